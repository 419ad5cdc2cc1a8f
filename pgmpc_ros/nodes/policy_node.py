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
``policy_node``: the guiding policy ``pi`` as a ROS node.

* ``mode: guide`` (default) answers queries: for each message on the query topic
  (``position = [x..., w...]``) it publishes ``pi(x, w)`` on the answer topic with the
  query's stamp and id (``header.frame_id``). ``pgmpc_node`` uses it with
  ``policy_source: topic``. It never waits: discovery matches each direction on its own,
  so the first query of a node that just started can arrive before that node's answer
  subscription has matched, and the answer topic keeps the last answers for it
  (:data:`~pgmpc_ros.nodes.qos.POLICY_QOS`). A node that publishes queries and
  never listens for answers costs one evaluation of ``pi`` per query, nothing more.
* ``mode: control`` drives the plant itself: for each step whose state and forecast it
  holds (matched by stamp) it publishes the command ``pi(x(k), p(k))`` stamped with the
  step, through the core's :class:`~pgmpc_ros.core.pgmpc.PolicyController` (the
  rule-based baseline through ROS).

The policy is ``policy_class`` (``module:Class``, built with ``params=EnergyParams(...)``
from the model parameters), by default the rule policy.
"""

import sys

from pgmpc_ros import interface
from pgmpc_ros.core.energy import energy_ocp
from pgmpc_ros.core.pgmpc import PolicyController
from pgmpc_ros.core.policy import load_policy
from pgmpc_ros.interface import node_topic
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.matching import StepPairs
from pgmpc_ros.nodes.parameters import (declare, energy_params, model_specs, NodeConfigError,
                                        ParamSpec, POLICY_MODEL)
from pgmpc_ros.nodes.pgmpc_node import choice, DEFAULT_POLICY_CLASS
from pgmpc_ros.nodes.sim_clock import read_clock_raw
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState

MODES = ('guide', 'control')

SPECS = model_specs(POLICY_MODEL) + [
    ParamSpec('mode', 'guide', "'guide' (answer queries) or 'control' (drive the plant)"),
    ParamSpec('policy_class', DEFAULT_POLICY_CLASS,
              "guiding policy 'module:Class', built with params=EnergyParams(...)"),
]


class PolicyNode(Node):
    """The policy node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('policy_node', **kwargs)
        read_clock_raw(self)   # on sim time, /clock as bytes (see sim_clock)
        values = declare(self, SPECS)
        self.mode = choice(values, 'mode', MODES)
        try:
            self.params = energy_params(values)
            self.policy = load_policy(values['policy_class'], params=self.params)
        except (TypeError, ValueError) as exc:
            raise NodeConfigError(str(exc)) from None
        self.ocp = energy_ocp(self.params)
        self.answered = 0
        self.commands = 0
        if self.mode == 'guide':
            self._answer_pub = self.create_publisher(
                JointState, node_topic(interface.POLICY_ANSWER), qos.POLICY_QOS)
            self.create_subscription(JointState, node_topic(interface.POLICY_QUERY),
                                     self._on_query, qos.POLICY_QOS)
        else:
            self.controller = PolicyController(self.policy)
            self._pairs = StepPairs()
            self._command_pub = self.create_publisher(
                JointState, node_topic(interface.COMMAND), qos.COMMAND_QOS)
            self.create_subscription(JointState, node_topic(interface.STATE), self._on_state,
                                     qos.STATE_QOS, raw=True)
            self.create_subscription(JointState, node_topic(interface.PRICE_FORECAST),
                                     self._on_forecast, qos.FORECAST_QOS, raw=True)
        self.get_logger().info(f'policy {values["policy_class"]} in mode {self.mode}')

    def _on_query(self, msg: JointState) -> None:
        x, w = conv.query_of(msg, self.ocp.n_x)
        self._answer_pub.publish(conv.answer_msg(self.policy(x, w), msg))
        self.answered += 1

    def _on_state(self, msg) -> None:
        self._take('state', msg, self._pairs.add_state)

    def _on_forecast(self, msg) -> None:
        self._take('forecast', msg, self._pairs.add_forecast)

    def _take(self, what: str, msg, add) -> None:
        """Hand a raw state or forecast to ``add(stamp, values)`` and act; warn if unreadable."""
        try:
            add(*conv.stamped_vector(msg))
        except ValueError as exc:
            self.get_logger().warning(f'{what} ignored: {exc}', throttle_duration_sec=5.0)
            return
        self._act()

    def _act(self) -> None:
        pair = self._pairs.take()
        if pair is None:
            return
        stamp, x, prices = pair
        decision = self.controller.step(x, prices.reshape(-1, self.ocp.n_w))
        self._command_pub.publish(conv.command_msg(decision.u, stamp))
        self.commands += 1


def main(args=None) -> int:
    """Run the policy node; return the exit status."""
    rclpy.init(args=args)
    try:
        node = PolicyNode()
    except (NodeConfigError, ParameterException) as exc:
        print(f'policy_node: error: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
