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
The controller's gate for received states and forecasts (the checks are the core's).

:class:`InputGate` calls :func:`pgmpc_ros.core.safety.check_state` and
:func:`~pgmpc_ros.core.safety.check_forecast` with the node's bookkeeping (the step of the
last accepted state, the node's current step, the age limit in steps) and counts every
rejection by kind (:data:`KINDS`), so that the node can report the counts in
``/diagnostics``. It also rejects a vector whose names are not the interface's
(:meth:`InputGate.misnamed`), a forecast whose demand is not the one the node plans with
(:meth:`InputGate.wrong_demand`) and a stamp further than ``stamp_tol_s`` from the step grid
(:meth:`InputGate.on_grid`): such a stamp names no step, and matched to the nearest one it
would pair a state with a forecast of another time.
"""

from typing import Dict, Optional, Tuple

import numpy as np

from pgmpc_ros import interface
from pgmpc_ros.core.problem import EconomicOCP
from pgmpc_ros.core.safety import (check_forecast, check_stamp_ahead, check_state, STATE_TOL,
                                   Verdict)

#: Kinds of rejected input, as counted and reported (``rejected_<kind>``).
KINDS = ('state_size', 'state_finite', 'state_bounds', 'state_stale', 'state_future',
         'state_backwards', 'state_names', 'state_grid', 'forecast_format',
         'forecast_finite', 'forecast_short', 'forecast_future', 'forecast_names',
         'forecast_grid', 'forecast_demand')
#: The default ``stamp_tolerance``: seconds a stamp may lie off the step grid.
STAMP_TOLERANCE_S = 1e-3

# The first words of the core's reasons that name each kind (see core.safety).
_STATE_WORDS = (('entries, expected', 'state_size'), ('not a list', 'state_size'),
                ('not finite', 'state_finite'), ('outside', 'state_bounds'),
                ('stale', 'state_stale'), ('ahead of now', 'state_future'),
                ('backwards', 'state_backwards'))
_FORECAST_WORDS = (('not a list', 'forecast_format'), ('not a multiple', 'forecast_format'),
                   ('not finite', 'forecast_finite'),
                   ('ahead of now', 'forecast_future'), ('needed', 'forecast_short'))


def grid_offset_s(stamp: Tuple[int, int], dt_s: float) -> float:
    """Return how far (seconds) the stamp ``(sec, nanosec)`` lies from the nearest step time."""
    total_ns = int(stamp[0]) * 1_000_000_000 + int(stamp[1])
    step = interface.step_of_stamp(int(stamp[0]), int(stamp[1]), dt_s)
    sec, nanosec = interface.stamp_of_step(step, dt_s)
    return abs(total_ns - (sec * 1_000_000_000 + nanosec)) * 1e-9


def kind_of(reason: str, words) -> str:
    """Return the kind whose words occur in the core's ``reason`` (the last kind if none)."""
    for word, kind in words:
        if word in reason:
            return kind
    return words[-1][1]


