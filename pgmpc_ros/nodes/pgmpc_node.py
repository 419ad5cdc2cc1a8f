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
``pgmpc_node``: the PG-MPC controller (or the standard MPC baseline) as a ROS node.

It subscribes to the plant's state and price forecast and, for each step whose state and
forecast it holds (matched by stamp), runs the core controller's ``step`` (the policy
rollout and the horizon solve), then publishes the command stamped with that step, the
plan, the centre ``x_f`` and a ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``.

When it acts (parameter ``trigger``):

* ``pair`` (default): as soon as the matched state and forecast of a new step are in.
  This is exactly one solve per step whatever the clock does. A timer on sim time cannot
  promise that: it first fires one period after the start (never at ``t = 0``, step 0) and,
  when ``/clock`` jumps a period, it fires on the clock message, which may be handled before
  the state of that step arrives.
* ``timer``: a timer at ``control_period`` on ROS time (``use_sim_time`` works) marks the
  steps that are due; a due step is solved once its matched pair is in. For a plant that
  keeps its own time (wall clock, no lockstep).

``policy_source``: ``inline`` evaluates ``policy_class`` in the node; ``topic`` asks a
``policy_node`` (``mode: guide``) over topics with a blocking round trip, so the node then
runs in a ``MultiThreadedExecutor`` and receives the answers in a callback group of their
own (see :mod:`pgmpc_ros.nodes.topic_policy`). Both give the identical closed loop.

