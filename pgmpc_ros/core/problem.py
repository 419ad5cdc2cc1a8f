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
Problem data of an economic optimal control problem (paper, section II-A).

The paper's system is time invariant, ``x+ = f(x, u)``; time-varying data such as the
energy price enter by augmenting the state with the step index ``k``. Here the augmented
state is carried as the pair ``(x, k)`` and the data of step ``k`` as ``w = w(k)``, so
that ``f(x, u, w(k))`` is the paper's ``f((x, k), u)``. Both the time components of
``x`` and ``x_f`` always coincide, so the terminal norm runs over the physical
components named by :attr:`EconomicOCP.terminal_idx` only.

Besides the problem data: how far a state, an input or a sequence of them is from the
constraints (:func:`state_violation`, :func:`input_violation`,
:func:`state_sequence_violation`, :func:`input_sequence_violation`), whether an input is in
``U`` to float precision (:func:`is_exact_input`) and the package's one way of putting an
input that is round-off away from ``U`` into it (:func:`exact_input`).

The balance of step ``k`` is ``E u = e + D w(k)`` (:func:`balance_rhs`): time-varying
data such as a site's demand enter it through ``D``; with ``D = 0`` (the default) it is the
constant ``E u = e``. Every check of an input for a given step therefore takes that step's
data ``w(k)``.
"""

from dataclasses import dataclass, field, replace
import math
from typing import Callable, NamedTuple, Optional, Sequence, Tuple

import numpy as np

Dynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
StageCost = Callable[[np.ndarray, np.ndarray, np.ndarray], float]


def _frozen_array(values, name: str, size: Optional[int] = None) -> np.ndarray:
    arr = np.array(values, dtype=float)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if size is not None and arr.shape[0] != size:
        raise ValueError(f'{name} must have {size} entries, got {arr.shape[0]}')
    arr.setflags(write=False)
    return arr


class ScalarData(NamedTuple):
    """
    The bounds and the rows of ``E`` of a problem as Python floats.

    The per-step checks of one state or one input (2 and 5 numbers in the energy example)
    run on these in plain Python: a numpy call costs a microsecond or more even on a
    vector this short, and each command passes several checks.

    Attributes
    ----------
    x_lb, x_ub, u_lb, u_ub : tuple of float
        The bounds.
    E : tuple of tuple
        Per row of ``E``, its non-zero entries as ``(column, coefficient)`` pairs.

    The balance's right-hand side depends on the step (:func:`balance_rhs`), so it is no
    part of this data: each check takes it as an argument.

    """

    x_lb: tuple
    x_ub: tuple
    u_lb: tuple
    u_ub: tuple
    E: tuple


def _scalar_data(x_lb, x_ub, u_lb, u_ub, E: np.ndarray) -> ScalarData:
    rows = tuple(tuple((j, float(c)) for j, c in enumerate(row) if c != 0.0) for row in E)
    return ScalarData(tuple(x_lb.tolist()), tuple(x_ub.tolist()), tuple(u_lb.tolist()),
                      tuple(u_ub.tolist()), rows)


def _least_norm_map(E: np.ndarray) -> Optional[np.ndarray]:
    """Return ``E^T (E E^T)^-1`` (read-only), None without rows or with dependent rows."""
    if not E.shape[0]:
        return None
    try:
        # nearly dependent rows give an inverse with inf/NaN: None below, no warning
        with np.errstate(invalid='ignore', over='ignore', divide='ignore'):
            out = E.T @ np.linalg.inv(E @ E.T)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(out)):
        return None
    out.setflags(write=False)
    return out


def _plan_bounds(ocp) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """Return ``((u_lb, x_lb), (u_ub, x_ub))`` concatenated and read-only, None if not finite."""
    lower = np.concatenate([ocp.u_lb, ocp.x_lb])
    upper = np.concatenate([ocp.u_ub, ocp.x_ub])
    if not (np.isfinite(lower).all() and np.isfinite(upper).all()):
        return None
    lower.setflags(write=False)
    upper.setflags(write=False)
    return lower, upper


@dataclass(frozen=True)
class LinearStructure:
    """
    Affine dynamics and a data-weighted linear stage cost.

    When a problem has this structure the convex backends can solve it:
    ``x+ = A x + B u`` and ``l(x, u, w) = w^T G u``.

    Attributes
    ----------
    A : numpy.ndarray
        State matrix, shape ``(n_x, n_x)``.
    B : numpy.ndarray
        Input matrix, shape ``(n_x, n_u)``.
    G : numpy.ndarray
        Cost map, shape ``(n_w, n_u)``: the stage cost is ``w^T G u``.
    integrator : bool
        Derived: ``A`` is the identity, so ``x(j) = x(0) + sum_{i<j} B u(i)``.

    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray

    def __post_init__(self):
        for name in ('A', 'B', 'G'):
            arr = np.atleast_2d(np.array(getattr(self, name), dtype=float))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        # not a field: whether x+ = x + B u (the states integrate the inputs)
        object.__setattr__(self, 'integrator', bool(
            self.A.shape[0] == self.A.shape[1]
            and np.array_equal(self.A, np.eye(self.A.shape[0]))))


