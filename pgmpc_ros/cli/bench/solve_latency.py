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
Per-step solve latency of seven solver paths on the problems of one PG-MPC closed loop.

The rows, each on the closed-loop problems of the default scenario at N = 48:

(a) production: the ``production`` backend of :mod:`pgmpc_ros.solvers.factory` (HiGHS on
    the horizon LP built once, warm-started, Clarabel behind it when a solve fails); each
    step changes only costs and bounds. Timed as ``pgmpc_compare`` times ``solve_ms_p50``: the
    wall time of the solver's update and solve call (``Plan.solve_s``).
(b) cvxpy rebuilt every step (:func:`~pgmpc_ros.cli.bench.peers.solve_rebuilt`): build,
    canonicalisation and solve, on a sample of the problems.
(c) cvxpy DPP + Clarabel (:class:`~pgmpc_ros.solvers.cvxpy_solver.CvxpySolver`): the
    same problem with parameters and a cached canonicalisation.
(d) CasADi + IPOPT, warm-started from the candidate ``zeta`` as in the closed loop, on
    the sample.
(e) do-mpc (:class:`~pgmpc_ros.cli.bench.peers.DoMpcPeer`), warm-started from its own
    last solution, on the sample; skipped when do-mpc is not installed.
(f) the solve time Clarabel itself reports inside (c): ``(c) - (f)`` is cvxpy's
    overhead per step.
(g) C code that CVXPYgen generates for (c)'s problem
    (:mod:`~pgmpc_ros.cli.bench.codegen`), on every problem, timed by turns with its own
    replay of (a): its ``x (a)`` is over that replay's p50. Skipped in the quick
    configuration and where CVXPYgen or a C compiler is missing.

