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
HiGHS horizon solver: one LP, warm-started dual simplex, the terminal norm by lazy cuts.

The problem is the one :class:`~pgmpc_ros.solvers.clarabel_solver.ClarabelSolver` solves
(paper, eq. (pgmpc)), with the same input elimination ``u = u_c + T v``
(:func:`~pgmpc_ros.solvers.elimination.eliminate_inputs`), written as a linear program
that is built once and, per step, only changed in the costs of ``v`` (prices) and in row
bounds (``x`` in the first dynamics rows, ``x_f`` in the cut rows and, when the balance
``E u = e + D w(k)`` depends on the step data, the rows of every stage that hold ``u_c(k)``:
dynamics, leftover equalities and pivot-input bounds). HiGHS keeps its basis
between solves, so each step is a dual simplex started from the previous optimal basis.

* The free inputs ``v`` and the states ``x(1..N)`` are columns; their bounds are column
  bounds. A pivot input (``u1 = E_ref - u4 - u5`` in the energy example) is one ranged row
  per step.
* The Euclidean terminal norm is exact by lazy cutting planes. The epigraph variable
  ``t`` (cost ``gamma^N rho``) is bounded below by cuts ``t >= g^T (x(N) - x_f)`` with unit
  ``g``: the directions of :func:`initial_directions` and, after a solve whose
  ``|x(N) - x_f|`` exceeds ``t`` by more than :data:`CUT_TOL`, the tangent cut at that
  point, re-solved warm. A cut holds for every ``x_f`` (only its row bound depends on it),
  so the cuts stay from one step to the next; beyond :data:`MAX_ADDED_CUTS` the ones not
  binding are dropped.
* The hard terminal constraint ``|x(N) - x_f| <= tau`` is the column bound ``t <= tau``:
  with the same cuts that is the region ``max_g g^T (x(N) - x_f) <= tau``, an outer
  approximation of the ball, and the cutting stops only when the returned point is within
  :data:`CUT_TOL` of the true norm, so the plan meets the true constraint to that.
* A soft terminal constraint (``slack_penalty > 0``) adds the slack column ``s >= 0``
  (cost ``slack_penalty``) and the row ``t - s <= tau``, as in the Clarabel solver:
  ``|x(N) - x_f| <= tau + s`` once ``t`` is the norm, which it is at the optimum since
  ``rho > 0``.
