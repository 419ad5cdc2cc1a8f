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
The inputs of a horizon program written through the balance: ``u = u_c + T v``.

The equalities ``E u = e`` are eliminated through pivot columns (:func:`eliminate_inputs`;
in the energy example ``u1 = E_ref - u4 - u5``), so ``u = u_c + T v`` with the free inputs
``v`` as the only input variables; ``E u = e`` then holds to round-off by construction.
This is the formulation, not a restoration: the controllers apply a plan's first input
through :func:`~pgmpc_ros.core.problem.exact_input`, the package's one restoration of the
bounds and ``E u = e``, which removes the solver's round-off on the bounds. When the
balance of stage ``k`` is ``E u = e + D w(k)`` the offset is per stage,
``u_c(k) = u_c + K_u w(k)`` (:func:`stage_offsets`), and each step sets the right-hand
sides that hold it (dynamics, leftover equalities, input bounds) from the horizon's ``w``.
:func:`input_rows` gives the input bounds in ``v`` without the rows the others imply, and
:func:`offset_cost` the cost of ``u_c(k)``, which is not in the program.

Both direct backends (:mod:`~pgmpc_ros.solvers.clarabel_solver`,
:mod:`~pgmpc_ros.solvers.highs_solver`) build their program on it.
"""

from dataclasses import dataclass

import numpy as np
from pgmpc_ros.core.problem import EconomicOCP

_PIVOT_TOL = 1e-9


@dataclass(frozen=True)
class InputElimination:
    """
    The inputs written as ``u = u_c + T v`` with ``E u = e`` for every free ``v``.

    Attributes
    ----------
    T : numpy.ndarray
        Shape ``(n_u, n_v)``; the rows of the free columns form an identity.
    u_c : numpy.ndarray
        Shape ``(n_u,)``; zero in the free columns.
    free : tuple of int
        Input components kept as variables ``v``.
    pivots : tuple of int
        Input components eliminated through ``E u = e``.
    E_rest, e_rest : numpy.ndarray
        Equalities that could not be eliminated, in terms of ``v`` (``E_rest v = e_rest``).
    K_u, K_rest : numpy.ndarray
        How the step data move ``u_c`` and ``e_rest`` when the balance is
        ``E u = e + D w(k)``: at step ``k`` they are ``u_c + K_u w(k)`` and
        ``e_rest + K_rest w(k)`` (zero with ``D = 0``). Shapes ``(n_u, n_w)`` and
        ``(len(e_rest), n_w)``.

    """

    T: np.ndarray
    u_c: np.ndarray
    free: tuple
    pivots: tuple
    E_rest: np.ndarray
    e_rest: np.ndarray
    K_u: np.ndarray
    K_rest: np.ndarray


def eliminate_inputs(ocp: EconomicOCP) -> InputElimination:
    """
    Eliminate ``E u = e`` through pivot columns where ``E`` allows it.

    Gauss-Jordan elimination on ``[E | e | D]``; each row's pivot is the column that keeps the
    reduced problem sparsest: one that does not enter the dynamics (zero column of ``B``),
    then the fewest non-zeros in ``E``, then the largest entry. If ``E`` has dependent rows
    that are consistent they are dropped; an inconsistent ``E u = e`` is kept as equality
    rows so that the solver reports it infeasible.
    """
    n_u = ocp.n_u
    # the columns of D go through the same row operations as e: e + D w(k) is reduced
    # as e and D are, and the columns of E and e see exactly the operations they saw alone
    M = np.hstack([np.array(ocp.E, float), np.array(ocp.e, float)[:, None],
                   np.array(ocp.D, float)])
    B = ocp.linear.B
    in_dynamics = np.any(B != 0.0, axis=0)
    pivots, rest = [], []
    scale = max(1.0, float(np.max(np.abs(M[:, :n_u]), initial=0.0)))
    for r in range(M.shape[0]):
        row = M[r, :n_u]
        cand = [j for j in range(n_u) if abs(row[j]) > _PIVOT_TOL * scale]
        if not cand:
            if np.any(np.abs(M[r, n_u:]) > _PIVOT_TOL * scale):
                rest.append(r)          # 0 = e_r != 0: kept, the solver reports infeasible
            continue
        j = min(cand, key=lambda c: (bool(in_dynamics[c]),
                                     int(np.count_nonzero(np.abs(M[:, c]) > _PIVOT_TOL)),
                                     -abs(row[c])))
        M[r] = M[r] / M[r, j]
        for other in range(M.shape[0]):
            if other != r and M[other, j] != 0.0:
                M[other] = M[other] - M[other, j] * M[r]
        pivots.append((r, j))
    pivot_cols = [j for _, j in pivots]
    free = tuple(j for j in range(n_u) if j not in pivot_cols)
    T = np.zeros((n_u, len(free)))
    u_c = np.zeros(n_u)
    K_u = np.zeros((n_u, ocp.n_w))
    for col, j in enumerate(free):
        T[j, col] = 1.0
    for r, j in pivots:
        T[j] = -M[r, list(free)]
        u_c[j] = M[r, n_u]
        K_u[j] = M[r, n_u + 1:]
    E_rest = M[rest][:, list(free)] if rest else np.zeros((0, len(free)))
    e_rest = M[rest, n_u] if rest else np.zeros(0)
    K_rest = M[rest, n_u + 1:] if rest else np.zeros((0, ocp.n_w))
    return InputElimination(T=T, u_c=u_c, free=free, pivots=tuple(pivot_cols),
                            E_rest=E_rest, e_rest=e_rest, K_u=K_u, K_rest=K_rest)


def stage_offsets(elim: InputElimination, w: np.ndarray) -> np.ndarray:
    r"""
    Return ``u_c(k)`` of each stage, one row per row of ``w``: the inputs at ``v = 0``.

    .. math::

        u(k) = u_c(k) + T v(k), \qquad u_c(k) = u_c + K_u w(k),

    so that ``E u(k) = e + D w(k)`` for every ``v(k)``.
    """
    return elim.u_c[None, :] + np.asarray(w, dtype=float) @ elim.K_u.T


def input_rows(ocp: EconomicOCP, elim: InputElimination):
    """
    Return ``(G, h, S)``: ``G v <= h`` is ``u_lb <= u_c + T v <= u_ub`` without redundant rows.

    ``S`` (one row per row of ``G``, ``n_u`` columns) holds the sign of the input each row
    bounds, so that a stage whose offset is ``u_c + K_u w(k)`` (:func:`stage_offsets`) has the
    right-hand side ``h - S K_u w(k)``. Infinite bounds give no row. A row is redundant when
    the other rows (and the equalities that could not be eliminated) already imply it:
    ``max g_i v`` over them, a small LP solved once at build time, is at most ``h_i``. Rows
    are dropped one at a time, each checked against the rows still kept. In the example
    ``u1 <= 100`` (``u4 + u5 >= -60``), ``u4 <= 100`` and ``u5 <= 100`` go: ``u1 >= 0``
    (``u4 + u5 <= 40``) and ``u4, u5 >= 0`` imply them. 7 rows per step remain of 10. When
    the balance depends on the step data (``ocp.varying_balance``) no row is dropped: what
    the others imply then changes from step to step.
    """
    from scipy.optimize import linprog
    rows, rhs, signs = [], [], []
    for i in range(ocp.n_u):
        for sign, bound in ((1.0, ocp.u_ub[i]), (-1.0, ocp.u_lb[i])):
            if np.isfinite(bound):
                rows.append(sign * elim.T[i])
                rhs.append(sign * (bound - elim.u_c[i]))
                signs.append(sign * np.eye(ocp.n_u)[i])
    G = np.array(rows).reshape(-1, elim.T.shape[1])
    h = np.array(rhs)
    S = np.array(signs).reshape(-1, ocp.n_u)
    keep = list(range(G.shape[0]))
    if ocp.varying_balance:
        return G, h, S
    eq = ({'A_eq': elim.E_rest, 'b_eq': elim.e_rest} if elim.E_rest.shape[0] else {})
    for i in range(G.shape[0]):
        others = [j for j in keep if j != i]
        if not others:
            continue
        result = linprog(-G[i], A_ub=G[others], b_ub=h[others], bounds=(None, None),
                         method='highs', **eq)
        if result.status == 0 and -result.fun <= h[i] + 1e-12 * max(1.0, abs(h[i])):
            keep.remove(i)
    return G[keep], h[keep], S[keep]


def offset_cost(ocp: EconomicOCP, disc: np.ndarray, w: np.ndarray, offsets: np.ndarray,
                G_uc: np.ndarray) -> float:
    """
    Return ``sum_k gamma^k w(k)^T G u_c(k)``: the cost of the offsets, not in the program.

    ``G_uc`` is ``G u_c``, used as it is when the balance is constant (``offsets`` then has
    one row).
    """
    if not ocp.varying_balance:
        return float(disc @ (w @ G_uc))
    return float(disc @ np.sum((w @ ocp.linear.G) * offsets, axis=1))