Timing by turns: the speed of a shared machine drifts within seconds, so (a) and (c)
are timed problem by problem, one right after the other, and the drift hits both alike.
(a) replays the loop's solve calls in order on a fresh production solver: the same
calls give the same plans (``a_replay_equal``), and (a)'s p50 in the loop itself is
reported beside it (``a_loop_p50_ms``). (a) is per solve call, the loop's figure per
step: the two are the same when every step is solved first time (``fallback_steps`` 0).
Every path's objective is compared with (a)'s (``objective_rel_diff_vs_a``): all of them
solve the same problems.
"""

import time
from typing import Callable, Dict, List

import numpy as np

from pgmpc_ros.cli.bench.codegen import codegen_row, CODEGEN_SOLVER
from pgmpc_ros.cli.bench.peers import DoMpcPeer, solve_rebuilt
from pgmpc_ros.cli.bench.problems import pgmpc_loop, sample_calls, tiled_scenario
from pgmpc_ros.cli.bench.stats import p50_ms, percentiles, rel_diff
from pgmpc_ros.solvers.factory import make_solver

#: Paths of the latency table, in order, with their labels.
PATHS = {
    'a': 'production (HiGHS warm, Clarabel fallback)',
    'b': 'cvxpy rebuilt every step',
    'c': 'cvxpy DPP + Clarabel (CvxpySolver)',
    'd': 'CasADi + IPOPT',
    'e': 'do-mpc',
    'f': 'Clarabel solve time reported for (c)',
    'g': f'CVXPYgen C code ({CODEGEN_SOLVER}) for (c)',
}
#: The horizon of the latency table.
LATENCY_N = 48


def _by_turns(scenario, calls: list, scale: float):
    """
    Time (a) and (c) by turns on ``calls``; return ``(rows, (c)'s diff, replay equal)``.

    (a) replays every call, failed ones too, so that the production solver's state
    follows the loop's; (c) solves the problems the loop solved.
    """
    production = make_solver(scenario.ocp, scenario.terminal, 'production')
    ref = make_solver(scenario.ocp, scenario.terminal, 'cvxpy')
    a_s, a_cpu, c_s, c_cpu, f_s, diffs = [], [], [], [], [], []
    replay_equal = True
    for x, w, x_f, warm_u, plan in calls:
        start = time.thread_time()
        again = production.solve(x, w, x_f, warm_u)
        a_cpu.append(time.thread_time() - start)
        a_s.append(again.solve_s)
        replay_equal &= again.ok == plan.ok and (not plan.ok or np.array_equal(again.u, plan.u))
        if not plan.ok:
            continue
        start = time.thread_time()
        ref_plan = ref.solve(x, w, x_f)
        c_cpu.append(time.thread_time() - start)
        c_s.append(ref_plan.solve_s)
        f_s.append(ref._problem.solver_stats.solve_time)
        diffs.append(rel_diff(plan.objective, ref_plan.objective, scale))
    rows = {'a': dict(percentiles(a_s), cpu_p50_ms=p50_ms(a_cpu)),
            'c': dict(percentiles(c_s), cpu_p50_ms=p50_ms(c_cpu)),
            'f': percentiles(f_s)}
    return rows, max(diffs), bool(replay_equal)


def _sampled(calls: list, scale: float, solve: Callable):
    """
    Time ``solve(x, w, x_f, warm_u) -> (ok, objective, seconds)`` on ``calls``.

    Returns the row of percentiles and the largest relative objective difference from the
    recorded plans over the solves that succeeded (NaN when none did).
    """
    seconds, diffs = [], []
    for x, w, x_f, warm_u, plan in calls:
        ok, objective, elapsed = solve(x, w, x_f, warm_u)
        seconds.append(elapsed)
        if ok:
            diffs.append(rel_diff(plan.objective, objective, scale))
    return percentiles(seconds), (max(diffs) if diffs else float('nan'))


def _rebuilt_path(ocp, terminal) -> Callable:
    """Return path (b) as ``solve(x, w, x_f, warm_u) -> (ok, objective, seconds)``."""
    def solve(x, w, x_f, warm_u):
        return (True,) + solve_rebuilt(ocp, terminal, x, w, x_f)
    return solve


def _casadi_path(ocp, terminal) -> Callable:
    """Return path (d), the CasADi backend warm-started from ``warm_u``."""
    casadi_solver = make_solver(ocp, terminal, 'casadi')

    def solve(x, w, x_f, warm_u):
        plan = casadi_solver.solve(x, w, x_f, warm_u=warm_u)
        return plan.ok, plan.objective, plan.solve_s
    return solve


def _do_mpc_path(ocp, terminal) -> Callable:
    """Return path (e), do-mpc warm-started from its own last solution."""
    peer = DoMpcPeer(ocp, terminal)

    def solve(x, w, x_f, warm_u):
        return peer.solve(x, w, x_f)
    return solve


#: The sampled paths: key, builder, errors that mean "not available", the skip note, label.
SAMPLED_PATHS = (
    ('b', _rebuilt_path, (), None, '(b) cvxpy rebuilt'),
    ('d', _casadi_path, (ImportError, ValueError),
     lambda exc: f'casadi backend unavailable: {exc}'.splitlines()[0], '(d) CasADi + IPOPT'),
    ('e', _do_mpc_path, (ImportError,),
     lambda exc: 'do-mpc not installed (optional extra: pgmpc_ros[bench])', '(e) do-mpc'),
)


def _sampled_paths(ocp, terminal, calls: list, scale: float,
                   tick: Callable[[str], None]):
    """Return the rows and objective differences of (b), (d) and (e) on ``calls``."""
    rows, agree = {}, {}
    for key, build, unavailable, skip_note, label in SAMPLED_PATHS:
        try:
            solve = build(ocp, terminal)
        except unavailable as exc:
            rows[key] = {'skipped': skip_note(exc)}
        else:
            rows[key], agree[key] = _sampled(calls, scale, solve)
        tick(label)
    return rows, agree


def latency(steps: int, sample: int, notes: List[str], quick: bool = False,
            tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Time paths (a) to (g) on the problems of one PG-MPC closed loop, N = 48.

    Parameters
    ----------
    steps : int
        Closed-loop steps; (a), (c) and (f) are timed on every problem of the loop.
    sample : int
        Problems, spread over the loop, that (b), (d) and (e) solve.
    notes : list of str
        Gets a line for each path skipped.
    quick : bool
        The quick configuration (no CVXPYgen row).
    tick : callable
        Called with a label after each part.

    Returns
    -------
    dict
        ``paths`` (key of :data:`PATHS` -> percentiles, or ``skipped``),
        ``objective_rel_diff_vs_a``, ``core_loop_wall_s``, ``core_loop_cost``,
        ``a_replay_equal``, ``a_loop_p50_ms``, ``fallback_steps``, ``steps``, ``N``,
        ``problems``.

    """
    scenario = tiled_scenario(steps, LATENCY_N)
    ocp, terminal = scenario.ocp, scenario.terminal
    loop, recorder = pgmpc_loop(scenario)
    calls = [c for c in recorder.calls if c[4].ok]
    scale = scenario.params.e_ref * float(np.mean(scenario.prices)) * ocp.N
    tick('(a) production closed loop')
    paths, c_diff, replay_equal = _by_turns(scenario, recorder.calls, scale)
    tick('(c), (f) cvxpy DPP')
    sampled, agree = _sampled_paths(ocp, terminal, sample_calls(calls, sample), scale, tick)
    paths.update(sampled)
    agree = {'c': c_diff, **agree}
    paths['g'] = codegen_row(scenario, calls, scale, quick, tick)
    if 'skipped' not in paths['g']:
        agree['g'] = paths['g']['objective_rel_diff']
    for key in ('d', 'e', 'g'):
        if 'skipped' in paths[key]:
            notes.append(f'({key}) skipped: {paths[key]["skipped"]}')
    return {'paths': paths, 'objective_rel_diff_vs_a': agree, 'core_loop_wall_s': loop.wall_s,
            'core_loop_cost': loop.total_cost, 'a_replay_equal': replay_equal,
            'a_loop_p50_ms': p50_ms(loop.solve_s),
            'fallback_steps': int(np.count_nonzero(loop.levels != 0)),
            'steps': steps, 'N': ocp.N, 'problems': len(calls)}


def ratios(paths: dict) -> Dict[str, float]:
    """Return each path's p50 over the production p50 (its own replay's, if it has one)."""
    base = paths['a']['p50_ms']
    return {key: row['p50_ms'] / row.get('a_p50_ms', base) for key, row in paths.items()
            if key != 'a' and 'p50_ms' in row}