* Without terminal ingredients (standard MPC) there is no ``t`` and no cut.
"""

import math
import time
from typing import Optional

import highspy
import numpy as np
from pgmpc_ros.core.pgmpc import FEASIBILITY_TOL
from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients
from pgmpc_ros.core.solver import failed_plan, Plan
from pgmpc_ros.solvers.elimination import eliminate_inputs, offset_cost, stage_offsets
from scipy import sparse

_INF = highspy.kHighsInf
_MS = highspy.HighsModelStatus

#: HiGHS model status -> the status word the Clarabel solver and the cvxpy reference use.
STATUS_WORDS = {
    _MS.kOptimal: 'optimal',
    _MS.kInfeasible: 'infeasible',
    _MS.kUnbounded: 'unbounded',
    _MS.kTimeLimit: 'time_limit',
    _MS.kIterationLimit: 'max_iter',
    _MS.kSolveError: 'numerical_error',
    _MS.kUnknown: 'numerical_error',
}
#: Cutting stops when ``|x(N) - x_f| - t`` is at most this, in the state units. It is
#: absolute, like the core's ``FEASIBILITY_TOL`` that the plan's terminal distance is
#: checked against, and a tenth of it: the hard constraint ``t <= tau`` then holds for the
#: true norm to within it, and the objective is low by at most ``gamma^N rho CUT_TOL``.
CUT_TOL = 0.1 * FEASIBILITY_TOL
#: Evenly spaced cut directions a terminal norm over two components starts with.
INITIAL_CUTS = 16
#: Re-solves with a new cut one solve may take before it reports ``max_iter``: each cut
#: about quarters the gap of a two-dimensional norm, so 16 rounds take a gap of the whole
#: initial polygon (``tau (1 - cos(pi / 16))``, 32 with ``tau = 1680``) to ``CUT_TOL``.
MAX_CUT_ROUNDS = 50
#: Cuts kept beyond the initial ones. A closed loop over the paper's profile adds 25 to 60
#: in all (the directions repeat from day to day, 25 over 17,520 steps); solves of random
#: states and centres add about one each, and with 1537 of them the 48-step LP took 2.6 ms
#: at the median instead of 1.0. At this count the added cuts that are not binding at the
#: current solution are dropped before a new one goes in.
MAX_ADDED_CUTS = 48
#: Largest miss of a bound by the returned column values (the rows recomputed from them)
#: that a solve may have; a tenth of the core's ``FEASIBILITY_TOL``.
RESIDUAL_TOL = 0.1 * FEASIBILITY_TOL
#: Simplex tolerances: tighter than the HiGHS defaults (1e-7), so that a bound or a cut
#: row is met to well within ``CUT_TOL`` by the basic variables as well.
HIGHS_OPTIONS = {
    'output_flag': False,
    'presolve': 'off',                  # keep the basis valid across the data updates
    'solver': 'simplex',
    'simplex_strategy': 1,              # dual (primal measured no faster on these steps)
    'primal_feasibility_tolerance': 1e-9,
    'dual_feasibility_tolerance': 1e-9,
}


def initial_directions(n_t: int) -> np.ndarray:
    """
    Return the unit cut directions ``g`` the terminal norm starts with, one per row.

    Two components: :data:`INITIAL_CUTS` directions evenly spaced on the circle. One
    component: ``+1`` and ``-1`` (exact). More: ``+-e_i`` and the normalised sign vectors of
    the first components (at most 64 of them); ``t`` is bounded below by every ``|x_i|``.
    """
    if n_t == 1:
        return np.array([[1.0], [-1.0]])
    if n_t == 2:
        angles = 2.0 * np.pi * np.arange(INITIAL_CUTS) / INITIAL_CUTS
        return np.column_stack([np.cos(angles), np.sin(angles)])
    axes = np.vstack([np.eye(n_t), -np.eye(n_t)])
    m = min(n_t, 6)
    signs = np.array(np.meshgrid(*[[1.0, -1.0]] * m)).reshape(m, -1).T
    diag = np.hstack([signs, np.zeros((signs.shape[0], n_t - m))]) / np.sqrt(m)
    return np.vstack([axes, diag])


def _model_status_word(h: highspy.Highs, model_status, bounded: bool) -> str:
    """Return the status word; a ``bounded`` LP reported infeasible or unbounded is infeasible."""
    if model_status == _MS.kUnboundedOrInfeasible:
        return 'infeasible' if bounded else 'infeasible_or_unbounded'
    word = STATUS_WORDS.get(model_status)
    if word is None:
        word = h.modelStatusToString(model_status).lower().replace(' ', '_')
    return word


class HighsSolver:
    """
    The horizon problem as one LP in HiGHS, updated in place and re-solved warm each step.

    Parameters
    ----------
    ocp : EconomicOCP
        A problem with linear structure (``ocp.linear``).
    terminal : TerminalIngredients or None
        PG-MPC terminal ingredients; None gives the standard economic MPC problem.
    time_limit : float or None
        Wall-time budget of one :meth:`solve` (all its cut rounds), in seconds.
    warm_start : bool
        Start each solve from the basis the previous one ended with (the default, the
        production path); False solves every problem from scratch, with the cuts found so
        far (the benchmarks' cold reference).

    Attributes
    ----------
    warm_solves : int
        Solves that started from the previous solve's basis.
    cuts_added : int
        Tangent cuts added to the initial directions so far. They persist across steps,
        up to :data:`MAX_ADDED_CUTS` at a time (see :attr:`n_cuts`).
    resolves : int
        Solves re-run after a cut was added.
    reinversions, cold_retries : int
        Warm solves that ended neither optimal nor infeasible (or optimal with values off
        their bounds, see :data:`RESIDUAL_TOL`) and were run again from the same basis
        factorised afresh; and those run again from scratch after that.

    """

    def __init__(self, ocp: EconomicOCP, terminal: Optional[TerminalIngredients] = None,
                 time_limit: Optional[float] = None, warm_start: bool = True):
        if ocp.linear is None:
            raise ValueError('the highs solver needs a problem with linear structure '
                             '(EconomicOCP.linear): affine dynamics and a linear stage cost')
        if time_limit is not None and not (float(time_limit) > 0.0):
            raise ValueError(f'time_limit must be > 0 seconds or None, got {time_limit!r}')
        if terminal is not None and not ocp.terminal_idx:
            raise ValueError('PG-MPC needs terminal components (EconomicOCP.terminal_idx) '
                             'to take |x(N) - x_f| over')
        self.ocp = ocp
        self.terminal = terminal
        self.elim = eliminate_inputs(ocp)
        self._time_limit = None if time_limit is None else float(time_limit)
        self._warm_start = bool(warm_start)
        self.warm_solves = 0
        n_t = len(ocp.terminal_idx)
        self._directions = initial_directions(n_t) if terminal is not None else None
        self.cuts_added = 0
        self.resolves = 0
        self.reinversions = 0
        self.cold_retries = 0
        #: Simplex iterations of every run so far (the benchmarks' iteration counts).
        self.simplex_iterations = 0
        #: Wall seconds inside HiGHS's ``run`` so far: a step's time less this is the
        #: Python around the solver (the benchmark's ``python_ms``).
        self.run_s = 0.0
        self._build()

    @property
    def n_cuts(self) -> int:
        """Return the number of cut rows in the LP now (initial and added)."""
        return 0 if self._directions is None else int(self._directions.shape[0])

    # -- construction -------------------------------------------------------------------

    def _build(self) -> None:
        """Build the LP with the current terminal ingredients and cut directions."""
        ocp, elim = self.ocp, self.elim
        N, n_x = ocp.N, ocp.n_x
        n_v = elim.T.shape[1]
        self._n_v = n_v
        self._x_off = N * n_v
        self._soft = self.terminal is not None and self.terminal.soft
        n_extra = (1 if self.terminal is not None else 0) + (1 if self._soft else 0)
        n_col = N * (n_v + n_x) + n_extra
        self._t_col = N * (n_v + n_x)
        self._s_col = self._t_col + 1 if self._soft else None
        A_rows, lower, upper = self._horizon_rows(n_col)
        col_lower, col_upper = self._column_bounds(n_col)
        # x is fixed by x(0) and v; t, s >= 0 have positive costs: finite v bounds => bounded
        v_bounds = np.concatenate([col_lower[:self._x_off], col_upper[:self._x_off]])
        self._bounded = bool(np.all(np.isfinite(v_bounds)))
        if self._soft:
            A_rows.append(sparse.csr_matrix(([1.0, -1.0], ([0, 0], [self._t_col, self._s_col])),
                                            shape=(1, n_col)))
            lower.append([-_INF])
            upper.append([0.0])       # tau: set_terminal
        A = sparse.vstack(A_rows, format='csc')
        A.sort_indices()
        self._soft_row = A.shape[0] - 1 if self._soft else None
        self._cut_start = A.shape[0]
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = n_col, A.shape[0]
        lp.col_cost_ = np.zeros(n_col)
        lp.col_lower_, lp.col_upper_ = col_lower, col_upper
        lp.row_lower_ = np.concatenate([np.asarray(v, float) for v in lower])
        lp.row_upper_ = np.concatenate([np.asarray(v, float) for v in upper])
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = A.indptr.astype(np.int32)
        lp.a_matrix_.index_ = A.indices.astype(np.int32)
        lp.a_matrix_.value_ = A.data
        h = highspy.Highs()
        for key, value in HIGHS_OPTIONS.items():
            h.setOptionValue(key, value)
        h.passModel(lp)
        self._h = h
        self._has_basis = False
        # the plan rows over the columns, and the identity under them, with every bound of
        # both in one vector: the check of the returned values is one product and one
        # comparison (the row and column bounds are views into these vectors)
        self._A_check = sparse.vstack([A, sparse.identity(n_col)], format='csr')
        self._lower = np.concatenate([lp.row_lower_, col_lower])
        self._upper = np.concatenate([lp.row_upper_, col_upper])
        n_plan = A.shape[0]
        self._row_lower, self._row_upper = self._lower[:n_plan], self._upper[:n_plan]
        # the horizon rows as built for u_c: a varying balance shifts them per step
        self._n_horizon = N * (n_x + elim.E_rest.shape[0] + len(self._piv))
        self._base_lower = self._row_lower[:self._n_horizon].copy()
        self._base_upper = self._row_upper[:self._n_horizon].copy()
        self._horizon_rows_index = np.arange(self._n_horizon, dtype=np.int32)
        self._col_lower, self._col_upper = self._lower[n_plan:], self._upper[n_plan:]
        self._v_cols = np.arange(self._x_off, dtype=np.int32)
        self._x0_rows = np.arange(n_x, dtype=np.int32)
        self._disc = ocp.gamma ** np.arange(N)
        self._disc_col = self._disc[:, None]
        self._GT = ocp.linear.G @ elim.T
        self._G_uc = ocp.linear.G @ elim.u_c
        self._B_uc = ocp.linear.B @ elim.u_c
        self._xN_cols = np.array([self._x_off + (N - 1) * n_x + i for i in ocp.terminal_idx],
                                 dtype=np.int32)
        self.n_variables = n_col
        self._n_initial = 0
        if self.terminal is not None:
            self._n_initial = len(initial_directions(len(self._xN_cols)))
            directions = self._directions
            self._set_directions(np.zeros((0, len(self._xN_cols))))
            for g in directions:
                self._add_cut(g)
            self.set_terminal(self.terminal)

    def _horizon_rows(self, n_col: int):
        """Return the dynamics, leftover equality and pivot-input rows and their bounds."""
        ocp, elim = self.ocp, self.elim
        N, n_x, n_v = ocp.N, ocp.n_x, self._n_v
        A, B = ocp.linear.A, ocp.linear.B
        eye_N = sparse.identity(N, format='csr')
        shift = sparse.eye(N, N, k=-1, format='csr')
        n_extra = n_col - N * (n_v + n_x)       # t and s: not in these rows

        def row_block(on_v, on_x):
            return sparse.hstack([on_v, on_x, sparse.csr_matrix((on_v.shape[0], n_extra))],
                                 format='csr')
        # x(k+1) - A x(k) - B T v(k) = B u_c (+ A x(0) for k = 0: per step)
        rows = [row_block(sparse.kron(eye_N, -(B @ elim.T)),
                          sparse.kron(eye_N, sparse.identity(n_x)) - sparse.kron(shift, A))]
        b_dyn = np.tile(B @ elim.u_c, N)
        lower, upper = [b_dyn], [b_dyn.copy()]
        if elim.E_rest.shape[0]:
            rows.append(row_block(sparse.kron(eye_N, elim.E_rest),
                                  sparse.csr_matrix((N * elim.E_rest.shape[0], N * n_x))))
            e = np.tile(elim.e_rest, N)
            lower.append(e)
            upper.append(e.copy())
        # u_lb <= u_c + T v <= u_ub for the eliminated inputs: one ranged row each
        piv = [j for j in elim.pivots
               if np.isfinite(ocp.u_lb[j]) or np.isfinite(ocp.u_ub[j])]
        self._piv = piv
        if piv:
            rows.append(row_block(sparse.kron(eye_N, elim.T[piv]),
                                  sparse.csr_matrix((N * len(piv), N * n_x))))
            lo = np.where(np.isfinite(ocp.u_lb[piv]), ocp.u_lb[piv] - elim.u_c[piv], -_INF)
            hi = np.where(np.isfinite(ocp.u_ub[piv]), ocp.u_ub[piv] - elim.u_c[piv], _INF)
            lower.append(np.tile(lo, N))
            upper.append(np.tile(hi, N))
        return rows, lower, upper

    def _column_bounds(self, n_col: int):
        """Return the column bounds: inputs ``v``, states ``x(1..N)``, ``t``, ``s``."""
        ocp, free = self.ocp, list(self.elim.free)
        N = ocp.N

        def finite(values, fill):
            return np.where(np.isfinite(values), values, fill)
        lower = np.concatenate([np.tile(finite(ocp.u_lb[free], -_INF), N),
                                np.tile(finite(ocp.x_lb, -_INF), N),
                                np.zeros(n_col - self._t_col)])
        upper = np.concatenate([np.tile(finite(ocp.u_ub[free], _INF), N),
                                np.tile(finite(ocp.x_ub, _INF), N),
                                np.full(n_col - self._t_col, _INF)])
        return lower, upper

    def _add_cut(self, g: np.ndarray) -> None:
        """Add the row ``t - g^T x(N) >= -g^T x_f`` (its bound set per step)."""
        cols = np.concatenate([[self._t_col], self._xN_cols]).astype(np.int32)
        values = np.concatenate([[1.0], -g])
        self._h.addRow(-_INF, _INF, len(cols), cols, values)
        self._set_directions(np.vstack([self._directions, g]))

    def _set_directions(self, directions: np.ndarray) -> None:
        """
        Keep the cut directions, and the rows whose bounds a step sets, with their bounds.

        The rows are those of ``x(0)`` (the first dynamics rows) and the cut rows, set in
        one call per step; the upper bounds of the cuts stay infinite.
        """
        self._directions = directions
        n_x, n_cuts = self.ocp.n_x, directions.shape[0]
        cut_rows = np.arange(self._cut_start, self._cut_start + n_cuts)
        self._step_rows = np.concatenate([self._x0_rows, cut_rows]).astype(np.int32)
        self._step_lower = np.empty(n_x + n_cuts)
        self._step_upper = np.full(n_x + n_cuts, _INF)

    def _drop_slack_cuts(self) -> None:
        """Delete the added cuts whose rows are basic (not binding) in the current basis."""
        status = self._h.getBasis().row_status
        first = self._cut_start + self._n_initial
        rows = [r for r in range(first, self._cut_start + self._directions.shape[0])
                if status[r] == highspy.HighsBasisStatus.kBasic]
        if rows:
            self._h.deleteRows(len(rows), np.array(rows, dtype=np.int32))
            keep = np.ones(self._directions.shape[0], dtype=bool)
            keep[np.array(rows) - self._cut_start] = False
            self._set_directions(self._directions[keep])

    # -- HorizonSolver ------------------------------------------------------------------

    def reset(self) -> None:
        """
        Forget the basis and the added cuts: the next solves are a fresh solver's.

        The LP is built again with the initial cut directions (the counters keep counting).
        """
        if self.terminal is not None:
            self._directions = initial_directions(len(self.ocp.terminal_idx))
        self._build()

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """
        Change ``tau``, ``rho`` and ``slack_penalty``: bounds and costs, no rebuild.

        A change between a hard (penalty 0) and a soft terminal constraint rebuilds the LP
        (the slack column and its row come or go); the cuts found so far are kept.
        """
        if self.terminal is None:
            raise ValueError('this solver was built without terminal ingredients')
        self.terminal = terminal
        if terminal.soft != self._soft:
            self._build()           # calls set_terminal again
            return
        h = self._h
        h.changeColCost(self._t_col, self.ocp.gamma ** self.ocp.N * terminal.rho)
        if self._soft:
            self._col_upper[self._t_col] = _INF
            self._row_upper[self._soft_row] = terminal.tau
            h.changeRowBounds(self._soft_row, -_INF, terminal.tau)
            h.changeColCost(self._s_col, terminal.slack_penalty)
        else:
            self._col_upper[self._t_col] = terminal.tau
        h.changeColBounds(self._t_col, 0.0, self._col_upper[self._t_col])

    def solve(self, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray] = None,
              warm_u: Optional[np.ndarray] = None) -> Plan:
        """
        Solve for state ``x``, data ``w(k..k+N-1)`` and centre ``x_f`` (see HorizonSolver).

        Every solve starts from the basis the previous one ended with, unless the solver
        was built with ``warm_start=False`` (``warm_u`` is not needed for that and is
        ignored). ``Plan.solve_s`` is the wall time of the updates
        and of all cut rounds; ``Plan.objective`` is ``V_N`` of the returned plan with the
        true norm.
        """
        ocp = self.ocp
        N, n_x = ocp.N, ocp.n_x
        x = np.asarray(x, dtype=float).reshape(n_x)
        w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)[:N]
        if w.shape[0] != N:
            raise ValueError(f'solve needs {N} rows of step data, got {w.shape[0]}')
        centre = None
        if self.terminal is not None:
            if x_f is None:
                raise ValueError('PG-MPC solve needs x_f')
            centre = np.asarray(x_f, dtype=float)[ocp.terminal_index]
        start = time.perf_counter()
        h = self._h
        if not self._warm_start:
            self._clear_basis()
        elif self._has_basis:
            self.warm_solves += 1
        costs = (self._disc_col * (w @ self._GT)).ravel()
        h.changeColsCost(len(self._v_cols), self._v_cols, costs)
        if ocp.varying_balance:
            b0 = self._set_balance_bounds(w) + ocp.linear.A @ x
        else:
            b0 = self._B_uc + ocp.linear.A @ x
        self._row_lower[:n_x] = self._row_upper[:n_x] = b0
        if centre is None:
            h.changeRowsBounds(n_x, self._x0_rows, b0, b0)
        else:
            self._set_step_bounds(b0, centre)
        status, t_gap = self._solve_with_cuts(centre, start)
        elapsed = time.perf_counter() - start
        if status != 'optimal':
            return failed_plan(status, N, n_x, ocp.n_u, elapsed)
        return self._plan(x, w, t_gap, elapsed)

    # -- solving ------------------------------------------------------------------------

    def _set_step_bounds(self, b0: np.ndarray, centre: np.ndarray) -> None:
        """Set ``x(0)``'s rows to ``b0`` and each cut ``t - g^T x(N) >= -g^T x_f``."""
        lower, upper, n_x = self._step_lower, self._step_upper, self.ocp.n_x
        lower[:n_x] = upper[:n_x] = b0
        np.negative(self._directions @ centre, out=lower[n_x:])
        self._h.changeRowsBounds(len(lower), self._step_rows, lower, upper)

    def _set_balance_bounds(self, w: np.ndarray) -> np.ndarray:
        """
        Set the bounds of each stage's rows that hold ``u_c(k) = u_c + K_u w(k)``.

        Returns ``B u_c(0)``, the part of the first dynamics rows that is not ``A x(0)``.
        """
        ocp, elim = self.ocp, self.elim
        n_x = ocp.n_x
        shift = w @ elim.K_u.T      # u_c(k) - u_c
        dyn = (shift @ ocp.linear.B.T).ravel()
        rest = (w @ elim.K_rest.T).ravel()
        piv = shift[:, self._piv].ravel()
        change = np.concatenate([dyn, rest, -piv])
        lower = self._base_lower + change
        upper = self._base_upper + change      # infinite bounds stay infinite
        self._row_lower[:self._n_horizon] = lower
        self._row_upper[:self._n_horizon] = upper
        self._h.changeRowsBounds(self._n_horizon, self._horizon_rows_index, lower, upper)
        return self._B_uc + dyn[:n_x]

    def _solve_with_cuts(self, centre: Optional[np.ndarray], start: float):
        """
        Run the simplex, adding tangent cuts until ``t`` is the norm to :data:`CUT_TOL`.

        Returns ``(status word, |x(N) - x_f| - t)`` (the gap 0 without a terminal norm).
        """
        for rounds in range(MAX_CUT_ROUNDS + 1):
            status = self._run(start)
            if status != 'optimal' or centre is None:
                return status, 0.0
            values = self._z
            diff = values[self._xN_cols] - centre
            distance = math.sqrt(float(diff @ diff))
            gap = distance - float(values[self._t_col])
            if gap <= CUT_TOL:
                return status, max(gap, 0.0)
            if rounds == MAX_CUT_ROUNDS:
                break
            g = diff / distance
            if self._directions.shape[0] - self._n_initial >= MAX_ADDED_CUTS:
                self._drop_slack_cuts()
            self._add_cut(g)
            self._h.changeRowBounds(self._h.getNumRow() - 1, -float(g @ centre), _INF)
            self.cuts_added += 1
            self.resolves += 1
        return 'max_iter', 0.0

    def _run(self, start: float) -> str:
        """
        Run HiGHS warm within the time left; on a failure, reinvert the basis, then go cold.

        A solve that HiGHS calls optimal but whose column values miss a row or column bound
        by more than :data:`RESIDUAL_TOL` (updates of the basis factors drift: measured
        1.3e-6 on random problems, above ``FEASIBILITY_TOL``) counts as failed: the same
        basis factorised afresh gives accurate values without a simplex iteration.
        """
        h = self._h
        status = 'numerical_error'
        for attempt in ('warm', 'reinvert', 'cold'):
            if attempt == 'reinvert':
                h.setBasis(h.getBasis())
                self.reinversions += 1
            elif attempt == 'cold':
                self._clear_basis()
                self.cold_retries += 1
            if self._time_limit is not None:
                left = self._time_limit - (time.perf_counter() - start)
                if left <= 0.0:
                    return 'time_limit'
                h.setOptionValue('time_limit', left)
            run_start = time.perf_counter()
            h.run()
            self.run_s += time.perf_counter() - run_start
            self._has_basis = True
            # one figure of the run's info: getInfo copies the whole record
            self.simplex_iterations += int(h.getInfoValue('simplex_iteration_count')[1])
            status = _model_status_word(h, h.getModelStatus(), self._bounded)
            if status == 'optimal':
                # the column values once per run, as an array: the cuts and the plan read them
                self._z = np.fromiter(h.getSolution().col_value, float, self.n_variables)
                if not self._bound_miss() <= RESIDUAL_TOL:      # NaN: values not finite
                    status = 'numerical_error'
            if status in ('optimal', 'infeasible', 'time_limit'):
                return status
        self._clear_basis()     # the next solve starts from scratch, not from this basis
        return status

    def _clear_basis(self) -> None:
        self._h.clearSolver()
        self._has_basis = False

    def _bound_miss(self) -> float:
        """
        Return how far the column values miss the bounds of the columns and plan rows.

        Negative when every value is strictly within its bounds; NaN when a value is not
        finite (NaN itself, or an infinity beside an infinite bound).
        """
        r = self._A_check @ self._z
        return float(np.maximum(self._lower - r, r - self._upper).max())

    def _plan(self, x: np.ndarray, w: np.ndarray, t_gap: float, elapsed: float) -> Plan:
        """Return the plan of the optimal LP solution in the solver."""
        ocp, elim = self.ocp, self.elim
        N, n_x = ocp.N, ocp.n_x
        h = self._h
        z = self._z
        v = z[:self._x_off].reshape(N, self._n_v)
        offsets = stage_offsets(elim, w) if ocp.varying_balance else elim.u_c[None, :]
        u = offsets + v @ elim.T.T
        xs = np.empty((N + 1, n_x))
        xs[0] = x
        xs[1:] = z[self._x_off:self._x_off + N * n_x].reshape(N, n_x)
        objective = float(h.getObjectiveValue()) + offset_cost(ocp, self._disc, w, offsets,
                                                               self._G_uc)
        if self.terminal is not None:
            objective += ocp.gamma ** N * self.terminal.rho * t_gap
        if not math.isfinite(objective):        # z is finite: _bound_miss checked it
            return failed_plan('numerical_error', N, n_x, ocp.n_u, elapsed)
        slack = max(0.0, float(z[self._s_col])) if self._soft else 0.0
        return Plan(ok=True, status='optimal', u=u, x=xs, objective=objective, solve_s=elapsed,
                    terminal_slack=slack)
