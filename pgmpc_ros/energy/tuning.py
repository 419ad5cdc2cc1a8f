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
Tuning on a market's history: the guide policy, then ``tau`` at fixed ``rho``, then ``rho``.

The paper's order (section IV): the policy is given first; ``tau`` is the largest deviation
from its rollout that is worth allowing; ``rho`` then trades the economics of the horizon
against adherence to the policy. Each stage runs closed loops over the whole history with
the site's forecast mode and keeps the lowest total cost:

1. the trailing-quantile policy on its own, over a grid of ``p_bar_window`` x
   ``p_bar_quantile`` (a policy loop costs no solve, so the grid can be fine);
2. PG-MPC with that policy over a grid of ``tau`` at the site's ``rho``;
3. PG-MPC over a grid of ``rho`` around the level of the prices, at the chosen ``tau``.

Cells of a stage run on an engine the caller gives (this process, a process pool or a Dask
cluster: :mod:`pgmpc_ros.cli.cells`); each cell is a deterministic closed loop and ties go
to the earlier cell of the grid, so the result does not depend on the engine.
"""

from dataclasses import dataclass, replace
from functools import partial
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from pgmpc_ros.core.problem import RHO_MAX
from pgmpc_ros.energy.backtest import (capture, closed_loop, grid_only_costs,
                                       perfect_foresight_optimum, Period)
from pgmpc_ros.energy.policies import GuideSettings

#: Stage 1: trailing windows (steps: 2, 7 and 28 days of 30-minute steps) and quantiles.
WINDOWS = (96, 336, 1344)
QUANTILES = (0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6)
#: Stage 2: terminal radii (energy units; the paper's 1680 in the middle).
TAUS = (420.0, 840.0, 1680.0, 3360.0, 6720.0)
#: Stage 3: terminal weights as multiples of the median absolute price of the history.
RHO_FACTORS = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)


@dataclass(frozen=True)
class Cell:
    """One closed loop of the tuning: a controller with a guide policy and ``tau``, ``rho``."""

    controller: str
    guide: GuideSettings
    tau: float
    rho: float


@dataclass(frozen=True)
class CellResult:
    """A cell's total cost on the history and its largest constraint violation."""

    cell: Cell
    cost: float
    max_violation: float


@dataclass(frozen=True)
class TuneResult:
    """
    The chosen settings and every cell behind them.

    Attributes
    ----------
    guide : GuideSettings
        The chosen guide policy.
    tau, rho : float
        The chosen terminal ingredients.
    cost : float
        PG-MPC's total cost on the history with them.
    grid_only, optimum : float
        The history's references.
    cells : tuple of CellResult
        Every cell run, in the order of the stages.

    """

    guide: GuideSettings
    tau: float
    rho: float
    cost: float
    grid_only: float
    optimum: float
    cells: Tuple[CellResult, ...]

    @property
    def capture(self) -> float:
        """Return the share of the optimum's savings the chosen PG-MPC achieves."""
        return capture(self.grid_only, self.cost, self.optimum)


def run_cell(period: Period, cell: Cell) -> CellResult:
    """Run one cell over the history and return its total cost."""
    s = period.scenario
    scenario = s.replace(terminal=replace(s.terminal, tau=cell.tau, rho=cell.rho),
                         guide=cell.guide)
    run = closed_loop(cell.controller, Period(scenario, period.source))
    return CellResult(cell, run.total_cost, run.max_violation)


#: How a stage's cells run: ``engine(fn, cells, done) -> [fn(cell) for cell in cells]`` in
#: the order of the cells, ``done`` called with each result as it finishes. The command
#: line passes its pool or cluster (:func:`pgmpc_ros.cli.cells.run_cells`).
Engine = Callable[[Callable, Sequence, Optional[Callable]], List]


def in_process(fn: Callable, cells: Sequence, done: Optional[Callable] = None) -> List:
    """Run ``fn`` on each cell in this process, in order (the default :data:`Engine`)."""
    results = []
    for cell in cells:
        results.append(fn(cell))
        if done is not None:
            done(results[-1])
    return results


def run_cells(period: Period, cells: Sequence[Cell], engine: Engine = in_process,
              done: Optional[Callable[[CellResult], None]] = None) -> List[CellResult]:
    """Run the cells on ``engine``; return their results in the order of ``cells``."""
    return engine(partial(run_cell, period), list(cells), done)


