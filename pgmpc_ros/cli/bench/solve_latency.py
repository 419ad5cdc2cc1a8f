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
    step changes only costs and bounds.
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
    (:mod:`~pgmpc_ros.cli.bench.codegen`), on every problem, in passes by turns with
    passes of (a) of its own: its ``x (a)`` is over those passes' p50. Skipped in the quick
    configuration and where CVXPYgen or a C compiler is missing.

(a) and (c) are timed in passes (:mod:`~pgmpc_ros.cli.bench.passes`): each solves all the
loop's problems in order in one uninterrupted run, so that the warm-started production
solver is timed as it runs in the loop, and the cvxpy reference as it would run in a loop
of its own; a pass of (a), then one of (c), :data:`~pgmpc_ros.cli.bench.passes.PASSES`
times (once in the quick configuration), and each figure is the median over the passes.
Both are timed by the same clocks around the whole ``solve`` call. (a) replays the loop's
solve calls, failed ones too, on a fresh production solver each pass: the same calls give
the same plans (``a_replay_equal``), and (a)'s p50 in the loop itself, the solver's own
``Plan.solve_s`` as ``pgmpc_compare`` reports it, is beside it (``a_loop_p50_ms``). (a) is
per solve call, the loop's figure per step: the two are the same when every step is solved
first time (``fallback_steps`` 0). Every path's objective is compared with (a)'s
(``objective_rel_diff_vs_a``): all of them solve the same problems.
"""

from typing import Callable, Dict, List

import numpy as np

from pgmpc_ros.cli.bench.codegen import codegen_row, CODEGEN_SOLVER
from pgmpc_ros.cli.bench.passes import pass_row, PASSES, production_pass, timed_pass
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


def _reference_pass(ref, calls: list) -> dict:
    """Return a timed pass of the cvxpy reference ``ref`` over ``calls`` (with (f) in it)."""
    f_s = []

    def solve(x, w, x_f, warm_u):
        plan = ref.solve(x, w, x_f)
        f_s.append(ref._problem.solver_stats.solve_time)
        return plan
    done = timed_pass(solve, calls)
    done['f'] = f_s
    return done


def _in_passes(scenario, calls: list, scale: float, passes: int):
    """
    Time (a) and (c) in ``passes`` passes each, by turns; return ``(rows, diff, equal)``.

    (a) replays every call, failed ones too, so that the production solver's state
    follows the loop's; (c) solves the problems the loop solved, with one reference
    solver for all its passes, as one loop would. ``diff`` is (c)'s largest relative
    objective difference from the loop's plans, ``equal`` whether every pass of (a)
    gave the loop's plans.
    """
    ref = make_solver(scenario.ocp, scenario.terminal, 'cvxpy')
    solved = [call for call in calls if call[4].ok]
    a_passes, c_passes = [], []
    for _ in range(passes):
        a_passes.append(production_pass(scenario, calls))
        c_passes.append(_reference_pass(ref, solved))
    diffs = [rel_diff(call[4].objective, plan.objective, scale)
             for done in c_passes for call, plan in zip(solved, done['results'])]
    rows = {'a': pass_row(a_passes), 'c': pass_row(c_passes), 'f': pass_row(c_passes, 'f')}
    return rows, max(diffs), all(done['equal'] for done in a_passes)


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
        The quick configuration (no CVXPYgen row, one pass of (a) and (c)).
    tick : callable
        Called with a label after each part.

    Returns
    -------
    dict
        ``paths`` (key of :data:`PATHS` -> percentiles, or ``skipped``),
        ``objective_rel_diff_vs_a``, ``core_loop_wall_s``, ``core_loop_cost``,
        ``a_replay_equal``, ``a_loop_p50_ms``, ``fallback_steps``, ``steps``, ``N``,
        ``problems``, ``passes`` (of (a) and of (c) each).

    """
    scenario = tiled_scenario(steps, LATENCY_N)
    ocp, terminal = scenario.ocp, scenario.terminal
    loop, recorder = pgmpc_loop(scenario)
    calls = [c for c in recorder.calls if c[4].ok]
    scale = scenario.params.e_ref * float(np.mean(scenario.prices)) * ocp.N
    tick('(a) production closed loop')
    passes = 1 if quick else PASSES
    paths, c_diff, replay_equal = _in_passes(scenario, recorder.calls, scale, passes)
    tick('(c), (f) cvxpy DPP')
    sampled, agree = _sampled_paths(ocp, terminal, sample_calls(calls, sample), scale, tick)
    paths.update(sampled)
    agree = {'c': c_diff, **agree}
    paths['g'] = codegen_row(scenario, recorder.calls, scale, quick, tick)
    if 'skipped' not in paths['g']:
        agree['g'] = paths['g']['objective_rel_diff']
    for key in ('d', 'e', 'g'):
        if 'skipped' in paths[key]:
            notes.append(f'({key}) skipped: {paths[key]["skipped"]}')
    return {'paths': paths, 'objective_rel_diff_vs_a': agree, 'core_loop_wall_s': loop.wall_s,
            'core_loop_cost': loop.total_cost, 'a_replay_equal': replay_equal,
            'a_loop_p50_ms': p50_ms(loop.solve_s),
            'fallback_steps': int(np.count_nonzero(loop.levels != 0)),
            'steps': steps, 'N': ocp.N, 'problems': len(calls), 'passes': passes}


def ratios(paths: dict) -> Dict[str, float]:
    """Return each path's p50 over the production p50 (its own replay's, if it has one)."""
    base = paths['a']['p50_ms']
    return {key: row['p50_ms'] / row.get('a_p50_ms', base) for key, row in paths.items()
            if key != 'a' and 'p50_ms' in row}
