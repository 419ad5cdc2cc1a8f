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
``plant_sim_node``: the energy example's plant on sim time.

The plant owns time. At step ``k`` it publishes ``/clock = t(k)``, the state ``x(k)`` and
the forecast ``p(k..k+N)`` (with the demands ``e(k..k+N)`` in ``effort`` when ``price_csv``
has a ``demand`` column, see :mod:`pgmpc_ros.interface`), all stamped ``t(k) = t0 + k dt``:
``t0 = 0`` on a profile without timestamps, the UNIX time of the first step on a market
price file, so that every stamp is the site's real time, as on a site whose nodes run on
the wall clock. The forecast is what the controller may know (``forecast``: ``perfect``, or
``day_ahead``: the prices published by 13:00 local time, the rest repeating the last known
day, see :mod:`pgmpc_ros.energy.forecast`); the plant pays the realised price. It then
waits for the command stamped ``t(k)``; the command is checked (size, finite, bounds, the
step's demand balance ``u1 + u4 + u5 = e(k)``, or ``e_ref`` without a demand column, next
state within bounds) and, if it fails, counted, logged and replaced by the grid-only
command (which meets the step's demand). The plant applies ``x(k+1) = f(x(k), u(k))``, adds
``l(x(k), u(k))`` to the cost and moves on.

Lockstep (default): a step ends when its command arrives, or after ``command_timeout``
seconds of wall time (a missed step: grid-only). Before the first command it waits for a
controller to appear on the command topic (``wait_for_controller``). With
``wait_for_subscribers`` it publishes the first step only once that many subscriptions
have matched the state topic (e.g. the controller and a bag recorder started in another
process): a subscription that matches after step 0 gets only the newest of the latched
values, so a recorder matched late would miss the first steps. Free-running
(``lockstep:=false``): every step lasts ``command_timeout`` seconds of wall time and the
last valid command received for it is applied (a rejected one after it does not replace
it; grid-only when none was valid).

After ``steps`` steps the node publishes the final state, logs ``total_cost=<value>``
(``repr`` precision, the sum of the stage costs as the core sums them) and exits with 0.

In one process (demo, tests, bench), :attr:`PlantSimNode.finished` is a future done after
the last step, to spin on with ``spin_until_future_complete``, and
:attr:`PlantSimNode.on_step` is called with the index of each step taken.
"""

from dataclasses import dataclass
import sys
import time
from typing import Callable, Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.core.pgmpc import FEASIBILITY_TOL
from pgmpc_ros.core.problem import state_violation
from pgmpc_ros.energy.forecast import DEFAULT_TZ, Forecaster
from pgmpc_ros.energy.model import energy_ocp, grid_only_input
from pgmpc_ros.energy.price_profile import default_prices, DEFAULT_X0
from pgmpc_ros.energy.prices import EPOCH, load_price_series, parse_instant, PriceSeries
from pgmpc_ros.energy.scenario import (PAPER_HORIZON, PAPER_STEPS, ScenarioError,
                                       validate_demand)
from pgmpc_ros.interface import node_topic
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.command_check import CommandCheck, REASONS
from pgmpc_ros.nodes.diagnostics import NodeStatus, SITE_ID_SPEC
from pgmpc_ros.nodes.main import run_node
from pgmpc_ros.nodes.matching import awaiting_controller
from pgmpc_ros.nodes.parameters import (declare, energy_params, model_specs,
                                        NodeConfigError, ParamSpec, PLANT_MODEL)
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64


#: Seconds of sim time per step (30 min).
DEFAULT_DT_S = 1800.0
#: How often the plant looks at its step deadline, in seconds of wall time.
WATCHDOG_PERIOD_S = 0.02

SPECS = model_specs(PLANT_MODEL) + [
    ParamSpec('x0', [float(v) for v in DEFAULT_X0], 'initial battery energies [x1, x2]'),
    ParamSpec('price_csv', '', "price CSV: a 'price' column per step, or a 'timestamp' column "
              '(ISO 8601 with a UTC offset) and a price column, any interval mapped onto dt; '
              "an optional 'demand' column (energy per step, e(k) in place of e_ref, "
              "published in the forecast's effort); '' = the embedded profile"),
    ParamSpec('price_column', '', "price column of price_csv; '' = the only numeric one"),
    ParamSpec('price_scale', 1.0, 'factor on the prices of price_csv (0.001: EUR/MWh to '
              'EUR/kWh)', -1e12, 1e12),
    ParamSpec('price_start', '', 'first instant of price_csv used (ISO 8601 with offset); '
              "'' = its first row"),
    ParamSpec('price_end', '', 'end instant of price_csv used (ISO 8601 with offset); '
              "'' = the end of its last row"),
    ParamSpec('price_fill', '', "'hold': fill gaps in price_csv with the last price; "
              "'' = a gap is an error"),
    ParamSpec('forecast', 'perfect', 'what the published forecast holds: perfect (the '
              'realised prices) or day_ahead (known to the end of the day, from 13:00 local '
              'time to the end of the next; the last known day repeats)'),
    ParamSpec('time_zone', DEFAULT_TZ, 'IANA time zone of the market (day_ahead forecasts)'),
    ParamSpec('steps', PAPER_STEPS, 'steps to simulate; the node exits with 0 after them',
              1, 10_000_000),
    ParamSpec('dt', DEFAULT_DT_S, 'step length in seconds of sim time', 1e-3, 1e7),
    ParamSpec('horizon', PAPER_HORIZON + 1, 'forecast length N + 1 (prices p(k..k+N))',
              1, 100_000),
    ParamSpec('lockstep', True, 'advance only when the command of the step has arrived'),
    ParamSpec('command_timeout', 10.0,
              'wall seconds to wait for a command (lockstep) or the step length (free-running)',
              1e-3, 1e6),
    ParamSpec('wait_for_controller', True,
              'before the first command, wait for a publisher on the command topic'),
    ParamSpec('wait_for_subscribers', 0,
              'publish the first step only once this many subscriptions have matched the '
              'state topic (e.g. 2: the controller and a recorder that must see step 0)',
              0, 1000),
    ParamSpec('command_tolerance', FEASIBILITY_TOL,
              'largest constraint violation of an accepted command', 0.0, 1e3),
    SITE_ID_SPEC,
]


@dataclass(frozen=True)
class PlantRun:
    """
    What the plant did so far.

    Attributes
    ----------
    states : numpy.ndarray
        ``x(0..k)``.
    inputs : numpy.ndarray
        Applied inputs ``u(0..k-1)``.
    stage_costs : numpy.ndarray
        ``l(x(j), u(j))`` for ``j < k``.
    total_cost : float
        Sum of the stage costs.
    rejected : dict
        Rejected commands by kind (see :data:`~pgmpc_ros.nodes.command_check.REASONS`).
    missed : int
        Steps without a command in time.
    stale : int
        Commands ignored: stamped for another step than the current one, or unreadable.

    """

    states: np.ndarray
    inputs: np.ndarray
    stage_costs: np.ndarray
    total_cost: float
    rejected: Dict[str, int]
    missed: int
    stale: int


class PlantSimNode(Node):
    """The plant simulator (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('plant_sim_node', **kwargs)
        values = declare(self, SPECS)
        self.dt_s = float(values['dt'])
        self.steps = int(values['steps'])
        self.lockstep = bool(values['lockstep'])
        self.timeout_s = float(values['command_timeout'])
        self.wait_for_controller = bool(values['wait_for_controller'])
        self.wait_for_subscribers = int(values['wait_for_subscribers'])
        self.horizon = int(values['horizon'])
        series = self._price_series(values)
        self.prices = series.prices
        #: The realised step data: rows ``(p(k),)``, or ``(p(k), e(k))`` with a demand column.
        self.w = series.w
        self.demand = series.demand is not None
        #: UNIX time of step 0 in whole seconds (0: a profile without timestamps).
        self.origin_s = int(series.epoch_s(0))
        self.ocp = energy_ocp(self.params, N=max(1, self.horizon - 1), demand=self.demand)
        x0 = np.array(values['x0'], dtype=float)
        if (x0.shape != (self.ocp.n_x,) or not np.all(np.isfinite(x0))
                or state_violation(self.ocp, x0) > 0.0):
            raise NodeConfigError(f'x0 must be {self.ocp.n_x} finite energies within the '
                                  f'battery bounds, got {list(values["x0"])}')
        self.check = CommandCheck(self.ocp, values['command_tolerance'])

        self._states: List[np.ndarray] = [x0]
        self._inputs: List[np.ndarray] = []
        self._costs: List[float] = []
        # The same stage costs in an array, summed each step as the core sums its array.
        self._cost_array = np.zeros(self.steps)
        self.rejected = dict.fromkeys(REASONS, 0)
        self.missed = 0
        self.stale = 0
        self.k = 0
        self.done = False
        #: Whether step 0 has been published (see ``wait_for_subscribers``).
        self.started = False
        self._got_command = False
        self._pending: Optional[np.ndarray] = None
        self._step_started = time.monotonic()
        #: Done, with the number of steps, once the last step has been taken.
        self.finished = Future()
        #: Called with the index ``k`` of each step once the plant has taken it.
        self.on_step: Optional[Callable[[int], None]] = None

        self._clock_msg = conv.ReusedClock()
        self._state_msg = conv.ReusedVector(interface.STATE_NAMES)
        self._forecast_msg = conv.ReusedVector()
        self._clock_pub = self.create_publisher(ClockMsg, interface.CLOCK, qos.CLOCK_QOS)
        self._state_pub = self.create_publisher(JointState, node_topic(interface.STATE),
                                                qos.STATE_QOS)
        self._forecast_pub = self.create_publisher(
            JointState, node_topic(interface.PRICE_FORECAST), qos.FORECAST_QOS)
        self._cost_pub = self.create_publisher(Float64, node_topic(interface.PLANT_COST),
                                               qos.COST_QOS)
        self.create_subscription(JointState, node_topic(interface.COMMAND), self._on_command,
                                 qos.COMMAND_READ_QOS, raw=True)
        self._watchdog = self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
        #: Missed plus rejected commands up to the last step, and whether that step had one.
        self._faults = 0
        self._last_step_faulty = False
        self.status = NodeStatus(self, 'plant', values['site_id'], self._summary)
        self.get_logger().info(
            f'plant: {self.steps} steps of {self.dt_s:g} s, x0={x0.tolist()}, '
            f'{"lockstep" if self.lockstep else "free-running"}, '
            f'command_timeout={self.timeout_s:g} s')
        self._start()

    def _price_series(self, values: dict):
        """Set ``params`` and ``forecaster`` from the parameters; return the price series."""
        try:
            self.params = energy_params(values, self.dt_s)
            series = price_series(values, self.dt_s)
            if series.demand is not None:
                try:
                    validate_demand(series.demand, series.prices, self.params)
                except ScenarioError as exc:
                    raise NodeConfigError(f'{values["price_csv"]}: {exc}') from None
            needed = self.steps + self.horizon - 1
            if series.steps < needed:
                raise NodeConfigError(
                    f'price profile has {series.steps} rows but steps + horizon - 1 = '
                    f'{needed} are needed')
            self.forecaster = Forecaster(series, self.horizon - 1, values['forecast'],
                                         values['time_zone'])
        except (ValueError, ScenarioError) as exc:
            raise NodeConfigError(str(exc)) from None
        return series

    def _start(self) -> bool:
        """Publish the first step once ``wait_for_subscribers`` have matched; return started."""
        if (not self.started
                and self._state_pub.get_subscription_count() >= self.wait_for_subscribers):
            self.started = True
            self._publish_step()
        return self.started

    @property
    def total_cost(self) -> float:
        """Return the sum of the stage costs so far (summed as the core sums them)."""
        return float(self._cost_array[:len(self._costs)].sum()) if self._costs else 0.0

    def result(self) -> PlantRun:
        """Return the run so far."""
        return PlantRun(states=np.array(self._states),
                        inputs=np.array(self._inputs).reshape(-1, self.ocp.n_u),
                        stage_costs=np.array(self._costs), total_cost=self.total_cost,
                        rejected=dict(self.rejected), missed=self.missed, stale=self.stale)

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait until subscribers acknowledged what was published (e.g. before exiting)."""
        timeout = Duration(nanoseconds=int(timeout_s * 1e9))
        return all(pub.wait_for_all_acked(timeout)
                   for pub in (self._state_pub, self._forecast_pub, self._cost_pub))

    def _stamp(self, k: int):
        return conv.stamp_of_step(k, self.dt_s, self.origin_s)

    def _publish_step(self) -> None:
        """Publish ``/clock``, the state and the forecast of the current step."""
        stamp = self._stamp(self.k)
        self._clock_pub.publish(self._clock_msg(stamp))
        self._state_pub.publish(self._state_msg(self._states[-1], stamp))
        if not self.done:
            window = self.forecaster.window(self.k)
            demand = window[:, 1] if self.demand else None
            self._forecast_pub.publish(self._forecast_msg(window[:, 0], stamp, demand))
        self._step_started = time.monotonic()

    def _on_command(self, msg) -> None:
        misnamed = ''
        try:
            stamp, u = conv.stamped_vector(msg, interface.INPUT_NAMES, 'command')
        except conv.NameMismatch as exc:
            stamp, u, misnamed = exc.stamp, None, str(exc)     # rejected if of this step
        except ValueError as exc:
            self.stale += 1
            self.get_logger().warning(f'ignoring a command: {exc}', throttle_duration_sec=5.0)
            return
        if self.done or not self.started or stamp != self._stamp(self.k):
            self.stale += 1
            step = interface.step_of_stamp(stamp[0], stamp[1], self.dt_s, self.origin_s)
            self.get_logger().warning(
                f'ignoring a command stamped for step {step} at step {self.k}',
                throttle_duration_sec=5.0)
            return
        self._got_command = True
        if misnamed:
            kind, reason = 'names', misnamed
        else:
            kind, reason = self.check(self._states[-1], u, self.w[self.k])
        if kind:
            self.rejected[kind] += 1
            keep = not self.lockstep and self._pending is not None
            self.get_logger().warning(
                f'step {self.k}: rejected command ({reason}); '
                f'{"keeping the last valid one" if keep else "applying grid-only"} '
                f'({sum(self.rejected.values())} rejected so far)', throttle_duration_sec=5.0)
            if keep:
                return      # free-running: the last valid command of the step stays
            u = self.grid_only
        if self.lockstep:
            self._advance(u)
        else:
            self._pending = u

    def _on_watchdog(self) -> None:
        if self.done:
            return
        if not self._start():
            self.get_logger().info(
                f'waiting for {self.wait_for_subscribers} subscriptions on '
                f'{self._state_pub.topic_name} '
                f'({self._state_pub.get_subscription_count()} matched)',
                throttle_duration_sec=10.0)
            return
        now = time.monotonic()
        if awaiting_controller(self, self.wait_for_controller, self._got_command):
            self._step_started = now
            return
        if now - self._step_started < self.timeout_s:
            return
        if self._pending is not None:
            u, self._pending = self._pending, None
        else:
            self.missed += 1
            self.get_logger().warning(
                f'step {self.k}: no command within {self.timeout_s:g} s; applying grid-only '
                f'({self.missed} missed so far)', throttle_duration_sec=5.0)
            u = self.grid_only
        self._advance(u)

    def _advance(self, u: np.ndarray) -> None:
        """Apply ``u`` at the current step, account its cost and publish the next step."""
        x, w_k = self._states[-1], self.w[self.k]
        u = np.array(u, dtype=float)
        self._inputs.append(u)
        cost = float(self.ocp.l(x, u, w_k))
        self._cost_array[len(self._costs)] = cost
        self._costs.append(cost)
        self._states.append(np.asarray(self.ocp.f(x, u, w_k), dtype=float))
        faults = self.missed + sum(self.rejected.values())
        self._last_step_faulty, self._faults = faults > self._faults, faults
        self.k += 1
        self._cost_pub.publish(conv.cost_msg(self.total_cost))
        if self.on_step is not None:
            self.on_step(self.k - 1)
        if self.k >= self.steps:
            self.done = True
            self._publish_step()
            self.get_logger().info(
                f'done: steps={self.k} missed={self.missed} '
                f'rejected={sum(self.rejected.values())} total_cost={self.total_cost!r}')
            self.finished.set_result(self.k)
            return
        self._publish_step()

    @property
    def grid_only(self) -> np.ndarray:
        """Return the grid-only command of the current step (it meets the step's demand)."""
        return grid_only_input(self.params, self.w[min(self.k, self.w.shape[0] - 1)])

    def _summary(self) -> tuple:
        """
        Return the heartbeat ``(level, message, values)``.

        WARN when the last step applied grid-only for a missed or rejected command.
        """
        if self.done:
            message = f'done after {self.k} steps'
        elif not self.started:
            message = 'waiting for subscribers'
        else:
            message = f'step {self.k} of {self.steps}'
        level = DiagnosticStatus.OK
        if self._last_step_faulty:
            level = DiagnosticStatus.WARN
            message += '; the last step applied grid-only (command missed or rejected)'
        values = {'step': self.k, 'steps': self.steps, 'lockstep': self.lockstep,
                  'total_cost': self.total_cost, 'missed': self.missed, 'stale': self.stale,
                  **{f'rejected_{kind}': n for kind, n in self.rejected.items()}}
        return level, message, values


def price_series(values: Dict[str, object], dt_s: float) -> PriceSeries:
    """
    Return the realised prices the ``price_*`` parameters name, on steps of ``dt_s`` seconds.

    Raises
    ------
    ScenarioError
        A bad file or parameter (one line naming the file and line).

    """
    if not values['price_csv']:
        return PriceSeries(EPOCH, dt_s, default_prices(), source='embedded profile')
    start = parse_instant(values['price_start'], 'price_start') if values['price_start'] \
        else None
    end = parse_instant(values['price_end'], 'price_end') if values['price_end'] else None
    return load_price_series(values['price_csv'], values['price_column'] or None,
                             values['price_scale'], dt_s, start, end,
                             values['price_fill'] or None)


def main(args=None) -> int:
    """Run the plant until its last step; return the exit status (see :func:`run_node`)."""
    return run_node(PlantSimNode, 'plant_sim_node', args)


if __name__ == '__main__':
    sys.exit(main())
