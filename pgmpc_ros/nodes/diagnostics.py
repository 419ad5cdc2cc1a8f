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
The ``/diagnostics`` of a node as ``diagnostic_updater`` publishes them: :class:`NodeStatus`.

Every node of the package has one status name, ``<node>: <task>`` (e.g.
``pgmpc_node: controller``), with the ``hardware_id`` of parameter ``site_id`` (``none``
when there is none: diagnostic_updater's convention, it warns on an empty id). Its status is
published

* at once when something happens (the controller's step, a rejected input): the step
  statuses, as ``diagnostic_updater.Updater.force_update``;
* and once a second of wall time, whatever the ROS clock does: the *heartbeat*, a summary
  (OK, WARN or ERROR, a message, the node's counters) from the node's ``summary()``. A
  ``diagnostic_aggregator`` marks a status STALE when it has not heard of it for 5 s; with
  control steps 1800 s apart only the heartbeat keeps it fresh.

A heartbeat's values begin with :data:`HEARTBEAT_KEY` (its period), so a consumer that wants
the step statuses only (a test, a bag comparison) can tell them apart
(:func:`is_heartbeat`). Like the step statuses, a heartbeat is built only while a
subscription is matched (``/diagnostics`` is volatile: a status nobody is matched to reaches
no one).
"""

from typing import Callable, Dict, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from pgmpc_ros import interface
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.parameters import ParamSpec
from rclpy.clock import Clock, ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation

#: Wall seconds between two heartbeats (diagnostic_updater's default period).
HEARTBEAT_PERIOD_S = 1.0
#: The first key of a heartbeat's values: its period in wall seconds.
HEARTBEAT_KEY = 'heartbeat_period_s'
#: ``hardware_id`` when the site has none (diagnostic_updater's convention).
NO_HARDWARE_ID = 'none'

#: ``site_id`` of every node: the ``hardware_id`` of its statuses.
SITE_ID_SPEC = ParamSpec(
    'site_id', NO_HARDWARE_ID,
    "hardware_id of this node's /diagnostics statuses: the site or device it runs; "
    "'none' when there is none")

#: ``(level, message, values)`` of a status.
Summary = Tuple[bytes, str, Dict[str, object]]


def is_heartbeat(status: DiagnosticStatus) -> bool:
    """Return whether ``status`` is a heartbeat (else a step status)."""
    return bool(status.values) and status.values[0].key == HEARTBEAT_KEY


def worst(*levels: bytes) -> bytes:
    """Return the worst of ``DiagnosticStatus`` levels (OK < WARN < ERROR)."""
    return max(levels, key=lambda level: level[0])


class NodeStatus:
    """
    The ``/diagnostics`` publisher of one node, its step statuses and its 1 Hz heartbeat.

    Parameters
    ----------
    node : rclpy.node.Node
        The node; the status is named after its fully qualified name.
    task : str
        What the status is about (``controller``, ``plant``, ``policy``).
    hardware_id : str
        The ``hardware_id`` of every status (parameter ``site_id``).
    summary : callable
        ``summary() -> (level, message, values)`` of the heartbeat, called each period.
    period_s : float
        Wall seconds between heartbeats.

    Attributes
    ----------
    name : str
        The status name, ``<node>: <task>``.
    publisher : rclpy.publisher.Publisher
        The ``/diagnostics`` publisher.
    heartbeats : int
        Heartbeats published.

    """

    def __init__(self, node, task: str, hardware_id: str, summary: Callable[[], Summary],
                 period_s: float = HEARTBEAT_PERIOD_S):
        self._node = node
        self.name = f'{node.get_fully_qualified_name().lstrip("/")}: {task}'
        self.hardware_id = hardware_id or NO_HARDWARE_ID
        self._summary = summary
        self.period_s = float(period_s)
        self.heartbeats = 0
        self.publisher = node.create_publisher(DiagnosticArray, interface.DIAGNOSTICS,
                                               qos.DIAGNOSTICS_QOS)
        # Wall time: the heartbeat must go on while sim time stands still between steps.
        self._timer = node.create_timer(self.period_s, self.beat,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def listened(self) -> bool:
        """Return whether a subscription is matched to ``/diagnostics``."""
        return self.publisher.get_subscription_count() > 0

    def message(self, stamp, level: bytes, message: str,
                values: Dict[str, object]) -> DiagnosticArray:
        """Return the ``DiagnosticArray`` of one status of this node, stamped ``stamp``."""
        return conv.diagnostics_msg(stamp, self.name, level, message, values,
                                    hardware_id=self.hardware_id)

    def publish(self, stamp, level: bytes, message: str, values: Dict[str, object]) -> None:
        """Publish a step status (see :meth:`message`)."""
        self.publisher.publish(self.message(stamp, level, message, values))

    def beat(self) -> None:
        """
        Publish the heartbeat: the node's summary, stamped with the node's ROS time now.

        An executor can still run a heartbeat that fell due just before its node was
        destroyed (the ``EventsExecutor`` queues timer events in its own thread); the
        destroyed publisher then raises ``InvalidHandle``, and there is nobody to tell.
        """
        try:
            if not self.listened():
                return
            level, message, values = self._summary()
            stamp = self._node.get_clock().now().seconds_nanoseconds()
            self.publish(stamp, level, message, {HEARTBEAT_KEY: self.period_s, **values})
        except rclpy_implementation.InvalidHandle:
            return
        self.heartbeats += 1

    def destroy(self) -> None:
        """Destroy the timer and the publisher (the node lives on)."""
        self._node.destroy_timer(self._timer)
        self._node.destroy_publisher(self.publisher)
