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
The interface every horizon solver implements, and the plan it returns.

A solver is built once for an :class:`~pgmpc_ros.core.problem.EconomicOCP` and, for
PG-MPC, a :class:`~pgmpc_ros.core.problem.TerminalIngredients`; each step it solves
``min V_N(x, x_f, u)`` over ``U_N(x, x_f)`` (paper, eq. (pgmpc)) for new ``x``, step data
and ``x_f``. Built without terminal ingredients it solves the standard economic MPC
problem (same horizon and constraints, no terminal cost or region).

:class:`RecordingSolver` wraps any solver and keeps every call (the theory trace reads the
objectives from it, the benchmarks re-solve the recorded problems).
"""

from dataclasses import dataclass
import time
from typing import List, NamedTuple, Optional, Protocol

import numpy as np

from pgmpc_ros.core.problem import TerminalIngredients


@dataclass(frozen=True)
class Plan:
    """
    The outcome of one horizon solve.

    Attributes
    ----------
    ok : bool
        True when the solver reports an optimal solution with finite values.
    status : str
        The solver's status word (``optimal``, ``infeasible``, ``time_limit``, ...).
    u : numpy.ndarray
        Optimal inputs ``u0(0..N-1)``, shape ``(N, n_u)`` (NaN when not ok).
    x : numpy.ndarray
        Predicted states ``x0(0..N)``, shape ``(N + 1, n_x)`` (NaN when not ok).
    objective : float
        ``V_N^0(x, x_f)`` (NaN when not ok).
    solve_s : float
        Wall time of the solve call, in seconds, as the caller sees it.
    terminal_slack : float
        The slack ``s`` of a soft terminal constraint ``|x(N) - x_f| <= tau + s``
        (:attr:`~pgmpc_ros.core.problem.TerminalIngredients.slack_penalty` > 0); 0 for the
        hard constraint and without terminal ingredients (NaN when not ok).

    """

    ok: bool
    status: str
    u: np.ndarray
    x: np.ndarray
    objective: float
    solve_s: float
    terminal_slack: float = 0.0


def failed_plan(status: str, N: int, n_x: int, n_u: int, solve_s: float) -> Plan:
    """Return a :class:`Plan` that records a failed solve."""
    return Plan(ok=False, status=status, u=np.full((N, n_u), np.nan),
                x=np.full((N + 1, n_x), np.nan), objective=float('nan'), solve_s=solve_s,
                terminal_slack=float('nan'))


class HorizonSolver(Protocol):
    """What the controllers need from a solver backend."""

    def solve(self, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray] = None,
              warm_u: Optional[np.ndarray] = None) -> Plan:
        """
        Solve the horizon problem.

        Parameters
        ----------
        x : numpy.ndarray
            Current state ``x``, shape ``(n_x,)``.
        w : numpy.ndarray
            Step data ``w(k..k+N-1)``, shape ``(N, n_w)``.
        x_f : numpy.ndarray, optional
            Terminal-region centre; ignored by a solver built without terminal ingredients.
        warm_u : numpy.ndarray, optional
            Initial guess ``(N, n_u)``: the controllers pass the candidate ``zeta`` when
            the solve continues the run (None after a fresh start or a re-centring).
            CasADi starts from it; the production solver (from ``WARM_START_MIN_N`` on)
            takes it as the sign to start from its own previous solution; solvers that
            cannot use it ignore it.

        Returns
        -------
        Plan
            The solution or the failure.

        """

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """
        Change ``tau``, ``rho`` and ``slack_penalty`` from the next solve on.

        ``tau`` and ``rho`` are data updates. A hard constraint has no slack variable, so a
        change between a hard (penalty 0) and a soft (penalty > 0) terminal constraint
        rebuilds the problem; a change of a positive penalty is a data update.
        """


class SolveCall(NamedTuple):
    """
    One call of :meth:`HorizonSolver.solve`, as :class:`RecordingSolver` keeps it.

    Attributes
    ----------
    x, w : numpy.ndarray
        The state and the step data passed (copies).
    x_f, warm_u : numpy.ndarray or None
        The centre and the warm start passed (copies; None when not given).
    plan : Plan
        What the solver returned.

    """

    x: np.ndarray
    w: np.ndarray
    x_f: Optional[np.ndarray]
    warm_u: Optional[np.ndarray]
    plan: Plan


class RecordingSolver:
    """
    A :class:`HorizonSolver` that passes each call on to ``inner`` and keeps it.

    Parameters
    ----------
    inner : HorizonSolver
        The solver that solves.

    Attributes
    ----------
    calls : list of SolveCall
        Every solve, in order.
    cpu_s : list of float
        The CPU time of the calling thread in each solve (``time.thread_time``).

    """

    def __init__(self, inner: HorizonSolver):
        self.inner = inner
        self.calls: List[SolveCall] = []
        self.cpu_s: List[float] = []

    @property
    def last(self) -> Optional[Plan]:
        """Return the plan of the latest call (None before the first)."""
        return self.calls[-1].plan if self.calls else None

    def solve(self, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray] = None,
              warm_u: Optional[np.ndarray] = None) -> Plan:
        """Solve with ``inner`` and record the call (see :meth:`HorizonSolver.solve`)."""
        start = time.thread_time()
        plan = self.inner.solve(x, w, x_f, warm_u)
        self.cpu_s.append(time.thread_time() - start)
        self.calls.append(SolveCall(np.array(x), np.array(w),
                                    None if x_f is None else np.array(x_f),
                                    None if warm_u is None else np.array(warm_u), plan))
        return plan

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """Pass the change on to ``inner``."""
        self.inner.set_terminal(terminal)
