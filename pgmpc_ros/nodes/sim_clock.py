# Copyright 2026 pgmpc_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
``/clock`` read as CDR bytes by a node on sim time (``use_sim_time: true``).

rclpy's time source subscribes to ``/clock`` with a typed subscription: for every tick the
executor builds a ``rosgraph_msgs/Clock`` and its ``builtin_interfaces/Time`` from the bytes
(rclpy's field-by-field conversion), and the time source converts that into an
``rclpy.time.Time`` for the node's clock. The lockstep plant publishes one tick a step, so
this conversion is paid on every step of the ROS loop.

:func:`read_clock_raw` swaps the time source's subscription for a raw one with the same QoS
whose callback does what rclpy's ``TimeSource.clock_callback`` does with the stamp read from
the bytes: remember the tick and set every clock attached to the time source. The node's
clock, the ``use_sim_time`` parameter and what a change of it does stay rclpy's: set to
false, the time source destroys the subscription; set to true again, it creates its own
typed one. It relies on the time source's attributes of rclpy 7 (Jazzy); where they differ,
it changes nothing.
"""

from pgmpc_ros import interface
from pgmpc_ros.nodes import conversions as conv, qos
from rclpy.clock_type import ClockType
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

#: What rclpy's ``TimeSource`` holds that :func:`read_clock_raw` uses.
_TIME_SOURCE_ATTRIBUTES = ('_clock_sub', '_associated_clocks', '_last_time_set')


def read_clock_raw(node) -> bool:
    """
    Make ``node``'s time source read ``/clock`` raw; return whether it does now.

    Nothing changes (False) when the node is not on sim time (no ``/clock`` subscription)
    or when this rclpy keeps its time source differently. A tick whose bytes are not a
    ``Clock``, or whose time rclpy cannot hold (negative), leaves the clock as it was, with
    a throttled warning.
    """
    source = getattr(node, '_time_source', None)
    if not all(hasattr(source, name) for name in _TIME_SOURCE_ATTRIBUTES):
        return False
    typed = source._clock_sub
    if typed is None:
        return False
    if getattr(typed, 'raw', False):
        return True
    logger = node.get_logger()

    def on_clock(data) -> None:
        try:
            sec, nanosec = conv.clock_stamp(data)
            tick = Time(seconds=sec, nanoseconds=nanosec, clock_type=ClockType.ROS_TIME)
        except (ValueError, OverflowError) as exc:
            logger.warning(f'ignoring a {interface.CLOCK} message: {exc}',
                           throttle_duration_sec=5.0)
            return
        source._last_time_set = tick
        for clock in source._associated_clocks:
            clock.set_ros_time_override(tick)

    node.destroy_subscription(typed)
    source._clock_sub = node.create_subscription(Clock, interface.CLOCK, on_clock,
                                                 qos.CLOCK_QOS, raw=True)
    return True
