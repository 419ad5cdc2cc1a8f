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

r"""
Backtests on a market's history: one continuous closed loop per controller over a period.

Each controller runs once over the whole period (the batteries carry over from one month to
the next), planning on what it may know at each step (the scenario's forecast mode) and
paying the realised price. Two references come with it: grid only (no battery use,
``u = (E_ref, 0, 0, 0, 0)``) and the perfect-foresight optimum of the whole period, one
program solved by the production solver. Figures are cut per calendar month (local time)
and summed for the period:

.. math::

    \text{capture} = \frac{J_\text{grid} - J}{J_\text{grid} - J^\star},

the share of the optimum's savings a controller achieves; it stays meaningful when costs are
negative. A month's share of the optimum is the optimum of the period cut at the month's
ends, so a single month can show a capture above 1 (the optimum moved savings across the
cut); the total cannot exceed 1 by more than the solver tolerance.

What limits the capture on real prices is the guide's storage level over days, not the
forecast. Measured with day-ahead forecasts, tuned by ``pgmpc_tune`` on the earlier
months, on the shipped excerpt (tuned 2023-Q1, run on 2023-Q2) and on the 18-month file
(2022-H2, 2023-H1): PG-MPC captures 79.6 % and 75.1 %; with perfect forecasts 80.4 % on
the excerpt. The large battery holds about 17 days of demand, and the optimum fills it
ahead of dear weeks that no price published yet reveals: with the optimum's own state
``N`` steps ahead as the centre PG-MPC reaches 97.8 % on the excerpt. Within the
trailing-quantile family the best settings chosen on the test months themselves
(hindsight) give 87.8 % and 81.8 %; those long windows (four weeks) lose on both tuning
periods, whose prices fell, so no causal tuning picks them. Longer trailing windows in the
grid, a threshold that falls with the state of charge, a quantile over the past and the
planning window's prices, and horizons of 72 or 96 steps each moved the held-out total by
-4.3 to +0.7 points. Fixing the optimum's end state to PG-MPC's, or capping its large
battery at PG-MPC's highest level, explains 0.4 to 7.5 points of the gap.
"""

from dataclasses import dataclass
from datetime import datetime
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from pgmpc_ros.core.closed_loop import (ClosedLoopResult, full_horizon_optimum, simulate,
                                        trajectory_violation)
from pgmpc_ros.core.problem import EconomicOCP
from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.forecast import time_zone
from pgmpc_ros.energy.model import EnergyParams, grid_only_input
from pgmpc_ros.energy.policies import GuideSettings
from pgmpc_ros.energy.prices import PriceSeries
from pgmpc_ros.energy.runs import guided_controller
from pgmpc_ros.energy.scenario import Scenario
from pgmpc_ros.energy.site_config import site_scenario, SiteConfig
from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver

#: Closed-loop controllers a backtest can run, in the order of its table.
BACKTEST_CONTROLLERS = ('pgmpc', 'mpc', 'policy')


@dataclass(frozen=True)
class Period:
    """
    A backtest period: the scenario to run, with the guide policy and its price record.

    Attributes
    ----------
    scenario : Scenario
        The site on the period: ``scenario.steps`` closed-loop steps from
        ``scenario.start``, its prices ``N`` steps longer (the last windows), its forecast
        mode, time zone, guide policy and the realised prices before the period
        (``scenario.history``).
    source : str
        The price file and column, for reports.

    """

    scenario: Scenario
    source: str = ''

    @property
    def guide(self) -> GuideSettings:
        """Return the guide policy of the period."""
        return self.scenario.guide

    @property
    def history(self) -> np.ndarray:
        """Return the realised prices before the period, oldest first."""
        return self.scenario.history

    @property
    def prices(self) -> np.ndarray:
        """Return the realised prices of the ``T`` steps of the period."""
        return self.scenario.prices[:self.scenario.steps]

    def months(self) -> Tuple[str, ...]:
        """Return ``YYYY-MM`` of each step's start instant in the market's local time."""
        zone = time_zone(self.scenario.tz)
        series = self.scenario.series
        return tuple(series.instant(k).astimezone(zone).strftime('%Y-%m')
                     for k in range(self.scenario.steps))


