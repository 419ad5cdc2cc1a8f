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
``pgmpc_sweep``: tune PG-MPC's terminal radius tau and weight rho on a scenario.

The paper's advice (section IV) is sequential: choose ``tau`` first, then ``rho``.
``--mode sequential`` does exactly that: sweep ``tau`` at ``rho = --rho0``, keep the
cheapest ``tau``, then sweep ``rho`` at it. ``--mode grid`` (default) runs every cell and
reports the same sequential pick (read off the grid) beside the grid's best cell.
Cells run in parallel worker processes, or on a Dask cluster with ``--scheduler ADDRESS``
(:mod:`pgmpc_ros.cli.cells`; the same figures either way). Writes ``sweep.csv`` and
``sweep.png`` (heatmaps of total cost and % above the full-horizon optimum; cells with
``d = 0`` hatched: ``tau = 0`` always, ``rho >= L`` for a bound ``L`` on the Lipschitz
constant of ``J_pi``: ``--lipschitz L``, or by default the rule policy's analytic bound
from :mod:`pgmpc_ros.energy.lipschitz`).

Example::

    pgmpc_sweep --taus 0,420,840,1680,3360 --rhos 0.5,1,1.5,2,3,4 --out-dir sweep/

Bad input gives a one-line error on stderr and exit status 2.
"""

import argparse
import csv
from dataclasses import dataclass
from functools import partial
import math
from pathlib import Path
import sys
from typing import List, Optional, Sequence, Tuple

import numpy as np

from pgmpc_ros.cli.args import (add_backend_argument, add_horizon_argument,
                                add_prices_argument, add_steps_argument, add_x0_argument,
                                check_at_least, make_parser, scenario_from_args, usage_error)
from pgmpc_ros.cli.cells import add_engine_arguments, CellEngine
from pgmpc_ros.cli.progress import add_quiet_argument, progress_bar
from pgmpc_ros.core.closed_loop import full_horizon_optimum
from pgmpc_ros.energy.runs import run
from pgmpc_ros.energy.scenario import make_terminal, PAPER_RHO, Scenario, ScenarioError
from pgmpc_ros.solvers.factory import optimum_solver

DEFAULT_TAUS = '0,420,840,1680,3360'
DEFAULT_RHOS = '0.5,1,1.5,2,3,4'
MODES = ('grid', 'sequential')
#: Relative cost difference below which two cells tie (solver round-off, not tuning).
TIE_RTOL = 1e-6
#: CSV columns, in order.
COLUMNS = ('stage', 'tau', 'rho', 'cost', 'pct_above_optimum', 'max_violation', 'd_zero',
           'd', 'fallback_steps', 'wall_s')


@dataclass(frozen=True)
class Cell:
    """
    One evaluated (tau, rho) pair.

    Attributes
    ----------
    stage : str
        ``grid``, ``tau`` (first sequential stage) or ``rho`` (second).
    tau, rho : float
        The terminal ingredients.
    cost : float
        PG-MPC's closed-loop total cost.
    max_violation : float
        Largest constraint violation of the run.
    fallback_steps : int
        Steps where PG-MPC did not apply its solved plan (fallback level > 0).
    wall_s : float
        Wall time of the run.

    """

    stage: str
    tau: float
    rho: float
    cost: float
    max_violation: float
    fallback_steps: int
    wall_s: float


def parse_values(text: str, flag: str, positive: bool) -> List[float]:
    """Parse a comma list of finite numbers (``> 0`` or ``>= 0``), keeping it sorted unique."""
    try:
        values = [float(part) for part in text.split(',') if part.strip()]
    except ValueError:
        raise ScenarioError(f'{flag} takes a comma list of numbers, got {text!r}') from None
    if not values:
        raise ScenarioError(f'{flag} takes a comma list of numbers, got {text!r}')
    for value in values:
        if not math.isfinite(value) or value < 0.0 or (positive and value == 0.0):
            bound = '> 0' if positive else '>= 0'
            raise ScenarioError(f'{flag}: every value must be finite and {bound}, got {value:g}')
    return sorted(set(values))


def d_is_zero(tau: float, rho: float, lipschitz: Optional[float]) -> bool:
    """
    Return whether ``d = max{0, (L - rho) tau}`` is known to be 0.

    ``tau = 0`` always gives ``d = 0``; ``rho >= L`` does when a bound ``L`` is known.
    """
    return tau == 0.0 or (lipschitz is not None and rho >= lipschitz)


def d_value(tau: float, rho: float, lipschitz: Optional[float]) -> Optional[float]:
    """Return ``d = max{0, (L - rho) tau}`` when ``L`` is known (``0`` for ``tau = 0``)."""
    if tau == 0.0:
        return 0.0
    return None if lipschitz is None else max(0.0, (lipschitz - rho) * tau)


def evaluate(scenario: Scenario, tau: float, rho: float, stage: str = 'grid',
             backend: str = 'production') -> Cell:
    """Run PG-MPC with ``(tau, rho)`` on ``scenario`` (one worker task)."""
    result = run('pgmpc', scenario.replace(terminal=make_terminal(tau, rho)), backend)
    return Cell(stage=stage, tau=tau, rho=rho, cost=result.total_cost,
                max_violation=result.max_violation,
                fallback_steps=int(np.count_nonzero(result.levels)), wall_s=result.wall_s)


def optimum_cost(scenario: Scenario) -> float:
    """Return the full-horizon optimum's total cost (one worker task)."""
    return full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, scenario.steps,
                                optimum_solver).total_cost


