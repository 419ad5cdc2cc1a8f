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
Nonlinear horizon solver: CasADi ``Opti`` with IPOPT, for general smooth ``f`` and ``l``.

The problem is built once with ``opti.parameter`` for the initial state, the data window
``w(k..k+N-1)``, ``x_f``, ``tau`` and ``rho``; each step only sets parameter values and
the initial guess. It uses the general :attr:`EconomicOCP.f` and :attr:`EconomicOCP.l`
(plain arithmetic and :func:`~pgmpc_ros.energy.model.stack` accept CasADi symbols), so it
also solves problems without :attr:`EconomicOCP.linear`.

Smooth reformulation of the terminal ingredients (the Euclidean norm is not
differentiable at ``x(N) = x_f``):

* region ``|x(N) - x_f| <= tau`` is imposed as ``sum((x(N) - x_f)^2) <= tau^2`` (the same
  set); with ``tau = 0`` it is imposed as the equality ``x(N) = x_f``;
* cost ``V_f = rho |x(N) - x_f|`` is replaced by
  ``rho (sqrt(sum((x(N) - x_f)^2) + eps^2) - eps)``, which is exact at ``x(N) = x_f`` and
  lies in ``[V_f - rho eps, V_f]`` everywhere. With the default ``eps = 1e-3`` (state
  units) the objective is at most ``gamma^N rho eps`` below the paper's ``V_N``; the
  reported objective is the paper's ``V_N`` evaluated at the solution.

