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
Peers of the production solver written for the benchmark: paths (b) and (e).

(b), :func:`solve_rebuilt`, is the straightforward way to solve PG-MPC's horizon problem
in cvxpy: the problem is built with the step's numbers as constants, canonicalised and
solved by Clarabel at every step. (e), :class:`DoMpcPeer`, is the same problem written for
do-mpc (CasADi and IPOPT underneath), an optional extra (``pip install pgmpc_ros[bench]``;
the ``test`` extra installs it too). The other peers are backends of the package:
(c) is :class:`~pgmpc_ros.solvers.cvxpy_solver.CvxpySolver` (cvxpy's DPP path with
parameters and a cached canonicalisation), (d) the CasADi + IPOPT backend.
"""

import time
import warnings

import numpy as np

from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients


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
