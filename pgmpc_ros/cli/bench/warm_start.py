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
Warm start against cold solves on the same problems, for both backends.

The production backend, HiGHS (:mod:`pgmpc_ros.solvers.highs_solver`), keeps its basis
between solves: each step is a dual simplex started from the previous optimal basis.
:func:`highs_row` records a production PG-MPC loop at horizon ``N`` and solves its
problems again with a warm HiGHS solver and with one that starts every problem from
scratch (``warm_start=False``, the cuts found so far kept), each in its own uninterrupted
pass (:mod:`~pgmpc_ros.cli.bench.passes`), as a warm-started solver runs in the loop.

The Clarabel backend (the fallback behind HiGHS, and ``--backend clarabel``) takes no
initial point; it warm-starts a solve that continues the run by scaling the bound rows
with the previous solution (see :mod:`pgmpc_ros.solvers.clarabel_solver`), from
``WARM_START_MIN_N`` on, where it pays. :func:`clarabel_row` shows where: a loop with
the cold Clarabel solver records its problems, which a cold and a warm-started Clarabel
solver (every solve that continues the run warm, whatever ``N``) then solve in order.

Each row has the median iterations and p50 of both, the warm solver's total time over
the cold one's (``warm_over_cold``), how many of the warm solves had to be solved again
(``warm_fallbacks`` of ``warm_solves``: HiGHS reinverted or cold, Clarabel cold), and the
largest relative difference of the optima (inf if either failed a problem). The LP has
ties (equal prices on different days), so warm and cold may return different optimal
plans of the same cost: the optima agree, the plans need not.
"""

from typing import Callable, List, Sequence

import numpy as np

from pgmpc_ros.cli.bench.instruments import IterationCounter
from pgmpc_ros.cli.bench.passes import timed_pass
from pgmpc_ros.cli.bench.problems import pgmpc_loop, tiled_scenario
from pgmpc_ros.cli.bench.stats import p50_ms, rel_diff


def _row(N: int, counters: list, times: List[List[float]], plans: List[list],
         warm_solves: int, warm_fallbacks: int) -> dict:
    """Return a table row from the cold and the warm solver's figures, cold first."""
    diff = 0.0
    for cold, warm in zip(*plans):
        diff = max(diff, rel_diff(warm.objective, cold.objective, 1.0)
                   if cold.ok and warm.ok else float('inf'))
    return {'N': int(N), 'cold_iters_p50': float(np.median(counters[0].iterations)),
            'warm_iters_p50': float(np.median(counters[1].iterations)),
            'cold_p50_ms': p50_ms(times[0]), 'warm_p50_ms': p50_ms(times[1]),
            'warm_over_cold': float(np.sum(times[1]) / np.sum(times[0])),
            'warm_solves': int(warm_solves), 'warm_fallbacks': int(warm_fallbacks),
            'objective_rel_diff': diff}


def highs_row(N: int, steps: int) -> dict:
    """Return the production (HiGHS) row at horizon ``N``: warm and cold in a pass each."""
    from pgmpc_ros.solvers.highs_solver import HighsSolver
    scenario = tiled_scenario(steps, N)
    _, recorder = pgmpc_loop(scenario)
    solvers = [HighsSolver(scenario.ocp, scenario.terminal, warm_start=warm)
               for warm in (False, True)]
    counters = [IterationCounter.attach(solver) for solver in solvers]
    passes = [timed_pass(solver.solve, recorder.calls) for solver in solvers]
    warm = solvers[1]
    return _row(N, counters, [done['wall'] for done in passes],
                [done['results'] for done in passes], warm.warm_solves,
                warm.reinversions + warm.cold_retries)


def clarabel_row(N: int, steps: int) -> dict:
    """Return the Clarabel backend's row at horizon ``N`` (one problem by both in turn)."""
    from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
    scenario = tiled_scenario(steps, N)
    _, recorder = pgmpc_loop(scenario, ClarabelSolver(scenario.ocp, scenario.terminal,
                                                      warm_start_min_n=None))
    cold = ClarabelSolver(scenario.ocp, scenario.terminal, warm_start_min_n=None)
    warm = ClarabelSolver(scenario.ocp, scenario.terminal, warm_start_min_n=1)
    counters = [IterationCounter.attach(cold), IterationCounter.attach(warm)]
    times: List[List[float]] = [[], []]
    plans: List[list] = [[], []]
    for x, w, x_f, warm_u, _ in recorder.calls:
        for held, done, solver in zip(times, plans, (cold, warm)):
            plan = solver.solve(x, w, x_f, warm_u)
            held.append(plan.solve_s)
            done.append(plan)
    return _row(N, counters, times, plans, warm.warm_solves, warm.warm_fallbacks)


def warm_start(horizons: Sequence[int], steps: int,
               tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Return the warm start against the cold solve per horizon, HiGHS and Clarabel.

    Parameters
    ----------
    horizons : sequence of int
        The horizons ``N``.
    steps : int
        Closed-loop steps whose problems are solved.
    tick : callable
        Called once at the end.

    Returns
    -------
    dict
        ``rows`` (:func:`highs_row` per ``N``: the production backend), ``clarabel``
        (:func:`clarabel_row` per ``N``), ``steps`` and ``clarabel_min_n``: the horizon
        from which the Clarabel backend warm-starts (``WARM_START_MIN_N``).

    """
    from pgmpc_ros.solvers.clarabel_solver import WARM_START_MIN_N
    rows = [highs_row(N, steps) for N in horizons]
    clarabel = [clarabel_row(N, steps) for N in horizons]
    tick('warm start')
    return {'rows': rows, 'clarabel': clarabel, 'steps': steps,
            'clarabel_min_n': WARM_START_MIN_N}
