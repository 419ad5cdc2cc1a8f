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
Match the state and the price forecast of one step by their stamps.

The controller acts on a step only when it holds the state and the forecast stamped with
that step's time. :class:`StepPairs` keeps the newest of each and hands out every matched
pair once, newest first; older pairs that were never used are dropped (a late controller
acts on the current step, not on history). A state whose forecast never comes can be taken
alone (:meth:`StepPairs.take_state`); the newest forecast held (of an earlier step) then
still gives the step data of the current step.
"""

from typing import Optional, Tuple

import numpy as np

Stamp = Tuple[int, int]


class StepPairs:
    """The newest state and forecast, and which step was last handed out."""

    def __init__(self):
        self._state: Optional[Tuple[Stamp, np.ndarray]] = None
        self._forecast: Optional[Tuple[Stamp, np.ndarray]] = None
        self.last_taken: Optional[Stamp] = None

    def add_state(self, stamp: Stamp, x: np.ndarray) -> None:
        """Keep the state ``x`` of ``stamp`` (an older stamp than the one held is ignored)."""
        if self._state is None or stamp >= self._state[0]:
            self._state = (stamp, x)

    def add_forecast(self, stamp: Stamp, prices: np.ndarray) -> None:
        """Keep the forecast of ``stamp`` (an older stamp than the one held is ignored)."""
        if self._forecast is None or stamp >= self._forecast[0]:
            self._forecast = (stamp, prices)

    def peek(self) -> Optional[Stamp]:
        """Return the stamp of a matched pair not yet taken, or None."""
        if self._state is None or self._forecast is None:
            return None
        stamp = self._state[0]
        if self._forecast[0] != stamp:
            return None
        if self.last_taken is not None and stamp <= self.last_taken:
            return None
        return stamp

    def take(self) -> Optional[Tuple[Stamp, np.ndarray, np.ndarray]]:
        """Return ``(stamp, x, prices)`` of a new matched pair and mark it taken, or None."""
        stamp = self.peek()
        if stamp is None:
            return None
        self.last_taken = stamp
        return stamp, self._state[1], self._forecast[1]

    def pending_state(self) -> Optional[Tuple[Stamp, np.ndarray]]:
        """Return ``(stamp, x)`` of the newest state not yet taken (matched or not), or None."""
        if self._state is None:
            return None
        if self.last_taken is not None and self._state[0] <= self.last_taken:
            return None
        return self._state

    def take_state(self) -> Optional[Tuple[Stamp, np.ndarray]]:
        """Return ``(stamp, x)`` of :meth:`pending_state` and mark its step taken, or None."""
        pending = self.pending_state()
        if pending is not None:
            self.last_taken = pending[0]
        return pending

    def timeline_restarted(self, stamp: Stamp, now: Optional[Stamp]) -> bool:
        """
        Return whether a state stamped ``stamp`` starts a new timeline; if so, forget all.

        True when the stamp is before the last step handed out and the receiver's clock
        ``now`` agrees with it, ``stamp <= now < last_taken``: the plant (and ``/clock``)
        restarted. A state that is only late (the clock still at or past the last step)
        is not: :meth:`add_state` ignores it. Without this every state of the new
        timeline would be ignored until its stamps passed the old ones.
        """
        if now is None or self.last_taken is None:
            return False
        if not (stamp < self.last_taken and stamp <= now < self.last_taken):
            return False
        self._state = self._forecast = self.last_taken = None
        return True

    @property
    def forecast(self) -> Optional[Tuple[Stamp, np.ndarray]]:
        """Return the newest forecast held ``(stamp, prices)``, or None."""
        return self._forecast