``tau`` and ``rho`` may be changed at runtime (validated, then applied with
``PolicyGuidedMPC.set_terminal``); everything else is read-only.
"""

import sys
import threading
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.core.energy import energy_ocp, EnergyParams, grid_only_input
from pgmpc_ros.core.pgmpc import (Decision, FALLBACK_NAMES, PolicyGuidedMPC, SAFE, SOLVED,
                                  StandardMPC)
from pgmpc_ros.core.policy import load_policy
from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients
from pgmpc_ros.core.scenario import PAPER_GAMMA, PAPER_HORIZON, PAPER_RHO, PAPER_TAU
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.matching import StepPairs
from pgmpc_ros.nodes.parameters import (declare, energy_params, model_specs, NodeConfigError,
                                        ParamSpec, POLICY_MODEL)
from pgmpc_ros.nodes.topic_policy import PolicyUnavailable, TopicPolicy
from pgmpc_ros.solvers.factory import make_solver
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import ParameterException
from rclpy.executors import (ExternalShutdownException, MultiThreadedExecutor,
                             SingleThreadedExecutor)
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


CONTROLLERS = ('pgmpc', 'mpc')
POLICY_SOURCES = ('inline', 'topic')
TRIGGERS = ('pair', 'timer')
DEFAULT_POLICY_CLASS = 'pgmpc_ros.core.energy:RulePolicy'
DIAGNOSTIC_NAME = 'pgmpc_node: controller'

SPECS = model_specs(POLICY_MODEL) + [
    ParamSpec('controller', 'pgmpc', "'pgmpc' (PG-MPC) or 'mpc' (standard economic MPC)"),
    ParamSpec('policy_source', 'inline',
              "'inline' (policy_class in this node) or 'topic' (ask policy_node)"),
    ParamSpec('policy_class', DEFAULT_POLICY_CLASS,
              "guiding policy 'module:Class', built with params=EnergyParams(...)"),
    ParamSpec('policy_timeout', 5.0, 'wall seconds to wait for a policy answer (topic)',
              1e-3, 1e4),
    ParamSpec('solver_backend', 'production', 'horizon solver backend (solvers.factory)'),
    ParamSpec('solver_time_limit', 0.0, 'per-solve time budget in seconds; 0 = none',
              0.0, 1e4),
    ParamSpec('horizon', PAPER_HORIZON, 'prediction horizon N (steps)', 1, 10_000),
    ParamSpec('gamma', PAPER_GAMMA, 'discount factor in (0, 1]', 1e-9, 1.0),
    ParamSpec('tau', PAPER_TAU, 'radius of the terminal region X_f, >= 0 (runtime)',
              0.0, 1e9, read_only=False),
    ParamSpec('rho', PAPER_RHO, 'weight of the terminal cost V_f, > 0 (runtime)',
              0.0, 1e9, read_only=False),
    ParamSpec('control_period', 1800.0, 'step length in seconds of ROS time', 1e-3, 1e7),
    ParamSpec('trigger', 'pair',
              "'pair' (act on each matched state+forecast) or 'timer' (at control_period)"),
]


def choice(values: dict, name: str, allowed) -> str:
    """Return ``values[name]`` if it is one of ``allowed``, else raise NodeConfigError."""
    if values[name] not in allowed:
        raise NodeConfigError(f'parameter {name} must be one of {", ".join(allowed)}, '
                              f'got {values[name]!r}')
    return values[name]


def build_controller(name: str, ocp: EconomicOCP, params: EnergyParams, policy,
                     terminal: TerminalIngredients, backend: str,
                     time_limit: Optional[float]):
    """
    Build the controller exactly as :func:`pgmpc_ros.core.runs.build_controller` does.

    The core function takes a whole scenario (with its price profile), which a node does
    not have; this builds the same objects from the problem and the terminal ingredients.
    """
    if name == 'pgmpc':
        return PolicyGuidedMPC(ocp, policy, make_solver(ocp, terminal, backend, time_limit),
                               terminal, safe_input=lambda x, w: grid_only_input(params))
    return StandardMPC(ocp, make_solver(ocp, None, backend, time_limit), policy)


class PgmpcNode(Node):
    """The controller node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('pgmpc_node', **kwargs)
        values = declare(self, SPECS)
        self.controller_name = choice(values, 'controller', CONTROLLERS)
        self.policy_source = choice(values, 'policy_source', POLICY_SOURCES)
        self.trigger = choice(values, 'trigger', TRIGGERS)
        try:
            self.dt_s = float(values['control_period'])
            self.params = energy_params(values, self.dt_s)
            self.ocp = energy_ocp(self.params, values['horizon'], values['gamma'])
            self.terminal = TerminalIngredients(values['tau'], values['rho'])
        except ValueError as exc:
            raise NodeConfigError(str(exc)) from None

        self._answers = MutuallyExclusiveCallbackGroup()
        self.topic_policy: Optional[TopicPolicy] = None
        if self.policy_source == 'topic':
            query_pub = self.create_publisher(JointState, interface.POLICY_QUERY,
                                              qos.POLICY_QOS)
            self.topic_policy = TopicPolicy(query_pub.publish, values['policy_timeout'])
            self.create_subscription(JointState, interface.POLICY_ANSWER,
                                     self.topic_policy.on_answer, qos.POLICY_QOS,
                                     callback_group=self._answers)
            policy = self.topic_policy
        else:
            try:
                policy = load_policy(values['policy_class'], params=self.params)
            except (ValueError, TypeError) as exc:
                raise NodeConfigError(str(exc)) from None
        time_limit = values['solver_time_limit'] or None
        try:
            self.controller = build_controller(self.controller_name, self.ocp, self.params,
                                               policy, self.terminal,
                                               values['solver_backend'], time_limit)
        except ValueError as exc:
            raise NodeConfigError(str(exc)) from None
        self.safe_input = grid_only_input(self.params)

        self._lock = threading.Lock()
        self._pairs = StepPairs()
        self._due: Optional[tuple] = None
        self.solve_s: List[float] = []
        self.level_counts = [0] * len(FALLBACK_NAMES)
        self.errors = 0
        self.steps_done = 0

        self._command_pub = self.create_publisher(JointState, interface.COMMAND,
                                                  qos.COMMAND_QOS)
        self._plan_pub = self.create_publisher(Float64MultiArray, interface.PLAN, qos.PLAN_QOS)
        self._x_f_pub = self.create_publisher(JointState, interface.X_F, qos.X_F_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, interface.DIAGNOSTICS,
                                               qos.DIAGNOSTICS_QOS)
        self.create_subscription(JointState, interface.STATE, self._on_state, qos.STATE_QOS)
        self.create_subscription(JointState, interface.PRICE_FORECAST, self._on_forecast,
                                 qos.FORECAST_QOS)
        if self.trigger == 'timer':
            self.create_timer(values['control_period'], self._on_tick)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(
            f'{self.controller_name}: N={self.ocp.N} gamma={self.ocp.gamma:g} '
            f'tau={self.terminal.tau:g} rho={self.terminal.rho:g} '
            f'policy={self.policy_source} backend={values["solver_backend"]} '
            f'trigger={self.trigger}')

    @property
    def needs_threads(self) -> bool:
        """Return whether the node must spin in a multi-threaded executor (topic policy)."""
        return self.topic_policy is not None

    def _on_state(self, msg: JointState) -> None:
        self._pairs.add_state(conv.stamp_of(msg), conv.vector_of(msg))
        self._try_solve()

    def _on_forecast(self, msg: JointState) -> None:
        self._pairs.add_forecast(conv.stamp_of(msg), conv.vector_of(msg))
        self._try_solve()

    def _on_tick(self) -> None:
        self._due = self.get_clock().now().seconds_nanoseconds()
        self._try_solve()

    def _try_solve(self) -> None:
        stamp = self._pairs.peek()
        if stamp is None:
            return
        if self.trigger == 'timer' and (self._due is None or stamp > self._due):
            return
        stamp, x, prices = self._pairs.take()
        self._solve(stamp, x, prices)

    def _solve(self, stamp, x: np.ndarray, prices: np.ndarray) -> None:
        """Run the controller for the step of ``stamp`` and publish what it decided."""
        w = prices.reshape(-1, self.ocp.n_w)
        if w.shape[0] < self.ocp.N + 1:
            self.errors += 1
            self.get_logger().error(
                f'forecast has {w.shape[0]} prices, {self.ocp.N + 1} needed; step skipped',
                throttle_duration_sec=5.0)
            return
        if self.topic_policy is not None:
            self.topic_policy.stamp = stamp
        try:
            with self._lock:
                decision = self.controller.step(x, w)
        except PolicyUnavailable as exc:
            self.errors += 1
            self.controller.reset()
            self.get_logger().error(f'{exc}; publishing the safe command',
                                    throttle_duration_sec=5.0)
            decision = Decision(u=self.safe_input, level=SAFE, status='', solve_s=0.0)
        self._publish(stamp, decision)

    def _publish(self, stamp, decision: Decision) -> None:
        self.steps_done += 1
        self.level_counts[decision.level] += 1
        if decision.status:
            self.solve_s.append(decision.solve_s)
        self._command_pub.publish(conv.command_msg(decision.u, stamp))
        if decision.plan_x is not None:
            self._plan_pub.publish(conv.plan_msg(decision.plan_x, decision.plan_u))
        if decision.x_f is not None:
            self._x_f_pub.publish(conv.state_msg(decision.x_f, stamp))
        self._diag_pub.publish(self._diagnostics(stamp, decision))

    def _diagnostics(self, stamp, decision: Decision) -> DiagnosticArray:
        if decision.level == SOLVED:
            level = DiagnosticStatus.OK
        elif decision.level == SAFE:
            level = DiagnosticStatus.ERROR
        else:
            level = DiagnosticStatus.WARN
        fallback = FALLBACK_NAMES[decision.level]
        values = {
            'step': interface.step_of_stamp(stamp[0], stamp[1], self.dt_s),
            'controller': self.controller_name,
            'solve_status': decision.status,
            'solve_ms': decision.solve_s * 1e3,
            'terminal_distance': decision.terminal_distance,
            'fallback_level': fallback,
            'tau': self.terminal.tau,
            'rho': self.terminal.rho,
            'recentre_count': getattr(self.controller, 'recentre_count', 0),
            'errors': self.errors,
        }
        counts = zip(FALLBACK_NAMES, self.level_counts)
        values.update({f'count_{name}': n for name, n in counts})
        message = f'{fallback} ({decision.status or "no solve"})'
        return conv.diagnostics_msg(stamp, DIAGNOSTIC_NAME, level, message, values)

    def _validate_parameters(self, parameters) -> SetParametersResult:
        """Accept a change of tau/rho only if the pair forms valid terminal ingredients."""
        new = {p.name: p.value for p in parameters}
        if 'tau' not in new and 'rho' not in new:
            return SetParametersResult(successful=True)
        tau = new.get('tau', self.terminal.tau)
        rho = new.get('rho', self.terminal.rho)
        try:
            TerminalIngredients(tau, rho)
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        """Apply accepted tau/rho from the next solve on."""
        new = {p.name: p.value for p in parameters}
        if 'tau' not in new and 'rho' not in new:
            return
        terminal = TerminalIngredients(new.get('tau', self.terminal.tau),
                                       new.get('rho', self.terminal.rho))
        with self._lock:
            self.terminal = terminal
            if isinstance(self.controller, PolicyGuidedMPC):
                self.controller.set_terminal(terminal)
        self.get_logger().info(f'terminal ingredients now tau={terminal.tau:g} '
                               f'rho={terminal.rho:g}')


def main(args=None) -> int:
    """Run the controller node; return the exit status."""
    rclpy.init(args=args)
    try:
        node = PgmpcNode()
    except (NodeConfigError, ParameterException) as exc:
        print(f'pgmpc_node: error: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = MultiThreadedExecutor(num_threads=2) if node.needs_threads \
        else SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
