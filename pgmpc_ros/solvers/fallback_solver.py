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
A horizon solver that asks a second solver when the first one fails.

The production path is HiGHS (warm-started dual simplex, fastest per step) with Clarabel
(interior point, no basis to lose) behind it: a simplex solve can end in a numerical error
or an iteration limit that an interior-point solve of the same problem does not.
"""

from dataclasses import replace
import time
from typing import Optional

import numpy as np
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.core.solver import HorizonSolver, Plan, reset_solver

#: Outcomes of the first solver that are answers, not failures: an infeasible problem is
#: infeasible for the second solver too (the controller re-centres on it), and a solve that
#: used up its time limit leaves the second one none of it.
ANSWERS = ('optimal', 'infeasible', 'time_limit')


class FallbackSolver:
    """
    Solve with ``primary``; when it fails, solve the same problem with ``fallback``.

    A failure is an exception or a plan that is not ok with a status outside
    :data:`ANSWERS`. The fallback solves cold (``warm_u`` is not passed on: its own
    previous solution, if any, is from an older step). ``Plan.solve_s`` of a fallen-back
    solve is the time of both.

    Parameters
    ----------
    primary, fallback : HorizonSolver
        Built for the same problem and terminal ingredients.

    Attributes
    ----------
    fallbacks : int
        Solves the fallback answered.
    last_failure : str
        The primary's status (or exception) of the latest solve that fell back ('' before).

    """

    def __init__(self, primary: HorizonSolver, fallback: HorizonSolver):
        self.primary, self.fallback = primary, fallback
        self.fallbacks = 0
        self.last_failure = ''

    @property
    def terminal(self) -> Optional[TerminalIngredients]:
        """Return the terminal ingredients both solvers hold (None: standard MPC)."""
        return self.primary.terminal

    def solve(self, x: np.ndarray, w: np.ndarray, x_f: Optional[np.ndarray] = None,
              warm_u: Optional[np.ndarray] = None) -> Plan:
        """Solve with the primary, else with the fallback (see HorizonSolver.solve)."""
        start = time.perf_counter()
        try:
            plan = self.primary.solve(x, w, x_f, warm_u)
        except Exception as exc:  # a failing primary is what the fallback is for
            self.last_failure = f'{type(exc).__name__}: {exc}'.splitlines()[0]
        else:
            if plan.ok or plan.status in ANSWERS:
                return plan
            self.last_failure = str(plan.status)
        self.fallbacks += 1
        plan = self.fallback.solve(x, w, x_f)
        return replace(plan, solve_s=time.perf_counter() - start)

    def reset(self) -> None:
        """Reset both solvers (see HorizonSolver.reset)."""
        reset_solver(self.primary)
        reset_solver(self.fallback)

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """Pass the change on to both solvers."""
        self.primary.set_terminal(terminal)
        self.fallback.set_terminal(terminal)
