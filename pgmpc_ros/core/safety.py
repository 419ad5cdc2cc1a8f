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
Input validation and the one final check of every command before it is published.

* :func:`check_state` and :func:`check_forecast` decide whether a received state or price
  forecast may be used at all (finite, right size, within the bounds, fresh, in order);
  :func:`check_state_values` and :func:`check_stamp_ahead` are their parts that a receiver
  without a step clock (or a forecast's stamp) needs.
* :func:`safe_command` is the single place, just before publishing, that guarantees
  ``u_lb <= u <= u_ub`` exactly, ``E u = e`` to float round-off and ``f(x, u)`` within the
  state bounds (for the model and for any extra pessimistic models). A command that is only
  round-off away from ``U`` is repaired: clipped to the bounds, then the pivot inputs (one
  per row of ``E``, for the energy example the grid input ``u1 = E_ref - u4 - u5``) are
  recomputed from the others. A command further away, not finite or of the wrong size is
  replaced by the fallback. A command that is in ``U`` but whose next state would leave the
  bounds is moved toward the fallback, ``u = u_fb + alpha (u - u_fb)`` with the largest
  ``alpha`` in ``[0, 1]`` found by bisection: ``U`` is convex, so the blend stays in ``U``.

Everything here is a pure function of numpy arrays and frozen dataclasses (no ROS).
"""

from dataclasses import dataclass
import math
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

from pgmpc_ros.core.problem import (balance_excess, bounds_excess, EconomicOCP,
                                    finite_floats, input_violation, state_violation)

#: Largest change a repair may make to a command: solver round-off, not a new command.
REPAIR_TOL = 1e-6
#: Allowance on the state bounds, for received states and for the next predicted state.
STATE_TOL = 1e-6
#: ``|E u - e|`` allowed, relative to ``max(1, |e|, |E| |u|)``: float round-off only.
BALANCE_RTOL = 1e-12
#: Bisection steps of the blend toward the fallback (``alpha`` to 2^-50).
BLEND_STEPS = 50

ACTIONS = ('passed', 'repaired', 'blended', 'fallback', 'unsafe')

Dynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Verdict:
    """
    Whether a received message may be used.

    Attributes
    ----------
    ok : bool
        True when it may be used.
    reason : str
        One line saying why not ('' when ok).
    excess : float
        For a state: how far outside the bounds it is (0 within them; an accepted one at
        most the tolerance it was checked with).

    """

    ok: bool
    reason: str = ''
    excess: float = 0.0


@dataclass(frozen=True)
class SafetyReport:
    """
    What :func:`safe_command` did to a command.

    Attributes
    ----------
    action : str
        ``passed`` (unchanged), ``repaired`` (round-off removed), ``blended`` (moved toward
        the fallback to keep the next state in bounds), ``fallback`` (replaced) or
        ``unsafe`` (no candidate passed the check; the caller must not publish it).
    safe : bool
        True when the returned command passed every check.
    reason : str
        One line saying why the command was changed ('' when passed or repaired).
    input_violation : float
        How far the command as given was from ``U`` (inf when not finite or wrong size).
    state_violation : float
        How far its next state was outside the bounds, worst over the models (NaN when the
        input check already failed).
    change : float
        ``max |u_out - u|`` (inf when the command was not finite or of the wrong size).
    alpha : float
        The blend factor (1 unless blended, 0 for a fallback).
    fallback_index : int
        Which fallback was used (-1 when none).

    """

    action: str
    safe: bool
    reason: str
    input_violation: float
    state_violation: float
    change: float
    alpha: float = 1.0
    fallback_index: int = -1


def check_state_values(x, ocp: EconomicOCP, tol: float = STATE_TOL) -> Verdict:
    """
    Decide whether the values of a received state may be used (no stamp checks).

    Parameters
    ----------
    x : array_like
        The state as received.
    ocp : EconomicOCP
        Gives the size and the bounds ``x_lb <= x <= x_ub``.
    tol : float
        Allowance on the bounds (round-off of the plant's arithmetic).

    Returns
    -------
    Verdict
        ``ok`` or the first reason found: wrong size, not finite, outside the bounds (with
        the value in full and by how much).

    """
    try:
        arr = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return Verdict(False, 'state is not a list of numbers')
    if arr.size != ocp.n_x:
        return Verdict(False, f'state has {arr.size} entries, expected {ocp.n_x}')
    values = arr.tolist()
    if not all(map(math.isfinite, values)):
        return Verdict(False, f'state is not finite: {_fmt(arr)}')
    excess = bounds_excess(values, ocp.scalar.x_lb, ocp.scalar.x_ub)
    if excess > tol:
        below, above = ocp.x_lb - arr, arr - ocp.x_ub
        worst = int(np.argmax(np.maximum(below, above)))
        name = _name(ocp.state_names, worst, 'x')
        return Verdict(False, f'state {name} = {values[worst]!r} is outside '
                              f'[{ocp.x_lb[worst]:.6g}, {ocp.x_ub[worst]:.6g}] by '
                              f'{excess:.3g}', excess)
    return Verdict(True, '', excess)


def check_stamp_ahead(what: str, stamp_step: int, now_step: int,
                      max_age_steps: int) -> Verdict:
    """
    Decide whether a message stamped ``stamp_step`` is not too far ahead of ``now_step``.

    A message from the future (a clock set wrong at the sender) would be held as the
    newest of its kind and hold back every later one until the clock got there.

    Parameters
    ----------
    what : str
        ``state`` or ``forecast`` (for the reason).
    stamp_step, now_step : int
        The step its stamp names and the receiver's current step.
    max_age_steps : int
        The latest stamp accepted is ``now_step + max_age_steps``.

    Returns
    -------
    Verdict
        ``ok``, or not ok with the reason ``... is ahead of now ...``.

    """
    if int(stamp_step) - int(now_step) > max_age_steps:
        return Verdict(False, f'{what} stamp step {stamp_step} is ahead of now {now_step}')
    return Verdict(True)


def check_state(x, stamp_step: int, last_step: Optional[int], now_step: int,
                max_age_steps: int, ocp: EconomicOCP, tol: float = STATE_TOL) -> Verdict:
    """
    Decide whether a received state may be used.

    Parameters
    ----------
    x : array_like
        The state as received.
    stamp_step : int
        The step its stamp names.
    last_step : int or None
        The step of the last state accepted (None before the first).
    now_step : int
        The receiver's current step.
    max_age_steps : int
        The oldest stamp accepted is ``now_step - max_age_steps``, the latest
        ``now_step + max_age_steps``.
    ocp : EconomicOCP
        Gives the size and the bounds.
    tol : float
        Allowance on the bounds (round-off of the plant's arithmetic).

    Returns
    -------
    Verdict
        ``ok`` or the first reason found: wrong size, not finite, outside the bounds
        (:func:`check_state_values`), stale, from the future (:func:`check_stamp_ahead`),
        going backwards.

    """
    values = check_state_values(x, ocp, tol)
    if not values.ok:
        return values
    if int(now_step) - int(stamp_step) > max_age_steps:
        return Verdict(False, f'state is stale: stamp step {stamp_step}, now {now_step}, '
                              f'max age {max_age_steps} steps')
    verdict = check_stamp_ahead('state', stamp_step, now_step, max_age_steps)
    if not verdict.ok:
        return verdict
    if last_step is not None and int(stamp_step) < int(last_step):
        return Verdict(False, f'state stamp went backwards: step {stamp_step} after '
                              f'{last_step}')
    return values


def check_forecast(prices, needed_len: int, n_w: int = 1) -> Verdict:
    """
    Decide whether a received forecast ``w(k..)`` may be used.

    Negative entries are data like any other: market prices fall below zero (the stage cost
    stays bounded below on the bounded input set, see :mod:`pgmpc_ros.energy.model`).

    Parameters
    ----------
    prices : array_like
        The forecast, ``rows * n_w`` numbers (row-major).
    needed_len : int
        Rows needed (``N + 1`` for PG-MPC).
    n_w : int
        Numbers per row.

    Returns
    -------
    Verdict
        ``ok`` or the first reason found: not numbers, ragged, not finite, too short.

    """
    try:
        arr = np.asarray(prices, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return Verdict(False, 'forecast is not a list of numbers')
    if arr.size % n_w:
        return Verdict(False, f'forecast has {arr.size} numbers, not a multiple of {n_w}')
    values = arr.tolist()
    if not all(map(math.isfinite, values)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0]) // n_w
        return Verdict(False, f'forecast row {bad} is not finite')
    rows = arr.size // n_w
    if rows < needed_len:
        return Verdict(False, f'forecast has {rows} rows, {needed_len} needed')
    return Verdict(True)


def pivot_columns(E: np.ndarray) -> Tuple[int, ...]:
    """
    Return one pivot column per row of ``E`` (Gauss-Jordan, largest entry, lowest index).

    The pivot inputs are recomputed from the others so that ``E u = e`` holds; for the
    energy example ``E = [1, 0, 0, 1, 1]`` and the pivot is the grid input ``u1``.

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


def balance_residual(ocp: EconomicOCP, u: np.ndarray) -> float:
    """Return ``max |E u - e|`` relative to the round-off scale ``max(1, |e|, |E| |u|)``."""
    values = finite_floats(u, ocp.n_u)
    if values is None:
        return float('inf')
    return _balance_residual(ocp, values)


def _balance_residual(ocp: EconomicOCP, values: list) -> float:
    data = ocp.scalar
    if not data.E:
        return 0.0
    scale = max(1.0, max(map(abs, data.e)),
                max(sum([abs(c * values[j]) for j, c in row]) for row in data.E))
    return balance_excess(data, values) / scale


def input_exact(ocp: EconomicOCP, u: np.ndarray) -> bool:
    """Return whether ``u`` is finite, in the bounds exactly and balanced to round-off."""
    values = finite_floats(u, ocp.n_u)
    return bool(values is not None
                and bounds_excess(values, ocp.scalar.u_lb, ocp.scalar.u_ub) == 0.0
                and _balance_residual(ocp, values) <= BALANCE_RTOL)


def repair_input(ocp: EconomicOCP, u: np.ndarray) -> Optional[np.ndarray]:
    """
    Return ``u`` clipped to its bounds with the pivot inputs recomputed from ``E u = e``.

    When a recomputed pivot falls outside its bounds it is clipped and the remaining
    residual is spread (least norm) over the non-pivot inputs strictly inside their bounds.
    The result may differ from ``u`` by much; the caller judges the change.

    Returns
    -------
    numpy.ndarray or None
        An input with :func:`input_exact`, or None when none was found this way.

    """
    u = np.asarray(u, dtype=float)
    if input_exact(ocp, u):
        return u.copy()     # already exact: the check must not move a controller's input
    u = np.clip(u, ocp.u_lb, ocp.u_ub)
    if ocp.E.shape[0]:
        pivots = list(pivot_columns(ocp.E))
        others = [j for j in range(ocp.n_u) if j not in pivots]
        for _ in range(2):
            u[pivots] = np.linalg.solve(ocp.E[:, pivots],
                                        ocp.e - ocp.E[:, others] @ u[others])
            if np.all(u[pivots] >= ocp.u_lb[pivots]) and np.all(u[pivots] <= ocp.u_ub[pivots]):
                break
            u[pivots] = np.clip(u[pivots], ocp.u_lb[pivots], ocp.u_ub[pivots])
            free = [j for j in others if ocp.u_lb[j] < u[j] < ocp.u_ub[j]
                    and np.any(ocp.E[:, j] != 0.0)]
            if not free:
                return None
            E_free = ocp.E[:, free]
            residual = ocp.e - ocp.E @ u
            delta, *_ = np.linalg.lstsq(E_free, residual, rcond=None)
            u[free] = np.clip(u[free] + delta, ocp.u_lb[free], ocp.u_ub[free])
    return u if input_exact(ocp, u) else None


def next_state_violation(ocp: EconomicOCP, x: np.ndarray, u: np.ndarray, w_k: np.ndarray,
                         models: Sequence[Dynamics] = ()) -> float:
    """Return how far ``f(x, u)`` leaves the state bounds, worst over ``ocp.f`` and ``models``."""
    worst = 0.0
    for f in (ocp.f, *models):
        worst = max(worst, state_violation(ocp, np.asarray(f(x, u, w_k), dtype=float)))
        if worst == float('inf'):
            break
    return worst


def safe_command(ocp: EconomicOCP, x, u, w_k, fallback_u,
                 models: Sequence[Dynamics] = (), tol: float = REPAIR_TOL,
                 blend: bool = True) -> Tuple[np.ndarray, SafetyReport]:
    """
    Return the command to publish for state ``x`` and a report of what was done to ``u``.

    Parameters
    ----------
    ocp : EconomicOCP
        Gives ``U`` (bounds and ``E u = e``), ``f`` and ``X``.
    x : array_like
        The current state (validated with :func:`check_state` first).
    u : array_like
        The controller's command.
    w_k : array_like
        The step data ``w(k)``.
    fallback_u : array_like or sequence of array_like
        The safe command(s), tried in order (e.g. ``pi(x)``, then grid only). The energy
        example's grid-only input is safe for every ``x`` in ``X`` since ``f(x, u) = x``.
    models : sequence of callable
        More dynamics ``f(x, u, w)`` the next state must stay in bounds for (e.g. the model
        with the lowest plausible efficiency); ``ocp.f`` is always checked.
    tol : float
        The largest repair (and next-state excess) accepted as round-off.
    blend : bool
        Move a command in ``U`` whose next state leaves the bounds toward the fallback
        instead of replacing it.

    Returns
    -------
    u_out : numpy.ndarray
        The command: when ``report.safe`` it has :func:`input_exact` and its next state is
        within the bounds up to ``tol`` for every model; for a state ``x`` already outside
        them (a reading its receiver accepted within a tolerance), no further outside than
        ``x`` is (grid-only, which keeps the state, stays safe; a plan may bring it back).
    report : SafetyReport
        What was done and why.

    """
    passed = _passed(ocp, x, u, w_k, models, tol)
    if passed is not None:
        return passed
    return _checked_command(ocp, x, u, w_k, fallback_u, models, tol,
                            _next_state_tol(ocp, x, tol), blend)


def _next_state_tol(ocp, x, tol: float) -> float:
    """Return how far the next state may leave the bounds: ``tol``, or ``x``'s own excess."""
    try:
        excess = state_violation(ocp, np.asarray(x, dtype=float).reshape(-1))
    except (TypeError, ValueError):
        return tol
    return max(tol, excess) if math.isfinite(excess) else tol


def _checked_command(ocp, x, u, w_k, fallback_u, models, tol, x_tol,
                     blend) -> Tuple[np.ndarray, SafetyReport]:
    """Return :func:`safe_command`'s result by the full path: repair, blend, fall back."""
    x = _vector(x)
    w_k = np.asarray(w_k, dtype=float).reshape(-1)
    fallbacks = _fallback_list(fallback_u)
    arr = _vector(u)
    if x is None or x.shape != (ocp.n_x,) or not np.all(np.isfinite(x)):
        return _use_fallback(ocp, None, w_k, fallbacks, models, tol, x_tol, arr,
                             'state not finite or wrong size: next state unchecked',
                             float('inf'), float('nan'))
    if arr is None or arr.shape != (ocp.n_u,):
        size = 'not numbers' if arr is None else f'{arr.size} entries, expected {ocp.n_u}'
        return _use_fallback(ocp, x, w_k, fallbacks, models, tol, x_tol, None,
                             f'command has {size}', float('inf'), float('nan'))
    if finite_floats(arr, ocp.n_u) is None:
        return _use_fallback(ocp, x, w_k, fallbacks, models, tol, x_tol, arr,
                             f'command is not finite: {_fmt(arr)}', float('inf'), float('nan'))
    given_violation = input_violation(ocp, arr)
    repaired = repair_input(ocp, arr)
    change = float('inf') if repaired is None else _change(arr, repaired)
    if repaired is None or change > tol:
        return _use_fallback(ocp, x, w_k, fallbacks, models, tol, x_tol, arr,
                             f'command violates the input constraints by '
                             f'{given_violation:.3g}', given_violation, float('nan'))
    state_violation = next_state_violation(ocp, x, repaired, w_k, models)
    if state_violation <= x_tol:
        action = 'passed' if change == 0.0 else 'repaired'
        return repaired, SafetyReport(action, True, '', given_violation, state_violation, change)
    reason = f'next state would leave the bounds by {state_violation:.3g}'
    if blend:
        for index, fb in enumerate(fallbacks):
            fb_ok = _checked(ocp, x, w_k, fb, models, tol, x_tol)
            if fb_ok is None:
                continue
            alpha, blended = _blend(ocp, x, w_k, fb_ok, repaired, models)
            if alpha > 0.0:
                return blended, SafetyReport(
                    'blended', True, f'{reason}; moved toward fallback {index} '
                    f'(alpha = {alpha:.6f})', given_violation, state_violation,
                    float(np.max(np.abs(blended - arr))), alpha, index)
            break
    return _use_fallback(ocp, x, w_k, fallbacks, models, tol, x_tol, arr, reason,
                         given_violation, state_violation)


def _passed(ocp, x, u, w_k, models, tol) -> Optional[Tuple[np.ndarray, SafetyReport]]:
    """
    Return what :func:`safe_command` returns for a command that passes unchanged, else None.

    The common case, checked without the repair: ``u`` in ``U`` exactly (bounds, and
    ``E u = e`` to round-off), a finite state of the right size and every next state
    within the bounds up to ``tol`` (or no further outside than ``x``, see
    :func:`_next_state_tol`). Anything else takes the full path.
    """
    try:
        values, x_values = finite_floats(u, ocp.n_u), finite_floats(x, ocp.n_x)
    except (TypeError, ValueError):
        return None
    if (values is None or x_values is None
            or bounds_excess(values, ocp.scalar.u_lb, ocp.scalar.u_ub) != 0.0
            or _balance_residual(ocp, values) > BALANCE_RTOL):
        return None
    u_out = np.array(values)
    violation = next_state_violation(ocp, np.array(x_values), u_out,
                                     np.asarray(w_k, dtype=float).reshape(-1), models)
    if violation > tol and violation > _next_state_tol(ocp, x_values, tol):
        return None
    return u_out, SafetyReport('passed', True, '', balance_excess(ocp.scalar, values),
                               violation, 0.0)


def _checked(ocp, x, w_k, u, models, tol, x_tol) -> Optional[np.ndarray]:
    """Return ``u`` repaired (within ``tol``) when its next state is within ``x_tol``."""
    if u is None or u.shape != (ocp.n_u,) or not np.all(np.isfinite(u)):
        return None
    repaired = repair_input(ocp, u)
    if repaired is None or float(np.max(np.abs(repaired - u))) > tol:
        return None
    if x is not None and next_state_violation(ocp, x, repaired, w_k, models) > x_tol:
        return None
    return repaired


def _blend(ocp, x, w_k, fb, u, models) -> Tuple[float, np.ndarray]:
    """Return the largest ``alpha`` (bisection) and ``fb + alpha (u - fb)`` that stays safe."""
    target = max(0.0, next_state_violation(ocp, x, fb, w_k, models))
    lo, hi, best = 0.0, 1.0, fb
    for _ in range(BLEND_STEPS):
        mid = 0.5 * (lo + hi)
        cand = repair_input(ocp, fb + mid * (u - fb))
        if cand is not None and next_state_violation(ocp, x, cand, w_k, models) <= target:
            lo, best = mid, cand
        else:
            hi = mid
    return lo, best


def _use_fallback(ocp, x, w_k, fallbacks, models, tol, x_tol, given, reason,
                  input_violation, state_violation) -> Tuple[np.ndarray, SafetyReport]:
    for index, fb in enumerate(fallbacks):
        checked = _checked(ocp, x, w_k, fb, models, tol, x_tol)
        if checked is not None:
            return checked, SafetyReport(
                'fallback' if x is not None else 'unsafe', x is not None,
                f'{reason}; fallback {index} used', input_violation, state_violation,
                _change(given, checked), 0.0, index)
    last = fallbacks[-1] if fallbacks else None
    out = None if last is None else repair_input(ocp, np.nan_to_num(last))
    if out is None:
        out = np.clip(np.nan_to_num(last if last is not None else np.zeros(ocp.n_u)),
                      ocp.u_lb, ocp.u_ub)
    return out, SafetyReport('unsafe', False, f'{reason}; no fallback passed the check',
                             input_violation, state_violation, _change(given, out), 0.0,
                             len(fallbacks) - 1)


def _fallback_list(fallback_u) -> list:
    """Return the fallbacks as a list of vectors (one vector, rows of a matrix, or a list)."""
    if fallback_u is None:
        return []
    try:
        arr = np.asarray(fallback_u, dtype=float)
    except (TypeError, ValueError):
        return [_vector(fb) for fb in fallback_u]
    if arr.ndim <= 1:
        return [arr.reshape(-1)]
    return [row.reshape(-1) for row in arr.reshape(arr.shape[0], -1)]


def _vector(values) -> Optional[np.ndarray]:
    try:
        return np.array(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None


def _change(given: Optional[np.ndarray], out: np.ndarray) -> float:
    if given is None or given.shape != out.shape or not np.all(np.isfinite(given)):
        return float('inf')
    return max((abs(a - b) for a, b in zip(out.tolist(), given.tolist())), default=0.0)


def _name(names: tuple, i: int, prefix: str) -> str:
    return names[i] if i < len(names) else f'{prefix}[{i}]'


def _fmt(arr: np.ndarray) -> str:
    return '[' + ', '.join(f'{v:.6g}' for v in arr[:8]) + (', ...]' if arr.size > 8 else ']')
