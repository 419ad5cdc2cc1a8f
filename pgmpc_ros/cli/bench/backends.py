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
The HiGHS and Clarabel backends side by side: the same PG-MPC closed loop with each.

Each backend runs the closed loop of the latency table (the default scenario, N = 48) with
its own solver, one loop right after the other: the row gives the per-step p50 and p95 of
the solve call (``Plan.solve_s``, wall) and the thread CPU p50, the loop's wall time and
its closed-loop total. The backends solve the same problems to their tolerances, so the
totals agree closely but need not be equal (the LP has ties: equal prices on different
days leave optimal plans of the same cost, and the loop follows the plan it got).
``highs`` is skipped when ``highspy`` is not installed (extra ``highs``).
"""

from typing import Callable

import numpy as np

from pgmpc_ros.cli.bench.problems import pgmpc_loop, tiled_scenario
from pgmpc_ros.cli.bench.stats import p50_ms, percentiles
from pgmpc_ros.solvers.factory import make_solver

#: The backends compared, in the order of the table, with their labels.
BACKEND_ROWS = {
    'clarabel': 'Clarabel (ClarabelSolver, the fallback and the optimum)',
    'highs': 'HiGHS dual simplex, warm basis, lazy cuts (HighsSolver)',
}


def backend_row(scenario, backend: str) -> dict:
    """Return one backend's row: its PG-MPC loop's per-step figures and total."""
    try:
        solver = make_solver(scenario.ocp, scenario.terminal, backend)
    except ImportError as exc:
        return {'skipped': str(exc).splitlines()[0]}
    loop, recorder = pgmpc_loop(scenario, solver)
    return {**percentiles(loop.solve_s), 'cpu_p50_ms': p50_ms(recorder.cpu_s),
            'loop_wall_s': loop.wall_s, 'total_cost': loop.total_cost,
            'max_violation': loop.max_violation,
            'fallback_steps': int(np.count_nonzero(loop.levels != 0))}


def backends(steps: int, N: int, tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Run the PG-MPC closed loop with each backend of :data:`BACKEND_ROWS`.

    Parameters
    ----------
    steps : int
        Closed-loop steps.
    N : int
        Horizon.
    tick : callable
        Called once at the end.

    Returns
    -------
    dict
        ``rows`` (backend -> row or ``skipped``), ``steps``, ``N``,
        ``highs_over_clarabel_p50`` and ``total_rel_diff`` (HiGHS's total against
        Clarabel's, relative; None when HiGHS was skipped).

    """
    scenario = tiled_scenario(steps, N)
    rows = {name: backend_row(scenario, name) for name in BACKEND_ROWS}
    out = {'rows': rows, 'steps': steps, 'N': N, 'highs_over_clarabel_p50': None,
           'total_rel_diff': None}
    highs, clarabel = rows['highs'], rows['clarabel']
    if 'skipped' not in highs:
        out['highs_over_clarabel_p50'] = highs['p50_ms'] / clarabel['p50_ms']
        out['total_rel_diff'] = (abs(highs['total_cost'] - clarabel['total_cost'])
                                 / max(abs(clarabel['total_cost']), 1.0))
    tick('backends side by side')
    return out
