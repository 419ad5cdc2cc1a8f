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
Solver wrappers that record what a solver was asked and what it cost.

:class:`RecordingSolver` sits between a controller and its
:class:`~pgmpc_ros.core.solver.HorizonSolver`: every benchmark that replays the problems
of a closed loop gets them from its ``calls``. It is the only recording solver of the
benchmarks; every module reaches it through :func:`recording`, so that a public
recording solver (in :mod:`pgmpc_ros.core.solver`) can replace it in this one module.

:class:`IterationCounter` sits inside a production solver, in place of its
``clarabel.DefaultSolver``, and counts the interior-point iterations of each solve: a
per-step cost that grows faster than ``N`` is then told apart as more iterations or
dearer ones.
"""

import time
from typing import List, Optional

import numpy as np

from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.core.solver import Plan


class RecordingSolver:
    """
    A :class:`HorizonSolver` that passes calls on and keeps each problem it was given.

    Attributes
    ----------
    inner : HorizonSolver
        The solver that solves.
    calls : list of tuple
        ``(x, w, x_f, warm_u, plan)`` of each solve, copies of the arguments.
    cpu_s : list of float
        Thread CPU time of each solve, in seconds.

    """

    def __init__(self, inner):
        self.inner = inner
        self.calls = []
        self.cpu_s = []

    def solve(self, x, w, x_f=None, warm_u=None) -> Plan:
        """Solve with the inner solver and record ``(x, w, x_f, warm_u, plan)``."""
        start = time.thread_time()
        plan = self.inner.solve(x, w, x_f, warm_u)
        self.cpu_s.append(time.thread_time() - start)
        self.calls.append((np.array(x), np.array(w), None if x_f is None else np.array(x_f),
                           None if warm_u is None else np.array(warm_u), plan))
        return plan

    def set_terminal(self, terminal: TerminalIngredients) -> None:
        """Pass on."""
        self.inner.set_terminal(terminal)


def recording(solver) -> RecordingSolver:
    """
    Return ``solver`` wrapped in the benchmarks' recording solver.

    Parameters
    ----------
    solver : HorizonSolver
        The solver to record.

    Returns
    -------
    RecordingSolver
        The wrapper; its ``calls`` and ``cpu_s`` grow with each solve.

    """
    return RecordingSolver(solver)


class IterationCounter:
    """
    Count the interior-point iterations of a production solver's Clarabel calls.

    It stands in for the ``clarabel.DefaultSolver`` a
    :class:`~pgmpc_ros.solvers.clarabel_solver.ClarabelSolver` keeps (``_solver``) and
    records each ``solve``'s iterations and wall time; :meth:`attach` returns None for any
    other solver.
    """

    def __init__(self, inner):
        self.inner = inner
        self.iterations: List[int] = []
        self.solve_s: List[float] = []

    @classmethod
    def attach(cls, solver) -> Optional['IterationCounter']:
        """Wrap ``solver._solver`` (a Clarabel solver) and return the counter, else None."""
        inner = getattr(solver, '_solver', None)
        if inner is None or not hasattr(inner, 'solve') or not hasattr(inner, 'update'):
            return None
        counter = cls(inner)
        solver._solver = counter
        return counter

    def solve(self):
        """Solve with the Clarabel solver and record its iterations and time."""
        start = time.perf_counter()
        solution = self.inner.solve()
        self.solve_s.append(time.perf_counter() - start)
        self.iterations.append(int(getattr(solution, 'iterations', 0)))
        return solution

    def __getattr__(self, name):
        """Return the Clarabel solver's attribute (``update``, ...)."""
        if name == 'inner':
            raise AttributeError(name)
        return getattr(self.inner, name)
