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
``pgmpc_bench``: solve latency of the solver paths, scaling, warm start, fleet, ROS loop.

Example::

    pgmpc_bench                  # the full benchmark on the default scenario (a few minutes)
    pgmpc_bench --quick --json   # a smoke run (< 30 s); the last line is one JSON object

All paths solve the same problems: the ones PG-MPC meets in closed loop on the default
scenario with the production solver. (a) is timed as ``pgmpc_compare`` times
``solve_ms_p50``: the wall time of the production solver's update and solve call.

The ROS lockstep loop is ``pgmpc_demo``'s (plant, policy and pgmpc nodes in one process,
EventsExecutor, discovery OFF), timed against the core loop repetition by repetition, also
with the bag recorder (``pgmpc_demo --bag``) and on SingleThreadedExecutor for reference
(:func:`ros_lockstep`). A progress bar over the parts goes to stderr when it is a terminal
(``--quiet``: none). Bad input gives a one-line error on stderr and exit status 2.
"""

import argparse
import os
import sys
import time
import tracemalloc
from typing import Callable, Dict, List, Optional, Sequence
import warnings

import numpy as np

from pgmpc_ros.cli.args import json_line
from pgmpc_ros.cli.fleet import rss_bytes, run_fleet
from pgmpc_ros.cli.progress import add_quiet_argument, progress_bar
from pgmpc_ros.core.closed_loop import full_horizon_optimum, simulate
from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients
from pgmpc_ros.core.solver import Plan
from pgmpc_ros.energy.runs import scenario_controller
from pgmpc_ros.energy.scenario import default_scenario, Scenario
from pgmpc_ros.solvers.factory import make_solver

#: Paths of the latency table, in order, with their labels.
PATHS = {
    'a': 'production (Clarabel direct, fixed pattern)',
    'b': 'cvxpy rebuilt every step',
    'c': 'cvxpy DPP + Clarabel (CvxpySolver)',
    'd': 'CasADi + IPOPT',
    'e': 'do-mpc',
    'f': 'Clarabel solve time reported for (c)',
}
DEFAULT_HORIZONS = (24, 48, 96, 192, 384)
DEFAULT_SITES = (10, 100)
FULL_STEPS = 11520
QUICK = {'steps': 48, 'horizons': (24, 48, 96), 'sites': (2, 4), 'sample': 4,
         'scale_steps': 6, 'scale_rounds': 2, 'full_steps': 480, 'ref_steps': 240,
         'periods': 2, 'ros_steps': 24, 'reps': 1}
FULL = {'sample': 60, 'scale_steps': 48, 'scale_rounds': 5, 'full_steps': FULL_STEPS,
        'ref_steps': 1152, 'periods': 24, 'ros_steps': None, 'reps': 5}


class BenchError(ValueError):
    """Bad benchmark input; the message is one line meant for the user."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2."""

    def error(self, message):
        raise BenchError(message)


