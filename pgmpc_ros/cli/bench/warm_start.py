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
The production solver's warm start against its cold solve, on the same problems.

Clarabel takes no initial point; the production solver warm-starts a solve that continues
the run by scaling the bound rows with the previous solution (see
:mod:`pgmpc_ros.solvers.clarabel_solver`), from ``WARM_START_MIN_N`` on, where it pays.
This benchmark shows where it pays: for each ``N`` a PG-MPC loop runs with the cold
solver and records its problems; they are then solved in order by a cold and by a
warm-started solver (every solve that continues the run warm, whatever ``N``), one
problem by both before the next, so that the drift of a shared machine hits both alike.

Each row has the median iterations and p50 of both, the warm solver's total time over
the cold one's (``warm_over_cold``), how many warm solves had to be solved again cold
(``warm_fallbacks`` of ``warm_solves``), and the largest relative difference of the
optima (inf if either failed a problem). The LP has ties (equal prices on different
days), so warm and cold may return different optimal plans of the same cost: the optima
agree, the plans need not.
"""

from typing import Callable, List, Sequence

import numpy as np

from pgmpc_ros.cli.bench.instruments import IterationCounter
from pgmpc_ros.cli.bench.problems import pgmpc_loop, tiled_scenario
from pgmpc_ros.cli.bench.stats import p50_ms, rel_diff


def warm_start_row(N: int, steps: int) -> dict:
    """Return the row of :func:`warm_start` at horizon ``N``."""
    from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
    scenario = tiled_scenario(steps, N)
    _, recorder = pgmpc_loop(scenario, ClarabelSolver(scenario.ocp, scenario.terminal,
                                                      warm_start_min_n=None))
    cold = ClarabelSolver(scenario.ocp, scenario.terminal, warm_start_min_n=None)
    warm = ClarabelSolver(scenario.ocp, scenario.terminal, warm_start_min_n=1)
    counters = [IterationCounter.attach(cold), IterationCounter.attach(warm)]
    times: List[List[float]] = [[], []]
    diff = 0.0
    for x, w, x_f, warm_u, _ in recorder.calls:
        plans = [solver.solve(x, w, x_f, warm_u) for solver in (cold, warm)]
        for held, plan in zip(times, plans):
            held.append(plan.solve_s)
        diff = max(diff, rel_diff(plans[1].objective, plans[0].objective, 1.0)
                   if plans[0].ok and plans[1].ok else float('inf'))
    return {'N': int(N), 'cold_iters_p50': float(np.median(counters[0].iterations)),
            'warm_iters_p50': float(np.median(counters[1].iterations)),
            'cold_p50_ms': p50_ms(times[0]), 'warm_p50_ms': p50_ms(times[1]),
            'warm_over_cold': float(np.sum(times[1]) / np.sum(times[0])),
            'warm_solves': warm.warm_solves, 'warm_fallbacks': warm.warm_fallbacks,
            'objective_rel_diff': diff}


def warm_start(horizons: Sequence[int], steps: int,
               tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Return the production solver's warm start against its cold solve, per horizon.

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
        ``rows`` (:func:`warm_start_row` per ``N``), ``steps`` and ``min_n``: the horizon
        from which the production solver warm-starts (``WARM_START_MIN_N``).

    """
    from pgmpc_ros.solvers.clarabel_solver import WARM_START_MIN_N
    rows = [warm_start_row(N, steps) for N in horizons]
    tick('warm start')
    return {'rows': rows, 'steps': steps, 'min_n': WARM_START_MIN_N}
