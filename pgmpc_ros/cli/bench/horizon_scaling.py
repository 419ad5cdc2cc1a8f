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
Per-step cost of the production solver against the horizon ``N``, and its fitted exponent.

For each ``N`` a short PG-MPC closed loop runs on the default profile (tiled), and the
row gives the solve call's p50 and p95 (wall time) and p50 of thread CPU time, the
median number of Clarabel iterations and the median time per iteration. The exponent
``k`` of ``p50 ~ N^k`` is fitted to the wall times, to the CPU times and to the times
per iteration: the production program keeps the states as sparse variables with the
dynamics as equality rows, so its KKT system is banded and one interior-point iteration
costs O(N); a fit above 1 is then either more iterations or dearer ones, and the
iteration column tells which.

The horizons run in interleaved rounds (every ``N`` once, then again): the speed of a
shared machine drifts over seconds, and one sweep in order would give a slow patch to a
few horizons only and tilt the fit. Each timing of a row is its best round's;
``rounds_p50_ms`` keeps every round's p50, and the report's ``max/min`` column is the
slowest over the fastest of them.
"""

from typing import Callable, Dict, List, Sequence

import numpy as np

from pgmpc_ros.cli.bench.instruments import IterationCounter
from pgmpc_ros.cli.bench.problems import pgmpc_loop, tiled_scenario
from pgmpc_ros.cli.bench.stats import fit_exponent, p50_ms, percentiles
from pgmpc_ros.solvers.factory import make_solver


def scaling_run(N: int, steps: int) -> dict:
    """Return one PG-MPC loop's row of :func:`horizon_scaling` at horizon ``N``."""
    scenario = tiled_scenario(steps, N)
    solver = make_solver(scenario.ocp, scenario.terminal, 'production')
    counter = IterationCounter.attach(solver)
    loop, recorder = pgmpc_loop(scenario, solver)
    row = {'N': int(N), **percentiles(loop.solve_s),
           'cpu_p50_ms': p50_ms(recorder.cpu_s), 'iters_p50': None, 'iter_us_p50': None}
    # a warm simplex start can end with no iteration at all: time per iteration over the
    # solves that iterated
    iters = np.asarray(counter.iterations if counter is not None else [], dtype=float)
    if np.any(iters > 0):
        per_iter = np.asarray(counter.solve_s)[iters > 0] / iters[iters > 0]
        row.update(iters_p50=float(np.median(iters)),
                   iter_us_p50=float(np.median(per_iter) * 1e6))
    return row


def _best_round(done: List[dict]) -> dict:
    """Return the row of the fastest round, each timing the best over the rounds."""
    row = dict(min(done, key=lambda run: run['p50_ms']))
    row['cpu_p50_ms'] = min(run['cpu_p50_ms'] for run in done)
    per_iter = [run['iter_us_p50'] for run in done]
    if None not in per_iter:
        row['iter_us_p50'] = min(per_iter)
    row['rounds_p50_ms'] = [run['p50_ms'] for run in done]
    return row


def horizon_scaling(horizons: Sequence[int], steps: int, rounds: int = 1,
                    tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Return the production p50 per N over a short PG-MPC loop, and the fitted exponents.

    Parameters
    ----------
    horizons : sequence of int
        The horizons ``N``.
    steps : int
        Closed-loop steps of each run.
    rounds : int
        Interleaved rounds over the horizons (at least one).
    tick : callable
        Called with a label after each round.

    Returns
    -------
    dict
        ``rows`` (one per ``N``: ``N``, ``p50_ms``, ``p95_ms``, ``max_ms``, ``n``,
        ``cpu_p50_ms``, ``iters_p50``, ``iter_us_p50``, ``rounds_p50_ms``), ``rounds``,
        ``exponent`` (wall), ``cpu_exponent`` and ``iteration_exponent`` (None when the
        solver's iterations cannot be counted).

    """
    runs: Dict[int, List[dict]] = {int(N): [] for N in horizons}
    for r in range(max(1, int(rounds))):
        for N in runs:
            runs[N].append(scaling_run(N, steps))
        tick(f'horizons, round {r + 1}')
    rows = [_best_round(done) for done in runs.values()]
    Ns = [r['N'] for r in rows]
    per_iter = [r['iter_us_p50'] for r in rows]
    return {'rows': rows, 'rounds': max(1, int(rounds)),
            'exponent': fit_exponent(Ns, [r['p50_ms'] for r in rows]),
            'cpu_exponent': fit_exponent(Ns, [r['cpu_p50_ms'] for r in rows]),
            'iteration_exponent': (None if None in per_iter
                                   else fit_exponent(Ns, per_iter))}