class InputGate:
    """
    Accept or reject states and forecasts, remembering what the checks need.

    Parameters
    ----------
    ocp : EconomicOCP
        Gives the sizes, the bounds and ``N``.
    max_age_steps : int
        A state stamped more than this many steps before (or after) the node's current
        step is rejected.
    state_tol : float
        How far outside the bounds a state may lie and still be accepted (a reading a hair
        below empty or above full). It is used as it is: the controller plans from it and
        the command check lets no command take it further out.
    dt_s : float
        The step length (seconds): the step grid of the stamps.
    stamp_tol_s : float
        How far (seconds) a stamp may lie off the step grid.

    Attributes
    ----------
    counts : dict
        Rejections by kind (:data:`KINDS`).
    last_state_step : int or None
        The step of the newest accepted state.
    acted_step : int or None
        The step the node last acted on: a state of an earlier step is rejected as going
        backwards (one of a later step held meanwhile, e.g. stamped ahead, does not make the
        current step's state go backwards).
    last_reason : str
        The reason of the last rejection ('' before the first).

    """

    def __init__(self, ocp: EconomicOCP, max_age_steps: int, state_tol: float = STATE_TOL,
                 dt_s: float = 1800.0, stamp_tol_s: float = STAMP_TOLERANCE_S):
        self.ocp = ocp
        self.max_age_steps = int(max_age_steps)
        self.state_tol = float(state_tol)
        self.dt_s = float(dt_s)
        self.stamp_tol_s = float(stamp_tol_s)
        self.counts: Dict[str, int] = dict.fromkeys(KINDS, 0)
        self.last_state_step: Optional[int] = None
        self.acted_step: Optional[int] = None
        self.last_reason = ''
        self.accepted = 0

    @property
    def rejected(self) -> int:
        """Return the number of rejected messages."""
        return sum(self.counts.values())

    def state(self, x: np.ndarray, stamp_step: int, now_step: Optional[int]) -> Verdict:
        """
        Check a received state; an accepted one becomes the last accepted state.

        Parameters
        ----------
        x : numpy.ndarray
            The state as received.
        stamp_step : int
            The step its stamp names.
        now_step : int or None
            The node's current step; None when the node's clock has not started (sim time
            before the first ``/clock``): then the age is not checked, only the order.

        """
        now = stamp_step if now_step is None else now_step
        verdict = check_state(x, stamp_step, self.acted_step, now, self.max_age_steps,
                              self.ocp, self.state_tol)
        if verdict.ok and (self.last_state_step is None or stamp_step > self.last_state_step):
            self.last_state_step = int(stamp_step)
        return self._count(verdict, _STATE_WORDS)

    def forecast(self, prices: np.ndarray, stamp_step: Optional[int] = None,
                 now_step: Optional[int] = None) -> Verdict:
        """
        Check a received forecast: finite, at least ``N + 1`` rows, not ahead.

        Parameters
        ----------
        prices : numpy.ndarray
            The forecast as received.
        stamp_step : int, optional
            The step its stamp names.
        now_step : int, optional
            The node's current step. With both given, a forecast stamped more than
            ``max_age_steps`` ahead is rejected: held as the newest, it would hold back
            every later forecast (an older stamp does no harm: a newer one replaces it).

        """
        verdict = check_forecast(prices, self.ocp.N + 1, self.ocp.n_w)
        if verdict.ok and stamp_step is not None and now_step is not None:
            verdict = check_stamp_ahead('forecast', stamp_step, now_step, self.max_age_steps)
        return self._count(verdict, _FORECAST_WORDS)

    def clock_went_back(self, now_step: Optional[int]) -> bool:
        """
        Return whether the clock is behind the last accepted state by more than the age limit.

        That happens when the simulation behind ``/clock`` restarted, or the clock was set
        back: every state of the new timeline would be rejected as going backwards. When
        it returns True the last accepted state is forgotten (the caller starts afresh).
        """
        if (now_step is None or self.last_state_step is None
                or now_step >= self.last_state_step - self.max_age_steps):
            return False
        self.last_state_step = self.acted_step = None
        return True

    def on_grid(self, what: str, stamp: Tuple[int, int]) -> Verdict:
        """Check that a stamp lies within ``stamp_tol_s`` of the step grid (counted if not)."""
        offset = grid_offset_s(stamp, self.dt_s)
        if offset <= self.stamp_tol_s:
            return Verdict(True)
        step = interface.step_of_stamp(int(stamp[0]), int(stamp[1]), self.dt_s)
        return self._count(Verdict(False, (
            f'{what} stamp {stamp[0]}.{int(stamp[1]):09d} s is off the step grid by '
            f'{offset:.9g} s (nearest step {step}, stamp_tolerance {self.stamp_tol_s:g} s)')),
            (), f'{what}_grid')

    def misnamed(self, what: str, reason: str) -> Verdict:
        """Count a state or forecast whose names are not the interface's (``reason``)."""
        return self._count(Verdict(False, reason), (), f'{what}_names')

    def wrong_demand(self, reason: str) -> Verdict:
        """Count a forecast whose demand (``effort``) is not the one planned with (``reason``)."""
        return self._count(Verdict(False, reason), (), 'forecast_demand')

    def unreadable(self, what: str, reason: str) -> Verdict:
        """Count a message whose bytes are no ``JointState`` (``what``: state or forecast)."""
        words = _STATE_WORDS if what == 'state' else _FORECAST_WORDS
        return self._count(Verdict(False, f'{what} is not a list of numbers ({reason})'),
                           words)

    def _count(self, verdict: Verdict, words, kind: str = '') -> Verdict:
        if verdict.ok:
            self.accepted += 1
        else:
            self.counts[kind or kind_of(verdict.reason, words)] += 1
            self.last_reason = verdict.reason
        return verdict