@dataclass(frozen=True)
class EconomicOCP:
    """
    Economic optimal control problem ``min sum gamma^k l(x(k), u(k))`` s.t. ``x+ = f(x, u)``.

    Attributes
    ----------
    n_x, n_u, n_w : int
        Sizes of the physical state, the input and the per-step data ``w(k)``.
    f : callable
        Dynamics ``f(x, u, w) -> x+``. Must work on numpy arrays; for the CasADi backend it
        must also work on CasADi symbols (plain arithmetic does).
    l : callable
        Stage cost ``l(x, u, w) >= 0``, same requirements as ``f``.
    x_lb, x_ub : numpy.ndarray
        State constraint set ``X = {x : x_lb <= x <= x_ub}``.
    u_lb, u_ub : numpy.ndarray
        Input constraint set bounds; with the balance ``E u = e + D w(k)`` they define the
        input set ``U(k)`` of step ``k``.
    E, e : numpy.ndarray
        Input equality constraints ``E u = e + D w(k)`` (may have zero rows): ``E`` of
        shape ``(n_e, n_u)``, ``e`` of ``n_e`` entries.
    gamma : float
        Discount factor in ``(0, 1]``.
    N : int
        Prediction horizon ``N >= 1``.
    terminal_idx : tuple of int
        State components over which ``|x - x_f|`` is taken.
    linear : LinearStructure or None
        Set when ``f`` is affine and ``l`` linear; enables the convex backends.
    state_names, input_names : tuple of str
        Labels for reports and messages.
    D : numpy.ndarray, optional
        The balance's data map, shape ``(n_e, n_w)`` (:func:`balance_rhs`); None gives
        zeros, the constant balance ``E u = e``.

    Derived from these (not fields): ``scalar`` (:class:`ScalarData`),
    ``varying_balance`` (``D`` has a non-zero entry), ``least_norm``
    (``E^T (E E^T)^-1``, None without rows or with dependent rows), ``terminal_index``
    (``terminal_idx`` as an index array) and ``plan_bounds`` (the pair ``(lower, upper)``
    of ``(u_lb, x_lb)`` and ``(u_ub, x_ub)``, one row of a plan's input and next state, or
    None when a bound is infinite).

    """

    n_x: int
    n_u: int
    n_w: int
    f: Dynamics
    l: StageCost
    x_lb: np.ndarray
    x_ub: np.ndarray
    u_lb: np.ndarray
    u_ub: np.ndarray
    E: np.ndarray
    e: np.ndarray
    gamma: float
    N: int
    terminal_idx: tuple
    linear: Optional[LinearStructure] = None
    state_names: tuple = field(default=())
    input_names: tuple = field(default=())
    D: Optional[np.ndarray] = None

    def __post_init__(self):
        if not isinstance(self.N, (int, np.integer)) or self.N < 1:
            raise ValueError(f'horizon N must be an integer >= 1, got {self.N}')
        if not (0.0 < float(self.gamma) <= 1.0):
            raise ValueError(f'discount gamma must lie in (0, 1], got {self.gamma}')
        object.__setattr__(self, 'x_lb', _frozen_array(self.x_lb, 'x_lb', self.n_x))
        object.__setattr__(self, 'x_ub', _frozen_array(self.x_ub, 'x_ub', self.n_x))
        object.__setattr__(self, 'u_lb', _frozen_array(self.u_lb, 'u_lb', self.n_u))
        object.__setattr__(self, 'u_ub', _frozen_array(self.u_ub, 'u_ub', self.n_u))
        E = np.array(self.E, dtype=float).reshape(-1, self.n_u)
        E.setflags(write=False)
        object.__setattr__(self, 'E', E)
        object.__setattr__(self, 'e', _frozen_array(self.e, 'e', E.shape[0]))
        D = np.zeros((0, 0)) if self.D is None else np.array(self.D, float)
        if not np.any(D):   # also the zeros a replace() with new E or n_w carries along
            D = np.zeros((E.shape[0], self.n_w))
        if D.shape != (E.shape[0], self.n_w):
            raise ValueError(f'D must have shape {(E.shape[0], self.n_w)}, got {D.shape}')
        D.setflags(write=False)
        object.__setattr__(self, 'D', D)
        # not a field: whether the balance depends on the step data at all
        object.__setattr__(self, 'varying_balance', bool(np.any(D != 0.0)))
        object.__setattr__(self, 'terminal_idx', tuple(int(i) for i in self.terminal_idx))
        object.__setattr__(self, 'gamma', float(self.gamma))
        object.__setattr__(self, 'N', int(self.N))
        # not a field: derived from the fields above, rebuilt by dataclasses.replace
        object.__setattr__(self, 'scalar', _scalar_data(self.x_lb, self.x_ub, self.u_lb,
                                                        self.u_ub, E))
        object.__setattr__(self, 'least_norm', _least_norm_map(E))
        index = np.array(self.terminal_idx, dtype=np.intp)
        index.setflags(write=False)
        object.__setattr__(self, 'terminal_index', index)
        object.__setattr__(self, 'plan_bounds', _plan_bounds(self))

    def with_horizon(self, N: int) -> 'EconomicOCP':
        """Return the same problem with horizon ``N``."""
        return replace(self, N=N)

    def with_gamma(self, gamma: float) -> 'EconomicOCP':
        """Return the same problem with discount ``gamma``."""
        return replace(self, gamma=gamma)


