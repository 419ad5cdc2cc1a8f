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
Timed passes over the solve calls of a recorded closed loop.

A pass solves the loop's problems in their order with one solver and nothing else between
two solves: a warm-started solver (the production HiGHS basis) is timed as it runs in the
loop, and a solver with a cached canonicalisation (cvxpy DPP) as it would run in a loop of
its own. Two paths are compared over passes taken in turns, one of each and again, and
each figure is the median over its passes: a shared machine's speed drifts from one
second to the next, and the turns spread the drift over both paths.

Every call is timed by the same two clocks around the whole ``solve`` call, whatever
the solver: the wall clock and the thread's CPU time.
"""

import time
from typing import Callable, Dict, List, Sequence

import numpy as np

from pgmpc_ros.cli.bench.stats import p50_ms, percentiles
from pgmpc_ros.solvers.factory import make_solver

#: Passes of each path in the full configuration (the quick one takes one).
PASSES = 3


def timed_pass(solve: Callable, calls: Sequence) -> dict:
    """
    Call ``solve(x, w, x_f, warm_u)`` on each of ``calls`` in order, timing each call.

    Parameters
    ----------
    solve : callable
        The solver's call; its result is kept.
    calls : sequence of tuple
        ``(x, w, x_f, warm_u, plan)`` as a :class:`~pgmpc_ros.core.solver.RecordingSolver`
        holds them.

    Returns
    -------
    dict
        ``wall`` and ``cpu`` (seconds, per call) and ``results``.

    """
    wall, cpu, results = [], [], []
    clock, thread = time.perf_counter, time.thread_time
    for x, w, x_f, warm_u, _ in calls:
        start, cpu_start = clock(), thread()
        result = solve(x, w, x_f, warm_u)
        cpu.append(thread() - cpu_start)
        wall.append(clock() - start)
        results.append(result)
    return {'wall': wall, 'cpu': cpu, 'results': results}


def production_pass(scenario, calls: Sequence) -> dict:
    """
    Replay every recorded call, failed ones too, on a fresh production solver.

    The production solver's state (the HiGHS basis and its cuts) then follows the
    loop's, so the same calls give the same plans: ``equal`` says whether they did.
    """
    solver = make_solver(scenario.ocp, scenario.terminal, 'production')
    done = timed_pass(solver.solve, calls)
    done['equal'] = all(
        again.ok == plan.ok and (not plan.ok or np.array_equal(again.u, plan.u))
        for again, (*_, plan) in zip(done['results'], calls))
    return done


def pass_row(passes: List[dict], key: str = 'wall') -> Dict[str, float]:
    """
    Return the row of a path timed in ``passes``: medians over the passes.

    ``p50_ms`` and ``p95_ms`` are the medians of the passes' own percentiles of ``key``
    (seconds per call), ``max_ms`` the slowest call of all, ``n`` the calls of one pass,
    ``passes_p50_ms`` each pass's p50 and, for the wall clock, ``cpu_p50_ms`` the median
    of the passes' thread CPU p50.
    """
    rows = [percentiles(done[key]) for done in passes]
    row = {'p50_ms': float(np.median([r['p50_ms'] for r in rows])),
           'p95_ms': float(np.median([r['p95_ms'] for r in rows])),
           'max_ms': max(r['max_ms'] for r in rows), 'n': rows[0]['n'],
           'passes_p50_ms': [r['p50_ms'] for r in rows]}
    if key == 'wall':
        row['cpu_p50_ms'] = float(np.median([p50_ms(done['cpu']) for done in passes]))
    return row