def _int_list(text: str, name: str) -> List[int]:
    try:
        values = [int(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise BenchError(f'{name} must be a comma list of integers, got {text!r}') from None
    if not values or min(values) < 1:
        raise BenchError(f'{name} must be a comma list of integers >= 1, got {text!r}')
    return values


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_bench``."""
    parser = _Parser(prog='pgmpc_bench', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--steps', type=int, default=None,
                        help='closed-loop steps timed for (a), (c), (f) and the loops '
                             '(default 1152; --quick 48)')
    parser.add_argument('--horizons', default=None,
                        help='horizons of the scaling fit (default 24,48,96,192,384)')
    parser.add_argument('--sites', default=None, help='fleet sizes (default 10,100)')
    parser.add_argument('--sample', type=int, default=None,
                        help='problems sampled for the slow paths (b), (d), (e) (default 60)')
    parser.add_argument('--quick', action='store_true', help='a smoke run in under 30 s')
    parser.add_argument('--no-ros', action='store_true', help='skip the ROS lockstep loop')
    parser.add_argument('--reps', type=int, default=None,
                        help='repetitions of the ROS and core loops (default 5; --quick 1)')
    parser.add_argument('--json', action='store_true',
                        help='print the results as one JSON object on the last line')
    add_quiet_argument(parser)
    return parser


def tiled_scenario(steps: int, N: int, x0: Optional[np.ndarray] = None,
                   shift: int = 0) -> Scenario:
    """Return the default scenario with ``N`` and the default profile tiled to ``steps + N``."""
    base = default_scenario()
    episode = base.prices[:base.steps]
    rows = steps + N + 1
    if shift == 0 and rows <= base.prices.size:
        prices = base.prices[:rows]            # the default scenario itself
    else:
        prices = np.roll(np.tile(episode, rows // episode.size + 2), -shift)[:rows]
    return base.replace(prices=prices, steps=steps, N=N,
                        x0=base.x0 if x0 is None else x0)


def percentiles(seconds: Sequence[float]) -> Dict[str, float]:
    """Return ``p50``, ``p95`` and ``max`` in ms and the sample size."""
    ms = np.asarray(seconds, dtype=float) * 1e3
    return {'p50_ms': float(np.percentile(ms, 50)), 'p95_ms': float(np.percentile(ms, 95)),
            'max_ms': float(ms.max()), 'n': int(ms.size)}


class RecordingSolver:
    """A :class:`HorizonSolver` that passes calls on and keeps each problem it was given."""

    def __init__(self, inner):
        self.inner = inner
        self.calls = []
        self.cpu_s = []

    def solve(self, x, w, x_f=None, warm_u=None) -> Plan:
        """Solve with the inner solver and record ``(x, w, x_f, warm_u, plan)``."""
        start = time.thread_time()
        plan = self.inner.solve(x, w, x_f, warm_u)
        self.cpu_s.append(time.thread_time() - start)
        self.calls.append((np.array(x), np.array(w), None if x_f is None else np.array(x_f),
                           None if warm_u is None else np.array(warm_u), plan))
        return plan

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """Pass on."""
        self.inner.set_terminal(terminal)


def pgmpc_loop(scenario: Scenario, solver=None):
    """
    Run a PG-MPC closed loop on ``scenario`` through a :class:`RecordingSolver`.

    The recorder wraps ``solver`` (default: the one ``scenario_controller`` gives, the
    production solver). Returns ``(loop, recorder)``: the closed-loop result and the
    recorder with every solve call of the loop.
    """
    controller = scenario_controller('pgmpc', scenario)
    recorder = RecordingSolver(controller.solver if solver is None else solver)
    controller.solver = recorder
    loop = simulate(scenario.ocp, controller, scenario.x0, scenario.w, scenario.steps)
    return loop, recorder


def solve_rebuilt(ocp: EconomicOCP, terminal: TerminalIngredients, x: np.ndarray,
                  w: np.ndarray, x_f: np.ndarray):
    """
    Build the horizon problem in cvxpy with the step's numbers as constants, and solve it.

    Path (b): the straightforward way, rebuilt and canonicalised at every step. Returns
    the objective and the wall time of build plus solve.
    """
    import cvxpy as cp
    start = time.perf_counter()
    N, lin = ocp.N, ocp.linear
    discount = ocp.gamma ** np.arange(N)
    u = cp.Variable((N, ocp.n_u))
    xs = cp.Variable((N + 1, ocp.n_x))
    idx = list(ocp.terminal_idx)
    dist = cp.norm(xs[N, idx] - np.asarray(x_f)[idx], 2)
    cost = (cp.sum(cp.multiply(discount[:, None] * (w[:N] @ lin.G), u))
            + ocp.gamma ** N * terminal.rho * dist)
    cons = [xs[0] == x, xs[1:] == xs[:-1] @ lin.A.T + u @ lin.B.T,
            u >= ocp.u_lb, u <= ocp.u_ub, xs[1:] >= ocp.x_lb, xs[1:] <= ocp.x_ub,
            u @ ocp.E.T == np.tile(ocp.e, (N, 1)), dist <= terminal.tau]
    problem = cp.Problem(cp.Minimize(cost), cons)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')       # cvxpy's note on its canonicalisation backend
        problem.solve(solver=cp.CLARABEL)
    return float(problem.value), time.perf_counter() - start


class DoMpcPeer:
    """
    Path (e): the same horizon problem written for do-mpc (CasADi + IPOPT underneath).

    do-mpc has neither input equalities, discounting nor a terminal set of its own, so:
    ``E u = e`` is two non-linear inequalities; ``gamma^k`` enters the stage cost as a
    time-varying parameter; ``|x(N) - x_f| <= tau`` is imposed at the last stage on
    ``A x + B u`` (that is ``x(N)``), switched on by a time-varying flag; the state bounds of
    ``x(N)`` are do-mpc's terminal bounds. ``V_f`` is smoothed as in the CasADi backend
    (``rho (sqrt(|.|^2 + eps^2) - eps)``); the objective returned is the paper's ``V_N``.
    """

    def __init__(self, ocp: EconomicOCP, terminal: TerminalIngredients, eps: float = 1e-3):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')   # do-mpc's notes on its optional features
            import casadi
            import do_mpc
        lin, N, idx = ocp.linear, ocp.N, list(ocp.terminal_idx)
        model = do_mpc.model.Model('discrete', 'SX')
        x = model.set_variable('_x', 'x', shape=(ocp.n_x, 1))
        u = model.set_variable('_u', 'u', shape=(ocp.n_u, 1))
        model.set_variable('_tvp', 'w', shape=(ocp.n_w, 1))
        model.set_variable('_tvp', 'x_f', shape=(ocp.n_x, 1))
        model.set_variable('_tvp', 'discount')
        model.set_variable('_tvp', 'last')
        model.set_rhs('x', casadi.mtimes(lin.A, x) + casadi.mtimes(lin.B, u))
        model.setup()
        x, u, w = model.x['x'], model.u['u'], model.tvp['w']
        x_f, disc, last = model.tvp['x_f'], model.tvp['discount'], model.tvp['last']
        x_next = casadi.mtimes(lin.A, x) + casadi.mtimes(lin.B, u)
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = N
        mpc.settings.t_step = 1.0
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {'ipopt.print_level': 0, 'ipopt.sb': 'yes', 'print_time': 0}
        gap = (x - x_f)[idx]
        mterm = ocp.gamma ** N * terminal.rho * (casadi.sqrt(casadi.sumsqr(gap) + eps ** 2) - eps)
        mpc.set_objective(mterm=mterm, lterm=disc * casadi.mtimes(casadi.mtimes(w.T, lin.G), u))
        mpc.set_rterm(u=np.zeros(ocp.n_u))
        mpc.bounds['lower', '_u', 'u'] = ocp.u_lb
        mpc.bounds['upper', '_u', 'u'] = ocp.u_ub
        mpc.bounds['lower', '_x', 'x'] = ocp.x_lb
        mpc.bounds['upper', '_x', 'x'] = ocp.x_ub
        mpc.terminal_bounds['lower', 'x'] = ocp.x_lb
        mpc.terminal_bounds['upper', 'x'] = ocp.x_ub
        for r in range(ocp.E.shape[0]):
            row = casadi.mtimes(ocp.E[r:r + 1], u)
            mpc.set_nl_cons(f'balance{r}_hi', row, ub=float(ocp.e[r]))
            mpc.set_nl_cons(f'balance{r}_lo', -row, ub=-float(ocp.e[r]))
        mpc.set_nl_cons('terminal_region',
                        last * (casadi.sumsqr((x_next - x_f)[idx]) - terminal.tau ** 2), ub=0.0)
        template = mpc.get_tvp_template()
        self._w, self._x_f = np.zeros((N, ocp.n_w)), np.zeros(ocp.n_x)

        def tvp_fun(t_now):
            for k in range(N + 1):
                template['_tvp', k, 'w'] = self._w[min(k, N - 1)]
                template['_tvp', k, 'x_f'] = self._x_f
                template['_tvp', k, 'discount'] = ocp.gamma ** k
                template['_tvp', k, 'last'] = 1.0 if k == N - 1 else 0.0
            return template

        mpc.set_tvp_fun(tvp_fun)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            mpc.setup()
        self.mpc, self.ocp, self.terminal = mpc, ocp, terminal
        self._started = False

    def solve(self, x: np.ndarray, w: np.ndarray, x_f: np.ndarray):
        """Return ``(ok, V_N, wall seconds of make_step)`` for one horizon problem."""
        from pgmpc_ros.solvers.cvxpy_solver import discounted_weights
        ocp, mpc = self.ocp, self.mpc
        self._w = np.asarray(w, float)[:ocp.N]
        self._x_f = np.asarray(x_f, float)
        x0 = np.asarray(x, float).reshape(-1, 1)
        if not self._started:
            mpc.x0 = x0
            mpc.set_initial_guess()
            self._started = True
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            mpc.make_step(x0)
        elapsed = time.perf_counter() - start
        u = np.array([np.asarray(mpc.opt_x_num['_u', k, 0]).ravel() for k in range(ocp.N)])
        x_N = np.asarray(mpc.opt_x_num['_x', ocp.N, 0, -1]).ravel()
        idx = list(ocp.terminal_idx)
        value = (float(np.sum(discounted_weights(ocp, self._w) * u))
                 + ocp.gamma ** ocp.N * self.terminal.rho
                 * float(np.linalg.norm(x_N[idx] - self._x_f[idx])))
        return bool(mpc.solver_stats['success']), value, elapsed


def _p50_ms(seconds: Sequence[float]) -> float:
    return float(np.median(seconds) * 1e3)


def _fit_exponent(N: Sequence[int], values: Sequence[float]) -> float:
    if len(N) < 2:
        return float('nan')
    return float(np.polyfit(np.log(N), np.log(values), 1)[0])


def _sample(calls: list, count: int) -> list:
    if len(calls) <= count:
        return list(calls)
    picks = np.unique(np.linspace(0, len(calls) - 1, count).round().astype(int))
    return [calls[i] for i in picks]


def _rel(a: float, b: float, scale: float) -> float:
    return abs(a - b) / max(abs(b), scale)


def latency(steps: int, sample: int, notes: List[str],
            tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Time paths (a) to (f) on the problems of one PG-MPC closed loop, N = 48.

    The loop runs with the production solver and records its problems. (a) and (c) are
    then timed problem by problem, one right after the other, so that the machine's drift
    (up to +-30 % within a minute on a shared machine) hits both alike: (a) replays the
    loop's calls in order on a fresh production solver (the same calls, so the same plans:
    ``a_replay_equal``), (c) solves each with the DPP reference.
    """
    scenario = tiled_scenario(steps, 48)
    ocp, terminal = scenario.ocp, scenario.terminal
    loop, recorder = pgmpc_loop(scenario)
    calls = [c for c in recorder.calls if c[4].ok]
    scale = scenario.params.e_ref * float(np.mean(scenario.prices)) * ocp.N
    agree = {}
    tick('(a) production closed loop')
    # (a), (c) and (f): the production solver again and the DPP reference, by turns.
    production = make_solver(ocp, terminal, 'production')
    ref = make_solver(ocp, terminal, 'cvxpy')
    a_s, a_cpu, c_s, c_cpu, f_s, diffs = [], [], [], [], [], []
    replay_equal = True
    for x, w, x_f, warm_u, plan in recorder.calls:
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
        diffs.append(_rel(plan.objective, ref_plan.objective, scale))
    out = {'a': dict(percentiles(a_s), cpu_p50_ms=_p50_ms(a_cpu)),
           'c': dict(percentiles(c_s), cpu_p50_ms=_p50_ms(c_cpu))}
    out['f'] = percentiles(f_s)
    agree['c'] = max(diffs)
    tick('(c), (f) cvxpy DPP')
    # (b): rebuilt every step, on a sample.
    b_s, diffs = [], []
    for x, w, x_f, _, plan in _sample(calls, sample):
        value, elapsed = solve_rebuilt(ocp, terminal, x, w, x_f)
        b_s.append(elapsed)
        diffs.append(_rel(plan.objective, value, scale))
    out['b'] = percentiles(b_s)
    agree['b'] = max(diffs)
    tick('(b) cvxpy rebuilt')
    # (d): CasADi + IPOPT, warm-started from the candidate zeta as in the closed loop.
    try:
        casadi_solver = make_solver(ocp, terminal, 'casadi')
    except (ImportError, ValueError) as exc:
        casadi_solver = None
        out['d'] = {'skipped': f'casadi backend unavailable: {exc}'.splitlines()[0]}
    if casadi_solver is not None:
        d_s, diffs = [], []
        for x, w, x_f, warm_u, plan in _sample(calls, sample):
            other = casadi_solver.solve(x, w, x_f, warm_u=warm_u)
            d_s.append(other.solve_s)
            if other.ok:
                diffs.append(_rel(plan.objective, other.objective, scale))
        out['d'] = percentiles(d_s)
        agree['d'] = max(diffs) if diffs else float('nan')
    tick('(d) CasADi + IPOPT')
    # (e): do-mpc, an optional extra, warm-started from its own last solution.
    try:
        peer = DoMpcPeer(ocp, terminal)
    except ImportError:
        peer = None
        out['e'] = {'skipped': 'do-mpc not installed (optional extra: pgmpc_ros[bench])'}
    if peer is not None:
        e_s, diffs = [], []
        for x, w, x_f, _, plan in _sample(calls, sample):
            ok, objective, elapsed = peer.solve(x, w, x_f)
            e_s.append(elapsed)
            if ok:
                diffs.append(_rel(plan.objective, objective, scale))
        out['e'] = percentiles(e_s)
        agree['e'] = max(diffs) if diffs else float('nan')
    tick('(e) do-mpc')
    for key in ('d', 'e'):
        if 'skipped' in out[key]:
            notes.append(f'({key}) skipped: {out[key]["skipped"]}')
    return {'paths': out, 'objective_rel_diff_vs_a': agree, 'core_loop_wall_s': loop.wall_s,
            'core_loop_cost': loop.total_cost, 'a_replay_equal': bool(replay_equal),
            'a_loop_p50_ms': _p50_ms(loop.solve_s),
            'fallback_steps': int(np.count_nonzero(loop.levels != 0)),
            'steps': steps, 'N': ocp.N, 'problems': len(calls)}


def ratios(paths: dict) -> Dict[str, float]:
    """Return each path's p50 over the production p50."""
    base = paths['a']['p50_ms']
    return {key: row['p50_ms'] / base for key, row in paths.items()
            if key != 'a' and 'p50_ms' in row}


class IterationCounter:
    """
    Count the interior-point iterations of a production solver's Clarabel calls.

    It stands in for the ``clarabel.DefaultSolver`` a
    :class:`~pgmpc_ros.solvers.clarabel_solver.ClarabelSolver` keeps (``_solver``) and
    records each ``solve``'s iterations and wall time; :meth:`attach` returns None for any
    other solver.
    """

    def __init__(self, inner):
        self.inner = inner
        self.iterations: List[int] = []
        self.solve_s: List[float] = []

    @classmethod
    def attach(cls, solver) -> Optional['IterationCounter']:
        """Wrap ``solver._solver`` (a Clarabel solver) and return the counter, else None."""
        inner = getattr(solver, '_solver', None)
        if inner is None or not hasattr(inner, 'solve') or not hasattr(inner, 'update'):
            return None
        counter = cls(inner)
        solver._solver = counter
        return counter

    def solve(self):
        """Solve with the Clarabel solver and record its iterations and time."""
        start = time.perf_counter()
        solution = self.inner.solve()
        self.solve_s.append(time.perf_counter() - start)
        self.iterations.append(int(getattr(solution, 'iterations', 0)))
        return solution

    def __getattr__(self, name):
        """Return the Clarabel solver's attribute (``update``, ...)."""
        if name == 'inner':
            raise AttributeError(name)
        return getattr(self.inner, name)


def _scaling_run(N: int, steps: int) -> dict:
    """Return one PG-MPC loop's row of :func:`horizon_scaling` at horizon ``N``."""
    scenario = tiled_scenario(steps, N)
    solver = make_solver(scenario.ocp, scenario.terminal, 'production')
    counter = IterationCounter.attach(solver)
    loop, recorder = pgmpc_loop(scenario, solver)
    row = {'N': int(N), **percentiles(loop.solve_s),
           'cpu_p50_ms': _p50_ms(recorder.cpu_s), 'iters_p50': None, 'iter_us_p50': None}
    if counter is not None and counter.iterations and min(counter.iterations) > 0:
        per_iter = np.asarray(counter.solve_s) / np.asarray(counter.iterations)
        row.update(iters_p50=float(np.median(counter.iterations)),
                   iter_us_p50=float(np.median(per_iter) * 1e6))
    return row


def horizon_scaling(horizons: Sequence[int], steps: int, rounds: int = 1,
                    tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Return the production p50 per N over a short PG-MPC loop, and the fitted exponents.

    Besides the solve call (wall and thread CPU time) each row has the median number of
    Clarabel iterations and the median time per iteration, so that a growth faster than
    ``N`` can be told apart: more iterations, or dearer ones.

    The horizons run in ``rounds`` interleaved rounds (every ``N`` once, then again): the
    machine's speed drifts over seconds, and one sweep in order gives a slow patch to a
    few horizons only, which tilts the fit (one full run fitted 0.99 instead of 1.1 when
    ``N = 24`` and ``48`` happened to run 40 % slow). Each timing of a row is its best
    round (lowest); ``rounds_p50_ms`` keeps every round's p50.
    """
    runs: Dict[int, List[dict]] = {int(N): [] for N in horizons}
    for r in range(max(1, int(rounds))):
        for N in runs:
            runs[N].append(_scaling_run(N, steps))
        tick(f'horizons, round {r + 1}')
    rows = []
    for N, done in runs.items():
        row = dict(min(done, key=lambda run: run['p50_ms']))
        row['cpu_p50_ms'] = min(run['cpu_p50_ms'] for run in done)
        per_iter = [run['iter_us_p50'] for run in done]
        if None not in per_iter:
            row['iter_us_p50'] = min(per_iter)
        row['rounds_p50_ms'] = [run['p50_ms'] for run in done]
        rows.append(row)
    Ns = [r['N'] for r in rows]
    per_iter = [r['iter_us_p50'] for r in rows]
    return {'rows': rows, 'rounds': max(1, int(rounds)),
            'exponent': _fit_exponent(Ns, [r['p50_ms'] for r in rows]),
            'cpu_exponent': _fit_exponent(Ns, [r['cpu_p50_ms'] for r in rows]),
            'iteration_exponent': (None if None in per_iter
                                   else _fit_exponent(Ns, per_iter))}


def warm_start(horizons: Sequence[int], steps: int,
               tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Return the production solver's warm start against its cold solve, per horizon.

    A PG-MPC loop of ``steps`` steps runs with the cold solver and records its problems;
    they are then solved in order by a cold and by a warm-started solver (every solve that
    continues the run warm, whatever ``N``), one problem by both before the next, so that
    the machine's drift hits both alike. Each row has the median iterations and p50 of
    both, the warm solver's total time over the cold one's, its solves solved again cold
    and the largest relative difference of the optima (inf if either failed a problem).
    ``min_n`` is the horizon from which the production solver warm-starts
    (``WARM_START_MIN_N``).
    """
    from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver, WARM_START_MIN_N
    rows = []
    for N in horizons:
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
            diff = max(diff, _rel(plans[1].objective, plans[0].objective, 1.0)
                       if plans[0].ok and plans[1].ok else float('inf'))
        rows.append({'N': int(N), 'cold_iters_p50': float(np.median(counters[0].iterations)),
                     'warm_iters_p50': float(np.median(counters[1].iterations)),
                     'cold_p50_ms': _p50_ms(times[0]), 'warm_p50_ms': _p50_ms(times[1]),
                     'warm_over_cold': float(np.sum(times[1]) / np.sum(times[0])),
                     'warm_solves': warm.warm_solves, 'warm_fallbacks': warm.warm_fallbacks,
                     'objective_rel_diff': diff})
    tick('warm start')
    return {'rows': rows, 'steps': steps, 'min_n': WARM_START_MIN_N}


def full_horizon(steps: int, ref_steps: int,
                 tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Time the full-horizon optimum over ``steps`` steps (default profile tiled).

    The cvxpy reference is timed beside the production solver on ``ref_steps`` only: its
    DPP parameter tensor grows as ``steps^2`` (at 11520 steps numpy asks for ~25 GiB).
    """
    from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
    from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver
    out = {'steps': steps, 'ref_steps': ref_steps}
    for label, n, factory in (('production', steps, ClarabelSolver),
                              ('production_ref', ref_steps, ClarabelSolver),
                              ('cvxpy_ref', ref_steps, CvxpySolver)):
        scenario = tiled_scenario(n, 1)
        start = time.perf_counter()
        result = full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, n,
                                      solver_factory=factory)
        out[f'{label}_s'] = time.perf_counter() - start
        out[f'{label}_cost'] = result.total_cost
        if label == 'production':
            out['cost'], out['max_violation'] = result.total_cost, result.max_violation
        tick(f'full horizon {label}')
    return out


def site_scenarios(sites: int, periods: int) -> List[Scenario]:
    """Return the fleet's sites: the default scenario with ``x0`` and prices varied per site."""
    base = default_scenario()
    return [tiled_scenario(periods, base.N, x0=base.x0 * (0.5 + (i % 10) / 10.0),
                           shift=17 * i) for i in range(sites)]


def fleet(sites: int, periods: int, with_ros: bool = True,
          notes: Optional[List[str]] = None) -> dict:
    """
    Dispatch ``sites`` PG-MPC sites for ``periods`` periods: core objects, then ROS sites.

    The core fleet steps one controller per site in a Python loop; the ROS fleet is
    :func:`pgmpc_ros.cli.fleet.run_fleet`: a plant and a pgmpc node per site, each site in
    its own namespace, all in one process and one executor. Both run the same sites, and
    the ROS states are checked against the core's (``ros_bit_equal``).

    Returns
    -------
    dict
        ``sites``, ``periods``; the core's ``period_ms`` (mean wall time of one period of
        all sites), ``per_site_ms``, ``rss_mb_per_site``, ``python_kb_per_site``; and
        ``ros_period_ms``, ``ros_per_site_ms``, ``ros_rss_mb_per_site``, ``ros_setup_s``,
        ``ros_bit_equal``, ``ros_missed`` (or ``ros_skipped``).

    """
    scenarios = site_scenarios(sites, periods)
    rss0 = rss_bytes()
    tracemalloc.start()
    members = [[sc, scenario_controller('pgmpc', sc), [sc.x0.copy()]] for sc in scenarios]
    py_bytes = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    N = scenarios[0].N
    start = time.perf_counter()
    for k in range(periods):
        for scenario, controller, states in members:
            w, x = scenario.w, states[-1]
            decision = controller.step(x, w[k:k + N + 1])
            states.append(scenario.ocp.f(x, decision.u, w[k]))
    period_ms = (time.perf_counter() - start) / periods * 1e3
    rss1 = rss_bytes()
    out = {'sites': sites, 'periods': periods, 'period_ms': period_ms,
           'per_site_ms': period_ms / sites,
           'rss_mb_per_site': (None if rss0 is None or rss1 is None
                               else (rss1 - rss0) / sites / 2 ** 20),
           'python_kb_per_site': py_bytes / sites / 1024.0}
    if not with_ros:
        out['ros_skipped'] = '--no-ros'
        return out
    try:
        ros = run_fleet(scenarios)
    except ImportError as exc:
        out['ros_skipped'] = str(exc).splitlines()[0]
        if notes is not None:
            notes.append(f'ROS fleet skipped: {out["ros_skipped"]}')
        return out
    out.update(ros_period_ms=ros['period_ms'], ros_per_site_ms=ros['per_site_ms'],
               ros_rss_mb_per_site=ros['rss_mb_per_site'], ros_setup_s=ros['setup_s'],
               ros_missed=ros['missed'] + ros['rejected'] + (0 if ros['done'] else 1),
               ros_bit_equal=all(np.array_equal(np.array(member[2]), states)
                                 for member, states in zip(members, ros['states'])))
    if notes is not None and not ros['done']:
        notes.append(f'ROS fleet of {sites} sites did not finish')
    return out


#: The ROS runs timed against the core loop, each repetition (see :func:`ros_lockstep`).
ROS_VARIANTS = {
    'ros': 'plant + policy + pgmpc nodes (pgmpc_demo)',
    'recorder': 'the same + bag recorder (pgmpc_demo --bag)',
    'single': 'the same, no recorder, SingleThreadedExecutor',
    'topic': 'the same, policy_source: topic',
}


def _median_ratio(num: Sequence[float], den: Sequence[float]) -> float:
    return float(np.median(np.asarray(num, float) / np.asarray(den, float)))


def ros_lockstep(steps: int, reps: int, notes: List[str], recorder: bool = True,
                 single: bool = True, topic: bool = True,
                 tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Time the ROS lockstep loop of ``pgmpc_demo`` against the core loop, in one process.

    The ROS loop is :func:`pgmpc_ros.cli.demo.run_demo`'s: plant, policy (mode guide) and
    pgmpc nodes in one Context with DDS discovery OFF, spun by
    :func:`pgmpc_ros.nodes.spinning.make_executor` (the EventsExecutor), timed from the
    first to the last step (node set-up excluded). The core loop is
    ``closed_loop.simulate`` of the same PG-MPC controller. Each repetition runs the core
    loop, then the ROS loop, and also (``recorder``) the ROS loop with the bag recorder
    (which needs ``MessageInfo``, so SingleThreadedExecutor), (``single``) the ROS loop
    without recorder on SingleThreadedExecutor and (``topic``) the ROS loop with
    ``policy_source: topic``, pgmpc_node asking policy_node for every ``pi(x)`` (the
    policy node spun by a thread of its own); a short run of each comes first so that no
    loop pays first-call costs. The ratios are medians over the repetitions of
    ``ROS wall / core wall`` of the same repetition (timings drift on a shared machine).

    Parameters
    ----------
    steps : int
        Closed-loop steps (default scenario, N = 48).
    reps : int
        Repetitions.
    notes : list of str
        Gets a line for anything skipped or failed.
    recorder : bool
        Also time the loop with the bag recorder.
    single : bool
        Also time the loop on SingleThreadedExecutor.
    topic : bool
        Also time the loop with the policy asked over topics.
    tick : callable
        Called after each repetition.

    Returns
    -------
    dict
        ``core_wall_s``, ``core_cpu_s`` and, per variant of :data:`ROS_VARIANTS` timed,
        ``<v>_wall_s`` and ``<v>_cpu_s`` (lists over the repetitions; CPU: the process's,
        all threads), ``<v>_ratio`` and ``<v>_cpu_ratio`` (medians), ``<v>_min_ratio``
        (the fastest repetition over the fastest core loop) and ``<v>_executor``;
        ``core_solve_ms`` and ``<v>_solve_ms``: the p50 of the solve call inside the loop,
        per repetition (the same call as path (a));
        ``ratio``, ``cpu_ratio`` and ``min_ratio`` are the ``ros_`` ones; ``overhead_ms``
        and ``min_overhead_ms``: what the ROS loop adds per step, in ms of wall time (the
        median over the repetitions of ROS minus core, and the fastest ROS run minus the
        fastest core run); ``bit_equal`` (the ROS states and inputs equal the core's
        exactly), ``missed`` and ``rejected`` (summed over the ROS runs).

    """
    try:
        from pgmpc_ros.cli import demo
        from pgmpc_ros.nodes import spinning
        run_demo: Callable = demo.run_demo
    except (ImportError, AttributeError) as exc:
        notes.append(f'ROS lockstep skipped: {exc}'.splitlines()[0])
        return {'skipped': str(exc).splitlines()[0]}
    import tempfile
    scenario = tiled_scenario(steps, 48)
    variants = (['ros'] + (['recorder'] if recorder else []) + (['single'] if single else [])
                + (['topic'] if topic else []))
    events = 'events' if spinning.events_executor_available() else 'single'
    executors = {'ros': events, 'recorder': 'single', 'single': 'single', 'topic': events}

    def core_loop(sc):
        return simulate(sc.ocp, scenario_controller('pgmpc', sc), sc.x0, sc.w, sc.steps)

    def ros_loop(sc, variant, tmp, rep):
        kind = os.environ.get(spinning.EXECUTOR_ENV)
        os.environ[spinning.EXECUTOR_ENV] = 'single' if variant == 'single' else 'auto'
        try:
            bag = os.path.join(tmp, f'{variant}{rep}') if variant == 'recorder' else None
            return run_demo(sc, bag_dir=bag, controller='pgmpc', backend='production',
                            discovery='OFF',
                            policy_source='topic' if variant == 'topic' else 'inline')
        finally:
            if kind is None:
                os.environ.pop(spinning.EXECUTOR_ENV, None)
            else:
                os.environ[spinning.EXECUTOR_ENV] = kind

    out = {'steps': steps, 'reps': reps, 'core_wall_s': [], 'core_cpu_s': [],
           'core_solve_ms': [], 'missed': 0, 'rejected': 0, 'bit_equal': True}
    out.update({f'{v}_wall_s': [] for v in variants})
    out.update({f'{v}_cpu_s': [] for v in variants})
    out.update({f'{v}_solve_ms': [] for v in variants})
    try:
        with tempfile.TemporaryDirectory(prefix='pgmpc_bench_') as tmp:
            warm = tiled_scenario(min(steps, 24), 48)
            core_loop(warm)
            for variant in variants:
                ros_loop(warm, variant, tmp, 'warm')
            for rep in range(reps):
                core = core_loop(scenario)
                out['core_wall_s'].append(core.wall_s)
                out['core_cpu_s'].append(core.cpu_s)
                out['core_solve_ms'].append(_p50_ms(core.solve_s))
                for variant in variants:
                    ros = ros_loop(scenario, variant, tmp, rep)
                    out[f'{variant}_wall_s'].append(float(ros['wall_s']))
                    out[f'{variant}_cpu_s'].append(float(ros['cpu_s']))
                    out[f'{variant}_solve_ms'].append(float(ros['solve_ms_p50']))
                    out['missed'] += int(ros.get('missed') or 0)
                    out['rejected'] += int(ros.get('rejected') or 0)
                    out['bit_equal'] = bool(
                        out['bit_equal'] and np.array_equal(ros['states'], core.states)
                        and np.array_equal(ros['inputs'], core.inputs))
                tick(f'ROS rep {rep + 1}/{reps}')
    except Exception as exc:  # noqa: B902 - a failed ROS run is a note, not a crash
        notes.append(f'ROS lockstep failed: {exc}'.splitlines()[0])
        return {'skipped': f'failed: {exc}'.splitlines()[0]}
    for variant in variants:
        out[f'{variant}_ratio'] = _median_ratio(out[f'{variant}_wall_s'], out['core_wall_s'])
        out[f'{variant}_cpu_ratio'] = _median_ratio(out[f'{variant}_cpu_s'], out['core_cpu_s'])
        out[f'{variant}_min_ratio'] = min(out[f'{variant}_wall_s']) / min(out['core_wall_s'])
        out[f'{variant}_executor'] = executors[variant]
    ros_wall, core_wall = np.asarray(out['ros_wall_s']), np.asarray(out['core_wall_s'])
    out['overhead_ms'] = float(np.median(ros_wall - core_wall)) * 1e3 / steps
    out['min_overhead_ms'] = float(ros_wall.min() - core_wall.min()) * 1e3 / steps
    out['ratio'], out['cpu_ratio'] = out['ros_ratio'], out['ros_cpu_ratio']
    out['min_ratio'] = out['ros_min_ratio']
    if not out['bit_equal']:
        notes.append('ROS closed loop differs from the core loop')
    return out


def bench_units(rounds: int, sites: Sequence[int], with_ros: bool, reps: int) -> int:
    """Return how many times :func:`run_bench` calls ``progress`` (a bar's total)."""
    return 5 + rounds + 4 + len(sites) + (reps if with_ros else 0)


def run_bench(steps: int, horizons: Sequence[int], sites: Sequence[int], sample: int,
              quick: bool, with_ros: bool = True, reps: Optional[int] = None,
              progress: Callable[[str], None] = lambda text: None) -> dict:
    """
    Run every part of the benchmark and return the results as one dict.

    Parameters
    ----------
    steps : int
        Closed-loop steps of the latency part and of the ROS loop (quick: 24 for the ROS).
    horizons : sequence of int
        Horizons of the scaling fit.
    sites : sequence of int
        Fleet sizes.
    sample : int
        Problems sampled for the slow paths (b), (d), (e).
    quick : bool
        The smoke configuration (:data:`QUICK`).
    with_ros : bool
        Time the ROS lockstep loop.
    reps : int, optional
        Repetitions of the ROS and core loops (default: quick 1, else 5).
    progress : callable
        Called with a label after each unit of work (:func:`bench_units` of them).

    Returns
    -------
    dict
        ``latency``, ``ratios``, ``horizons``, ``warm_start``, ``full_horizon``, ``fleet``,
        ``ros``, ``targets``, ``notes``, ``quick``.

    """
    cfg = QUICK if quick else FULL
    reps = cfg['reps'] if reps is None else reps
    notes: List[str] = []
    lat = latency(steps, sample, notes, tick=progress)
    scaling = horizon_scaling(horizons, cfg['scale_steps'], cfg['scale_rounds'],
                              tick=progress)
    warm = warm_start(horizons, cfg['scale_steps'], tick=progress)
    full = full_horizon(cfg['full_steps'], cfg['ref_steps'], tick=progress)
    fleets = []
    if with_ros and sites:
        fleet(1, 2, notes=[])        # node set-up and first-call costs out of the figures
    for m in sites:
        fleets.append(fleet(m, cfg['periods'], with_ros, notes))
        progress(f'fleet M = {m}')
    ros = {'skipped': '--no-ros'}
    if with_ros:
        ros = ros_lockstep(cfg['ros_steps'] or steps, reps, notes, tick=progress)
    r = ratios(lat['paths'])
    paths = lat['paths']
    cpu_ratio = paths['c']['cpu_p50_ms'] / paths['a']['cpu_p50_ms']
    ros_ratios = [ros.get(key) for key in ('ratio', 'cpu_ratio', 'min_ratio')]
    targets = {
        'c_over_a_p50': r.get('c'), 'c_over_a_p50_at_least_3': bool(r.get('c', 0.0) >= 3.0),
        'c_over_a_cpu_p50': cpu_ratio,
        'horizon_exponent': scaling['exponent'],
        'horizon_cpu_exponent': scaling['cpu_exponent'],
        'horizon_cpu_exponent_at_most_1': bool(scaling['cpu_exponent'] <= 1.0),
        'horizon_iteration_exponent': scaling['iteration_exponent'],
        'ros_over_core': ros_ratios[0],
        'ros_over_core_cpu': ros_ratios[1],
        'ros_over_core_min': ros_ratios[2],
        'ros_over_core_at_most_1_25': (None if None in ros_ratios
                                       else bool(max(ros_ratios) <= 1.25)),
        'full_horizon_s': full['production_s'],
    }
    return {'latency': lat, 'ratios': r, 'horizons': scaling, 'warm_start': warm,
            'full_horizon': full, 'fleet': fleets, 'ros': ros, 'targets': targets,
            'notes': notes, 'quick': quick}


def _fmt(value, spec='.2f') -> str:
    return '-' if value is None or (isinstance(value, float) and np.isnan(value)) \
        else format(value, spec)


def format_ros(ros: dict) -> List[str]:
    """Return the lines of the ROS lockstep table (:func:`ros_lockstep`'s result)."""
    if 'skipped' in ros:
        return [f'ROS lockstep loop: skipped ({ros["skipped"]})']
    lines = [f'ROS lockstep loop against the core loop, {ros["steps"]} steps, '
             f'{ros["reps"]} repetition(s); x core: median of ROS / core per repetition '
             "(wall time; CPU: the process's CPU time), min: fastest ROS / fastest core run",
             f'{"loop":<48} {"executor":<8} {"wall [s], each repetition":<27} {"x core":>6} '
             f'{"CPU":>5} {"min":>5} {"solve p50 [ms]":>15}']
    lines.append('-' * len(lines[-1]))

    def row(label, executor, walls, ratios, solve_ms):
        text = ' '.join(f'{w:.2f}' for w in walls)
        solve = _fmt(float(np.median(solve_ms)) if solve_ms else None, '.3f')
        lines.append(f'{label:<48} {executor:<8} {text:<27} {ratios[0]:6.2f} '
                     f'{ratios[1]:5.2f} {ratios[2]:5.2f} {solve:>15}')

    row('core (closed_loop.simulate, PG-MPC)', '-', ros['core_wall_s'], (1.0, 1.0, 1.0),
        ros.get('core_solve_ms', []))
    for variant, label in ROS_VARIANTS.items():
        if f'{variant}_wall_s' in ros:
            row(label, ros[f'{variant}_executor'], ros[f'{variant}_wall_s'],
                [ros[f'{variant}_{kind}'] for kind in ('ratio', 'cpu_ratio', 'min_ratio')],
                ros.get(f'{variant}_solve_ms', []))
    lines.append('solve p50: median over the repetitions of the p50 of the solve call inside '
                 'the loop (path (a))')
    core_ms = np.asarray(ros['core_wall_s']) * 1e3 / ros['steps']
    lines.append(f'ROS adds per step: {ros["overhead_ms"]:.3f} ms (median over the repetitions '
                 f'of ROS - core) to a core step of {float(np.median(core_ms)):.3f} ms; '
                 f'fastest runs: {ros["min_overhead_ms"]:.3f} ms to {core_ms.min():.3f} ms')
    lines.append("ROS states and inputs equal the core loop's bit for bit: "
                 f'{ros["bit_equal"]}; missed steps {ros["missed"]}, '
                 f'rejected commands {ros["rejected"]}')
    return lines


def format_report(res: dict) -> str:
    """Return the human-readable tables of a benchmark result."""
    lat = res['latency']
    lines = [f'per-step solve latency, default scenario, N = {lat["N"]}, '
             f'{lat["problems"]} closed-loop problems (PG-MPC total {lat["core_loop_cost"]:.1f}, '
             f'{lat["fallback_steps"]} steps not solved first time)',
             "(a) and (c) timed by turns on each problem, (a) replaying the loop's solve "
             f'calls (the same plans: {lat["a_replay_equal"]}; (a) in the loop itself: p50 '
             f'{lat["a_loop_p50_ms"]:.2f} ms)',
             f'{"path":<48} {"p50 [ms]":>9} {"p95 [ms]":>9} {"max [ms]":>9} {"n":>5} '
             f'{"x (a)":>7} {"obj diff":>9} {"cpu p50":>8}']
    lines.append('-' * len(lines[-1]))
    for key, label in PATHS.items():
        row = lat['paths'][key]
        name = f'({key}) {label}'
        if 'skipped' in row:
            lines.append(f'{name:<48} skipped: {row["skipped"]}')
            continue
        ratio = 1.0 if key == 'a' else res['ratios'][key]
        diff = lat['objective_rel_diff_vs_a'].get(key)
        lines.append(f'{name:<48} {row["p50_ms"]:9.2f} {row["p95_ms"]:9.2f} '
                     f'{row["max_ms"]:9.2f} {row["n"]:5d} {ratio:7.2f} {_fmt(diff, ".1e"):>9} '
                     f'{_fmt(row.get("cpu_p50_ms")):>8}')
    rounds = res['horizons'].get('rounds', 1)
    lines += ['', f'per-step cost against N (production, PG-MPC closed loop; best of {rounds} '
              'interleaved round(s), max/min: slowest over fastest round p50)',
              f'{"N":>5} {"p50 [ms]":>9} {"p95 [ms]":>9} {"cpu p50 [ms]":>13} '
              f'{"iterations":>10} {"per iteration [us]":>19} {"max/min":>8}']
    for row in res['horizons']['rows']:
        spread = row.get('rounds_p50_ms') or [row['p50_ms']]
        lines.append(f'{row["N"]:5d} {row["p50_ms"]:9.2f} {row["p95_ms"]:9.2f} '
                     f'{row["cpu_p50_ms"]:13.2f} {_fmt(row.get("iters_p50"), ".1f"):>10} '
                     f'{_fmt(row.get("iter_us_p50"), ".1f"):>19} '
                     f'{max(spread) / min(spread):8.2f}')
    lines.append(f'fitted exponent p50 ~ N^k: k = {_fmt(res["horizons"]["exponent"])} (wall), '
                 f'{_fmt(res["horizons"]["cpu_exponent"])} (thread CPU time), '
                 f'{_fmt(res["horizons"].get("iteration_exponent"))} (per iteration)')
    warm = res['warm_start']
    lines += ['', f'warm start against cold, the same {warm["steps"]}-step PG-MPC loop\'s '
              f'problems (production: warm from N = {warm["min_n"]} on); x cold: total time',
              f'{"N":>5} {"cold iterations":>16} {"warm iterations":>16} {"cold p50 [ms]":>14} '
              f'{"warm p50 [ms]":>14} {"x cold":>7} {"solved again cold":>18} {"obj diff":>9}']
    for row in warm['rows']:
        lines.append(f'{row["N"]:5d} {row["cold_iters_p50"]:16.1f} {row["warm_iters_p50"]:16.1f} '
                     f'{row["cold_p50_ms"]:14.2f} {row["warm_p50_ms"]:14.2f} '
                     f'{row["warm_over_cold"]:7.2f} '
                     f'{row["warm_fallbacks"]:>8d} of {row["warm_solves"]:<6d}'
                     f' {row["objective_rel_diff"]:9.1e}')
    full = res['full_horizon']
    lines += ['', f'full-horizon optimum, {full["steps"]} steps (profile tiled): '
              f'{full["production_s"]:.2f} s (production), cost {full["cost"]:.1f}',
              f'  at {full["ref_steps"]} steps: {full["production_ref_s"]:.2f} s (production) '
              f'against {full["cvxpy_ref_s"]:.2f} s (cvxpy reference, the default of '
              f'full_horizon_optimum); costs {full["production_ref_cost"]:.1f} and '
              f'{full["cvxpy_ref_cost"]:.1f}']
    lines += ['', 'fleet: M PG-MPC sites in one process, mean wall time of one period of all '
              'sites; core controllers, then ROS sites (plant + pgmpc node per namespace)',
              f'{"M":>5} {"period [ms]":>12} {"per site [ms]":>14} {"RSS/site [MB]":>14} '
              f'{"py heap/site [kB]":>18} {"ROS period [ms]":>16} {"ROS per site [ms]":>18} '
              f'{"ROS RSS/site [MB]":>18} {"ROS set-up [s]":>15}']
    for row in res['fleet']:
        line = (f'{row["sites"]:5d} {row["period_ms"]:12.1f} {row["per_site_ms"]:14.2f} '
                f'{_fmt(row["rss_mb_per_site"]):>14} {row["python_kb_per_site"]:18.1f}')
        if 'ros_skipped' in row:
            line += f'  ROS skipped: {row["ros_skipped"]}'
        else:
            line += (f' {row["ros_period_ms"]:16.1f} {row["ros_per_site_ms"]:18.2f} '
                     f'{_fmt(row["ros_rss_mb_per_site"]):>18} {row["ros_setup_s"]:15.1f}')
        lines.append(line)
    ros_rows = [row for row in res['fleet'] if 'ros_skipped' not in row]
    if ros_rows:
        lines.append('ROS sites equal the core sites bit for bit: '
                     f'{all(row["ros_bit_equal"] for row in ros_rows)}; missed or rejected '
                     f'steps {sum(row["ros_missed"] for row in ros_rows)}')
    lines += [''] + format_ros(res['ros'])
    t = res['targets']
    lines += ['', f'targets: (c)/(a) p50 = {_fmt(t["c_over_a_p50"])} wall, '
              f'{_fmt(t["c_over_a_cpu_p50"])} CPU (>= 3: {t["c_over_a_p50_at_least_3"]}); '
              f'exponent = {_fmt(t["horizon_exponent"])} wall, '
              f'{_fmt(t["horizon_cpu_exponent"])} CPU '
              f'(<= 1: {t["horizon_cpu_exponent_at_most_1"]}); '
              f'ROS/core = {_fmt(t["ros_over_core"])} wall, {_fmt(t["ros_over_core_cpu"])} CPU, '
              f'{_fmt(t["ros_over_core_min"])} min '
              f'(<= 1.25: {t["ros_over_core_at_most_1_25"]}); '
              f'full horizon {full["steps"]} steps {full["production_s"]:.2f} s']
    lines += [f'note: {note}' for note in res['notes']]
    return '\n'.join(lines)


def main(args=None) -> int:
    """Run ``pgmpc_bench``; return the exit status."""
    try:
        ns = build_parser().parse_args(args)
        cfg = QUICK if ns.quick else FULL
        steps = ns.steps if ns.steps is not None else (QUICK['steps'] if ns.quick else 1152)
        if steps < 1:
            raise BenchError(f'--steps must be >= 1, got {steps}')
        horizons = (_int_list(ns.horizons, '--horizons') if ns.horizons is not None
                    else list(QUICK['horizons'] if ns.quick else DEFAULT_HORIZONS))
        sites = (_int_list(ns.sites, '--sites') if ns.sites is not None
                 else list(QUICK['sites'] if ns.quick else DEFAULT_SITES))
        sample = ns.sample if ns.sample is not None else cfg['sample']
        if sample < 1:
            raise BenchError(f'--sample must be >= 1, got {sample}')
        reps = ns.reps if ns.reps is not None else cfg['reps']
        if reps < 1:
            raise BenchError(f'--reps must be >= 1, got {reps}')
    except BenchError as exc:
        print(f'pgmpc_bench: error: {exc}', file=sys.stderr)
        return 2
    total = bench_units(cfg['scale_rounds'], sites, not ns.no_ros, reps)
    with progress_bar(total, 'bench', quiet=ns.quiet, unit='part') as bar:
        def progress(text: str) -> None:
            bar.set_postfix_str(text)
            bar.update(1)

        res = run_bench(steps, horizons, sites, sample, ns.quick, with_ros=not ns.no_ros,
                        reps=reps, progress=progress)
    print(format_report(res))
    if ns.json:
        print(json_line(res))
    return 0


if __name__ == '__main__':
    sys.exit(main())
