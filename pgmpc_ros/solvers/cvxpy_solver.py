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
Convex horizon solver: a cvxpy problem built once (DPP), solved with Clarabel.

This is the readable reference formulation. Only parameter values change per step: the
initial state, the discounted cost weights ``gamma^k G^T w(k)``, ``x_f``, ``tau``, ``rho``,
for a balance that depends on the step data the right-hand sides ``e + D w(k)`` and, for a
soft terminal constraint (``slack_penalty > 0``), the penalty. It needs
:attr:`EconomicOCP.linear`.

The soft terminal constraint is ``|x(N) - x_f| <= tau + s`` with ``s >= 0`` and
``slack_penalty * s`` in the cost; the slack variable exists only in a problem built for a
soft constraint, so :meth:`CvxpySolver.set_terminal` rebuilds the problem when the
constraint changes between hard and soft (and only then).
"""

import time
from typing import Optional

import cvxpy as cp
import numpy as np

from pgmpc_ros.core.problem import balance_rhs_sequence, EconomicOCP, TerminalIngredients
from pgmpc_ros.core.solver import failed_plan, Plan

_OK = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


def discounted_weights(ocp: EconomicOCP, w: np.ndarray) -> np.ndarray:
    """Return ``Q`` with ``Q[k] = gamma^k G^T w(k)``, so that ``sum_k Q[k] . u(k)`` is the cost."""
    w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)
    discount = ocp.gamma ** np.arange(w.shape[0])
    return discount[:, None] * (w @ ocp.linear.G)


class CvxpySolver:
    """
    The horizon problem in cvxpy, built once, solved with Clarabel.

    Parameters
    ----------
    ocp : EconomicOCP
        A problem with linear structure.
    terminal : TerminalIngredients or None
        PG-MPC terminal ingredients; None gives the standard economic MPC problem.
    time_limit : float or None
        Clarabel's ``time_limit`` in seconds (None: no limit).
    solver_options : dict, optional
        More Clarabel settings passed through cvxpy.

    """

    def __init__(self, ocp: EconomicOCP, terminal: Optional[TerminalIngredients] = None,
                 time_limit: Optional[float] = None, solver_options: Optional[dict] = None):
        if ocp.linear is None:
            raise ValueError('the cvxpy solver needs a problem with linear structure')
        self.ocp = ocp
        self.terminal = terminal
        self._options = dict(solver_options or {})
        if time_limit is not None:
            self._options['time_limit'] = float(time_limit)
        self._build(terminal is not None and terminal.soft)
        if terminal is not None:
            self.set_terminal(terminal)

    def _build(self, soft: bool) -> None:
        """Build the DPP problem, with a terminal slack variable if ``soft``."""
        ocp, terminal = self.ocp, self.terminal
        N, n_x, n_u = ocp.N, ocp.n_x, ocp.n_u
        A, B = ocp.linear.A, ocp.linear.B
        self._soft = bool(soft)
        self._x0 = cp.Parameter(n_x, name='x0')
        self._q = cp.Parameter((N, n_u), name='q')
        self._u = cp.Variable((N, n_u), name='u')
        self._x = cp.Variable((N + 1, n_x), name='x')
        self._s = None
        self._e = None
        cons = [self._x[0] == self._x0,
                self._x[1:] == self._x[:-1] @ A.T + self._u @ B.T,
                self._u >= ocp.u_lb[None, :], self._u <= ocp.u_ub[None, :],
                self._x[1:] >= ocp.x_lb[None, :], self._x[1:] <= ocp.x_ub[None, :]]
        if ocp.E.shape[0]:
            if ocp.varying_balance:     # E u(k) = e + D w(k): a parameter per stage
                self._e = cp.Parameter((N, ocp.E.shape[0]), name='e')
                cons.append(self._u @ ocp.E.T == self._e)
            else:
                cons.append(self._u @ ocp.E.T == np.tile(ocp.e, (N, 1)))
        objective = cp.sum(cp.multiply(self._q, self._u))
        if terminal is not None:
            idx = list(ocp.terminal_idx)
            self._x_f = cp.Parameter(len(idx), name='x_f')
            self._tau = cp.Parameter(nonneg=True, name='tau')
            self._rho = cp.Parameter(nonneg=True, name='rho')
            # Epigraph t >= |x(N) - x_f| keeps rho * t DPP (parameter times variable).
            self._t = cp.Variable(nonneg=True, name='t')
            dist = cp.norm(self._x[N, idx] - self._x_f, 2)
            objective = objective + ocp.gamma ** N * self._rho * self._t
            cons.append(dist <= self._t)
            if self._soft:
                self._s = cp.Variable(nonneg=True, name='s')
                self._penalty = cp.Parameter(nonneg=True, name='slack_penalty')
                objective = objective + self._penalty * self._s
                cons.append(dist <= self._tau + self._s)
            else:
                cons.append(dist <= self._tau)
        self._problem = cp.Problem(cp.Minimize(objective), cons)
        if not self._problem.is_dpp():
            raise RuntimeError('horizon problem is not DPP')  # pragma: no cover

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """
        Change ``tau``, ``rho`` and ``slack_penalty`` (parameter values).

        A change between a hard (penalty 0) and a soft terminal constraint rebuilds the
        problem (the slack variable exists only in a soft one).
        """
        if self.terminal is None:
            raise ValueError('this solver was built without terminal ingredients')
        self.terminal = terminal
        if terminal.soft != self._soft:
            self._build(terminal.soft)
        self._tau.value = terminal.tau
        self._rho.value = terminal.rho
        if self._soft:
            self._penalty.value = terminal.slack_penalty

    def solve(self, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray] = None,
              warm_u: Optional[np.ndarray] = None) -> Plan:
        """Solve for state ``x``, data ``w(k..k+N-1)`` and centre ``x_f`` (see HorizonSolver)."""
        ocp = self.ocp
        self._x0.value = np.asarray(x, dtype=float)
        self._q.value = discounted_weights(ocp, w)
        if self._e is not None:
            self._e.value = np.array(balance_rhs_sequence(ocp, w, ocp.N))
        if self.terminal is not None:
            if x_f is None:
                raise ValueError('PG-MPC solve needs x_f')
            self._x_f.value = np.asarray(x_f, dtype=float)[ocp.terminal_index]
        start = time.perf_counter()
        try:
            self._problem.solve(solver=cp.CLARABEL, warm_start=False, **self._options)
            status = str(self._problem.status)
        except cp.error.SolverError as exc:
            status = f'solver_error: {exc}'.splitlines()[0]
        elapsed = time.perf_counter() - start
        u, xs = self._u.value, self._x.value
        if (status not in _OK or u is None or xs is None
                or not (np.all(np.isfinite(u)) and np.all(np.isfinite(xs)))):
            return failed_plan(status, ocp.N, ocp.n_x, ocp.n_u, elapsed)
        slack = 0.0 if self._s is None else max(0.0, float(self._s.value))
        return Plan(ok=True, status=status, u=np.array(u), x=np.array(xs),
                    objective=float(self._problem.value), solve_s=elapsed,
                    terminal_slack=slack)
