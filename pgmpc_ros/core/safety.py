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

r"""
Input validation and the one final check of every command before it is published.

**Received messages.** :func:`check_state` and :func:`check_forecast` decide whether a
received state or price forecast may be used at all (finite, right size, within the bounds,
fresh, in order); :func:`check_state_values` and :func:`check_stamp_ahead` are their parts
for a receiver without a step clock (or a forecast's stamp). A state a hair outside the
bounds, within the tolerance the receiver passes (:data:`STATE_TOL` by default;
pgmpc_node's ``state_tolerance``), is accepted as it is: refusing it would stop the
commands for good, since the safe input holds the batteries where they are.

**The safety filter.** :class:`SafetyFilter` (and :func:`safe_command`, one call of it) is
the single place, just before publishing, that decides what is sent. For the state ``x``,
the step data ``w(k)`` and the controller's command ``u`` it returns a command ``u_out``
and a :class:`SafetyReport`. When ``report.safe``, ``u_out``

* is in ``U(k)`` to float precision (:func:`~pgmpc_ros.core.problem.is_exact_input`):
  ``u_lb <= u_out <= u_ub`` exactly and ``|E u_out - e(k)|`` at most
  :data:`~pgmpc_ros.core.problem.BALANCE_RTOL` relative to its round-off scale, where
  ``e(k) = e + D w(k)`` is the step's balance
  (:func:`~pgmpc_ros.core.problem.balance_rhs`);
* has its next state within the state bounds up to ``x_tol`` for the model ``ocp.f`` and
  for every extra model the filter was given (for example the battery with the lowest
  plausible efficiency), where

  .. math::

      x_{tol} = \max\bigl(tol, \; \operatorname{excess}(x)\bigr),

  ``excess(x)`` being how far the state itself is outside the bounds: from a state
  already a hair outside, the command may not take it further out.

The rules, in the order they are applied:

1. **passed**: a command in ``U`` to float precision whose next states are within
   ``x_tol`` is returned unchanged (bit for bit; the filter never moves such a command).
2. **repaired**: any other finite command of the right size is restored into ``U`` by
   :func:`~pgmpc_ros.core.problem.exact_input`, the package's one restoration of the
   bounds and ``E u = e(k)`` (least-norm correction; where a bound stops it, the pivot
   inputs, for the energy example the grid input ``u1 = E_ref - u4 - u5``). The repair
   is accepted when it moves no entry by more than ``tol`` (:data:`REPAIR_TOL`: solver
   round-off, not a new command) and the next states are within ``x_tol``.
3. **blended**: a command in ``U`` (as repaired) whose next state would leave the bounds
   is moved toward the first fallback that passes these checks,

   .. math::

       u_{out} = u_{fb} + \alpha (u - u_{fb}),

   with the largest ``alpha`` in ``[0, 1]`` (bisection, :data:`BLEND_STEPS` halvings, to
   ``2^-50``) whose next states leave the bounds by no more than the fallback's. ``U`` is
   convex, so the blend is in ``U`` up to round-off, which the restoration removes.
   ``alpha = 0`` means the fallback itself (rule 4). ``blend=False`` skips this rule.
4. **fallback**: a command that is not finite, of the wrong size, further than ``tol``
   from ``U`` or not blendable is replaced by the first fallback (tried in order, e.g.
   ``pi(x)``, then grid only) that passes rule 1 or 2. The energy example's grid-only
   input is safe for every ``x`` in ``X`` since ``f(x, u) = x``.
5. **unsafe**: no fallback passes (or the state is not finite or of the wrong size, so no
   next state can be checked): ``report.safe`` is False and the caller must not publish
   ``u_out`` (the nodes publish nothing for that step; the plant applies grid only after
   its command timeout).

The plant checks every command again (bounds, exact balance, next state) and applies grid
only to one that fails: the controller does not trust its inputs, the plant does not trust
the controller.

Everything here works on numpy arrays and frozen dataclasses, without ROS; a
:class:`SafetyFilter` holds its configuration only, nothing from one command to the next.
"""

from dataclasses import dataclass, replace
import math
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from pgmpc_ros.core.problem import (balance_excess, balance_rhs, bounds_excess, EconomicOCP,
                                    exact_input, exact_values, finite_floats, input_violation,
                                    is_exact_input, state_violation)

#: Largest change a repair may make to a command: solver round-off, not a new command.
REPAIR_TOL = 1e-6
#: Allowance on the state bounds, for received states and for the next predicted state.
STATE_TOL = 1e-6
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


def next_state_violation(ocp: EconomicOCP, x: np.ndarray, u: np.ndarray, w_k: np.ndarray,
                         models: Sequence[Dynamics] = ()) -> float:
    """Return how far ``f(x, u)`` leaves the state bounds, worst over ``ocp.f`` and ``models``."""
    worst = 0.0
    for f in (ocp.f, *models):
        worst = max(worst, state_violation(ocp, np.asarray(f(x, u, w_k), dtype=float)))
        if worst == float('inf'):
            break
    return worst


