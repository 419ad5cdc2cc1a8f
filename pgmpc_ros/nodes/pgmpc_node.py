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
plan, the centre ``x_f`` and a ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics``
(the last three, volatile streams, only while a subscription is matched: :func:`listened`).

When it acts (parameter ``trigger``):

* ``pair`` (default): as soon as the matched state and forecast of a new step are in.
  This is exactly one solve per step whatever the clock does. A timer on sim time cannot
  promise that: it first fires one period after the start (never at ``t = 0``, step 0) and,
  when ``/clock`` jumps a period, it fires on the clock message, which may be handled before
  the state of that step arrives.
* ``timer``: a timer at ``control_period`` on ROS time (``use_sim_time`` works) marks the
  steps that are due; a due step is solved once its matched pair is in. For a plant that
  keeps its own time (no lockstep). The stamps and this node's clock must be one time:
  ``plant_sim_node`` stamps sim time and publishes ``/clock`` also when free-running, so
  next to it run this node with ``use_sim_time:=true`` (on wall time every state is
  rejected as stale, its stamp steps behind now by decades).

A managed (lifecycle) node (``rclpy.lifecycle``): its parameters are declared when it is
built; ``configure`` builds the controller, topics and timers from them (a bad value fails
the transition, the node stays unconfigured); ``activate`` starts the commands with the
controller re-initialised from the current state (``x_f = phi_pi(N; x)``); ``deactivate``
stops them (a lockstep plant applies its safe input after its ``command_timeout``) while
``/diagnostics`` goes on and says ``inactive``; ``cleanup`` destroys what configure built.
``/pgmpc_node/get_state`` and ``change_state`` (``lifecycle_msgs``) answer as for any
lifecycle node. With ``autostart: true`` (default) it configures and activates itself when
built (a bad parameter then raises, as for any node of the package).

``/diagnostics`` (:class:`~pgmpc_ros.nodes.diagnostics.NodeStatus`): the status
``<node>: controller`` with ``hardware_id`` = ``site_id``, published at each step (and each
rejected input) and as a 1 Hz wall-clock heartbeat: the last step's level and message (or
WARN ``inactive``) with every counter. A step is OK only when solved with the centre as
planned; a fallback, a blended command, a soft-terminal slack, a step without a forecast or
with policy queries not answered in time is WARN; the safe input or a replaced command is
ERROR (:func:`step_status`).

``policy_source``: ``inline`` evaluates ``policy_class`` in the node; ``topic`` asks a
``policy_node`` (``mode: guide``) over topics with a blocking round trip; the answers
arrive on a helper node ``<name>_policy_client`` spun by a thread of its own (see
:mod:`pgmpc_ros.nodes.topic_policy`). Both give the identical closed loop.
``p_bar_mode: trailing_quantile`` makes the rule policy's threshold a quantile of the last
``p_bar_window`` realised prices, each heard from the step's forecast before the solve
(:func:`pgmpc_ros.energy.policies.observe_price`), as in the core closed loop; with
``policy_source: topic`` the policy node's own ``p_bar_mode`` decides (it hears the same
forecasts, see :mod:`pgmpc_ros.nodes.policy_node`).

``demand: true`` plans with a time-varying demand: the forecast carries ``e(k..k+N)`` in
``effort`` (a plant on a price file with a ``demand`` column), the step data are
``w(k) = (p(k), e(k))`` and each stage's balance is ``u1 + u4 + u5 = e(k)``
(:func:`~pgmpc_ros.energy.model.energy_ocp` with ``demand=True``); the grid-only fallback
meets the step's own demand. A forecast with a demand where none is planned with, or
without one where it is, or with another number of demands than of prices, is rejected
with the reason (``rejected_forecast_demand``).

