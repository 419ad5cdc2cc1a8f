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
  step, the decision of the core's :class:`~pgmpc_ros.core.pgmpc.PolicyController` (the
  rule-based baseline through ROS), checked by :func:`~pgmpc_ros.core.safety.safe_command`
  as pgmpc_node checks its commands.

Neither mode ends on bad input: a query or a state that is not finite numbers of the right
size (in control mode also a state outside the bounds by more than ``state_tolerance``, or
a forecast that is not finite), a policy that raises or answers no ``n_u`` finite numbers,
gets no answer or no command, a throttled warning, and is counted (``ignored``). In
control mode a state older than the last step acted on while the clock agrees with it
(the plant restarted) starts afresh (``clock_resets``).

The policy is ``policy_class`` (``module:Class``, built with ``params=EnergyParams(...)``
from the model parameters), by default the rule policy. ``p_bar_mode: trailing_quantile``
makes the rule's threshold a quantile of the last ``p_bar_window`` realised prices
(:mod:`pgmpc_ros.energy.policies`), each the first entry of a step's forecast (known in every
forecast mode). In mode ``control`` the node acts on that forecast. In mode ``guide`` a
query's ``w`` is a rollout step's data, not the step's realised price, so the node also
reads the forecast topic: it hears the price of each step once, in the order the steps
come, and answers a query stamped with step ``k`` with the threshold ``p_bar(k)``, after
``p(k)`` and before ``p(k + 1)``, as the core closed loop evaluates it
(:class:`~pgmpc_ros.energy.policies.ObservingController`). A query that arrives before its
step's forecast waits for it; one whose step has passed gets no answer (``ignored``).

