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
Backtests on a market's history: one continuous closed loop per controller over a period.

Each controller runs once over the whole period (the batteries carry over from one month to
the next), planning on what it may know at each step (``forecasts[k]``) and paying the
realised price. Two references come with it: grid only (no battery use,
``u = (E_ref, 0, 0, 0, 0)``) and the perfect-foresight optimum of the whole period, one
program solved by the production solver. Figures are cut per calendar month (local time)
and summed for the period:

.. math::

    \\text{capture} = \\frac{J_\\text{grid} - J}{J_\\text{grid} - J^\\star},

the share of the optimum's savings a controller achieves; it stays meaningful when costs are
negative. A month's share of the optimum is the optimum of the period cut at the month's
ends, so a single month can show a capture above 1 (the optimum moved savings across the
cut); the total cannot exceed 1 by more than the solver tolerance.
"""

from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np

from pgmpc_ros.core.closed_loop import (ClosedLoopResult, full_horizon_optimum, simulate,
                                        trajectory_violation)
from pgmpc_ros.core.pgmpc import Decision
from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, grid_only_input
from pgmpc_ros.energy.policies import (DEFAULT_QUANTILE, DEFAULT_WINDOW, make_policy,
                                       ObservingController)
from pgmpc_ros.energy.runs import make_controller
from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver

#: Closed-loop controllers a backtest can run, in the order of its table.
BACKTEST_CONTROLLERS = ('pgmpc', 'mpc', 'policy')


@dataclass(frozen=True)
class GuideSettings:
    """
    The guide policy of a site: ``p_bar_mode``, ``p_bar_window`` and ``p_bar_quantile``.

    ``fixed`` is the paper's rule with ``EnergyParams.p_bar``; ``trailing_quantile`` the
    rule with the threshold of :mod:`pgmpc_ros.energy.policies`.
    """

    mode: str = 'fixed'
    window: int = DEFAULT_WINDOW
    quantile: float = DEFAULT_QUANTILE


@dataclass(frozen=True)
class Site:
    """
    Everything of a site a backtest needs besides the market.

    Attributes
    ----------
    params : EnergyParams
        Model numbers (``p_bar`` is the fixed threshold).
    x0 : tuple of float
        Battery energies at the start of the period.
    N : int
        Prediction horizon.
    gamma : float
        Discount factor of the controllers' programs.
    terminal : TerminalIngredients
        ``tau`` and ``rho`` of PG-MPC.
    guide : GuideSettings
        The guide policy.

    """

    params: EnergyParams
    x0: Tuple[float, float]
    N: int
    gamma: float
    terminal: TerminalIngredients
    guide: GuideSettings = GuideSettings()

    @property
    def ocp(self) -> EconomicOCP:
        """Return the energy problem of the site."""
        return energy_ocp(self.params, self.N, self.gamma)


@dataclass(frozen=True)
class Market:
    """
    The prices of a period as the plant and the controllers see them.

    Attributes
    ----------
    prices : numpy.ndarray
        Realised ``p(k)`` of the period's ``T`` steps (what the site pays).
    forecasts : numpy.ndarray
        Shape ``(T, N + 1)``: row ``k`` is what a controller knows at step ``k`` of
        ``p(k..k+N)`` (its first entry is ``p(k)``).
    months : tuple of str
        ``YYYY-MM`` of each step in the site's local time.
    history : numpy.ndarray
        Realised prices before the period, oldest first (the guide policy's record).

    """

    prices: np.ndarray
    forecasts: np.ndarray
    months: Tuple[str, ...]
    history: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self):
        T = len(self.prices)
        if T < 1:
            raise ValueError('a backtest needs at least one step')
        if self.forecasts.ndim != 2 or self.forecasts.shape[0] != T:
            raise ValueError(f'forecasts must have one row per step ({T}), got shape '
                             f'{self.forecasts.shape}')
        if len(self.months) != T:
            raise ValueError(f'months must label every step ({T}), got {len(self.months)}')
        if not np.array_equal(self.forecasts[:, 0], self.prices):
            raise ValueError("each forecast must start with the step's realised price")

    @property
    def steps(self) -> int:
        """Return ``T``, the number of steps of the period."""
        return len(self.prices)


class ForecastFeed:
    """
    A controller that plans on ``forecasts[k]`` instead of the realised prices.

    :func:`~pgmpc_ros.core.closed_loop.simulate` hands each step the realised window
    ``w(k..k+N)`` and charges the realised price; this wrapper replaces the window by what
    the controller may know at step ``k`` (it counts the steps since ``reset``).
    """

    def __init__(self, controller, forecasts: np.ndarray):
        self.controller = controller
        self.forecasts = forecasts
        self.name = controller.name
        self._k = 0

    def reset(self) -> None:
        """Start again at step 0."""
        self.controller.reset()
        self._k = 0

    def step(self, x: np.ndarray, w: np.ndarray) -> Decision:
        """Decide on the forecast of step ``k`` (``w`` is the realised window, unused)."""
        window = self.forecasts[self._k].reshape(-1, 1)
        self._k += 1
        return self.controller.step(x, window)


def closed_loop(name: str, site: Site, market: Market,
                progress: Optional[Callable[[int], None]] = None) -> ClosedLoopResult:
    """
    Run controller ``name`` (``pgmpc``, ``mpc`` or ``policy``) over the whole period.

    Parameters
    ----------
    name : str
        One of :data:`BACKTEST_CONTROLLERS`.
    site : Site
        The site.
    market : Market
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
    ocp = site.ocp
    if market.forecasts.shape[1] < ocp.N + 1:
        raise ValueError(f'forecasts cover {market.forecasts.shape[1]} steps, the horizon '
                         f'needs N + 1 = {ocp.N + 1}')
    guide = site.guide
    policy = make_policy(site.params, guide.mode, guide.window, guide.quantile,
                         market.history)
    controller = make_controller(name, ocp, site.params, site.terminal, policy)
    feed = ForecastFeed(ObservingController(controller, policy), market.forecasts)
    # simulate reads the realised price of each step from these rows (the rows past the
    # period are never charged: the feed supplies every planning window)
    w = np.concatenate([market.prices, np.repeat(market.prices[-1:], ocp.N)])
    return simulate(ocp, feed, np.asarray(site.x0, float), w, market.steps,
                    progress=progress)


def perfect_foresight_optimum(site: Site, market: Market) -> ClosedLoopResult:
    """Return the least total cost of the period: one program over all ``T`` steps."""
    return full_horizon_optimum(site.ocp, np.asarray(site.x0, float), market.prices,
                                market.steps, production_solver)


def production_solver(ocp: EconomicOCP) -> ClarabelSolver:
    """Return the production solver (no terminal ingredients) of ``ocp``."""
    return ClarabelSolver(ocp, None)


def grid_only_costs(params: EnergyParams, prices: np.ndarray) -> np.ndarray:
    """Return the stage costs ``p(k) (u1 + u2 + u3)`` of meeting demand from the grid alone."""
    u = grid_only_input(params)
    return np.asarray(prices, float) * float(u[0] + u[1] + u[2])


def capture(grid_only: float, cost: float, optimum: float) -> float:
    """
    Return the share of the optimum's savings that a cost achieves.

    .. math::

        \\text{capture} = \\frac{J_\\text{grid} - J}{J_\\text{grid} - J^\\star}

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


def period_figures(label: str, ocp: EconomicOCP, part: slice, grid: np.ndarray,
                   optimum: ClosedLoopResult,
                   runs: Dict[str, ClosedLoopResult]) -> PeriodFigures:
    """Return the figures of the steps ``part`` of the period."""
    grid_cost = float(grid[part].sum())
    best = float(optimum.stage_costs[part].sum())
    states = slice(part.start, part.stop + 1)   # the states x(k..k_end) of the month
    figures = {}
    for name, run in runs.items():
        cost = float(run.stage_costs[part].sum())
        figures[name] = ControllerFigures(
            cost=cost, savings=grid_cost - cost, capture=capture(grid_cost, cost, best),
            max_violation=trajectory_violation(ocp, run.states[states], run.inputs[part]))
    return PeriodFigures(label=label, steps=part.stop - part.start, grid_only=grid_cost,
                         optimum=best, controllers=figures)


def backtest(site: Site, market: Market, names: Sequence[str] = BACKTEST_CONTROLLERS,
             progress: Optional[Callable[[int], None]] = None) -> BacktestReport:
    """
    Run the named controllers, grid only and the optimum over the period.

    Parameters
    ----------
    site : Site
        The site.
    market : Market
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
    runs = {name: closed_loop(name, site, market, progress) for name in names}
    optimum = perfect_foresight_optimum(site, market)
    grid = grid_only_costs(site.params, market.prices)
    ocp = site.ocp
    months = tuple(period_figures(label, ocp, part, grid, optimum, runs)
                   for label, part in month_slices(market.months).items())
    total = period_figures('total', ocp, slice(0, market.steps), grid, optimum, runs)
    return BacktestReport(months=months, total=total, runs=runs, optimum=optimum,
                          grid_only=grid, month_of_step=tuple(market.months))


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