def market_period(series: PriceSeries, site: SiteConfig, start: Optional[datetime] = None,
                  end: Optional[datetime] = None) -> Period:
    """
    Return the period ``[start, end)`` of a price series for a site.

    The prices before ``start`` become the guide policy's record; the ``N`` steps after
    ``end`` (where the series has them) complete the last planning windows. A series that
    ends before ``end + N`` steps shortens the period to the steps that have a full window.

    Parameters
    ----------
    series : PriceSeries
        The market's realised prices on the site's steps (the whole file).
    site : SiteConfig
        The site (horizon, forecast mode, guide policy in its controller's parameters).
    start, end : datetime.datetime, optional
        Aware instants; default the series' start and end.

    Returns
    -------
    Period
        The period.

    Raises
    ------
    ScenarioError
        An instant off the step grid or outside the series, or no step with a full window.

    """
    first = 0 if start is None else _step_of(series, start, 'start')
    last = series.steps if end is None else _step_of(series, end, 'end')
    last = min(last, series.steps - site.N)
    if last <= first:
        raise ScenarioError(f'{series.source}: the period has no step with a full window of '
                            f'N + 1 = {site.N + 1} prices')
    demand = None if series.demand is None else series.demand[first:last + site.N]
    part = PriceSeries(series.instant(first), series.dt_s,
                       series.prices[first:last + site.N], demand, source=series.source)
    return Period(site_scenario(site, part, steps=last - first,
                                history=series.prices[:first]), series.source)


def _step_of(series: PriceSeries, instant: datetime, what: str) -> int:
    """Return the step that starts at ``instant`` (its end, for ``series.steps``)."""
    offset = (instant - series.start).total_seconds() / series.dt_s
    k = int(round(offset))
    if abs(offset - k) > 1e-9 or not 0 <= k <= series.steps:
        raise ScenarioError(f'--{what} {instant.isoformat()} is not a step of the price '
                            f'series ({series.instant(0).isoformat()} to '
                            f'{series.instant(series.steps).isoformat()}, every '
                            f'{series.dt_s:g} s)')
    return k


def closed_loop(name: str, period: Period,
                progress: Optional[Callable[[int], None]] = None) -> ClosedLoopResult:
    """
    Run controller ``name`` (``pgmpc``, ``mpc`` or ``policy``) over the whole period.

    The controller plans on the scenario's forecast and its guide policy observes each
    step's realised price (:class:`~pgmpc_ros.energy.policies.ObservingController`).

    Parameters
    ----------
    name : str
        One of :data:`BACKTEST_CONTROLLERS`.
    period : Period
        The period.
    progress : callable, optional
        Called with the step index after each step.

    Returns
    -------
    ClosedLoopResult
        The run; its costs are paid at the realised prices.

    """
    if name not in BACKTEST_CONTROLLERS:
        raise ValueError(f'unknown controller {name!r}; choose from '
                         f'{", ".join(BACKTEST_CONTROLLERS)}')
    s = period.scenario
    return simulate(s.ocp, guided_controller(name, s), s.x0, s.w, s.steps, progress=progress)


def perfect_foresight_optimum(period: Period) -> ClosedLoopResult:
    """Return the least total cost of the period: one program over all ``T`` steps."""
    s = period.scenario
    return full_horizon_optimum(s.ocp, s.x0, s.w, s.steps, production_solver)


def production_solver(ocp: EconomicOCP) -> ClarabelSolver:
    """Return the production solver (no terminal ingredients) of ``ocp``."""
    return ClarabelSolver(ocp, None)


def grid_only_costs(params: EnergyParams, w: np.ndarray) -> np.ndarray:
    """
    Return the stage costs ``p(k) (u1 + u2 + u3)`` of meeting demand from the grid alone.

    ``w`` holds the step data, rows ``(p(k),)`` or ``(p(k), e(k))``: each step imports its
    own demand (:func:`~pgmpc_ros.energy.model.grid_only_input`).
    """
    w = np.asarray(w, float).reshape(len(w), -1)
    imports = np.array([float(np.sum(grid_only_input(params, w_k)[:3])) for w_k in w])
    return w[:, 0] * imports


def capture(grid_only: float, cost: float, optimum: float) -> float:
    r"""
    Return the share of the optimum's savings that a cost achieves.

    .. math::

        \text{capture} = \frac{J_\text{grid} - J}{J_\text{grid} - J^\star}

    Parameters
    ----------
    grid_only : float
        ``J_grid``, the cost without battery use.
    cost : float
        ``J``, the controller's cost.
    optimum : float
        ``J*``, the perfect-foresight optimum.

    Returns
    -------
    float
        The capture; NaN when the optimum saves nothing.

    """
    saved = grid_only - optimum
    return (grid_only - cost) / saved if saved > 0.0 else float('nan')


