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
The messages of the ROS lockstep loop alone: what rclpy costs a step before any logic.

A step of ``pgmpc_demo``'s loop is eight messages: the plant publishes ``/clock``, the
state, the price forecast and its accumulated cost; pgmpc_node takes the state and the
forecast and publishes the command; the plant takes the command and starts the next step.
:func:`message_loop` runs exactly those messages between two nodes that do nothing else:
the same types, sizes, topics and QoS profiles, built by the same reused messages and read
by the same conversions (:mod:`pgmpc_ros.nodes.conversions`), in one Context with
discovery OFF, spun by the loop's executor in ``spin_until_future_complete``. No bounds,
no matching by step, no controller, no safety check, no plant model.

Its time per step is the floor under what the ROS loop adds to the core loop: no node of
the package can add less while it keeps these eight messages. ``ros_lockstep`` runs it
after each repetition's ROS loops and reports it beside the ROS loop's overhead.
"""

import time

import numpy as np

from pgmpc_ros import interface
from pgmpc_ros.interface import node_topic


def message_loop(steps: int, horizon: int = 48, executor_kind: str = 'auto',
                 timeout_s: float = 120.0) -> float:
    """
    Run ``steps`` lockstep steps of the loop's messages alone; return the wall seconds.

    Parameters
    ----------
    steps : int
        Steps (each: ``/clock``, state, forecast and cost published, state and forecast
        taken and read, the command published, taken and read).
    horizon : int
        ``N``: the forecast carries ``N + 1`` prices, as the plant's does.
    executor_kind : str
        The executor (:data:`~pgmpc_ros.nodes.spinning.EXECUTOR_KINDS`), as the ROS loop's.
    timeout_s : float
        Wall seconds after which a loop not finished raises.

    Returns
    -------
    float
        Wall seconds from the first step's messages to the last command taken.

    Raises
    ------
    RuntimeError
        When the last command has not been taken within ``timeout_s``.

    """
    from pgmpc_ros.nodes.in_process import InProcessLoop

    with InProcessLoop(discovery='OFF', executor_kind=executor_kind) as loop:
        pair = _MessagePair(loop, steps, horizon)
        start = time.perf_counter()
        pair.publish_step()
        # as InProcessLoop.run spins: many steps in one call, not a return per message
        while (not pair.finished.done() and loop.context.ok()
               and time.perf_counter() < start + timeout_s):
            loop.executor.spin_until_future_complete(pair.finished, timeout_sec=0.5)
        if not pair.finished.done():
            raise RuntimeError(f'message loop: {pair.k} of {steps} steps in {timeout_s} s')
        return time.perf_counter() - start


class _MessagePair:
    """A plant that only publishes a step's messages, a controller that only answers them."""

    def __init__(self, loop, steps: int, horizon: int):
        from rclpy.node import Node
        from rclpy.task import Future
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        from pgmpc_ros.nodes import conversions as conv
        from pgmpc_ros.nodes import qos
        self._conv, self.steps, self.k, self.finished = conv, steps, 0, Future()
        plant = loop.add(Node('floor_plant', context=loop.context))
        controller = loop.add(Node('floor_controller', context=loop.context))
        self._state, self._prices = np.array([1200.0, 6720.0]), np.linspace(0.1, 0.2, horizon + 1)
        self._clock_msg = conv.ReusedClock()
        self._state_msg = conv.ReusedVector(interface.STATE_NAMES)
        self._forecast_msg = conv.ReusedVector()
        self._command_msg = conv.ReusedVector(interface.INPUT_NAMES)
        self._pubs = [plant.create_publisher(kind, name, qos.TOPIC_QOS[topic])
                      for topic, kind, name in (
                          (interface.CLOCK, Clock, interface.CLOCK),
                          (interface.STATE, JointState, node_topic(interface.STATE)),
                          (interface.PRICE_FORECAST, JointState,
                           node_topic(interface.PRICE_FORECAST)),
                          (interface.PLANT_COST, Float64, node_topic(interface.PLANT_COST)))]
        self._command_pub = controller.create_publisher(
            JointState, node_topic(interface.COMMAND), qos.COMMAND_QOS)
        self._taken = {'state': None, 'forecast': None}
        for topic, callback in ((interface.STATE, self._on_state),
                                (interface.PRICE_FORECAST, self._on_forecast)):
            controller.create_subscription(JointState, node_topic(topic), callback,
                                           qos.INPUT_READ_QOS, raw=True)
        plant.create_subscription(JointState, node_topic(interface.COMMAND), self._on_command,
                                  qos.COMMAND_READ_QOS, raw=True)

    def publish_step(self) -> None:
        """Publish ``/clock``, the state, the forecast and the cost of step ``k``."""
        stamp = self._conv.stamp_of_step(self.k, 1800.0)
        clock, state, forecast, cost = self._pubs
        clock.publish(self._clock_msg(stamp))
        state.publish(self._state_msg(self._state, stamp))
        forecast.publish(self._forecast_msg(self._prices, stamp))
        cost.publish(self._conv.cost_msg(float(self.k)))

    def _on_state(self, msg) -> None:
        self._taken['state'] = self._conv.stamped_vector(msg, interface.STATE_NAMES, 'state')[0]
        self._answer()

    def _on_forecast(self, msg) -> None:
        self._taken['forecast'] = self._conv.stamped_forecast(msg, False)[0]
        self._answer()

    def _answer(self) -> None:
        stamp = self._taken['state']
        if stamp is not None and stamp == self._taken['forecast']:
            self._command_pub.publish(self._command_msg(np.zeros(len(interface.INPUT_NAMES)),
                                                        stamp))

    def _on_command(self, msg) -> None:
        self._conv.stamped_vector(msg, interface.INPUT_NAMES, 'command')
        self.k += 1
        if self.k < self.steps:
            self.publish_step()
        else:
            self.finished.set_result(True)
