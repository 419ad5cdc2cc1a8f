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
Helpers of the ROS tests: parameter overrides, a deep QoS and a probe of the controller.

The loop itself (Context, nodes, executor, teardown) is
:class:`pgmpc_ros.nodes.in_process.InProcessLoop`.
"""

from diagnostic_msgs.msg import DiagnosticArray
from pgmpc_ros import interface
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.diagnostics import is_heartbeat
from pgmpc_ros.nodes.in_process import as_parameters
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

#: Seconds of sim time per step in the tests.
DT = 1800.0


def params(**values) -> list:
    """Return ``Parameter`` overrides of keyword values."""
    return as_parameters(values)


def deep(profile: QoSProfile) -> QoSProfile:
    """Return ``profile`` with a deep history (a probe must not drop a message)."""
    return QoSProfile(depth=1000, reliability=profile.reliability,
                      durability=profile.durability)


class Probe(Node):
    """
    Record what the controller publishes: commands, plans, centres and statuses.

    ``diagnostics`` holds the step statuses, ``heartbeats`` the 1 Hz heartbeats of every node
    (:func:`~pgmpc_ros.nodes.diagnostics.is_heartbeat`).
    """

    def __init__(self, name: str = 'probe', **kwargs):
        super().__init__(name, **kwargs)
        self.commands, self.plans, self.x_f, self.diagnostics = [], [], [], []
        self.heartbeats = []
        self.create_subscription(JointState, interface.COMMAND, self.commands.append,
                                 deep(qos.COMMAND_QOS))
        self.create_subscription(Float64MultiArray, interface.PLAN, self.plans.append,
                                 deep(qos.PLAN_QOS))
        self.create_subscription(JointState, interface.X_F, self.x_f.append,
                                 deep(qos.X_F_QOS))
        self.create_subscription(DiagnosticArray, interface.DIAGNOSTICS,
                                 self._on_diagnostics, deep(qos.DIAGNOSTICS_QOS))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        heartbeat = any(is_heartbeat(status) for status in msg.status)
        (self.heartbeats if heartbeat else self.diagnostics).append(msg)

    def statuses(self) -> list:
        """Return ``[(level, message, values)]`` of every diagnostics message received."""
        return [(m.status[0].level, m.status[0].message, conv.diagnostic_values(m))
                for m in self.diagnostics]