def best(results: Sequence[CellResult]) -> CellResult:
    """Return the cheapest result; the earliest one among equal costs."""
    return min(results, key=lambda r: r.cost)   # min keeps the first of equal keys


def rho_grid(prices: np.ndarray, factors: Sequence[float] = RHO_FACTORS) -> Tuple[float, ...]:
    """
    Return the weights ``rho`` to try: ``factors`` times the median absolute price.

    ``rho`` weighs a distance in energy against costs of price x energy, so its scale is
    the price level; rounded to three significant digits (a readable parameter file).
    """
    level = float(np.median(np.abs(prices)))
    if not level > 0.0:
        level = 1.0
    return tuple(min(RHO_MAX, float(f'{f * level:.3g}')) for f in factors)


def stage_cells(stage: str, guide: GuideSettings, tau: float, rho: float,
                grid: Sequence) -> List[Cell]:
    """Return the cells of a stage (``policy``: grid of (window, quantile); else values)."""
    if stage == 'policy':
        return [Cell('policy', GuideSettings('trailing_quantile', w, q), tau, rho)
                for w, q in grid]
    if stage == 'tau':
        return [Cell('pgmpc', guide, t, rho) for t in grid]
    return [Cell('pgmpc', guide, tau, r) for r in grid]


def tune(period: Period, engine: Engine = in_process,
         done: Optional[Callable[[CellResult], None]] = None,
         windows: Sequence[int] = WINDOWS, quantiles: Sequence[float] = QUANTILES,
         taus: Sequence[float] = TAUS,
         rhos: Optional[Sequence[float]] = None) -> TuneResult:
    """
    Choose the guide policy, then ``tau`` at the site's ``rho``, then ``rho``.

    Parameters
    ----------
    period : Period
        The history (its scenario gives the site, forecast mode and the base ``rho``).
    engine : callable
        How the cells of a stage run (:data:`Engine`; default: in this process).
    done : callable, optional
        Called with each finished cell (a progress bar).
    windows, quantiles : sequences
        Stage 1 grid.
    taus : sequence of float
        Stage 2 grid.
    rhos : sequence of float, optional
        Stage 3 grid; default :func:`rho_grid` of the history's prices.

    Returns
    -------
    TuneResult
        The choice and every cell.

    """
    base = period.scenario.terminal
    rhos = tuple(rhos) if rhos is not None else rho_grid(period.prices)
    policy = run_cells(period, stage_cells('policy', None, base.tau, base.rho,
                                           [(w, q) for w in windows for q in quantiles]),
                       engine, done)
    guide = best(policy).cell.guide
    by_tau = run_cells(period, stage_cells('tau', guide, 0.0, base.rho, taus), engine, done)
    tau = best(by_tau).cell.tau
    known = {r.cell.rho: r for r in by_tau if r.cell.tau == tau}
    by_rho = run_cells(period, stage_cells('rho', guide, tau, 0.0,
                                           [r for r in rhos if r not in known]), engine, done)
    chosen = best(sorted([*by_rho, *known.values()], key=lambda r: r.cell.rho))
    optimum = perfect_foresight_optimum(period).total_cost
    s = period.scenario
    grid = float(grid_only_costs(s.params, s.w[:s.steps]).sum())
    return TuneResult(guide=guide, tau=tau, rho=chosen.cell.rho, cost=chosen.cost,
                      grid_only=grid, optimum=optimum,
                      cells=(*policy, *by_tau, *by_rho))


def tuned_sections(result: TuneResult, forecast: str,
                   demand: bool = False) -> Dict[str, Dict[str, object]]:
    """
    Return the tuned parameters of each node, to be written into a parameter file.

    The controller gets the guide policy (``p_bar_mode``, ``p_bar_window``,
    ``p_bar_quantile``; it evaluates the policy itself, ``policy_source: inline``), ``tau``
    and ``rho``; the plant the forecast mode tuned for. A history with a demand column
    (``demand``) also sets ``demand: true`` for the controller and the policy node, so that
    they plan with the demands a plant on such a file publishes.
    """
    sections = {'plant_sim_node': {'forecast': forecast},
                'pgmpc_node': {'p_bar_mode': result.guide.mode,
                               'p_bar_window': int(result.guide.window),
                               'p_bar_quantile': float(result.guide.quantile),
                               'tau': float(result.tau), 'rho': float(result.rho)}}
    if demand:
        sections['pgmpc_node']['demand'] = True
        sections['policy_node'] = {'demand': True}
    return sections