def pct_above(cost: float, optimum: Optional[float]) -> float:
    """Return ``100 (cost - optimum) / optimum`` (NaN when the optimum is unknown or 0)."""
    if optimum is None or not optimum > 1e-9:
        return math.nan
    return 100.0 * (cost - optimum) / optimum


def vs_optimum(cost: float, optimum: Optional[float]) -> str:
    """Return ``(+x.x% vs optimum)``; no percentage of an optimum of 0 or unknown (NaN)."""
    pct = pct_above(cost, optimum)
    return f'({pct:+.1f}% vs optimum)' if math.isfinite(pct) else '(no % vs optimum)'


def evaluate_pair(scenario: Scenario, stage: str, backend: str,
                  pair: Tuple[float, float]) -> Cell:
    """Run PG-MPC with ``pair = (tau, rho)`` (one cell of :meth:`CellEngine.run`)."""
    return evaluate(scenario, pair[0], pair[1], stage, backend)


class Sweep:
    """Run the cells of a sweep on a :class:`~pgmpc_ros.cli.cells.CellEngine`, with a bar."""

    def __init__(self, scenario: Scenario, engine: CellEngine, backend: str, bar):
        self.scenario = scenario
        self.engine = engine
        self.backend = backend
        self.bar = bar

    def optimum(self):
        """Start the full-horizon optimum; return a callable giving its cost."""
        return self.engine.submit(optimum_cost, self.scenario).result

    def cells(self, pairs: Sequence[Tuple[float, float]], stage: str) -> List[Cell]:
        """Evaluate ``(tau, rho)`` pairs; return the cells in the order of ``pairs``."""
        return self.engine.run(partial(evaluate_pair, self.scenario, stage, self.backend),
                               list(pairs), self._tick)

    def _tick(self, cell: Cell) -> None:
        self.bar.update(1)
        self.bar.set_postfix_str(f'tau={cell.tau:g} rho={cell.rho:g} cost={cell.cost:,.0f}')


def nearest(values: Sequence[float], target: float) -> float:
    """Return the element of ``values`` closest to ``target``."""
    return min(values, key=lambda v: (abs(v - target), v))


def _cheapest(cells: Sequence[Cell], prefer) -> Cell:
    """Return the cheapest cell; costs within :data:`TIE_RTOL` tie and ``prefer`` decides."""
    low = min(c.cost for c in cells)
    ties = [c for c in cells if c.cost <= low + TIE_RTOL * max(abs(low), 1.0)]
    return min(ties, key=prefer)


def best_tau(cells: Sequence[Cell]) -> float:
    """Return the ``tau`` of the cheapest cell; ties keep the smaller ``tau``."""
    return _cheapest(cells, lambda c: c.tau).tau


def best_rho(cells: Sequence[Cell]) -> float:
    """Return the ``rho`` of the cheapest cell; ties keep the larger ``rho`` (nearer pi)."""
    return _cheapest(cells, lambda c: -c.rho).rho


def sequential_pick(cells: Sequence[Cell], rho0: float) -> Tuple[float, float]:
    """
    Apply the paper's order to evaluated cells: best ``tau`` at ``rho0``, then best ``rho``.

    ``rho0`` is replaced by the nearest evaluated ``rho``. Costs within :data:`TIE_RTOL`
    (relative) tie: the smaller ``tau`` and the larger ``rho`` win (closer to the policy).
    """
    rho_first = nearest(sorted({c.rho for c in cells}), rho0)
    tau = best_tau([c for c in cells if c.rho == rho_first])
    return tau, best_rho([c for c in cells if c.tau == tau])