@dataclass(frozen=True)
class _Step:
    """What one check is about: the state (None if unusable), data, allowance, fallbacks."""

    x: Optional[np.ndarray]
    w_k: np.ndarray
    x_tol: float
    fallbacks: List[Optional[np.ndarray]]


class SafetyFilter:
    """
    The final check of every command (the rules are in the module docstring).

    Parameters
    ----------
    ocp : EconomicOCP
        Gives ``U(k)`` (bounds and ``E u = e + D w(k)``), ``f`` and ``X``.
    models : sequence of callable
        More dynamics ``f(x, u, w)`` the next state must stay in bounds for (e.g. the model
        with the lowest plausible efficiency); ``ocp.f`` is always checked.
    tol : float
        The largest repair (and next-state excess) accepted as round-off.
    blend : bool
        Move a command in ``U`` whose next state leaves the bounds toward the fallback
        instead of replacing it.

    """

    def __init__(self, ocp: EconomicOCP, models: Sequence[Dynamics] = (),
                 tol: float = REPAIR_TOL, blend: bool = True):
        self.ocp = ocp
        self.models = tuple(models)
        self.tol = tol
        self.blend = blend

    def command(self, x, u, w_k, fallback_u) -> Tuple[np.ndarray, SafetyReport]:
        """
        Return the command to publish for state ``x`` and a report of what was done to ``u``.

        Parameters
        ----------
        x : array_like
            The current state (validated with :func:`check_state` first).
        u : array_like
            The controller's command.
        w_k : array_like
            The step data ``w(k)``.
        fallback_u : array_like or sequence of array_like
            The safe command(s), tried in order (e.g. ``pi(x)``, then grid only).

        Returns
        -------
        u_out : numpy.ndarray
            The command: when ``report.safe`` it is in ``U`` to float precision and its
            next state is within the bounds up to ``x_tol`` (module docstring) for every
            model.
        report : SafetyReport
            What was done and why.

        """
        unchanged = self._unchanged_if_safe(x, u, w_k)
        if unchanged is not None:
            return unchanged
        return self._full_check(x, u, w_k, fallback_u)

    def next_state_tol(self, x) -> float:
        """Return how far the next state may leave the bounds: ``tol``, or ``x``'s own excess."""
        try:
            excess = state_violation(self.ocp, np.asarray(x, dtype=float).reshape(-1))
        except (TypeError, ValueError):
            return self.tol
        return max(self.tol, excess) if math.isfinite(excess) else self.tol

    def _next_violation(self, x: np.ndarray, u: np.ndarray, w_k: np.ndarray) -> float:
        return next_state_violation(self.ocp, x, u, w_k, self.models)

    def _unchanged_if_safe(self, x, u, w_k) -> Optional[Tuple[np.ndarray, SafetyReport]]:
        """
        Return rule 1's result when ``u`` passes unchanged, else None (the full check).

        The common case, checked without a restoration: ``u`` in ``U`` to float precision,
        a finite state of the right size and every next state within ``x_tol``.
        """
        ocp = self.ocp
        try:
            values, x_values = finite_floats(u, ocp.n_u), finite_floats(x, ocp.n_x)
            w_k = np.asarray(w_k, dtype=float).reshape(-1)
            rhs = balance_rhs(ocp, w_k).tolist()
        except (TypeError, ValueError):
            return None
        if values is None or x_values is None or not exact_values(ocp.scalar, values, rhs):
            return None
        u_out = np.array(values)
        violation = self._next_violation(np.array(x_values), u_out, w_k)
        if violation > self.tol and violation > self.next_state_tol(x_values):
            return None
        return u_out, SafetyReport('passed', True, '', balance_excess(ocp.scalar, values, rhs),
                                   violation, 0.0)

    def _full_check(self, x, u, w_k, fallback_u) -> Tuple[np.ndarray, SafetyReport]:
        """Return :meth:`command`'s result by rules 2 to 5: repair, blend, fall back."""
        ocp = self.ocp
        x_tol = self.next_state_tol(x)
        x = _vector(x)
        step = _Step(x, np.asarray(w_k, dtype=float).reshape(-1), x_tol,
                     _fallback_list(fallback_u))
        arr = _vector(u)
        if x is None or x.shape != (ocp.n_x,) or not np.all(np.isfinite(x)):
            return self._fallback(replace(step, x=None), arr,
                                  'state not finite or wrong size: next state unchecked',
                                  float('inf'), float('nan'))
        if arr is None or arr.shape != (ocp.n_u,):
            size = 'not numbers' if arr is None else f'{arr.size} entries, expected {ocp.n_u}'
            return self._fallback(step, None, f'command has {size}', float('inf'),
                                  float('nan'))
        if finite_floats(arr, ocp.n_u) is None:
            return self._fallback(step, arr, f'command is not finite: {_fmt(arr)}',
                                  float('inf'), float('nan'))
        given_violation = input_violation(ocp, arr, step.w_k)
        repaired = self._restored(arr, step.w_k)
        change = float('inf') if repaired is None else _change(arr, repaired)
        if repaired is None or change > self.tol:
            return self._fallback(step, arr, f'command violates the input constraints by '
                                             f'{given_violation:.3g}', given_violation,
                                  float('nan'))
        violation = self._next_violation(x, repaired, step.w_k)
        if violation <= x_tol:
            action = 'passed' if change == 0.0 else 'repaired'
            return repaired, SafetyReport(action, True, '', given_violation, violation, change)
        reason = f'next state would leave the bounds by {violation:.3g}'
        blended = self._blended(step, arr, repaired, reason, given_violation, violation)
        if blended is not None:
            return blended
        return self._fallback(step, arr, reason, given_violation, violation)

    def _restored(self, u: np.ndarray, w_k: np.ndarray) -> Optional[np.ndarray]:
        """Return ``u`` when it is in ``U(k)`` to float precision, else :func:`exact_input`."""
        if is_exact_input(self.ocp, u, w_k):
            return u.copy()     # already in U: the check must not move a controller's input
        return exact_input(self.ocp, u, w_k)

    def _restored_if_safe(self, step: _Step, u: Optional[np.ndarray]) -> Optional[np.ndarray]:
        """Return ``u`` restored (within ``tol``) when its next state is within ``x_tol``."""
        if u is None or u.shape != (self.ocp.n_u,) or not np.all(np.isfinite(u)):
            return None
        restored = self._restored(u, step.w_k)
        if restored is None or float(np.max(np.abs(restored - u))) > self.tol:
            return None
        if step.x is not None and self._next_violation(step.x, restored, step.w_k) > step.x_tol:
            return None
        return restored

    def _blended(self, step: _Step, given: np.ndarray, u: np.ndarray, reason: str,
                 input_violation: float, state_violation: float
                 ) -> Optional[Tuple[np.ndarray, SafetyReport]]:
        """Return rule 3's result with the first fallback that passes, None if none blends."""
        if not self.blend:
            return None
        for index, fb in enumerate(step.fallbacks):
            fb_ok = self._restored_if_safe(step, fb)
            if fb_ok is None:
                continue
            alpha, blended = self._blend(step, fb_ok, u)
            if alpha > 0.0:
                return blended, SafetyReport(
                    'blended', True, f'{reason}; moved toward fallback {index} '
                    f'(alpha = {alpha:.6f})', input_violation, state_violation,
                    float(np.max(np.abs(blended - given))), alpha, index)
            break
        return None

    def _blend(self, step: _Step, fb: np.ndarray, u: np.ndarray) -> Tuple[float, np.ndarray]:
        """Return the largest ``alpha`` (bisection) and ``fb + alpha (u - fb)`` that stays safe."""
        target = max(0.0, self._next_violation(step.x, fb, step.w_k))
        lo, hi, best = 0.0, 1.0, fb
        for _ in range(BLEND_STEPS):
            mid = 0.5 * (lo + hi)
            cand = self._restored(fb + mid * (u - fb), step.w_k)
            if cand is not None and self._next_violation(step.x, cand, step.w_k) <= target:
                lo, best = mid, cand
            else:
                hi = mid
        return lo, best

    def _fallback(self, step: _Step, given: Optional[np.ndarray], reason: str,
                  input_violation: float, state_violation: float
                  ) -> Tuple[np.ndarray, SafetyReport]:
        """Return rule 4's result (the first fallback that passes), else rule 5's."""
        for index, fb in enumerate(step.fallbacks):
            checked = self._restored_if_safe(step, fb)
            if checked is not None:
                return checked, SafetyReport(
                    'fallback' if step.x is not None else 'unsafe', step.x is not None,
                    f'{reason}; fallback {index} used', input_violation, state_violation,
                    _change(given, checked), 0.0, index)
        last = step.fallbacks[-1] if step.fallbacks else None
        out = None if last is None else self._restored(np.nan_to_num(last), step.w_k)
        if out is None:
            out = np.clip(np.nan_to_num(last if last is not None else np.zeros(self.ocp.n_u)),
                          self.ocp.u_lb, self.ocp.u_ub)
        return out, SafetyReport('unsafe', False, f'{reason}; no fallback passed the check',
                                 input_violation, state_violation, _change(given, out), 0.0,
                                 len(step.fallbacks) - 1)


def safe_command(ocp: EconomicOCP, x, u, w_k, fallback_u,
                 models: Sequence[Dynamics] = (), tol: float = REPAIR_TOL,
                 blend: bool = True) -> Tuple[np.ndarray, SafetyReport]:
    """
    Return ``SafetyFilter(ocp, models, tol, blend).command(x, u, w_k, fallback_u)``.

    See :class:`SafetyFilter` and the module docstring for the parameters and the rules.
    """
    return SafetyFilter(ocp, models, tol, blend).command(x, u, w_k, fallback_u)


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