A soft terminal constraint (``slack_penalty > 0``, see
:class:`~pgmpc_ros.core.problem.TerminalIngredients`) with ``tau > 0`` has a slack variable
``s >= 0``: the region is imposed as ``sum((x(N) - x_f)^2) <= (tau + s)^2`` (the same set
as ``|x(N) - x_f| <= tau + s``) and ``slack_penalty * s`` is added to the cost. With
``tau = 0`` that form is degenerate at ``x(N) = x_f``; there the optimal slack is
``s = |x(N) - x_f|``, so the problem is solved as the one without a region whose terminal
weight is ``gamma^N rho + slack_penalty`` (smoothed as above), and the reported slack is
``|x(N) - x_f|``. Each kind of region (:func:`region_kind`) has one ``Opti`` build.
"""

import time
from typing import Dict, Optional

import casadi
import numpy as np

from pgmpc_ros.core.problem import (EconomicOCP, exact_input, input_violation,
                                    state_violation, TerminalIngredients)
from pgmpc_ros.core.solver import failed_plan, Plan

#: Default smoothing length of the terminal cost, in state units.
DEFAULT_EPS = 1e-3

#: Largest constraint violation of a plan reported as solved (state and input units).
FEASIBILITY_TOL = 1e-6

#: IPOPT return statuses that mean a solution, with the status word reported for each.
_SOLVED = {'Solve_Succeeded': 'optimal', 'Solved_To_Acceptable_Level': 'optimal_inaccurate'}

#: Status words for the IPOPT failures worth naming; others are reported in lower case.
_FAILED = {
    'Infeasible_Problem_Detected': 'infeasible',
    'Maximum_WallTime_Exceeded': 'time_limit',
    'Maximum_CpuTime_Exceeded': 'time_limit',
    'Maximum_Iterations_Exceeded': 'iteration_limit',
}

#: IPOPT settings: quiet, tight, bounds not relaxed (the plans are applied as solved).
_IPOPT_DEFAULTS = {
    'print_level': 0,
    'sb': 'yes',
    'tol': 1e-8,
    'constr_viol_tol': 1e-8,
    'bound_relax_factor': 0.0,
    'max_iter': 500,
}


def _tile(column: np.ndarray, n: int) -> casadi.DM:
    """Return ``n`` copies of a vector side by side, as a CasADi matrix."""
    return casadi.repmat(casadi.DM(np.asarray(column, dtype=float)), 1, n)


def _middle_inputs(ocp: EconomicOCP, w: np.ndarray) -> np.ndarray:
    """
    Return the middle of the input bounds put in each stage's ``U(k)``, one row per row of ``w``.

    A stage whose ``U(k)`` the middle cannot be put in keeps the middle itself.
    """
    middle = 0.5 * (ocp.u_lb + ocp.u_ub)
    rows = []
    for w_k in w:
        exact = exact_input(ocp, middle, w_k)
        rows.append(middle if exact is None else exact)
    return np.array(rows)


def region_kind(terminal: Optional[TerminalIngredients]) -> str:
    """
    Return the kind of terminal region, each with its own ``Opti`` build.

    ``'soft'`` (``slack_penalty > 0``, ``tau > 0``), ``'soft_point'`` (``slack_penalty > 0``,
    ``tau = 0``), ``'point'`` (hard, ``tau = 0``), else ``'ball'`` (also without terminal
    ingredients, where no region is built).
    """
    if terminal is not None and terminal.soft:
        return 'soft' if terminal.tau > 0.0 else 'soft_point'
    if terminal is not None and terminal.tau == 0.0:
        return 'point'
    return 'ball'


def ipopt_status(return_status: str) -> str:
    """Return the status word of :class:`Plan` for an IPOPT ``return_status``."""
    if return_status in _SOLVED:
        return _SOLVED[return_status]
    return _FAILED.get(return_status, str(return_status).lower())


class CasadiSolver:
    """
    The horizon problem ``min V_N`` over ``U_N(x, x_f)`` in CasADi ``Opti``, solved by IPOPT.

    ``V_N(x, x_f, u) = sum_{k<N} gamma^k l(x(k), u(k), w(k)) + gamma^N V_f(x(N), x_f)``
    (paper, eq. (V_N)), with the smooth terminal reformulation described in the module
    docstring. Without terminal ingredients it is the standard economic MPC problem.

    Parameters
    ----------
    ocp : EconomicOCP
        The problem; ``f`` and ``l`` must accept CasADi symbols.
    terminal : TerminalIngredients or None
        PG-MPC terminal ingredients; None gives the standard economic MPC problem.
    time_limit : float or None
        IPOPT ``max_wall_time`` in seconds (None: no limit).
    eps : float
        Smoothing length of the terminal cost (see the module docstring).
    ipopt_options : dict, optional
        More IPOPT settings, overriding the defaults.
    feasibility_tol : float
        A solution IPOPT accepts is still reported as failed (``ok=False``) when it
        violates a constraint by more than this.

    """

    def __init__(self, ocp: EconomicOCP, terminal: Optional[TerminalIngredients] = None,
                 time_limit: Optional[float] = None, eps: float = DEFAULT_EPS,
                 ipopt_options: Optional[dict] = None,
                 feasibility_tol: float = FEASIBILITY_TOL):
        if not (np.isfinite(eps) and eps > 0.0):
            raise ValueError(f'eps must be finite and > 0, got {eps}')
        self.ocp = ocp
        self.terminal = terminal
        self.eps = float(eps)
        self.feasibility_tol = float(feasibility_tol)
        self._ipopt = dict(_IPOPT_DEFAULTS)
        if time_limit is not None:
            if not (np.isfinite(time_limit) and time_limit > 0.0):
                raise ValueError(f'time_limit must be finite and > 0, got {time_limit}')
            self._ipopt['max_wall_time'] = float(time_limit)
        self._ipopt.update(ipopt_options or {})
        # One Opti per kind of terminal region (see region_kind).
        self._problems: Dict[str, dict] = {}
        self._last_u: Optional[np.ndarray] = None
        self._problem = self._build(region_kind(terminal))
        if terminal is not None:
            self.set_terminal(terminal)

    def _build(self, kind: str) -> dict:
        """Build (once per kind of terminal region) the parametric ``Opti`` problem."""
        if kind in self._problems:
            return self._problems[kind]
        ocp = self.ocp
        N, n_x, n_u, n_w = ocp.N, ocp.n_x, ocp.n_u, ocp.n_w
        opti = casadi.Opti()
        X = opti.variable(n_x, N + 1)
        U = opti.variable(n_u, N)
        x0 = opti.parameter(n_x)
        W = opti.parameter(n_w, N)
        opti.subject_to(X[:, 0] == x0)
        cost = 0
        for k in range(N):
            opti.subject_to(X[:, k + 1] == ocp.f(X[:, k], U[:, k], W[:, k]))
            cost = cost + ocp.gamma ** k * ocp.l(X[:, k], U[:, k], W[:, k])
        opti.subject_to(opti.bounded(_tile(ocp.u_lb, N), U, _tile(ocp.u_ub, N)))
        opti.subject_to(opti.bounded(_tile(ocp.x_lb, N), X[:, 1:], _tile(ocp.x_ub, N)))
        if ocp.E.shape[0]:
            # each stage's balance E u(k) = e + D w(k) (balance_rhs); D w only where D != 0
            rhs = _tile(ocp.e, N)
            if ocp.varying_balance:
                rhs = rhs + casadi.mtimes(casadi.DM(ocp.D), W)
            opti.subject_to(casadi.mtimes(casadi.DM(ocp.E), U) == rhs)
        problem = {'opti': opti, 'X': X, 'U': U, 'x0': x0, 'W': W}
        if self.terminal is not None:
            idx = list(ocp.terminal_idx)
            x_f = opti.parameter(len(idx))
            tau = opti.parameter()
            rho = opti.parameter()
            diff = X[idx, N] - x_f
            sq = casadi.sumsqr(diff)
            weight = ocp.gamma ** N * rho
            if kind == 'soft_point':      # s = |x(N) - x_f| at the optimum
                penalty = opti.parameter()
                weight = weight + penalty
                problem.update(penalty=penalty)
            elif kind == 'soft':
                slack, penalty = opti.variable(), opti.parameter()
                opti.subject_to(slack >= 0)
                opti.subject_to(sq <= (tau + slack) ** 2)
                cost = cost + penalty * slack
                problem.update(slack=slack, penalty=penalty)
            elif kind == 'point':
                opti.subject_to(diff == 0)
            else:
                opti.subject_to(sq <= tau ** 2)
            cost = cost + weight * (casadi.sqrt(sq + self.eps ** 2) - self.eps)
            problem.update(x_f=x_f, tau=tau, rho=rho)
        opti.minimize(cost)
        opti.solver('ipopt', {'expand': True, 'print_time': False, 'error_on_fail': False},
                    self._ipopt)
        self._problems[kind] = problem
        return problem

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """Change ``tau``, ``rho``, ``slack_penalty`` (values; each region kind has a build)."""
        if self.terminal is None:
            raise ValueError('this solver was built without terminal ingredients')
        self.terminal = terminal
        self._problem = self._build(region_kind(terminal))
        opti = self._problem['opti']
        opti.set_value(self._problem['tau'], terminal.tau)
        opti.set_value(self._problem['rho'], terminal.rho)
        if 'penalty' in self._problem:
            opti.set_value(self._problem['penalty'], terminal.slack_penalty)

    def _initial_guess(self, x: np.ndarray, w: np.ndarray,
                       warm_u: Optional[np.ndarray]):
        """Return ``(U, X)`` guesses: ``warm_u``, else the shifted last plan, else a mid input."""
        ocp = self.ocp
        if warm_u is not None:
            u = np.asarray(warm_u, dtype=float).reshape(ocp.N, ocp.n_u)
        elif self._last_u is not None:
            u = np.vstack([self._last_u[1:], self._last_u[-1:]])
        else:
            u = _middle_inputs(ocp, w[:ocp.N])
        if not np.all(np.isfinite(u)):
            u = _middle_inputs(ocp, w[:ocp.N])
        xs = np.empty((ocp.N + 1, ocp.n_x))
        xs[0] = x
        for k in range(ocp.N):
            xs[k + 1] = np.clip(np.asarray(ocp.f(xs[k], u[k], w[k]), dtype=float).reshape(-1),
                                ocp.x_lb, ocp.x_ub)
        return u, xs

    def solve(self, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray] = None,
              warm_u: Optional[np.ndarray] = None) -> Plan:
        """Solve for state ``x``, data ``w(k..k+N-1)`` and centre ``x_f`` (see HorizonSolver)."""
        ocp, p = self.ocp, self._problem
        opti = p['opti']
        x = np.asarray(x, dtype=float).reshape(ocp.n_x)
        w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)[:ocp.N]
        if w.shape[0] < ocp.N:
            raise ValueError(f'need {ocp.N} rows of step data, got {w.shape[0]}')
        opti.set_value(p['x0'], x)
        opti.set_value(p['W'], w.T)
        if self.terminal is not None:
            if x_f is None:
                raise ValueError('PG-MPC solve needs x_f')
            opti.set_value(p['x_f'], np.asarray(x_f, dtype=float)[list(ocp.terminal_idx)])
        u_guess, x_guess = self._initial_guess(x, w, warm_u)
        opti.set_initial(p['U'], u_guess.T)
        opti.set_initial(p['X'], x_guess.T)
        if 'slack' in p:
            # Start on the boundary of the soft region along the guess (not at s = 0).
            idx = list(ocp.terminal_idx)
            gap = np.linalg.norm(x_guess[ocp.N, idx] - np.asarray(x_f, dtype=float)[idx])
            opti.set_initial(p['slack'], max(0.0, float(gap) - self.terminal.tau))
        start = time.perf_counter()
        try:
            # solve_limited returns on iteration and time limits, raises on other failures;
            # in both cases IPOPT's return status decides.
            solution = opti.solve_limited()
        except RuntimeError:
            solution = None
        status = ipopt_status(opti.stats().get('return_status', 'solver_error'))
        if solution is None and status in _SOLVED.values():
            status = 'solver_error'  # raised without a failing IPOPT status
        elapsed = time.perf_counter() - start
        if solution is None or status not in _SOLVED.values():
            return failed_plan(status, ocp.N, ocp.n_x, ocp.n_u, elapsed)
        u = np.array(solution.value(p['U']), dtype=float).reshape(ocp.n_u, ocp.N).T
        xs = np.array(solution.value(p['X']), dtype=float).reshape(ocp.n_x, ocp.N + 1).T
        slack = self._slack(solution, xs, x_f)
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(xs)) and np.isfinite(slack)):
            return failed_plan('nan_solution', ocp.N, ocp.n_x, ocp.n_u, elapsed)
        violation = self.violation(x, w, x_f, u, xs, slack)
        if violation > self.feasibility_tol:
            return failed_plan(f'{status}_but_violated_{violation:.1e}', ocp.N, ocp.n_x,
                               ocp.n_u, elapsed)
        self._last_u = u
        return Plan(ok=True, status=status, u=u, x=xs,
                    objective=self.V_N(xs, u, w, x_f, slack), solve_s=elapsed,
                    terminal_slack=slack)

    def _slack(self, solution, xs: np.ndarray, x_f: Optional[np.ndarray]) -> float:
        """Return the terminal slack of a solution (0 for a hard terminal constraint)."""
        p = self._problem
        if 'slack' in p:
            return max(0.0, float(solution.value(p['slack'])))
        if 'penalty' in p:            # soft_point: s = |x(N) - x_f|
            idx = list(self.ocp.terminal_idx)
            return float(np.linalg.norm(xs[self.ocp.N, idx] - np.asarray(x_f, float)[idx]))
        return 0.0

    def violation(self, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray],
                  u: np.ndarray, xs: np.ndarray, slack: float = 0.0) -> float:
        """
        Return how far a solved plan is from the constraints of the horizon problem.

        The worst of: initial-state and dynamics residuals, input and state bounds,
        ``E u = e`` and, with terminal ingredients, ``|x(N) - x_f| - tau - slack``.
        """
        ocp = self.ocp
        worst = float(np.max(np.abs(xs[0] - x)))
        for k in range(ocp.N):
            x_next = np.asarray(ocp.f(xs[k], u[k], w[k]), dtype=float).reshape(-1)
            worst = max(worst, float(np.max(np.abs(xs[k + 1] - x_next))),
                        input_violation(ocp, u[k], w[k]), state_violation(ocp, xs[k + 1]))
        if self.terminal is not None:
            idx = list(ocp.terminal_idx)
            dist = float(np.linalg.norm(xs[ocp.N, idx] - np.asarray(x_f, dtype=float)[idx]))
            worst = max(worst, dist - self.terminal.tau - slack)
        return worst

    def V_N(self, xs: np.ndarray, u: np.ndarray, w: np.ndarray,
            x_f: Optional[np.ndarray], slack: float = 0.0) -> float:
        """
        Return the paper's ``V_N = sum_k gamma^k l(x(k), u(k)) + gamma^N rho |x(N) - x_f|``.

        The exact (non-smoothed) objective at a plan; without terminal ingredients the
        terminal term is absent. A soft terminal constraint adds ``slack_penalty * slack``.
        """
        ocp = self.ocp
        value = sum(ocp.gamma ** k * float(ocp.l(xs[k], u[k], w[k])) for k in range(ocp.N))
        if self.terminal is not None:
            idx = list(ocp.terminal_idx)
            dist = float(np.linalg.norm(xs[ocp.N, idx] - np.asarray(x_f, dtype=float)[idx]))
            value += ocp.gamma ** ocp.N * self.terminal.rho * dist
            value += self.terminal.slack_penalty * slack
        return float(value)
