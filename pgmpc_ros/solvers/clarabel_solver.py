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
Production horizon solver: Clarabel called directly on a fixed sparsity pattern.

The same problem as :class:`~pgmpc_ros.solvers.cvxpy_solver.CvxpySolver` (paper, eq.
(pgmpc)), written once as the conic program ``min q^T z`` s.t. ``b - A z in K`` and, per
step, only updated in ``q`` (prices, ``rho``) and ``b`` (``x``, ``x_f``, ``tau``) with
``solver.update(q=..., b=...)``: no modelling layer, no canonicalisation, no new symbolic
factorisation. What it does differently from the reference formulation, and why:

* **Inputs eliminated** (:mod:`pgmpc_ros.solvers.elimination`): ``u = u_c + T v`` with
  the free inputs ``v`` as the only input variables, so ``E u = e`` holds to round-off by
  construction; each step sets the right-hand sides a varying balance moves.
* **Redundant rows dropped.** Input bound rows that the other input constraints imply are
  dropped (``u1 <= 100``, ``u4 <= 100``, ``u5 <= 100``;
  :func:`~pgmpc_ros.solvers.elimination.input_rows`), and so are infinite bounds: 7 rows
  per step of 10.
* **Banded KKT system.** The states stay sparse variables (``x+ = A x + B u`` as equality
  rows), so the KKT system is banded and one interior-point iteration costs O(N); cold,
  the iteration count grows slowly with ``N`` (about 15 at ``N <= 96``, 18 at 192 and 20
  at 384 in ``pgmpc_bench``), which the warm start below takes back. The states are
  scaled to the input range (:func:`variable_scaling`).
* **Cones.** ``t >= |x(N) - x_f|`` and ``|x(N) - x_f| <= tau`` are one second-order cone
  each; ``tau`` enters ``b`` only and ``rho`` enters ``q`` only, so ``set_terminal`` is a
  data update as well.
* **Soft terminal constraint.** With ``slack_penalty > 0`` one column is added, the slack
  ``s`` with ``slack_penalty`` in ``q``, and the second cone is replaced by the two rows
  ``t <= tau + s`` and ``s >= 0``: with ``t >= |x(N) - x_f|`` that is
  ``|x(N) - x_f| <= tau + s`` (``t`` is the distance at the optimum since ``rho > 0``),
  without two cones active on the same vector. A hard constraint has no slack column, so
  its problem is exactly the one without the option; a change between hard and soft in
  ``set_terminal`` rebuilds the solver. Soft problems use tighter stopping rules
  (:data:`SOFT_SETTINGS`).
* **Cost scale.** A cost vector whose price entries exceed :data:`COST_MAX` (prices in
  EUR/MWh instead of EUR/kWh) is divided down to it for the solve and the objective
  multiplied back: Clarabel's stopping criteria are relative, and unscaled prices 100x the
  example's gave "optimal" plans outside the constraints by more than the controller
  accepts. Only the price entries decide the scale (a large slack penalty must not divide
  them down); the example's prices are not touched. ``test_clarabel_solver.py`` runs
  standard MPC at 100x and 1e6x the prices without a fallback.
* **Settings.** Presolve is off (data updates need the original rows) and iterative
  refinement is off (:data:`PRODUCTION_SETTINGS`: it roughly doubles the cost per
  iteration on these banded problems without changing the solution beyond tolerance).
* **Warm start.** From ``N >= WARM_START_MIN_N`` on, a solve that continues a run (the
  controller passes the candidate ``zeta`` as ``warm_u``) is warm-started. Clarabel takes
  no initial point, but it computes its own as a least-squares fit of the constraint rows
  and measures its steps in their scale: each input and state bound row is scaled by
  ``sqrt(z / s)`` of the previous solution, one step on (:func:`warm_row_weights`). That
  leaves the feasible set, the objective and the central path as they are and maps the
  previous optimum to its Nesterov-Todd scaling point, so the solve starts near the
  shifted plan. It costs a data update of ``A`` (same pattern) per step, which does not
  pay at short horizons (see :data:`WARM_START_MIN_N`). A warm solve that does not end
  ``Solved`` is solved again cold, unless it ran out of time: with a time limit the cold
  solve gets only the time the warm one left. The candidate's values are not used (they
  warm-start only the CasADi/IPOPT path).
