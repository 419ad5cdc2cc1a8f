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
Match the state and the price forecast of one step by their stamps; account for lost steps.

The controller acts on a step only when it holds the state and the forecast stamped with
that step's time. :class:`StepPairs` keeps several states and forecasts, each under its
stamp (a valid message of one step never displaces one of another step: a state stamped
ahead arriving between the state and the forecast of the current step leaves both
there), and hands out every matched pair once, newest first; older pairs that were never
used are dropped (a late controller acts on the current step, not on history). A state
whose forecast never comes can be taken alone (:meth:`StepPairs.take_state`); the newest
forecast held of an earlier step then still gives the step data of the current step.

:class:`StepLedger` keeps, for the steps not yet commanded, why each has no command, so
that every step that ends without a command is counted and reported with its cause.

:func:`awaiting_controller` is the other side, for the nodes that publish the steps in
lockstep (the plant, the bag player): before the first command, a step is held, not timed
out, while no controller publishes on the command topic, so a controller that is still
starting costs no step.
"""

from typing import Dict, List, Optional, Tuple

import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.interface import node_topic

Stamp = Tuple[int, int]

#: How many states and forecasts :class:`StepPairs` keeps, each (the newest stamps).
KEEP = 8


class StepPairs:
    """The states and forecasts held by stamp, and which step was last handed out."""

    def __init__(self, keep: int = KEEP):
        self._keep = int(keep)
        self._states: Dict[Stamp, np.ndarray] = {}
        self._forecasts: Dict[Stamp, np.ndarray] = {}
        self.last_taken: Optional[Stamp] = None

    def _put(self, held: Dict[Stamp, np.ndarray], stamp: Stamp, values: np.ndarray) -> None:
        held[stamp] = values
        while len(held) > self._keep:
            del held[min(held)]

    def add_state(self, stamp: Stamp, x: np.ndarray) -> None:
        """Keep the state ``x`` of ``stamp`` (one of a step already handed out is ignored)."""
        if self.last_taken is None or stamp > self.last_taken:
            self._put(self._states, stamp, x)

    def add_forecast(self, stamp: Stamp, prices: np.ndarray) -> None:
        """Keep the forecast of ``stamp`` (the newest of the same stamp replaces it)."""
        self._put(self._forecasts, stamp, prices)

    def peek(self) -> Optional[Stamp]:
        """Return the newest stamp of a matched pair not yet taken, or None."""
        matched = [stamp for stamp in self._states if stamp in self._forecasts
                   and (self.last_taken is None or stamp > self.last_taken)]
        return max(matched) if matched else None

    def _mark_taken(self, stamp: Stamp) -> None:
        """Mark ``stamp`` taken; drop the states up to it, the forecasts before the newest."""
        self.last_taken = stamp
        self._states = {s: x for s, x in self._states.items() if s > stamp}
        held = self.forecast_before(stamp)
        self._forecasts = {s: p for s, p in self._forecasts.items()
                           if s > stamp or (held is not None and s == held[0])}

    def take(self) -> Optional[Tuple[Stamp, np.ndarray, np.ndarray]]:
        """Return ``(stamp, x, prices)`` of a new matched pair and mark it taken, or None."""
        stamp = self.peek()
        if stamp is None:
            return None
        pair = stamp, self._states[stamp], self._forecasts[stamp]
        self._mark_taken(stamp)
        return pair

    def pending_state(self, stamp: Optional[Stamp] = None) -> Optional[Tuple[Stamp, np.ndarray]]:
        """
        Return ``(stamp, x)`` of a state not yet taken (matched or not), or None.

        That of ``stamp`` when given, else the newest.
        """
        if stamp is None:
            stamp = max(self._states, default=None)
        if stamp is None or stamp not in self._states:
            return None
        return stamp, self._states[stamp]

    def take_state(self, stamp: Optional[Stamp] = None) -> Optional[Tuple[Stamp, np.ndarray]]:
        """Return ``(stamp, x)`` of :meth:`pending_state` and mark its step taken, or None."""
        pending = self.pending_state(stamp)
        if pending is not None:
            self._mark_taken(pending[0])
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
        self._states, self._forecasts, self.last_taken = {}, {}, None
        return True

    def forecast_before(self, stamp: Stamp) -> Optional[Tuple[Stamp, np.ndarray]]:
        """Return the newest forecast held stamped at or before ``stamp``, or None."""
        older = [s for s in self._forecasts if s <= stamp]
        return (max(older), self._forecasts[max(older)]) if older else None

    @property
    def forecast(self) -> Optional[Tuple[Stamp, np.ndarray]]:
        """Return the newest forecast held ``(stamp, prices)``, or None."""
        if not self._forecasts:
            return None
        newest = max(self._forecasts)
        return newest, self._forecasts[newest]


#: Why a step ended without a command, from the least to the most telling.
LOST_CAUSES = ('no_state', 'state_rejected', 'forecast', 'unsafe')


class StepLedger:
    """
    The steps a node commanded, and why the others ended without a command.

    The node notes what it learns of a step (:meth:`note`: a rejected state, a state held
    without a usable forecast, a command found unsafe); when it commands a later step,
    :meth:`commanded` returns every step in between with its cause, counted in
    :attr:`counts`. A step of which nothing was noted had no valid state (``no_state``).

    Attributes
    ----------
    counts : dict
        Steps lost by cause (:data:`LOST_CAUSES`).
    last_commanded : int or None
        The last step commanded.

    """

    def __init__(self):
        self.counts: Dict[str, int] = dict.fromkeys(LOST_CAUSES, 0)
        self.last_commanded: Optional[int] = None
        self._why: Dict[int, Tuple[str, str]] = {}
        #: The last notes of steps at or before the last one commanded: of a new timeline
        #: whose messages came before the clock went back (see :meth:`restart`).
        self._behind: Dict[int, Tuple[str, str]] = {}

    @property
    def lost(self) -> int:
        """Return the number of steps that ended without a command."""
        return sum(self.counts.values())

    def note(self, step: int, cause: str, reason: str) -> None:
        """Note why ``step`` has no command yet (a more telling cause replaces a lesser)."""
        notes = self._why
        if self.last_commanded is not None and step <= self.last_commanded:
            notes = self._behind
            while len(notes) >= KEEP:
                del notes[min(notes)]
        held = notes.get(step)
        if held is None or LOST_CAUSES.index(cause) >= LOST_CAUSES.index(held[0]):
            notes[step] = (cause, reason)

    def commanded(self, step: int) -> List[Tuple[int, str, str]]:
        """
        Mark ``step`` commanded; return ``(step, cause, reason)`` of each step lost before it.

        The steps lost are those after the last step commanded (before the first command:
        from the first step noted) and before ``step``.
        """
        if self.last_commanded is not None:
            first = self.last_commanded + 1
        else:
            first = min([s for s in self._why if s < step], default=step)
        lost = []
        for k in range(first, step):
            cause, reason = self._why.get(k, ('no_state', 'no valid state came'))
            self.counts[cause] += 1
            lost.append((k, cause, reason))
        self._why = {k: why for k, why in self._why.items() if k > step}
        self.last_commanded = step
        return lost

    def restart(self, now_step: Optional[int] = None) -> None:
        """
        Start a new timeline (the clock went back to ``now_step``); keep the counts.

        The notes of the old timeline are dropped. Those of steps up to ``now_step`` noted
        while the clock was still on the old timeline (a restarted plant's first state,
        rejected as stale before its ``/clock`` came) are kept: those steps are lost too.
        """
        self._why = {k: why for k, why in self._behind.items()
                     if now_step is not None and k <= now_step}
        self._behind = {}
        self.last_commanded = None


def awaiting_controller(node, wait: bool, got_command: bool) -> bool:
    """
    Return whether a lockstep node holds its step: no controller publishes commands yet.

    True (with an info log, once per 10 s) while ``wait`` (``wait_for_controller``), no
    command has come (``got_command``) and no publisher is matched on the node's command
    topic; the caller then restarts the step's command timeout.
    """
    if not wait or got_command or node.count_publishers(node_topic(interface.COMMAND)) > 0:
        return False
    node.get_logger().info('waiting for a controller on ' + interface.COMMAND,
                           throttle_duration_sec=10.0)
    return True