``demand: true``: the step data are ``w(k) = (p(k), e(k))`` (a plant on a price file with a
``demand`` column, see :mod:`pgmpc_ros.interface`): a query is named ``x1, x2, p, e``, the
forecast carries the demands in ``effort``, and the policy and the grid-only fallback meet
each step's own demand. A query or forecast of the other form is ignored with the reason.
"""

from collections import deque
import sys
from typing import Optional

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.core.problem import finite_floats
from pgmpc_ros.core.safety import (check_forecast, check_state_values, safe_command,
                                   STATE_TOL)
from pgmpc_ros.energy.model import energy_ocp, grid_only_input
from pgmpc_ros.energy.policies import guide_policy, guide_settings, observe_price
from pgmpc_ros.interface import node_topic
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.diagnostics import NodeStatus, SITE_ID_SPEC
from pgmpc_ros.nodes.main import run_node
from pgmpc_ros.nodes.matching import StepPairs
from pgmpc_ros.nodes.parameters import (declare, DEMAND_SPEC, energy_params, GUIDE_SPECS,
                                        load_policy_class, model_specs, NodeConfigError,
                                        ParamSpec, POLICY_MODEL, STATE_TOLERANCE_SPEC)
from pgmpc_ros.nodes.pgmpc_node import choice, DEFAULT_POLICY_CLASS
from rclpy.node import Node
from sensor_msgs.msg import JointState

MODES = ('guide', 'control')
#: Queries kept for a step whose forecast has not arrived (a PG-MPC step asks N + 2 times).
QUERIES_WAITING = 1024

SPECS = model_specs(POLICY_MODEL) + GUIDE_SPECS + [
    ParamSpec('mode', 'guide', "'guide' (answer queries) or 'control' (drive the plant)"),
    ParamSpec('policy_class', DEFAULT_POLICY_CLASS,
              "guiding policy 'module:Class', built with params=EnergyParams(...)"),
    STATE_TOLERANCE_SPEC,
    DEMAND_SPEC,
    SITE_ID_SPEC,
]


class PolicyNode(Node):
    """The policy node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('policy_node', **kwargs)
        values = declare(self, SPECS)
        self.mode = choice(values, 'mode', MODES)
        try:
            self.params = energy_params(values)
            guide = guide_settings(values)
        except (TypeError, ValueError) as exc:
            raise NodeConfigError(str(exc)) from None
        self.ocp = energy_ocp(self.params, demand=bool(values['demand']))
        if guide.mode == 'fixed':
            self.policy = load_policy_class(values['policy_class'], self.ocp, params=self.params)
        else:
            try:
                self.policy = guide_policy(values['policy_class'], self.params, guide)
            except (TypeError, ValueError) as exc:
                raise NodeConfigError(str(exc)) from None
        self.answered = 0
        self.commands = 0
        #: Queries, states and forecasts that got no answer or command (see _evaluate).
        self.ignored = 0
        #: Times a state started a new timeline (control mode; the plant restarted).
        self.clock_resets = 0
        self.state_tol = max(STATE_TOL, float(values['state_tolerance']))
        if self.mode == 'guide':
            self._answer_pub = self.create_publisher(
                JointState, node_topic(interface.POLICY_ANSWER), qos.POLICY_QOS)
            self.create_subscription(JointState, node_topic(interface.POLICY_QUERY),
                                     self._on_query, qos.POLICY_QOS)
            #: The stamp of the last step whose price the policy heard, and the queries
            #: of a later step waiting for that step's forecast.
            self._heard, self._waiting = None, deque(maxlen=QUERIES_WAITING)
            if hasattr(self.policy, 'observe'):
                self.create_subscription(JointState, node_topic(interface.PRICE_FORECAST),
                                         self._on_guide_forecast, qos.INPUT_READ_QOS, raw=True)
        else:
            self._pairs = StepPairs()
            self._command_pub = self.create_publisher(
                JointState, node_topic(interface.COMMAND), qos.COMMAND_QOS)
            self.create_subscription(JointState, node_topic(interface.STATE), self._on_state,
                                     qos.INPUT_READ_QOS, raw=True)
            self.create_subscription(JointState, node_topic(interface.PRICE_FORECAST),
                                     self._on_forecast, qos.INPUT_READ_QOS, raw=True)
        #: ``ignored`` at the last heartbeat (WARN when it grew since).
        self._ignored_at_beat = 0
        self.status = NodeStatus(self, 'policy', values['site_id'], self._summary)
        self.get_logger().info(f'policy {values["policy_class"]} in mode {self.mode}')

    def _summary(self) -> tuple:
        """Return the heartbeat ``(level, message, values)``: WARN if it ignored any since."""
        new, self._ignored_at_beat = self.ignored - self._ignored_at_beat, self.ignored
        level, message = DiagnosticStatus.OK, f'mode {self.mode}'
        if new:
            level, message = DiagnosticStatus.WARN, f'mode {self.mode}; {new} inputs ignored'
        return level, message, {'mode': self.mode, 'answered': self.answered,
                                'commands': self.commands, 'ignored': self.ignored,
                                'clock_resets': self.clock_resets}

    def _on_query(self, msg: JointState) -> None:
        if hasattr(self.policy, 'observe') and conv.stamp_of(msg) != self._heard:
            # kept until the forecast of its step: a restarted plant's first step may come
            # with a stamp before the last one heard
            self._waiting.append(msg)
            return
        self._answer(msg)

    def _drop(self, msg: JointState, why: str) -> None:
        self.ignored += 1
        self.get_logger().warning(f'query {msg.header.frame_id!r} ignored: {why} '
                                  f'({self.ignored} so far)', throttle_duration_sec=5.0)

    def _on_guide_forecast(self, msg) -> None:
        """Hear ``p(k)`` of a new step's forecast, then answer the queries of that step."""
        try:
            stamp, prices = conv.stamped_forecast(msg, self.ocp.n_w > 1)
        except ValueError as exc:
            self.ignored += 1
            self.get_logger().warning(f'forecast ignored: {exc} ({self.ignored} so far)',
                                      throttle_duration_sec=5.0)
            return
        if stamp == self._heard:
            return
        if prices.size < self.ocp.n_w or not np.all(np.isfinite(prices)):
            self.ignored += 1
            self.get_logger().warning(f'forecast at {stamp[0]}.{stamp[1]:09d} s ignored: not '
                                      f'{self.ocp.n_w} finite prices ({self.ignored} so far)',
                                      throttle_duration_sec=5.0)
            return
        observe_price(self.policy, prices.reshape(-1, self.ocp.n_w))
        self._heard = stamp
        waiting, self._waiting = list(self._waiting), deque(maxlen=QUERIES_WAITING)
        for query in waiting:
            if conv.stamp_of(query) == stamp:
                self._answer(query)
            elif conv.stamp_of(query) < stamp:
                self._drop(query, 'its step has passed')
            else:
                self._waiting.append(query)

    def _answer(self, msg: JointState) -> None:
        """Publish ``pi(x, w)`` for a query (nothing for a bad one: counted, warned)."""
        try:
            x, w = conv.query_of(msg, self.ocp.n_x, self.ocp.n_w)
        except ValueError as exc:
            self.ignored += 1
            self.get_logger().warning(f'query {msg.header.frame_id!r} ignored: {exc} '
                                      f'({self.ignored} so far)', throttle_duration_sec=5.0)
            return
        u = self._evaluate(x, w, f'query {msg.header.frame_id!r}')
        if u is None:
            return
        self._answer_pub.publish(conv.answer_msg(u, msg))
        self.answered += 1

    def _evaluate(self, x: np.ndarray, w: np.ndarray, what: str) -> Optional[np.ndarray]:
        """
        Return ``pi(x, w)``, or None (counted in ``ignored``, a throttled warning).

        None when ``x`` is not ``n_x`` finite numbers, ``w`` not at least one finite row,
        the policy raises or its answer is not ``n_u`` finite numbers: a bad query or a
        faulty policy must not end the node (an asker that gets no answer falls back after
        its ``policy_timeout``).
        """
        ocp = self.ocp
        why = ''
        if finite_floats(x, ocp.n_x) is None:
            why = f'x is not {ocp.n_x} finite numbers'
        elif w.size < ocp.n_w or not np.all(np.isfinite(w)):
            why = f'w is not at least {ocp.n_w} finite numbers'
        else:
            try:
                u = np.asarray(self.policy(x, w), dtype=float).reshape(-1)
            except Exception as exc:  # noqa: B902 - the node must outlive a faulty policy
                why = f'the policy raised {type(exc).__name__}: {exc}'.splitlines()[0]
            else:
                if finite_floats(u, ocp.n_u) is not None:
                    return u
                why = f'the policy gave {u.size} numbers, not {ocp.n_u} finite ones'
        self.ignored += 1
        self.get_logger().warning(f'{what} ignored: {why} ({self.ignored} so far)',
                                  throttle_duration_sec=5.0)
        return None

    def _on_state(self, msg) -> None:
        self._take('state', msg, self._add_state,
                   lambda raw: conv.stamped_vector(raw, interface.STATE_NAMES, 'state'))

    def _add_state(self, stamp, x) -> None:
        now = self.get_clock().now().seconds_nanoseconds()
        if self._pairs.timeline_restarted(stamp, now):
            self.clock_resets += 1
            self.get_logger().warning('the clock went back: a new timeline, held state and '
                                      'forecast dropped', throttle_duration_sec=5.0)
        self._pairs.add_state(stamp, x)

    def _on_forecast(self, msg) -> None:
        self._take('forecast', msg, self._pairs.add_forecast,
                   lambda raw: conv.stamped_forecast(raw, self.ocp.n_w > 1))

    def _take(self, what: str, msg, add, read) -> None:
        """Hand a raw state or forecast ``read(msg)`` to ``add(stamp, values)`` and act."""
        try:
            add(*read(msg))
        except ValueError as exc:
            self.ignored += 1
            self.get_logger().warning(f'{what} ignored: {exc} ({self.ignored} so far)',
                                      throttle_duration_sec=5.0)
            return
        self._act()

    def _act(self) -> None:
        pair = self._pairs.take()
        if pair is None:
            return
        stamp, x, prices = pair
        step = f'step at {stamp[0]}.{stamp[1]:09d} s'
        verdict = check_state_values(x, self.ocp, self.state_tol)
        if not verdict.ok:
            self.ignored += 1
            self.get_logger().warning(f'{step}: no command, {verdict.reason}',
                                      throttle_duration_sec=5.0)
            return
        verdict = check_forecast(prices, 1, self.ocp.n_w)
        if not verdict.ok:
            self.ignored += 1
            self.get_logger().warning(f'{step}: no command, {verdict.reason}',
                                      throttle_duration_sec=5.0)
            return
        w = prices.reshape(-1, self.ocp.n_w)
        observe_price(self.policy, w)
        u = self._evaluate(x, w[0], step)
        if u is None:
            return
        # PolicyController.step's decision pi(x, w(k)), checked as pgmpc_node checks its
        # commands: the plant must not get a command that breaks a constraint.
        u, report = safe_command(self.ocp, x, u, w[0], grid_only_input(self.params, w[0]))
        if not report.safe:
            self.ignored += 1
            self.get_logger().error(f'{step}: no safe command ({report.reason})',
                                    throttle_duration_sec=5.0)
            return
        self._command_pub.publish(conv.command_msg(u, stamp))
        self.commands += 1


def main(args=None) -> int:
    """Run the policy node until stopped; return the exit status (see :func:`run_node`)."""
    return run_node(PolicyNode, 'policy_node', args)


if __name__ == '__main__':
    sys.exit(main())