* **Ties.** The horizon problem is an LP with ties (equal prices on different days), so a
  warm and a cold solve may return different optimal plans of the same cost (objectives
  within about 3e-8 relative): from ``WARM_START_MIN_N`` on, a plan depends on the
  previous solve as well as on ``(x, w, x_f)``. Either is an optimum of the paper's
  problem, which is all its guarantees ask of a solve. ``test_warm_start.py`` checks the
  optima, the iteration saving, the threshold and the cold re-solve.
"""

import time
from typing import Optional

import clarabel
import numpy as np
from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients
from pgmpc_ros.core.solver import failed_plan, Plan
from pgmpc_ros.solvers.elimination import (eliminate_inputs, input_rows, InputElimination,
                                           offset_cost, stage_offsets)
from scipy import sparse

#: Clarabel status -> the status word the cvxpy reference reports for it.
STATUS_WORDS = {
    'Solved': 'optimal',
    'AlmostSolved': 'optimal_inaccurate',
    'PrimalInfeasible': 'infeasible',
    'AlmostPrimalInfeasible': 'infeasible_inaccurate',
    'DualInfeasible': 'unbounded',
    'AlmostDualInfeasible': 'unbounded_inaccurate',
    'MaxTime': 'time_limit',
    'MaxIterations': 'max_iter',
    'NumericalError': 'numerical_error',
    'InsufficientProgress': 'insufficient_progress',
}
_OK = ('optimal', 'optimal_inaccurate')

#: Settings of the production path (measured by ``pgmpc_bench``): iterative refinement of
#: the KKT solves roughly doubles the cost per interior-point iteration on these banded
#: problems and does not change the solution beyond the solver tolerance.
PRODUCTION_SETTINGS = {'iterative_refinement_enable': False}
#: Tighter stopping rules with a soft terminal constraint: a used slack can make the penalty
#: term dominate the objective by orders of magnitude, and Clarabel's relative stopping
#: rules then leave state residuals above the core's feasibility tolerance (measured: up to
#: 4e-5 with penalties 1e2..1e4 and slacks of thousands); these keep them below 1e-6 for
#: about 10% more time per solve. Explicit ``settings`` win.
SOFT_SETTINGS = {'tol_feas': 1e-10, 'tol_gap_abs': 1e-10, 'tol_gap_rel': 1e-10}
#: Horizons from which a continuing solve is warm-started (:func:`warm_row_weights`).
#: Measured by ``pgmpc_bench --horizons 64,96,128,160,192`` (its warm-start table: both on
#: the same problems): warm saves iterations at every N (15 -> 13 at N = 64 and 96, 17 ->
#: 14 at 128, 19 -> 12 at 160, 18 -> 9 at 192), but up to N = 128 the data update of ``A``
#: it needs costs as much or more (1.11x, 1.03x and 1.03x the cold time at 64, 96 and
#: 128); from 160 on it pays (0.78x; 0.74x at 192).
WARM_START_MIN_N = 160
#: :func:`warm_row_weights`: slacks and multipliers below this count as this (scaled units).
WARM_FLOOR = 3e-2
#: :func:`warm_row_weights`: weights stay within this factor of their geometric mean.
WARM_CAP = 1e3
#: Largest price entry of ``q`` handed to Clarabel; a larger cost vector is divided so that
#: its price part is at most this (``rho`` and the slack penalty with it).
#: Clarabel's stopping criteria are relative to the data: with undivided prices 100x the
#: example's (EUR/MWh instead of EUR/kWh) it returns "optimal" plans outside the constraints
#: by up to 5e-6 kWh, more than the controller accepts (``FEASIBILITY_TOL``), and standard
#: MPC falls back to the policy at 19 of 1152 steps (378 at 1e6x). Dividing the cost by a
#: positive number leaves the optimum as it is; the example's prices (``|q| < 4``) are not
#: touched.
COST_MAX = 10.0


def variable_scaling(ocp: EconomicOCP, elim: InputElimination):
    """
    Return the column scales ``(d_v, d_x, d_t)``: the solver works on ``z / d``.

    ``d_x = sqrt(range(x) / mean range(v))`` brings the states half-way (in log scale) to
    the units of the inputs (in the example ``x1 / 4.9`` and ``x2 / 18.3``) and ``t``
    is scaled like the states it bounds. Clarabel's own equilibration leaves much of the
    1e4:1 spread between battery energies and input rates in place; this cuts the
    interior-point iterations (full-horizon problem of 11520 steps: 173 -> 74). Scaling
    all the way (``d_x = range(x) / mean range(v)``) saves a few more iterations but
    leaves state residuals of ~1e-6 in energy units, the core's feasibility tolerance.
    """
    free = list(elim.free)
    ranges = ocp.u_ub[free] - ocp.u_lb[free]
    finite = ranges[np.isfinite(ranges) & (ranges > 0.0)]
    ref = float(np.mean(finite)) if finite.size else 1.0
    x_range = ocp.x_ub - ocp.x_lb
    d_x = np.sqrt(np.where(np.isfinite(x_range) & (x_range > 0.0), x_range / ref, 1.0))
    d_t = float(np.mean(d_x[list(ocp.terminal_idx)])) if ocp.terminal_idx else 1.0
    return np.ones(len(free)), d_x, d_t


def warm_row_weights(previous, steps: int, floor: float = WARM_FLOOR,
                     cap: float = WARM_CAP) -> np.ndarray:
    """
    Return weights ``r`` of the bound rows from the previous solution, one step on.

    ``previous`` holds ``(s, z)``, the slacks and multipliers of the previous solve, for
    each block of bound rows (inputs, states); a block is ``steps`` parts of equal size in
    step order. The rows of step ``k + 1`` become those of step ``k``; the last step keeps
    its rows. Then

        ``r = sqrt(max(z, floor) / max(s, floor))``,

    over all blocks, divided by its geometric mean and clipped to ``[1 / cap, cap]``.

    Scaling the rows ``b_i - a_i^T z >= 0`` by ``r_i > 0`` changes neither the feasible set
    nor the central path (the barrier ``-sum log(r_i s_i)`` moves by a constant). It
    changes where Clarabel starts (its initial point is a least-squares fit of the scaled
    rows) and how it measures steps: with these weights the previous solution's slack and
    multiplier become ``sqrt(s_i z_i)`` in every row, its Nesterov-Todd scaling point. The
    bounds active at the previous optimum weigh most, so the solve starts near the
    previous plan shifted by one step, which is the candidate ``zeta`` up to its last step.
    """
    parts = []
    for s, z in previous:
        s = np.asarray(s, dtype=float).reshape(steps, -1)
        z = np.asarray(z, dtype=float).reshape(steps, -1)
        s = np.vstack([s[1:], s[-1:]])
        z = np.vstack([z[1:], z[-1:]])
        parts.append(np.sqrt(np.maximum(z, floor) / np.maximum(s, floor)).ravel())
    r = np.concatenate(parts)
    r /= np.exp(np.mean(np.log(r)))
    return np.clip(r, 1.0 / cap, cap)


class ClarabelSolver:
    """
    The horizon problem as one fixed conic program, updated in place each step.

    Parameters
    ----------
    ocp : EconomicOCP
        A problem with linear structure.
    terminal : TerminalIngredients or None
        PG-MPC terminal ingredients; None gives the standard economic MPC problem.
    time_limit : float or None
        Clarabel's ``time_limit`` in seconds (None: no limit).
    settings : dict, optional
        More Clarabel settings (attribute names of ``clarabel.DefaultSettings``).
    warm_start_min_n : int or None
        Horizon from which continuing solves are warm-started; None: never.

    Attributes
    ----------
    warm_solves, warm_fallbacks : int
        Solves that were warm-started, and those of them solved again cold.

    """

    def __init__(self, ocp: EconomicOCP, terminal: Optional[TerminalIngredients] = None,
                 time_limit: Optional[float] = None, settings: Optional[dict] = None,
                 warm_start_min_n: Optional[int] = WARM_START_MIN_N):
        if ocp.linear is None:
            raise ValueError('the clarabel solver needs a problem with linear structure')
        self.ocp = ocp
        self.terminal = terminal
        self.elim = eliminate_inputs(ocp)
        self._extra = dict(settings or {})
        self._time_limit = time_limit
        self._warm = warm_start_min_n is not None and ocp.N >= warm_start_min_n
        self.warm_solves = 0
        self.warm_fallbacks = 0
        self._build(self._extra, time_limit)

    # -- construction -------------------------------------------------------------------

    def _build(self, extra: dict, time_limit: Optional[float]) -> None:
        """Build the conic program and the Clarabel solver that holds it."""
        ocp, elim = self.ocp, self.elim
        N, n_x = ocp.N, ocp.n_x
        A, B = ocp.linear.A, ocp.linear.B
        n_v = elim.T.shape[1]
        self._n_v = n_v
        self._x_off = N * n_v
        self._soft = self.terminal is not None and self.terminal.soft
        n_extra = (1 if self.terminal is not None else 0) + (1 if self._soft else 0)
        n_z = N * (n_v + n_x) + n_extra
        self._t_col = N * (n_v + n_x)
        self._s_col = self._t_col + 1 if self._soft else None
        blocks, b_parts, cones = self._dynamics_and_bound_rows()
        rows = sum(blk.shape[0] for blk in blocks)
        A_c = sparse.vstack(blocks, format='csr')
        d_v, d_x, d_t = variable_scaling(ocp, elim)
        self._D = np.concatenate([np.tile(d_v, N), np.tile(d_x, N), np.full(n_extra, d_t)])
        if self.terminal is not None:
            A_c = sparse.hstack([A_c, sparse.csr_matrix((rows, n_extra))], format='csr')
            A_c = self._add_terminal_rows(A_c, rows, n_z, b_parts, cones)
        self._b = np.concatenate(b_parts)
        self._q = np.zeros(n_z)
        self._Ax0 = A
        self._B_uc = B @ elim.u_c
        # Per step only these change: q (prices, rho) and b rows of x(0), x_f and tau.
        self._disc = ocp.gamma ** np.arange(N)
        self._GT = ocp.linear.G @ elim.T
        self._G_uc = ocp.linear.G @ elim.u_c
        self._b_rows = list(range(n_x))
        if ocp.varying_balance:     # the balance rows of every stage follow w as well
            self._b_rows = list(range(self._bound_span.start + N * self._h_u.shape[0]))
        if self.terminal is not None:
            # x_f in the first cone, tau, and x_f in the second cone (hard only).
            last = self._tau_row + (0 if self._soft else self._n_t)
            self._b_rows += list(range(self._row_soc + 1, last + 1))
        settings = self._clarabel_settings(extra, time_limit)
        P = sparse.csc_matrix((n_z, n_z))
        A_c = (A_c @ sparse.diags(self._D)).tocsc()
        A_c.sort_indices()
        self._A = A_c if self._warm else None     # unscaled values, for warm starts only
        self._A_scaled = False    # whether the solver holds A with warm row weights
        self._previous = None     # (s, z) of the bound rows of the last solve, if solved
        self._settings = settings
        self._solver = clarabel.DefaultSolver(P, self._q, A_c, self._b, cones, settings)
        if not self._solver.is_data_update_allowed():
            raise RuntimeError('clarabel does not allow data updates with these settings')
        self.n_variables, self.n_constraints = n_z, A_c.shape[0]
        if self.terminal is not None:
            self.set_terminal(self.terminal)

    def _dynamics_and_bound_rows(self):
        """
        Return ``(blocks, b_parts, cones)`` of the dynamics, leftover equalities and bounds.

        Sets the row span of the bounds (inputs, then states, in step order) that warm
        starts weight.
        """
        ocp, elim = self.ocp, self.elim
        N, n_x, n_v = ocp.N, ocp.n_x, self._n_v
        A, B = ocp.linear.A, ocp.linear.B
        eye_N = sparse.identity(N, format='csr')
        shift = sparse.eye(N, N, k=-1, format='csr')
        blocks, b_parts, cones = [], [], []
        # Dynamics x(k+1) - A x(k) - B T v(k) = B u_c (+ A x(0) for k = 0): zero cone.
        blocks.append(sparse.hstack([sparse.kron(eye_N, -(B @ elim.T)),
                                     sparse.kron(eye_N, sparse.identity(n_x))
                                     - sparse.kron(shift, A)]))
        b_parts.append(np.tile(B @ elim.u_c, N))
        n_eq = N * n_x
        if elim.E_rest.shape[0]:
            blocks.append(sparse.hstack([sparse.kron(eye_N, elim.E_rest),
                                         sparse.csr_matrix((N * elim.E_rest.shape[0],
                                                            N * n_x))]))
            b_parts.append(np.tile(elim.e_rest, N))
            n_eq += N * elim.E_rest.shape[0]
        cones.append(clarabel.ZeroConeT(n_eq))
        # Input and state bounds: non-negative cone.
        G_u, h_u, S_u = input_rows(ocp, elim)
        sel = [np.isfinite(ocp.x_ub), np.isfinite(ocp.x_lb)]
        G_x = np.vstack([np.eye(n_x)[sel[0]], -np.eye(n_x)[sel[1]]])
        h_x = np.concatenate([ocp.x_ub[sel[0]], -ocp.x_lb[sel[1]]])
        blocks.append(sparse.hstack([sparse.kron(eye_N, G_u),
                                     sparse.csr_matrix((N * G_u.shape[0], N * n_x))]))
        blocks.append(sparse.hstack([sparse.csr_matrix((N * G_x.shape[0], N * n_v)),
                                     sparse.kron(eye_N, G_x)]))
        b_parts += [np.tile(h_u, N), np.tile(h_x, N)]
        cones.append(clarabel.NonnegativeConeT(N * (G_u.shape[0] + G_x.shape[0])))
        rows = sum(blk.shape[0] for blk in blocks)
        # The bound rows of the inputs, then of the states, in step order (warm starts):
        # one span, and the blocks in it.
        self._bound_span = slice(n_eq, rows)
        # the rows whose right-hand side follows the step data when the balance does
        self._b_dyn, self._n_rest, self._h_u = b_parts[0].copy(), elim.E_rest.shape[0], h_u
        self._u_shift = S_u @ elim.K_u      # h(k) = h_u - S K_u w(k)
        self._bound_blocks = (slice(0, N * G_u.shape[0]), slice(N * G_u.shape[0], rows - n_eq))
        return blocks, b_parts, cones

    def _add_terminal_rows(self, A_c, rows: int, n_z: int, b_parts: list, cones: list):
        """
        Return ``A_c`` with the rows of ``t >= |x(N) - x_f|`` and of the terminal region.

        Appends their parts of ``b`` and their cones, and sets the row indices that
        :meth:`set_terminal` and :meth:`solve` update.
        """
        ocp, N, n_x = self.ocp, self.ocp.N, self.ocp.n_x
        idx = list(ocp.terminal_idx)
        n_t = len(idx)
        cols = [self._x_off + (N - 1) * n_x + i for i in idx]
        sel_N = sparse.csr_matrix((np.full(n_t, -1.0), (np.arange(n_t), cols)),
                                  shape=(n_t, n_z))
        t_row = sparse.csr_matrix(([-1.0], ([0], [self._t_col])), shape=(1, n_z))
        # (t, x(N) - x_f) in SOC, then the region:
        self._row_soc = rows
        self._n_t = n_t
        self._tau_row = rows + 1 + n_t
        if self._soft:
            # tau + s - t >= 0 and s >= 0. With t >= |x(N) - x_f| this is the region
            # |x(N) - x_f| <= tau + s (t = |x(N) - x_f| at the optimum, rho > 0); a
            # second cone on the same vector would be degenerate once the slack is used.
            s_col = self._s_col
            region = [sparse.csr_matrix(([1.0, -1.0], ([0, 0], [self._t_col, s_col])),
                                        shape=(1, n_z)),
                      sparse.csr_matrix(([-1.0], ([0], [s_col])), shape=(1, n_z))]
            cones += [clarabel.SecondOrderConeT(1 + n_t), clarabel.NonnegativeConeT(2)]
            b_parts += [np.zeros(1 + n_t), np.zeros(2)]
        else:
            # (tau, x(N) - x_f) in SOC.
            region = [sparse.csr_matrix((1, n_z)), sel_N]
            cones += [clarabel.SecondOrderConeT(1 + n_t), clarabel.SecondOrderConeT(1 + n_t)]
            b_parts += [np.zeros(1 + n_t), np.zeros(1 + n_t)]
        return sparse.vstack([A_c, t_row, sel_N] + region, format='csr')

    def _clarabel_settings(self, extra: dict, time_limit: Optional[float]):
        """Return Clarabel's settings: fixed pattern, production, soft and ``extra`` ones."""
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.presolve_enable = False          # data updates need the original rows
        settings.input_sparse_dropzeros = False   # keep the pattern fixed
        if time_limit is not None:
            settings.time_limit = float(time_limit)
        soft_settings = SOFT_SETTINGS if self._soft else {}
        for key, value in {**PRODUCTION_SETTINGS, **soft_settings, **extra}.items():
            setattr(settings, key, value)
        return settings

    # -- HorizonSolver ------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the previous solution: the next solve is not warm-started."""
        self._previous = None

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """
        Change ``tau`` (in ``b``), ``rho`` and ``slack_penalty`` (in ``q``).

        A data update, no rebuild; except that a change between a hard (penalty 0) and a
        soft terminal constraint rebuilds the solver (the slack column comes or goes).
        """
        if self.terminal is None:
            raise ValueError('this solver was built without terminal ingredients')
        self.terminal = terminal
        if terminal.soft != self._soft:
            self._build(self._extra, self._time_limit)   # calls set_terminal again
            return
        self._b[self._tau_row] = terminal.tau
        self._q[self._t_col] = self.ocp.gamma ** self.ocp.N * terminal.rho
        if self._soft:
            self._q[self._s_col] = terminal.slack_penalty

    def solve(self, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray] = None,
              warm_u: Optional[np.ndarray] = None) -> Plan:
        """
        Solve for state ``x``, data ``w(k..k+N-1)`` and centre ``x_f`` (see HorizonSolver).

        ``warm_u`` (the candidate ``zeta``) marks a solve that continues a run: from
        ``N >= WARM_START_MIN_N`` on it is then warm-started from the previous solve (see
        :func:`warm_row_weights`; its values are not used beyond that). ``Plan.solve_s`` is
        the wall time of the weights, ``update`` and ``solve`` (both solves of a warm
        start solved again cold). A warm solve that does not end ``Solved`` is solved again
        cold, unless it ran out of time (with a time limit, the cold solve gets the time
        that is left).
        """
        ocp, elim = self.ocp, self.elim
        N, n_x, n_v = ocp.N, ocp.n_x, self._n_v
        x = np.asarray(x, dtype=float).reshape(n_x)
        w = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)[:N]
        if w.shape[0] != N:
            raise ValueError(f'solve needs {N} rows of step data, got {w.shape[0]}')
        q, b = self._q, self._b
        # q(v(k)) = gamma^k T^T G^T w(k), the cost of u(k) = u_c + T v(k) less a constant.
        q[:self._x_off] = (self._disc[:, None] * (w @ self._GT)).ravel()
        if ocp.varying_balance:
            self._set_balance_rows(w)
        else:
            b[:n_x] = self._B_uc
        b[:n_x] += self._Ax0 @ x
        if self.terminal is not None:
            if x_f is None:
                raise ValueError('PG-MPC solve needs x_f')
            centre = np.asarray(x_f, dtype=float)[ocp.terminal_index]
            start_t = self._row_soc + 1
            b[start_t:start_t + self._n_t] = -centre
            if not self._soft:
                b[self._tau_row + 1:self._tau_row + 1 + self._n_t] = -centre
        start = time.perf_counter()
        previous, self._previous = self._previous, None
        weights = None
        if self._warm and warm_u is not None and previous is not None:
            weights = np.ones(b.shape[0])
            weights[self._bound_span] = warm_row_weights(previous, N)
            self.warm_solves += 1
        # by the prices' part only: a large slack penalty must not divide the prices down
        q_max = float(np.max(np.abs(q[:self._x_off]), initial=0.0))
        cost_scale = q_max / COST_MAX if q_max > COST_MAX else 1.0
        q_scaled = q * (self._D / cost_scale) if cost_scale != 1.0 else q * self._D
        solution = self._solve_scaled(q_scaled, b, weights)
        word = str(solution.status).split('.')[-1]
        if weights is not None and word not in ('Solved', 'MaxTime'):
            again = self._solve_again_cold(q_scaled, b, start)
            if again is not None:
                self.warm_fallbacks += 1
                weights, solution = None, again
                word = str(solution.status).split('.')[-1]
        status = STATUS_WORDS.get(word, str(solution.status).lower())
        if self._warm and status in _OK:
            self._previous = self._bound_solution(solution, weights)
        elapsed = time.perf_counter() - start
        z = np.asarray(solution.x, dtype=float)
        if status not in _OK or z.shape[0] != q.shape[0] or not np.all(np.isfinite(z)):
            self._previous = None
            return failed_plan(status, N, n_x, ocp.n_u, elapsed)
        z = z * self._D
        v = z[:self._x_off].reshape(N, n_v)
        offsets = stage_offsets(elim, w) if ocp.varying_balance else elim.u_c[None, :]
        u = offsets + v @ elim.T.T
        xs = np.vstack([x[None, :], z[self._x_off:self._x_off + N * n_x].reshape(N, n_x)])
        with np.errstate(over='ignore', invalid='ignore'):   # checked just below
            objective = (float(solution.obj_val) * cost_scale
                         + offset_cost(ocp, self._disc, w, offsets, self._G_uc))
        if not np.isfinite(objective):      # prices near the float range: no finite cost
            self._previous = None
            return failed_plan('numerical_error', N, n_x, ocp.n_u, elapsed)
        slack = max(0.0, float(z[self._s_col])) if self._soft else 0.0
        return Plan(ok=True, status=status, u=u, x=xs, objective=objective, solve_s=elapsed,
                    terminal_slack=slack)

    def _set_balance_rows(self, w: np.ndarray) -> None:
        """Set ``b`` of each stage's dynamics, leftover equality and input rows from ``w``."""
        ocp, elim, b = self.ocp, self.elim, self._b
        N, n_x = ocp.N, ocp.n_x
        shift = w @ elim.K_u.T      # u_c(k) - u_c
        b[:N * n_x] = self._b_dyn + (shift @ ocp.linear.B.T).ravel()
        n_rest = N * self._n_rest
        if n_rest:
            b[N * n_x:N * n_x + n_rest] = np.tile(elim.e_rest, N) + (w @ elim.K_rest.T).ravel()
        start = self._bound_span.start
        n_h = N * self._h_u.shape[0]
        b[start:start + n_h] = np.tile(self._h_u, N) - (w @ self._u_shift.T).ravel()

    def _bound_solution(self, solution, weights: Optional[np.ndarray]) -> tuple:
        """Return ``(s, z)`` of each block of bound rows, unscaled: ``s / r`` and ``z r``."""
        span = self._bound_span
        s = np.array(solution.s[span])
        z = np.array(solution.z[span])
        if weights is not None:
            s /= weights[span]
            z *= weights[span]
        return tuple((s[block], z[block]) for block in self._bound_blocks)

    def _solve_again_cold(self, q: np.ndarray, b: np.ndarray, start: float):
        """
        Solve cold after a warm solve that did not end ``Solved``, within the time left.

        Returns None when the time limit is used up. With a time limit the cold solve gets
        what the warm one left of it (a settings update, undone afterwards).
        """
        if self._time_limit is None:
            return self._solve_scaled(q, b, None)
        left = self._time_limit - (time.perf_counter() - start)
        if left <= 0.0:
            return None
        self._settings.time_limit = left
        self._solver.update(settings=self._settings)
        try:
            return self._solve_scaled(q, b, None)
        finally:
            self._settings.time_limit = float(self._time_limit)
            self._solver.update(settings=self._settings)

    def _solve_scaled(self, q: np.ndarray, b: np.ndarray, weights: Optional[np.ndarray]):
        """Update ``q``, ``b`` (and ``A`` with row ``weights``, None: unscaled); solve."""
        # A goes in as the values of its fixed pattern (a list: cheapest for the binding).
        if weights is None:
            if self._A_scaled:
                self._solver.update(q=q, b=b.tolist(), A=self._A.data.tolist())
                self._A_scaled = False
            else:
                self._solver.update(q=q, b=(self._b_rows, b[self._b_rows].tolist()))
        else:
            self._solver.update(q=q, b=(b * weights).tolist(),
                                A=(self._A.data * weights[self._A.indices]).tolist())
            self._A_scaled = True
        return self._solver.solve()