def run_sweep(scenario: Scenario, taus: Sequence[float], rhos: Sequence[float],
              mode: str = 'grid', rho0: float = PAPER_RHO, workers: int = 1,
              backend: str = 'production', quiet: bool = False,
              scheduler: Optional[str] = None):
    """
    Evaluate the sweep; return ``(cells, optimum cost, (tau, rho) picked)``.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its own terminal ingredients are replaced per cell).
    taus, rhos : sequence of float
        Grid values.
    mode : str
        ``grid`` (every cell) or ``sequential`` (tau at ``rho0``, then rho at the best tau).
    rho0 : float
        The fixed ``rho`` of the tau stage.
    workers : int
        Worker processes (1: run in this process).
    backend : str
        Solver backend.
    quiet : bool
        No progress bar.
    scheduler : str, optional
        Address of a Dask scheduler whose workers run the cells (``workers`` unused).

    Returns
    -------
    tuple
        ``(cells, optimum_cost, (tau, rho))``.

    """
    total = len(taus) * len(rhos) if mode == 'grid' else \
        len(taus) + len([r for r in rhos if r != rho0])
    with progress_bar(total, 'sweep', quiet=quiet, unit='cell') as bar:
        with CellEngine(workers, scheduler) as engine:
            sweep = Sweep(scenario, engine, backend, bar)
            optimum = sweep.optimum()
            if mode == 'grid':
                cells = sweep.cells([(t, r) for t in taus for r in rhos], 'grid')
                pick = sequential_pick(cells, rho0)
            else:
                first = sweep.cells([(t, rho0) for t in taus], 'tau')
                tau = best_tau(first)
                second = sweep.cells([(tau, r) for r in rhos if r != rho0], 'rho')
                cells = first + second
                pick = (tau, best_rho([c for c in cells if c.tau == tau]))
            optimum_value = optimum()
    return cells, optimum_value, pick