#: ``|E u - e|`` an input in ``U`` may keep, relative to ``max(1, |e|, |E| |u|)``
#: (:func:`balance_residual`): float round-off only.
BALANCE_RTOL = 1e-12
#: Largest ``rho`` the nodes and commands accept. Weights far above the price scale gain
#: nothing (``rho >= L`` already gives ``d = 0``; ``L`` is about 3 in the example) and break
#: the solvers' numerics: at 1e9 the reference solver reported bounded problems unbounded,
#: IPOPT failed from 1e5 on, and the production plans missed the theory checks' tolerance.
RHO_MAX = 1e4
#: Largest soft-terminal penalty the nodes and commands accept (1e3 is above the
#: multiplier of the hard constraint in the example); at 1e9 the production solver returned
#: plans 78 % dearer than the hard optimum as optimal.
SLACK_PENALTY_MAX = 1e6


@dataclass(frozen=True)
class TerminalIngredients:
    """
    Design parameters of the PG-MPC terminal cost and region (paper, section II-C).

    Attributes
    ----------
    tau : float
        Radius of ``X_f(x_f) = {x : |x - x_f| <= tau}``, ``tau >= 0``.
    rho : float
        Weight of ``V_f(x, x_f) = rho |x - x_f|``, ``rho > 0``.
    slack_penalty : float
        ``0`` (default): the hard terminal constraint ``|x(N) - x_f| <= tau`` of the paper.
        ``> 0``: the soft constraint ``|x(N) - x_f| <= tau + s`` with a slack ``s >= 0``
        and ``slack_penalty * s`` added to the cost (not discounted). The horizon problem
        is then feasible whenever the input and state constraints are; with a penalty
        above the multiplier of the hard constraint the solutions coincide when the hard
        problem is feasible. The paper's guarantees assume the hard constraint.

    """

    tau: float
    rho: float
    slack_penalty: float = 0.0

    def __post_init__(self):
        for name in ('tau', 'rho', 'slack_penalty'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise TypeError(f'{name} must be a number, got {value!r}')
        tau, rho = float(self.tau), float(self.rho)
        penalty = float(self.slack_penalty)
        if not np.isfinite(tau) or tau < 0.0:
            raise ValueError(f'tau must be finite and >= 0, got {self.tau}')
        if not np.isfinite(rho) or rho <= 0.0:
            raise ValueError(f'rho must be finite and > 0, got {self.rho}')
        if not np.isfinite(penalty) or penalty < 0.0:
            raise ValueError(f'slack_penalty must be finite and >= 0, got {self.slack_penalty}')
        object.__setattr__(self, 'tau', tau)
        object.__setattr__(self, 'rho', rho)
        object.__setattr__(self, 'slack_penalty', penalty)

    @property
    def soft(self) -> bool:
        """Return True for a soft terminal constraint, i.e. ``slack_penalty > 0``."""
        return self.slack_penalty > 0.0


def finite_floats(values, size: int) -> Optional[list]:
    """Return ``values`` as a list of ``size`` finite floats, or None (wrong size, not finite)."""
    arr = np.asarray(values, dtype=float)
    if arr.shape != (size,):
        return None
    out = arr.tolist()
    return out if all(map(math.isfinite, out)) else None


def bounds_excess(values: Sequence[float], lb: Sequence[float], ub: Sequence[float]) -> float:
    """Return ``max(0, max(lb - v), max(v - ub))`` of finite Python floats."""
    worst = 0.0
    for v, lo, hi in zip(values, lb, ub):
        if lo - v > worst:
            worst = lo - v
        if v - hi > worst:
            worst = v - hi
    return worst


def balance_rhs(ocp: EconomicOCP, w_k) -> np.ndarray:
    r"""
    Return the right-hand side of the balance of the step with data ``w_k``.

    .. math::

        E u(k) = e + D w(k)

    Without a data map (``D = 0``) this is ``ocp.e`` itself, whatever ``w_k`` holds.

    Parameters
    ----------
    ocp : EconomicOCP
        Gives ``e`` and ``D``.
    w_k : numpy.ndarray
        The step's data ``w(k)``, ``n_w`` numbers.

    Returns
    -------
    numpy.ndarray
        ``e + D w(k)``, ``n_e`` numbers (read-only when it is ``ocp.e``).

    """
    if not ocp.varying_balance:
        return ocp.e
    return ocp.e + ocp.D @ np.asarray(w_k, dtype=float).reshape(ocp.n_w)


def balance_rhs_sequence(ocp: EconomicOCP, w: np.ndarray, n: int) -> np.ndarray:
    """Return :func:`balance_rhs` of the first ``n`` rows of ``w``, shape ``(n, n_e)``."""
    if not ocp.varying_balance:
        return np.broadcast_to(ocp.e, (n, ocp.e.shape[0]))
    W = np.asarray(w, dtype=float).reshape(-1, ocp.n_w)[:n]
    if W.shape[0] != n:
        raise ValueError(f'{n} rows of step data needed, got {W.shape[0]}')
    return ocp.e + W @ ocp.D.T


def balance_excess(data: ScalarData, u: Sequence[float], e: Sequence[float]) -> float:
    """Return ``max |E u - e|`` of finite Python floats, ``e`` the step's right-hand side."""
    worst = 0.0
    for row, target in zip(data.E, e):
        miss = abs(sum([c * u[j] for j, c in row]) - target)
        if miss > worst:
            worst = miss
    return worst


def input_violation(ocp: EconomicOCP, u: np.ndarray, w_k: np.ndarray) -> float:
    """
    Return the largest violation of ``u_lb <= u <= u_ub`` and ``E u = e + D w_k``.

    inf when ``u`` is not ``n_u`` finite numbers; ``w_k`` is the step's data.
    """
    values = finite_floats(u, ocp.n_u)
    if values is None:
        return float('inf')
    data = ocp.scalar
    return max(bounds_excess(values, data.u_lb, data.u_ub),
               balance_excess(data, values, balance_rhs(ocp, w_k).tolist()))


def state_violation(ocp: EconomicOCP, x: np.ndarray) -> float:
    """Return the largest violation of ``x_lb <= x <= x_ub`` (inf if not a finite state)."""
    values = finite_floats(x, ocp.n_x)
    if values is None:
        return float('inf')
    return bounds_excess(values, ocp.scalar.x_lb, ocp.scalar.x_ub)


def input_sequence_violation(ocp: EconomicOCP, inputs: np.ndarray, w: np.ndarray) -> float:
    """
    Return the largest :func:`input_violation` over the rows of ``inputs`` (0 if none).

    One vectorised pass, for a plan or a trajectory of shape ``(n, n_u)``, row ``j`` of
    ``w`` the data of input ``j`` (more rows are ignored); inf when a row is not finite or
    the shape is wrong.
    """
    U = np.asarray(inputs, dtype=float)
    if U.size == 0:
        return 0.0
    if U.ndim != 2 or U.shape[1] != ocp.n_u or not np.isfinite(U).all():
        return float('inf')
    worst = max(0.0, float(np.maximum(ocp.u_lb - U, U - ocp.u_ub).max()))
    if ocp.E.shape[0]:
        rhs = balance_rhs_sequence(ocp, w, U.shape[0])
        worst = max(worst, float(np.abs(U @ ocp.E.T - rhs).max()))
    return worst


def state_sequence_violation(ocp: EconomicOCP, states: np.ndarray) -> float:
    """
    Return the largest :func:`state_violation` over the rows of ``states`` (0 if none).

    One vectorised pass, shape ``(n, n_x)``; inf when a row is not finite or the shape is
    wrong.
    """
    X = np.asarray(states, dtype=float)
    if X.size == 0:
        return 0.0
    if X.ndim != 2 or X.shape[1] != ocp.n_x or not np.isfinite(X).all():
        return float('inf')
    return max(0.0, float(np.maximum(ocp.x_lb - X, X - ocp.x_ub).max()))


def balance_residual(ocp: EconomicOCP, u: np.ndarray, w_k: np.ndarray) -> float:
    r"""
    Return ``max |E u - e(k)|`` relative to its round-off scale (inf when not finite).

    .. math::

        r(u) = \frac{\max_i |E_i u - e_i|}{\max(1, \max_i |e_i|, \max_i |E_i| |u|)}

    where ``e = e + D w_k`` is the step's right-hand side (:func:`balance_rhs`) and
    ``|E_i| |u|`` the sum of the absolute products of row ``i``: the size of the terms the
    float sum ``E_i u`` adds up. 0 without rows.
    """
    values = finite_floats(u, ocp.n_u)
    if values is None:
        return float('inf')
    return _balance_residual(ocp.scalar, values, balance_rhs(ocp, w_k).tolist())


def _balance_residual(data: ScalarData, values: Sequence[float], e: Sequence[float]) -> float:
    """Return :func:`balance_residual` of finite floats: the products of each row once."""
    if not data.E:
        return 0.0
    worst, scale = 0.0, max(1.0, max(map(abs, e)))
    for row, target in zip(data.E, e):
        terms = [c * values[j] for j, c in row]
        worst = max(worst, abs(sum(terms) - target))
        scale = max(scale, sum(map(abs, terms)))
    return worst / scale


def is_exact_input(ocp: EconomicOCP, u: np.ndarray, w_k: np.ndarray) -> bool:
    """
    Return whether ``u`` is in ``U(k)`` to float precision, ``w_k`` the step's data.

    That is: ``n_u`` finite numbers, ``u_lb <= u <= u_ub`` exactly and
    :func:`balance_residual` at most :data:`BALANCE_RTOL`.
    """
    values = finite_floats(u, ocp.n_u)
    return values is not None and exact_values(ocp.scalar, values,
                                               balance_rhs(ocp, w_k).tolist())


def exact_values(data: ScalarData, values: Sequence[float], e: Sequence[float]) -> bool:
    """Return :func:`is_exact_input` for ``n_u`` finite floats, ``e`` the step's balance."""
    return (bounds_excess(values, data.u_lb, data.u_ub) == 0.0
            and _balance_residual(data, values, e) <= BALANCE_RTOL)


def pivot_columns(E: np.ndarray) -> Tuple[int, ...]:
    """
    Return one pivot column per row of ``E`` (Gauss-Jordan, largest entry, lowest index).

    :func:`exact_input` recomputes the pivot inputs from the others when a bound stops
    its least-norm correction; for the energy example ``E = [1, 0, 0, 1, 1]`` and the pivot
    is the grid input ``u1``.

    Raises
    ------
    ValueError
        When ``E`` has dependent rows.

    """
    A = np.array(E, dtype=float)
    cols = []
    for r in range(A.shape[0]):
        j = int(np.argmax(np.abs(A[r])))
        if abs(A[r, j]) <= 1e-12 * max(1.0, float(np.max(np.abs(E)))):
            raise ValueError(f'E has dependent rows: no pivot for row {r}')
        cols.append(j)
        for i in range(A.shape[0]):
            if i != r:
                A[i] -= A[i, j] / A[r, j] * A[r]
    return tuple(cols)


def exact_input(ocp: EconomicOCP, u: Sequence[float], w_k: np.ndarray) -> Optional[np.ndarray]:
    r"""
    Return an input near ``u`` that is in ``U(k)`` to float precision, or None.

    The one way the package restores ``u_lb <= u <= u_ub`` and the step's balance
    ``E u = e`` (here ``e`` stands for :func:`balance_rhs` of ``w_k``): the result
    has :func:`is_exact_input`. It is meant for inputs that are round-off away from ``U``
    (a solver's first input, a blend of two inputs in ``U``); the caller judges how far the
    result moved. Three stages, each only when the one before left a residual:

    1. clip to the bounds and take the least-norm correction onto ``E u = e``, then clip
       again (``ocp.least_norm`` holds :math:`E^T (E E^T)^{-1}`):

       .. math::

           u \leftarrow \operatorname{clip}\bigl(u - E^T (E E^T)^{-1} (E u - e)\bigr);

    2. where a bound stopped that correction, recompute the pivot inputs
       (:func:`pivot_columns`; for the energy example the grid input
       ``u1 = E_ref - u4 - u5``) from the others;
    3. where a recomputed pivot falls outside its bounds, clip it and spread the residual
       (least squares) over the other inputs of the balance that are strictly inside their
       bounds.

    Parameters
    ----------
    ocp : EconomicOCP
        Gives the bounds and ``E u = e``.
    u : sequence of float
        The input, ``n_u`` numbers.
    w_k : numpy.ndarray
        The data ``w(k)`` of the step the input is for.

    Returns
    -------
    numpy.ndarray or None
        The input in ``U``; None when ``u`` is not ``n_u`` finite numbers or these stages
        find no input of ``U``.

    Raises
    ------
    numpy.linalg.LinAlgError
        When ``E`` has dependent rows (``E E^T`` is singular).

    """
    u = np.asarray(u, dtype=float)
    if u.shape != (ocp.n_u,) or not all(map(math.isfinite, u.tolist())):
        return None
    # minimum/maximum: np.clip's argument handling costs more than the clipping of 5 numbers
    u = np.minimum(np.maximum(u, ocp.u_lb), ocp.u_ub)
    if not ocp.E.shape[0]:
        return u
    e = balance_rhs(ocp, w_k)
    residual = ocp.E @ u - e
    if ocp.least_norm is not None:
        u = u - ocp.least_norm @ residual
    else:   # nearly dependent rows: a direct solve, or numpy's error for dependent ones
        u = u - ocp.E.T @ np.linalg.solve(ocp.E @ ocp.E.T, residual)
    u = np.minimum(np.maximum(u, ocp.u_lb), ocp.u_ub)
    values = u.tolist()
    e_values = e.tolist()
    if all(map(math.isfinite, values)) and exact_values(ocp.scalar, values, e_values):
        return u
    u = _pivot_repair(ocp, u, e)
    if u is None:
        return None
    values = finite_floats(u, ocp.n_u)
    return u if values is not None and exact_values(ocp.scalar, values, e_values) else None


def _pivot_repair(ocp: EconomicOCP, u: np.ndarray, e: np.ndarray) -> Optional[np.ndarray]:
    """Return :func:`exact_input`'s stages 2 and 3 on a clipped ``u`` (None: no free input)."""
    u = u.copy()
    pivots = list(pivot_columns(ocp.E))
    others = [j for j in range(ocp.n_u) if j not in pivots]
    for _ in range(2):
        u[pivots] = np.linalg.solve(ocp.E[:, pivots], e - ocp.E[:, others] @ u[others])
        if np.all(u[pivots] >= ocp.u_lb[pivots]) and np.all(u[pivots] <= ocp.u_ub[pivots]):
            break
        u[pivots] = np.clip(u[pivots], ocp.u_lb[pivots], ocp.u_ub[pivots])
        free = [j for j in others if ocp.u_lb[j] < u[j] < ocp.u_ub[j]
                and np.any(ocp.E[:, j] != 0.0)]
        if not free:
            return None
        residual = e - ocp.E @ u
        delta, *_ = np.linalg.lstsq(ocp.E[:, free], residual, rcond=None)
        u[free] = np.clip(u[free] + delta, ocp.u_lb[free], ocp.u_ub[free])
    return u