@dataclass(frozen=True)
class ControllerFigures:
    """A controller's figures over a month or the period (costs in price x energy units)."""

    cost: float
    savings: float
    capture: float
    max_violation: float


@dataclass(frozen=True)
class PeriodFigures:
    """The figures of one month (``YYYY-MM``) or of the whole period (``total``)."""

    label: str
    steps: int
    grid_only: float
    optimum: float
    controllers: Dict[str, ControllerFigures]


@dataclass(frozen=True)
class BacktestReport:
    """The monthly figures, the total and the runs behind them."""

    months: Tuple[PeriodFigures, ...]
    total: PeriodFigures
    runs: Dict[str, ClosedLoopResult]
    optimum: ClosedLoopResult
    grid_only: np.ndarray
    month_of_step: Tuple[str, ...]


def month_slices(months: Sequence[str]) -> Dict[str, slice]:
    """Return ``{YYYY-MM: slice of its steps}``; the labels must come in contiguous runs."""
    slices: Dict[str, slice] = {}
    start = 0
    for k in range(1, len(months) + 1):
        if k == len(months) or months[k] != months[start]:
            if months[start] in slices:
                raise ValueError(f'month {months[start]} is not contiguous')
            slices[months[start]] = slice(start, k)
            start = k
    return slices


def period_figures(label: str, ocp: EconomicOCP, w: np.ndarray, part: slice, grid: np.ndarray,
                   optimum: ClosedLoopResult,
                   runs: Dict[str, ClosedLoopResult]) -> PeriodFigures:
    """Return the figures of the steps ``part`` of the period (``w``: its step data)."""
    grid_cost = float(grid[part].sum())
    best = float(optimum.stage_costs[part].sum())
    states = slice(part.start, part.stop + 1)   # the states x(k..k_end) of the month
    figures = {}
    for name, run in runs.items():
        cost = float(run.stage_costs[part].sum())
        figures[name] = ControllerFigures(
            cost=cost, savings=grid_cost - cost, capture=capture(grid_cost, cost, best),
            max_violation=trajectory_violation(ocp, run.states[states], run.inputs[part],
                                               w[part]))
    return PeriodFigures(label=label, steps=part.stop - part.start, grid_only=grid_cost,
                         optimum=best, controllers=figures)


def backtest(period: Period, names: Sequence[str] = BACKTEST_CONTROLLERS,
             progress: Optional[Callable[[int], None]] = None) -> BacktestReport:
    """
    Run the named controllers, grid only and the optimum over the period.

    Parameters
    ----------
    period : Period
        The period.
    names : sequence of str
        Controllers of :data:`BACKTEST_CONTROLLERS`.
    progress : callable, optional
        Called after each closed-loop step of every controller.

    Returns
    -------
    BacktestReport
        Per month and in total.

    """
    runs = {name: closed_loop(name, period, progress) for name in names}
    optimum = perfect_foresight_optimum(period)
    s = period.scenario
    grid = grid_only_costs(s.params, s.w[:s.steps])
    labels = period.months()
    w = s.w
    months = tuple(period_figures(label, s.ocp, w, part, grid, optimum, runs)
                   for label, part in month_slices(labels).items())
    total = period_figures('total', s.ocp, w, slice(0, s.steps), grid, optimum, runs)
    return BacktestReport(months=months, total=total, runs=runs, optimum=optimum,
                          grid_only=grid, month_of_step=labels)


def report_json(report: BacktestReport) -> dict:
    """Return the report in the ``--json`` schema of ``pgmpc_backtest``."""
    def entry(figures: PeriodFigures, key: str, value: str) -> dict:
        out = {key: value, 'grid_only': figures.grid_only, 'optimum': figures.optimum}
        for name, f in figures.controllers.items():
            out[name] = {'cost': f.cost, 'capture': f.capture,
                         'max_violation': f.max_violation}
        return out
    months = [entry(m, 'month', m.label) for m in report.months]
    total = entry(report.total, 'month', 'total')
    del total['month']
    return {'months': months, 'total': total}