def write_csv(path: Path, cells: Sequence[Cell], optimum: float,
              lipschitz: Optional[float]) -> None:
    """Write one row per cell with the columns :data:`COLUMNS`."""
    with path.open('w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(COLUMNS)
        for c in cells:
            d = d_value(c.tau, c.rho, lipschitz)
            writer.writerow([c.stage, repr(c.tau), repr(c.rho), f'{c.cost:.6f}',
                             f'{pct_above(c.cost, optimum):.4f}', f'{c.max_violation:.3e}',
                             int(d_is_zero(c.tau, c.rho, lipschitz)),
                             '' if d is None else f'{d:g}', c.fallback_steps,
                             f'{c.wall_s:.3f}'])


def grids(cells: Sequence[Cell], taus: Sequence[float], rhos: Sequence[float],
          optimum: float, lipschitz: Optional[float]):
    """Return ``(cost, pct, d_zero)`` arrays over (tau, rho); cells not run are NaN."""
    cost = np.full((len(taus), len(rhos)), np.nan)
    pct = np.full_like(cost, np.nan)
    index_t = {t: i for i, t in enumerate(taus)}
    index_r = {r: j for j, r in enumerate(rhos)}
    for c in cells:
        if c.tau in index_t and c.rho in index_r:
            cost[index_t[c.tau], index_r[c.rho]] = c.cost
            pct[index_t[c.tau], index_r[c.rho]] = pct_above(c.cost, optimum)
    d_zero = np.array([[d_is_zero(t, r, lipschitz) for r in rhos] for t in taus], dtype=bool)
    return cost, pct, d_zero


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_sweep``."""
    parser = make_parser('pgmpc_sweep', __doc__)
    parser.add_argument('--taus', default=DEFAULT_TAUS,
                        help=f'comma list of terminal radii tau >= 0 (default {DEFAULT_TAUS})')
    parser.add_argument('--rhos', default=DEFAULT_RHOS,
                        help=f'comma list of terminal weights rho > 0 (default {DEFAULT_RHOS})')
    parser.add_argument('--mode', default='grid', choices=MODES,
                        help='grid: every cell; sequential: tau at --rho0, then rho (paper)')
    parser.add_argument('--rho0', type=float, default=PAPER_RHO,
                        help=f'rho of the tau stage (default {PAPER_RHO:g}; in grid mode the '
                             'nearest grid rho)')
    add_steps_argument(parser, default=None,
                       help_text='closed-loop steps (default: 1152 on a profile, the whole '
                                 'period of a timestamped file)')
    add_horizon_argument(parser)
    add_prices_argument(parser)
    add_x0_argument(parser)
    parser.add_argument('--lipschitz', default='auto', metavar='L|auto|none',
                        help='an upper bound on the Lipschitz constant L of J_pi: cells with '
                             'rho >= L are marked d = 0 (tau = 0 always is); auto (default): '
                             "the rule policy's analytic bound over the episode's prices; "
                             'none: mark tau = 0 only')
    add_engine_arguments(parser)
    add_backend_argument(parser)
    parser.add_argument('--out-dir', default='.', help='where sweep.csv and sweep.png go')
    add_quiet_argument(parser)
    return parser


def _validate(ns: argparse.Namespace) -> Tuple[List[float], List[float], Scenario]:
    taus = parse_values(ns.taus, '--taus', positive=False)
    rhos = parse_values(ns.rhos, '--rhos', positive=True)
    check_at_least(ns.workers, '--workers')
    if not (math.isfinite(ns.rho0) and ns.rho0 > 0.0):
        raise ScenarioError(f'--rho0 must be finite and > 0, got {ns.rho0:g}')
    scenario = scenario_from_args(ns)
    ns.lipschitz = parse_lipschitz(ns.lipschitz, scenario)
    out = Path(ns.out_dir)
    if out.exists() and not out.is_dir():
        raise ScenarioError(f'--out-dir {out} exists and is not a directory')
    return taus, rhos, scenario


def lipschitz_bound(scenario: Scenario) -> Optional[float]:
    """
    Return an upper bound on ``L`` of ``J_pi`` for the rule policy on ``scenario``, or None.

    Uses :func:`pgmpc_ros.energy.lipschitz.rule_policy_lipschitz_bound` over the episode's data
    window ``p(0..steps+N-1)`` (a sampled estimate would be a lower bound: useless for
    ``d = 0``); None when that module is not available, or when the guide policy's
    threshold follows the market (the bound is the fixed-threshold rule's).
    """
    if scenario.guide.mode != 'fixed':
        return None
    try:
        from pgmpc_ros.energy.lipschitz import rule_policy_lipschitz_bound
    except ImportError:
        return None
    return float(rule_policy_lipschitz_bound(scenario.params, scenario.w[:, 0],
                                             scenario.gamma))


def parse_lipschitz(text: str, scenario: Scenario) -> Optional[float]:
    """Parse ``--lipschitz``: a number ``>= 0``, ``auto`` (:func:`lipschitz_bound`) or ``none``."""
    word = str(text).strip().lower()
    if word == 'none':
        return None
    if word == 'auto':
        return lipschitz_bound(scenario)
    try:
        value = float(word)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0.0):
        raise ScenarioError(f'--lipschitz takes a number >= 0, auto or none, got {text!r}')
    return value


def main(args=None) -> int:
    """Run ``pgmpc_sweep``; return the exit status."""
    try:
        ns = build_parser().parse_args(args)
        taus, rhos, scenario = _validate(ns)
        out = Path(ns.out_dir)
        out.mkdir(parents=True, exist_ok=True)
    except (ScenarioError, OSError) as exc:
        return usage_error('pgmpc_sweep', exc)
    if ns.mode == 'sequential':
        rhos = sorted(set(rhos) | {ns.rho0})
    workers = min(ns.workers, len(taus) * len(rhos))
    try:
        cells, optimum, pick = run_sweep(scenario, taus, rhos, ns.mode, ns.rho0, workers,
                                         ns.backend, ns.quiet, ns.scheduler)
    except ScenarioError as exc:
        return usage_error('pgmpc_sweep', exc)
    except KeyboardInterrupt:
        print('pgmpc_sweep: interrupted', file=sys.stderr)
        return 130
    except (RuntimeError, ValueError) as exc:
        return usage_error('pgmpc_sweep', exc, status=1)
    from pgmpc_ros.plotting import sweep_heatmaps
    csv_path, png_path = out / 'sweep.csv', out / 'sweep.png'
    write_csv(csv_path, cells, optimum, ns.lipschitz)
    cost, pct, d_zero = grids(cells, taus, rhos, optimum, ns.lipschitz)
    sweep_heatmaps(taus, rhos, cost, pct, d_zero, png_path,
                   chosen=(taus.index(pick[0]), rhos.index(pick[1])), lipschitz=ns.lipschitz)
    best = _cheapest(cells, lambda c: (c.tau, -c.rho))
    picked = next(c for c in cells if (c.tau, c.rho) == pick)
    print(f'full-horizon optimum: {optimum:,.1f}')
    print('d = 0 marked at tau = 0' + (f' and rho >= L = {ns.lipschitz:.4g}'
                                       if ns.lipschitz is not None else ''))
    print(f'paper order (tau at rho={nearest(rhos, ns.rho0) if ns.mode == "grid" else ns.rho0:g}'
          f', then rho): tau={pick[0]:g} rho={pick[1]:g} cost={picked.cost:,.1f} '
          f'{vs_optimum(picked.cost, optimum)}')
    print(f'best cell: tau={best.tau:g} rho={best.rho:g} cost={best.cost:,.1f} '
          f'{vs_optimum(best.cost, optimum)}')
    print(f'wrote {csv_path} and {png_path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