``tau`` and ``rho`` may be changed at runtime (validated, then applied with
``PolicyGuidedMPC.set_terminal``); everything else is read-only, ``use_sim_time`` too (the
stamps are checked against this node's clock). ``policy_class`` must name a class whose
instances are policies, checked on one call at start
(:func:`~pgmpc_ros.nodes.parameters.load_policy_class`). A positive
``terminal_slack_penalty`` makes the terminal constraint soft (see
:class:`~pgmpc_ros.core.problem.TerminalIngredients`; the paper's guarantees assume the hard
constraint, the default 0).

Reliability:

* Every state is read by name (:func:`~pgmpc_ros.interface.by_name`): a
  permutation of ``x1, x2`` is mapped, unknown, missing or duplicate names are rejected
  with the reason; a forecast must have no names. A stamp further than
  ``stamp_tolerance`` from the step grid ``k * control_period`` is rejected; one within it
  is taken as its step's own stamp (the pair is matched, and the command stamped, by step).
* States and forecasts are kept by stamp, several of each
  (:class:`~pgmpc_ros.nodes.matching.StepPairs`), and the subscriptions queue several
  (:data:`~pgmpc_ros.nodes.qos.INPUT_READ_QOS`): a rejected message never displaces a
  valid one of the same step, nor a valid one of another step the current step's pair,
  and a rejected forecast never makes the node act before the valid one of its step.
* Every step that ends without a command from this node is counted with its cause
  (:class:`~pgmpc_ros.nodes.matching.StepLedger`: no state, state rejected, no usable
  forecast, no safe command; ``lost_*`` in ``/diagnostics``), logged, and named in the
  status of the next step commanded.
* Every received state and forecast passes :class:`~pgmpc_ros.nodes.input_check.InputGate`
  (the core's ``check_state`` / ``check_forecast``: finite, right size, within the bounds,
  stamp not older than ``max_state_age`` nor as far ahead, not going backwards, at least
  ``N + 1`` prices, a forecast stamp not further ahead than ``max_state_age`` either). A
  rejected message is not used: a throttled error, a ``/diagnostics`` ERROR with the
  reason, counted by kind. Without a valid state of a step nothing is published for it (a
  lockstep plant applies grid-only after its ``command_timeout``). Until the first
  ``/clock`` arrives (sim time, e.g. just after a restart) the age is not checked, only the
  order, so a restarted node acts on the plant's latched state at once.
* A state outside the bounds by at most ``state_tolerance`` (kWh; a measured charge a hair
  below empty or above full) is used as it is (``states_outside``): the plan starts from
  it (PG-MPC's plan brings the state back within the bounds, its first state after the
  current one must be in ``X``) and ``safe_command`` lets no command take it further out.
  Refused, it would stop the commands until the reading moved back, which a battery held
  by grid-only never does. Further out it is rejected.
* When the node's clock goes back behind the last accepted state by more than
  ``max_state_age`` (the simulation behind ``/clock`` restarted, a clock set back), the
  held state and forecast are dropped and the controller starts afresh
  (``clock_resets``); otherwise every state of the new timeline would be rejected as going
  backwards. A clock back at 0 once it has run is such a time (a restarted plant's step
  0), not a clock that has not started: that step is commanded.
* A valid state whose valid forecast has not come within ``forecast_timeout`` wall
  seconds (when that is > 0) is acted on without a solve: the first input of the candidate
  ``zeta`` of the previous step's plan if the controller made one at the previous step,
  else the safe grid-only input; the step data ``w(k)`` is the row of step ``k`` of the
  newest valid forecast held. The controller is reset (it re-centres at the next solve).
  When no valid forecast covers the step, nothing is published. A rejected forecast does
  not cut the wait short (the valid one may come just after it): with
  ``forecast_timeout: 0`` a step whose only forecasts were rejected gets no command and
  is counted lost (``lost_forecast``, the rejection its reason).
* Every command goes through :func:`pgmpc_ros.core.safety.safe_command` in one place just
  before it is published (:meth:`PgmpcNode._emit`), with the grid-only input as the fallback
  and, with ``eta2_margin > 0``, the pessimistic models ``eta2 -+ eta2_margin`` (a plant
  whose efficiency is not known exactly).
  A command the check has blended or replaced was not the controller's plan, so the
  controller is reset; an ``unsafe`` result is not published at all.
* A step that follows a step this node did not command (a rejected state, a restart) starts
  the controller afresh from the current state (``x_f = phi_pi(N; x)``): the centre and the
  candidate it held were meant for another step.
* With ``policy_source: topic``, a policy node that stops answering costs at most one
  ``policy_timeout`` per step (see :mod:`pgmpc_ros.nodes.topic_policy`); the core's chain
  then falls back to the candidate, or to the safe input. Such a step logs a throttled
  WARN and its status is at least WARN, naming the timeout and the fallback.
"""

from dataclasses import dataclass, fields, replace
from functools import partial
import math
import sys
import threading
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.core.pgmpc import (CANDIDATE, Decision, FALLBACK_NAMES, POLICY,
                                  PolicyGuidedMPC, SAFE, SOLVED)
from pgmpc_ros.core.problem import RHO_MAX, SLACK_PENALTY_MAX, TerminalIngredients
from pgmpc_ros.core.safety import ACTIONS, safe_command, SafetyReport, STATE_TOL
from pgmpc_ros.energy.mismatch import pessimistic_models
from pgmpc_ros.energy.model import energy_ocp, grid_only_input
from pgmpc_ros.energy.policies import guide_policy, guide_settings, observe_price
from pgmpc_ros.energy.runs import energy_controller
from pgmpc_ros.energy.scenario import PAPER_GAMMA, PAPER_HORIZON, PAPER_RHO, PAPER_TAU
from pgmpc_ros.interface import node_topic
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.diagnostics import NodeStatus, SITE_ID_SPEC
from pgmpc_ros.nodes.input_check import InputGate, KINDS, STAMP_TOLERANCE_S
from pgmpc_ros.nodes.main import run_node
from pgmpc_ros.nodes.matching import LOST_CAUSES, StepLedger, StepPairs
from pgmpc_ros.nodes.parameters import (declare, DEMAND_SPEC, energy_params, GUIDE_SPECS,
                                        load_policy_class, model_specs, NodeConfigError,
                                        ParamSpec, POLICY_MODEL, STATE_TOLERANCE_SPEC)
from pgmpc_ros.nodes.spinning import BackgroundSpinner
from pgmpc_ros.nodes.topic_policy import TopicPolicy
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


CONTROLLERS = ('pgmpc', 'mpc')
POLICY_SOURCES = ('inline', 'topic')
TRIGGERS = ('pair', 'timer')
DEFAULT_POLICY_CLASS = 'pgmpc_ros.energy.model:RulePolicy'
#: How often the node looks whether a held state has waited ``forecast_timeout`` (wall s).
FORECAST_WATCH_PERIOD_S = 0.02

SPECS = model_specs(POLICY_MODEL) + GUIDE_SPECS + [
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
    DEMAND_SPEC,
    ParamSpec('tau', PAPER_TAU, 'radius of the terminal region X_f, >= 0 (runtime)',
              0.0, 1e9, read_only=False),
    ParamSpec('rho', PAPER_RHO, 'weight of the terminal cost V_f, > 0 (runtime; up to 1e4: '
              'larger weights break the solver numerics)', 0.0, RHO_MAX, read_only=False),
    ParamSpec('terminal_slack_penalty', 0.0,
              '0 = hard terminal constraint |x(N) - x_f| <= tau (the paper); > 0 = soft: '
              '<= tau + s, s >= 0, cost += penalty * s (1e3 is above the multiplier here; '
              'up to 1e6)', 0.0, SLACK_PENALTY_MAX),
    ParamSpec('control_period', 1800.0, 'step length in seconds of ROS time', 1e-3, 1e7),
    ParamSpec('trigger', 'pair',
              "'pair' (act on each matched state+forecast) or 'timer' (at control_period)"),
    ParamSpec('max_state_age', 3600.0,
              'seconds of ROS time a state stamp may be older (or newer) than now; '
              'use >= control_period', 0.0, 1e9),
    ParamSpec('stamp_tolerance', STAMP_TOLERANCE_S,
              'seconds a state or forecast stamp may lie off the step grid '
              'k * control_period; further off it is rejected', 0.0, 1e6),
    STATE_TOLERANCE_SPEC,
    ParamSpec('eta2_margin', 0.0,
              'uncertainty of the large battery efficiency eta2: each command must keep the '
              'next state in bounds for eta2 - margin and eta2 + margin too (0 = the model '
              'only)', 0.0, 0.5),
    ParamSpec('forecast_timeout', 0.0,
              'wall seconds a valid state waits for its forecast before the node acts '
              'without a solve; 0 = wait (no command)', 0.0, 1e6),
    ParamSpec('autostart', True,
              'configure and activate at start; false = wait unconfigured for the '
              'lifecycle services (change_state)'),
    SITE_ID_SPEC,
]


@dataclass(frozen=True)
class StatusCounters:
    """
    The counters every status of the node carries after the values of its step.

    Each field name is the key of its pair in ``/diagnostics``, in this order. The
    ``count_*`` fields are the decisions by fallback level
    (:data:`~pgmpc_ros.core.pgmpc.FALLBACK_NAMES`), ``safety_*`` the outcomes of
    ``safe_command`` (:data:`~pgmpc_ros.core.safety.ACTIONS`), ``rejected_*`` the rejected
    inputs by kind (:data:`~pgmpc_ros.nodes.input_check.KINDS`), ``lost_*`` the steps that
    ended without a command by cause (:data:`~pgmpc_ros.nodes.matching.LOST_CAUSES`).
    """

    tau: float
    rho: float
    solver_time_limit: float
    recentre_count: int
    controller_resets: int
    errors: int
    input_accepted: int
    input_rejected: int
    last_input_error: str
    without_forecast: int
    held_steps: int
    controller_errors: int
    policy_timeouts: int
    clock_resets: int
    states_outside: int
    lost_steps: int
    lost_no_state: int
    lost_state_rejected: int
    lost_forecast: int
    lost_unsafe: int
    count_solved: int
    count_recentred: int
    count_candidate: int
    count_policy: int
    count_safe: int
    safety_passed: int
    safety_repaired: int
    safety_blended: int
    safety_fallback: int
    safety_unsafe: int
    rejected_state_size: int
    rejected_state_finite: int
    rejected_state_bounds: int
    rejected_state_stale: int
    rejected_state_future: int
    rejected_state_backwards: int
    rejected_state_names: int
    rejected_state_grid: int
    rejected_forecast_format: int
    rejected_forecast_finite: int
    rejected_forecast_short: int
    rejected_forecast_future: int
    rejected_forecast_names: int
    rejected_forecast_grid: int
    rejected_forecast_demand: int

    def as_dict(self) -> Dict[str, object]:
        """Return ``{key: value}`` in field order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def listened(publisher) -> bool:
    """
    Return whether a subscription is matched to ``publisher`` (of a volatile topic).

    A volatile writer keeps nothing for subscriptions that match later, so a message
    published while none is matched is delivered to no one: skipping it changes nothing a
    subscriber, recorder or late joiner could see. A lockstep simulation without listeners
    on plan, x_f and ``/diagnostics`` then does not build them each step (the status alone
    is ~46 key/value messages). Not for latched topics.
    """
    return publisher.get_subscription_count() > 0


def choice(values: dict, name: str, allowed) -> str:
    """Return ``values[name]`` if it is one of ``allowed``, else raise NodeConfigError."""
    if values[name] not in allowed:
        raise NodeConfigError(f'parameter {name} must be one of {", ".join(allowed)}, '
                              f'got {values[name]!r}')
    return values[name]


@dataclass(frozen=True)
class ControllerSetup:
    """
    What ``pgmpc_node`` builds from its parameter values (:func:`controller_setup`).

    Attributes
    ----------
    name : 'pgmpc' or 'mpc'.
    dt_s : step length in seconds (``control_period``).
    params, ocp, terminal : the model numbers, the economic OCP and ``(tau, rho, penalty)``.
    controller : the core controller (``reset()``, ``step(x, w) -> Decision``).
    policy : the guide policy; one with a price record (``p_bar_mode: trailing_quantile``)
        hears each step's price before the controller steps (:func:`observe_price`).
    safety_models : the dynamics with ``eta2 -+ eta2_margin`` every command is checked with.

    """

    name: str
    dt_s: float
    params: object
    ocp: object
    terminal: TerminalIngredients
    controller: object
    safety_models: tuple
    policy: object = None

    def safe_input(self, w_k: np.ndarray) -> np.ndarray:
        """Return the grid-only input of the step data ``w_k``, the fallback of the check."""
        return grid_only_input(self.params, w_k)

    def check(self, x: np.ndarray, decision: Decision, w_k: np.ndarray) -> tuple:
        """
        Return ``(u, report, restart)``: the command ``safe_command`` lets through.

        ``restart``: the controller must start afresh, because nothing safe was found or
        the command was blended or replaced (the plan behind the centre was not applied).
        """
        u, report = safe_command(self.ocp, x, decision.u, w_k, self.safe_input(w_k),
                                 self.safety_models)
        restart = not report.safe or (report.action in ('blended', 'fallback')
                                      and decision.level < POLICY)
        return u, report, restart


def controller_setup(values: dict, topic_policy=None) -> ControllerSetup:
    """
    Build the controller of ``pgmpc_node`` from its parameter values (as declared).

    The node and ``pgmpc_replay`` (a recording fed to a new build) build it here, so both
    run the same controller for the same parameters.

    Parameters
    ----------
    values : dict
        Parameter name -> value, every name of :data:`SPECS`.
    topic_policy : callable, optional
        Called (after the model numbers are checked) to make the guiding policy; by default
        ``policy_class`` is loaded inline.

    Returns
    -------
    ControllerSetup
        The controller and what its commands are checked with.

    Raises
    ------
    NodeConfigError
        A value or combination the controller cannot run with.

    """
    name = choice(values, 'controller', CONTROLLERS)
    try:
        dt_s = float(values['control_period'])
        params = energy_params(values, dt_s)
        ocp = energy_ocp(params, values['horizon'], values['gamma'], bool(values['demand']))
        terminal = TerminalIngredients(values['tau'], values['rho'],
                                       values['terminal_slack_penalty'])
    except ValueError as exc:
        raise NodeConfigError(str(exc)) from None
    try:
        guide = guide_settings(values)
    except ValueError as exc:
        raise NodeConfigError(str(exc)) from None
    if topic_policy is not None:
        policy = topic_policy()
    else:
        try:
            policy = (load_policy_class(values['policy_class'], ocp, params=params)
                      if guide.mode == 'fixed'
                      else guide_policy(values['policy_class'], params, guide))
        except (ValueError, TypeError) as exc:
            raise NodeConfigError(str(exc)) from None
    try:
        controller = energy_controller(name, ocp, params, terminal, policy,
                                       values['solver_backend'],
                                       values['solver_time_limit'] or None)
    except ValueError as exc:
        raise NodeConfigError(str(exc)) from None
    return ControllerSetup(name, dt_s, params, ocp, terminal, controller,
                           pessimistic_models(params, float(values['eta2_margin']), ocp.N),
                           policy)


def step_status(decision: Decision, report: SafetyReport, note: str = '') -> tuple:
    """
    Return ``(level, message)`` of a decided step.

    ERROR: the safe input, or a command ``safe_command`` replaced or found unsafe. WARN: any
    other fallback (re-centred, the candidate, the policy), a blended command, a plan that
    ends outside ``X_f`` (soft terminal) or a ``note`` (no forecast, policy queries not
    answered in time: the solve is not the one the paper's guarantees are about). Else OK.
    """
    fallback = FALLBACK_NAMES[decision.level]
    if decision.level == SAFE or report.action in ('fallback', 'unsafe'):
        level = DiagnosticStatus.ERROR
    elif (decision.level != SOLVED or report.action == 'blended' or note
          or decision.terminal_slack > 0.0):
        level = DiagnosticStatus.WARN
    else:
        level = DiagnosticStatus.OK
    message = f'{fallback} ({decision.status or "no solve"}), command {report.action}'
    if decision.terminal_slack > 0.0:
        message += '; plan ends outside X_f (soft terminal): no guarantee this step'
    if note:
        message += f'; {note}'
    return level, message


class PgmpcNode(LifecycleNode):
    """The controller node, a managed (lifecycle) node (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('pgmpc_node', **kwargs)
        # Declared once, in every lifecycle state (a manager may set them before configure).
        declare(self, SPECS)
        self.active = False
        self.configured = False
        #: Why the last configure failed (NodeConfigError: a bad parameter), else None.
        self.config_error: Optional[Exception] = None
        self.topic_policy: Optional[TopicPolicy] = None
        self._policy_client: Optional[Node] = None
        self._policy_spinner: Optional[BackgroundSpinner] = None
        self.status: Optional[NodeStatus] = None
        self._entities: List[tuple] = []
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        if self.get_parameter('autostart').value:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise self.config_error     # as a node that is not managed would
            self.trigger_activate()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """
        Build the controller, topics and timers from the parameters.

        FAILURE on a bad parameter (it stays unconfigured), ERROR on any other exception
        (kept in :attr:`config_error`: rclpy's state machine would swallow it).
        """
        try:
            self._configure({s.name: self.get_parameter(s.name).value for s in SPECS})
        except Exception as exc:  # noqa: B902 - kept and reported, see the docstring
            self.config_error = exc
            self.get_logger().error(f'configure failed: {exc}')
            self._release()
            if isinstance(exc, NodeConfigError):
                return TransitionCallbackReturn.FAILURE
            return TransitionCallbackReturn.ERROR
        self.config_error = None
        self.configured = True
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """
        Start commanding, the controller re-initialised from the current state.

        The centre and candidate held were meant for the steps before the node stopped:
        the next solve starts afresh, ``x_f = phi_pi(N; x)``. A state held while inactive
        (the plant waiting for its command) is acted on at once.
        """
        if self._last_step is not None:     # it commanded before: start afresh
            self._reset_controller()
            self._last_step = None
        self.active = True
        result = super().on_activate(state)       # enables the command, plan, x_f publishers
        self.get_logger().info('active: commanding')
        self._try_solve()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop commanding (the plant applies its safe input after its command_timeout)."""
        self.active = False
        result = super().on_deactivate(state)
        self.get_logger().warning('inactive: no commands until activated')
        self.status.beat()        # at once: /diagnostics says inactive
        return result

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy the controller's topics, timers and policy client: back to unconfigured."""
        self._release()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop commanding and release everything (finalized)."""
        self.active = False
        self._release()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything after a failed transition: back to unconfigured."""
        self.active = False
        self._release()
        return super().on_error(state)

    def _configure(self, values: dict) -> None:
        """Build what the node runs with from parameter ``values`` (see on_configure)."""
        self.controller_name = choice(values, 'controller', CONTROLLERS)
        self.policy_source = choice(values, 'policy_source', POLICY_SOURCES)
        self.trigger = choice(values, 'trigger', TRIGGERS)
        self.topic_policy = None
        self._build_controller(values)
        self.solver_time_limit = float(values['solver_time_limit'])
        self.max_age_steps = int(math.floor(values['max_state_age'] / self.dt_s + 1e-9))
        self.forecast_timeout = float(values['forecast_timeout'])
        self.state_tol = max(STATE_TOL, float(values['state_tolerance']))
        self.gate = InputGate(self.ocp, self.max_age_steps, self.state_tol, self.dt_s,
                              float(values['stamp_tolerance']))
        self._lock = threading.Lock()
        self._pairs = StepPairs()
        #: Why each step not commanded has no command (every lost step counted by cause).
        self.ledger = StepLedger()
        self._due: Optional[tuple] = None
        self._bad_forecast_stamp: Optional[tuple] = None
        self._state_wall: Optional[float] = None
        #: Whether the clock has shown a time other than 0 (see _now_step).
        self._clock_started = False
        self._last_step: Optional[int] = None
        #: ``(level, message)`` of the last status of a step (the heartbeat's summary).
        self._last_status: Optional[tuple] = None
        self.solve_s: List[float] = []
        self.level_counts = [0] * len(FALLBACK_NAMES)
        self.safety_counts = dict.fromkeys(ACTIONS, 0)
        self.last_report: Optional[SafetyReport] = None
        self.errors = 0
        self.steps_done = 0
        self.controller_errors = 0
        self.controller_resets = 0
        self.without_forecast = 0
        self.held_steps = 0
        #: Times the clock went back behind the last accepted state (see _on_clock_back).
        self.clock_resets = 0
        #: States accepted a little outside the bounds (``state_tolerance``).
        self.states_outside = 0
        self._create_topics(values['site_id'])
        if self.trigger == 'timer':
            self._entities.append(('timer', self.create_timer(values['control_period'],
                                                              self._on_tick)))
        if self.forecast_timeout > 0.0:
            self._entities.append(('timer', self.create_timer(
                min(FORECAST_WATCH_PERIOD_S, self.forecast_timeout), self._try_solve,
                clock=Clock(clock_type=ClockType.STEADY_TIME))))
        self.get_logger().info(
            f'{self.controller_name}: N={self.ocp.N} gamma={self.ocp.gamma:g} '
            f'tau={self.terminal.tau:g} rho={self.terminal.rho:g} '
            f'terminal_slack_penalty={self.terminal.slack_penalty:g} '
            f'policy={self.policy_source} backend={values["solver_backend"]} '
            f'trigger={self.trigger} time_limit={self.solver_time_limit:g} s '
            f'max_state_age={self.max_age_steps} steps')

    def _release(self) -> None:
        """Destroy the topics, timers, status and policy client of the configuration."""
        destroy = {'publisher': self.destroy_lifecycle_publisher,
                   'subscription': self.destroy_subscription, 'timer': self.destroy_timer}
        for kind, entity in reversed(self._entities):
            destroy[kind](entity)
        self._entities = []
        if self.status is not None:
            self.status.destroy()
            self.status = None
        if self._policy_spinner is not None:
            self._policy_spinner.stop()
            self._policy_spinner = None
        if self._policy_client is not None:
            self._policy_client.destroy_node()
            self._policy_client = None
        self.configured = False

    def _build_controller(self, values: dict) -> None:
        """Build the controller as :func:`controller_setup` does (a topic policy: a client)."""
        topic_policy = None
        if self.policy_source == 'topic':
            topic_policy = partial(self._start_policy_client, values['policy_timeout'])
        setup = self._setup = controller_setup(values, topic_policy)
        self.controller_name, self.dt_s, self.params = (setup.name, setup.dt_s,
                                                        setup.params)
        self.ocp, self.terminal, self.controller = setup.ocp, setup.terminal, setup.controller
        self.safe_input, self.safety_models = setup.safe_input, setup.safety_models
        self.policy = setup.policy

    def _create_topics(self, site_id: str) -> None:
        """
        Create the publishers, the (raw: :func:`conv.stamped_vector`) subscriptions, the status.

        Command, plan and x_f are lifecycle publishers: they publish only while the node is
        active. ``/diagnostics`` (:class:`~pgmpc_ros.nodes.diagnostics.NodeStatus`) goes on
        while inactive, to say so.
        """
        self._command_msg = conv.ReusedVector(interface.INPUT_NAMES)
        self._command_pub = self.create_lifecycle_publisher(
            JointState, node_topic(interface.COMMAND), qos.COMMAND_QOS)
        self._plan_pub = self.create_lifecycle_publisher(
            Float64MultiArray, node_topic(interface.PLAN), qos.PLAN_QOS)
        self._x_f_pub = self.create_lifecycle_publisher(JointState, node_topic(interface.X_F),
                                                        qos.X_F_QOS)
        self.status = NodeStatus(self, 'controller', site_id, self._summary)
        self._diag_pub = self.status.publisher
        self.diagnostic_name = self.status.name
        state_sub = self.create_subscription(JointState, node_topic(interface.STATE),
                                             self._on_state, qos.INPUT_READ_QOS, raw=True)
        forecast_sub = self.create_subscription(JointState, node_topic(interface.PRICE_FORECAST),
                                                self._on_forecast, qos.INPUT_READ_QOS, raw=True)
        self._entities += [('publisher', self._command_pub), ('publisher', self._plan_pub),
                           ('publisher', self._x_f_pub), ('subscription', state_sub),
                           ('subscription', forecast_sub)]

    def _start_policy_client(self, timeout_s: float) -> TopicPolicy:
        """
        Create the node that asks policy_node, spun by a thread of its own; return the policy.

        A PG-MPC step calls the policy inside this node's callback and blocks until the
        answer is in, so the answers must arrive on another thread: the query publisher
        and the answer subscription live on ``<name>_policy_client`` (same namespace),
        which a :class:`~pgmpc_ros.nodes.spinning.BackgroundSpinner` spins. This node then
        runs in any single-threaded executor.
        """
        # The topics are this node's, resolved with its remaps (its own cli_args and the
        # command line's), and the helper takes no global arguments: a `-r __node:=...`
        # on the command line renames every node of the process, and two nodes of one name
        # share parameter services. Its answers wait on wall time (threading.Event): no
        # /clock subscription, even with use_sim_time set for every node of the process.
        query_topic = self.resolve_topic_name(node_topic(interface.POLICY_QUERY))
        answer_topic = self.resolve_topic_name(node_topic(interface.POLICY_ANSWER))
        client = Node(f'{self.get_name()}_policy_client', namespace=self.get_namespace(),
                      context=self.context, use_global_arguments=False,
                      parameter_overrides=[Parameter('use_sim_time', value=False)])
        query_pub = client.create_publisher(JointState, query_topic, qos.POLICY_QOS)
        policy = TopicPolicy(query_pub.publish, timeout_s)
        client.create_subscription(JointState, answer_topic, policy.on_answer,
                                   qos.POLICY_QOS)
        self._policy_client, self.topic_policy = client, policy
        self._policy_spinner = BackgroundSpinner(self.context, [client],
                                                 name='pgmpc_policy_client')
        return policy

    def destroy_node(self) -> None:
        """Release the configuration (stop the policy client's thread), then destroy the node."""
        self.active = False
        self._release()
        super().destroy_node()

    def _step(self, stamp) -> int:
        return interface.step_of_stamp(stamp[0], stamp[1], self.dt_s)

    def _now(self) -> tuple:
        return self.get_clock().now().seconds_nanoseconds()

    def _now_step(self) -> Optional[int]:
        """
        Return the node's current step, None before its clock started (sim time).

        Before the first ``/clock`` the ROS time reads 0. Once the clock has shown another
        time, 0 is a time like any other: that of step 0 of a restarted simulation, whose
        clock went back to 0 (taken for "not started", the clock's going back would go
        unseen and the new plant's first state would be rejected as going backwards).
        """
        sec, nanosec = self._now()
        if sec == 0 and nanosec == 0 and not self._clock_started:
            return None
        self._clock_started = True
        return interface.step_of_stamp(sec, nanosec, self.dt_s)

    def _read(self, what: str, msg):
        """
        Return ``(stamp, values)`` of a raw state or forecast, read by name; else reject it.

        Unreadable bytes, names other than the interface's, a forecast whose demand is not
        the one planned with (``demand``) and a stamp off the step grid by more than
        ``stamp_tolerance`` are rejected with the reason. The stamp returned is the step's
        own (on the grid): the pair is matched, and the command stamped, by step. A
        forecast's values are its step data row by row (:func:`conv.stamped_forecast`).
        """
        try:
            if what == 'state':
                stamp, values = conv.stamped_vector(msg, interface.STATE_NAMES, what)
            else:
                stamp, values = conv.stamped_forecast(msg, self.ocp.n_w > 1)
        except conv.NameMismatch as exc:
            self._reject(what, self.gate.misnamed(what, str(exc)).reason,
                         self._step(exc.stamp))
            self._mark_bad_forecast(what, exc.stamp)
            return None
        except conv.DemandMismatch as exc:
            self._reject(what, self.gate.wrong_demand(str(exc)).reason, self._step(exc.stamp))
            self._mark_bad_forecast(what, exc.stamp)
            return None
        except ValueError as exc:
            self._reject(what, self.gate.unreadable(what, str(exc)).reason)
            return None
        verdict = self.gate.on_grid(what, stamp)
        if not verdict.ok:
            self._reject(what, verdict.reason, self._step(stamp))
            self._mark_bad_forecast(what, stamp)
            return None
        return conv.stamp_of_step(self._step(stamp), self.dt_s), values

    def _mark_bad_forecast(self, what: str, stamp) -> None:
        """Note that the forecast of the step of ``stamp`` was rejected (see _try_solve)."""
        if what == 'forecast':
            self._bad_forecast_stamp = conv.stamp_of_step(self._step(stamp), self.dt_s)

    def _on_state(self, msg) -> None:
        read = self._read('state', msg)
        if read is None:
            return
        stamp, x = read
        now_step = self._now_step()
        if self.gate.clock_went_back(now_step):
            self._on_clock_back(now_step)
        verdict = self.gate.state(x, self._step(stamp), now_step)
        if not verdict.ok:
            self._reject('state', verdict.reason, self._step(stamp))
            return
        self.ledger.note(self._step(stamp), 'forecast', 'a valid state, no valid forecast')
        if verdict.excess > STATE_TOL:
            # within state_tolerance (else rejected above): used as it is; no command may
            # take it further out (safe_command), a solved plan brings it back
            self.states_outside += 1
            self.get_logger().warning(f'step {self._step(stamp)}: state outside the bounds '
                                      'within state_tolerance, used as it is '
                                      f'({self.states_outside} so far)',
                                      throttle_duration_sec=5.0)
        self._pairs.add_state(stamp, x)
        self._state_wall = time.monotonic()
        self._try_solve()

    def _on_forecast(self, msg) -> None:
        read = self._read('forecast', msg)
        if read is None:
            return
        stamp, prices = read
        step, last = self._step(stamp), self.gate.last_state_step
        now_step = None
        if last is None or step > last or step < last - self.max_age_steps:
            # Of an accepted state's step (the plant's order: state, then forecast) it can be
            # neither ahead of now nor of an older timeline: that state was checked against
            # the clock. Else (ahead, or long before it: a restart) the clock is read.
            now_step = self._now_step()
            if self.gate.clock_went_back(now_step):
                self._on_clock_back(now_step)
        verdict = self.gate.forecast(prices, step, now_step)
        if not verdict.ok:
            self._bad_forecast_stamp = stamp
            self._reject('forecast', verdict.reason, step)
            return
        self._pairs.add_forecast(stamp, prices)
        self._try_solve()

    def _on_tick(self) -> None:
        self._due = self._now()
        self._try_solve()

    def _try_solve(self) -> None:
        """
        Act on a new matched pair, or on a held state whose forecast has not come in time.

        A held state waits for a valid forecast of its step for ``forecast_timeout`` wall
        seconds (0: for ever), whether or not a forecast of that step was rejected
        meanwhile: a rejected forecast may come just before the valid one (another
        publisher, a fault), and acting on it would leave the valid one a step already
        done. After the timeout the step is acted on without a solve, named ``rejected``
        when a forecast of its step was rejected, else ``late``.
        """
        if not self.active or (self.trigger == 'timer' and self._due is None):
            return
        stamp = self._pairs.peek()
        if stamp is not None:
            if self.trigger == 'timer' and stamp > self._due:
                return
            stamp, x, prices = self._pairs.take()
            self._solve(stamp, x, prices)
            return
        pending = self._pairs.pending_state()
        if (pending is None or self.forecast_timeout <= 0.0 or self._state_wall is None
                or time.monotonic() - self._state_wall < self.forecast_timeout
                or (self.trigger == 'timer' and pending[0] > self._due)):
            return
        stamp, x = self._pairs.take_state(pending[0])
        self._act_without_forecast(
            stamp, x, 'rejected' if stamp == self._bad_forecast_stamp else 'late')

    def _solve(self, stamp, x: np.ndarray, prices: np.ndarray) -> None:
        """Run the controller for the step of ``stamp`` and publish what it decided."""
        w = prices.reshape(-1, self.ocp.n_w)
        k = self._step(stamp)
        if self._last_step is not None and k != self._last_step + 1:
            # A step went by without this node's command (rejected input, late start):
            # the centre and the candidate were meant for another step. Start afresh.
            self._reset_controller()
            self.get_logger().warning(f'step {k} after step {self._last_step}: controller '
                                      're-initialised from the current state',
                                      throttle_duration_sec=5.0)
        if self.topic_policy is not None:
            self.topic_policy.begin_step(stamp)
        unanswered = self._unanswered_queries()
        try:
            with self._lock:
                observe_price(self.policy, w)
                decision = self.controller.step(x, w)
        except Exception as exc:  # noqa: B902 - the node must outlive a faulty controller
            self.errors += 1
            self.controller_errors += 1
            self._reset_controller()
            first = f'{type(exc).__name__}: {exc}'.splitlines()[0]
            self.get_logger().error(f'controller failed ({first}); using the safe command',
                                    throttle_duration_sec=5.0)
            decision = Decision(u=self.safe_input(w[0]), level=SAFE, status='controller_error',
                                solve_s=0.0)
        self._last_step = self.gate.acted_step = k
        late = self._unanswered_queries() - unanswered
        note = ''
        if late:
            fallback = FALLBACK_NAMES[decision.level]
            note = (f'policy timeout ({self.topic_policy.timeout_s:g} s): {late} policy '
                    f'queries not answered within policy_timeout, {fallback} fallback')
            self.get_logger().warning(f'step {k}: the policy node did not answer within '
                                      f'{self.topic_policy.timeout_s:g} s; {fallback} command '
                                      f'({self.topic_policy.timeouts} timeouts so far)',
                                      throttle_duration_sec=5.0)
        self._emit(stamp, x, w[0], decision, note)

    def _unanswered_queries(self) -> int:
        """Return the policy queries that timed out or failed at once so far (topic policy)."""
        policy = self.topic_policy
        return 0 if policy is None else policy.timeouts + policy.failed_fast

    def _act_without_forecast(self, stamp, x: np.ndarray, why: str) -> None:
        """
        Act on a valid state without a usable forecast (rejected or late).

        The step data ``w(k)`` is taken from the newest valid forecast held (of an earlier
        step) if it covers step ``k``; the command is the first input of the candidate
        ``zeta`` when the controller made one at the previous step, else the safe input.
        """
        k = self._step(stamp)
        held = self._pairs.forecast_before(stamp)
        w_k = None
        if held is not None:
            rows = held[1].reshape(-1, self.ocp.n_w)
            offset = k - self._step(held[0])
            if 0 <= offset < rows.shape[0]:
                w_k = rows[offset]
        if w_k is None:
            self.errors += 1
            self.held_steps += 1
            self.ledger.note(k, 'forecast', f'forecast {why}, no earlier forecast covers it')
            self.get_logger().error(f'step {k}: forecast {why} and no earlier forecast covers '
                                    'the step; no command', throttle_duration_sec=5.0)
            self._publish_status(self._now(), DiagnosticStatus.ERROR,
                                 f'no command: forecast {why}, no step data for step {k}', {})
            return
        candidate = getattr(self.controller, 'candidate', None)
        if candidate is not None and self._last_step == k - 1:
            decision = Decision(u=np.asarray(candidate[0], dtype=float), level=CANDIDATE,
                                status='', solve_s=0.0)
        else:
            decision = Decision(u=self.safe_input(w_k), level=SAFE, status='', solve_s=0.0)
        self.without_forecast += 1
        self._reset_controller()
        self._last_step = self.gate.acted_step = k
        self.get_logger().error(f'step {k}: forecast {why}; using the '
                                f'{FALLBACK_NAMES[decision.level]} command without a solve',
                                throttle_duration_sec=5.0)
        self._emit(stamp, x, w_k, decision, f'forecast {why}')

    def _on_clock_back(self, now_step: int) -> None:
        """
        Start afresh after the clock went back (a restarted simulation, a clock set back).

        The held state and forecast, the step of the last command and the controller's
        centre belong to the old timeline: without this every new state would be rejected
        as going backwards until the clock passed the old steps again.
        """
        self._pairs = StepPairs()
        self.ledger.restart(now_step)
        self._bad_forecast_stamp = None
        self._state_wall = None
        self._last_step = None
        self._due = None            # trigger timer: the next tick of the new timeline
        self.clock_resets += 1
        self._reset_controller()
        self.get_logger().warning(f'the clock went back to step {now_step}: held inputs '
                                  'dropped, controller re-initialised',
                                  throttle_duration_sec=5.0)

    def _reset_controller(self) -> None:
        with self._lock:
            self.controller.reset()
        self.controller_resets += 1

    def _reject(self, what: str, reason: str, step: Optional[int] = None) -> None:
        """Count, log and report a rejected state or forecast (of ``step`` if known)."""
        self.errors += 1
        if step is not None:
            self.ledger.note(step, 'state_rejected' if what == 'state' else 'forecast',
                             f'{what} rejected: {reason}')
        self.get_logger().error(f'{what} rejected: {reason}', throttle_duration_sec=5.0)
        self._publish_status(self._now(), DiagnosticStatus.ERROR, f'{what} rejected: {reason}',
                             {})

    def _emit(self, stamp, x: np.ndarray, w_k: np.ndarray, decision: Decision,
              note: str = '') -> None:
        """Check the decided command with ``safe_command`` and publish it (the one place)."""
        if not self.context.ok():
            return      # shut down during the step (Ctrl-C while it waited for the policy)
        u, report, restart = self._setup.check(x, decision, w_k)
        self.safety_counts[report.action] += 1
        self.last_report = report
        self._last_status = step_status(decision, report, note)
        if not report.safe:
            self.errors += 1
            self.ledger.note(self._step(stamp), 'unsafe', f'no safe command: {report.reason}')
            self._reset_controller()
            self.get_logger().error(f'step {self._step(stamp)}: no safe command '
                                    f'({report.reason}); nothing published',
                                    throttle_duration_sec=5.0)
            if listened(self._diag_pub):
                self._diag_pub.publish(self._diagnostics(stamp, decision, report, note))
            return
        if restart:
            self._reset_controller()   # the plan behind the centre was not applied
        note = self._account_lost_steps(self._step(stamp), note)
        self.steps_done += 1
        self.level_counts[decision.level] += 1
        if decision.status:
            self.solve_s.append(decision.solve_s)
        self._command_pub.publish(self._command_msg(u, stamp))
        # Plan, x_f and the status are volatile streams: what is published while no
        # subscription is matched reaches no one, so it is not built (see listened()).
        if decision.plan_x is not None and listened(self._plan_pub):
            self._plan_pub.publish(conv.plan_msg(decision.plan_x, decision.plan_u))
        if decision.x_f is not None and listened(self._x_f_pub):
            self._x_f_pub.publish(conv.state_msg(decision.x_f, stamp))
        if listened(self._diag_pub):
            self._diag_pub.publish(self._diagnostics(stamp, decision, report, note))

    def _account_lost_steps(self, k: int, note: str) -> str:
        """Mark step ``k`` commanded; log each step lost before it; return the step's note."""
        lost = self.ledger.commanded(k)
        for step, cause, reason in lost:
            self.get_logger().warning(f'step {step} ended without a command ({cause}: '
                                      f'{reason}); {self.ledger.lost} lost so far',
                                      throttle_duration_sec=5.0)
        if not lost:
            return note
        causes = sorted({cause for _, cause, _ in lost})
        text = f'{len(lost)} step(s) before without a command ({", ".join(causes)})'
        return f'{note}; {text}' if note else text

    def _diagnostics(self, stamp, decision: Decision, report: SafetyReport,
                     note: str = '') -> DiagnosticArray:
        """Return the status of a decided step, as :func:`step_status` sums it up."""
        values = {
            'step': self._step(stamp),
            'controller': self.controller_name,
            'solve_status': decision.status,
            'solve_ms': decision.solve_s * 1e3,
            'terminal_distance': decision.terminal_distance,
            'terminal_slack': decision.terminal_slack,
            'fallback_level': FALLBACK_NAMES[decision.level],
            'safety_action': report.action,
            'safety_reason': report.reason,
            'safety_change': report.change,
        }
        level, message = step_status(decision, report, note)
        return self._status_msg(stamp, level, message, values)

    def _publish_status(self, stamp, level, message: str, values: dict) -> None:
        """Keep a status of a step without a decision for the heartbeat; publish it."""
        self._last_status = (level, message)
        if listened(self._diag_pub):
            self._diag_pub.publish(self._status_msg(stamp, level, message, values))

    def _status_msg(self, stamp, level, message: str, values: dict) -> DiagnosticArray:
        """Return the status with ``values``, then every counter (:class:`StatusCounters`)."""
        return self.status.message(stamp, level, message,
                                   {**values, **self.status_counters().as_dict()})

    def _summary(self) -> tuple:
        """
        Return the heartbeat ``(level, message, values)``: the last step's, or inactive.

        Inactive is a WARN: the plant is not controlled (it applies its safe input).
        """
        last = '' if self._last_step is None else self._last_step
        values = {'lifecycle_state': 'active' if self.active else 'inactive',
                  'last_step': last, **self.status_counters().as_dict()}
        if not self.active:
            return DiagnosticStatus.WARN, 'inactive: no commands (lifecycle)', values
        if self._last_status is None:
            return DiagnosticStatus.OK, 'active, no step yet', values
        level, message = self._last_status
        return level, f'last step {last}: {message}', values

    def status_counters(self) -> 'StatusCounters':
        """Return the node's counters now."""
        gate = self.gate
        return StatusCounters(
            tau=self.terminal.tau, rho=self.terminal.rho,
            solver_time_limit=self.solver_time_limit,
            recentre_count=getattr(self.controller, 'recentre_count', 0),
            controller_resets=self.controller_resets, errors=self.errors,
            input_accepted=gate.accepted, input_rejected=gate.rejected,
            last_input_error=gate.last_reason, without_forecast=self.without_forecast,
            held_steps=self.held_steps, controller_errors=self.controller_errors,
            policy_timeouts=self.topic_policy.timeouts if self.topic_policy is not None else 0,
            clock_resets=self.clock_resets, states_outside=self.states_outside,
            lost_steps=self.ledger.lost,
            **{f'lost_{cause}': self.ledger.counts[cause] for cause in LOST_CAUSES},
            **{f'count_{name}': n for name, n in zip(FALLBACK_NAMES, self.level_counts)},
            **{f'safety_{name}': self.safety_counts[name] for name in ACTIONS},
            **{f'rejected_{kind}': gate.counts[kind] for kind in KINDS})

    def _validate_parameters(self, parameters) -> SetParametersResult:
        """Accept a change of tau/rho only for PG-MPC and valid ingredients; no use_sim_time."""
        new = {p.name: p.value for p in parameters}
        if 'use_sim_time' in new:
            # the stamps are checked against this node's clock: switching clocks at runtime
            # makes every state stale (or from the future) until the node is restarted
            return SetParametersResult(successful=False, reason=(
                'use_sim_time is read-only at runtime: set it when the node starts'))
        if ('tau' not in new and 'rho' not in new) or not self.configured:
            return SetParametersResult(successful=True)     # unconfigured: configure checks
        if not isinstance(self.controller, PolicyGuidedMPC):
            return SetParametersResult(successful=False, reason=(
                f'controller {self.controller_name} has no terminal cost or region: tau '
                'and rho change only PG-MPC (controller: pgmpc)'))
        tau = new.get('tau', self.terminal.tau)
        rho = new.get('rho', self.terminal.rho)
        try:
            replace(self.terminal, tau=tau, rho=rho)
        except (TypeError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        """Apply accepted tau/rho from the next solve on."""
        new = {p.name: p.value for p in parameters}
        if ('tau' not in new and 'rho' not in new) or not self.configured:
            return
        terminal = replace(self.terminal, tau=new.get('tau', self.terminal.tau),
                           rho=new.get('rho', self.terminal.rho))
        with self._lock:
            self.terminal = terminal
            if isinstance(self.controller, PolicyGuidedMPC):
                self.controller.set_terminal(terminal)
        self.get_logger().info(f'terminal ingredients now tau={terminal.tau:g} '
                               f'rho={terminal.rho:g}')


def main(args=None) -> int:
    """Run the controller node; return the exit status (see :func:`run_node`)."""
    return run_node(PgmpcNode, 'pgmpc_node', args)


if __name__ == '__main__':
    sys.exit(main())
