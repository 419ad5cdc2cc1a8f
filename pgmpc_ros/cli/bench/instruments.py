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
The iteration counter of the benchmarks (Clarabel or HiGHS iterations per solve).

(The benchmarks record a closed loop's problems with
:class:`pgmpc_ros.core.solver.RecordingSolver`, the core's one recording solver.)

:class:`IterationCounter` sits inside a production solver, in place of its
``clarabel.DefaultSolver``, and counts the interior-point iterations of each solve: a
per-step cost that grows faster than ``N`` is then told apart as more iterations or
dearer ones.
"""

import time
from typing import Callable, List, Optional


class IterationCounter:
    """
    Count the iterations of each solve of a production solver, with its wall time.

    For a :class:`~pgmpc_ros.solvers.clarabel_solver.ClarabelSolver` it stands in for the
    ``clarabel.DefaultSolver`` the solver keeps (``_solver``) and counts interior-point
    iterations; for a :class:`~pgmpc_ros.solvers.highs_solver.HighsSolver` (also the first
    solver of the production :class:`~pgmpc_ros.solvers.fallback_solver.FallbackSolver`)
    it wraps the solver's ``solve`` and counts the simplex iterations of all its runs (the
    lazy cuts' re-solves included). :meth:`attach` returns None for any other solver.
    """

    def __init__(self, solve: Callable, iterations: Callable[[object, int], int],
                 inner=None):
        self._solve = solve
        self._iterations = iterations
        self.inner = inner
        self.iterations: List[int] = []
        self.solve_s: List[float] = []

    @classmethod
    def attach(cls, solver) -> Optional['IterationCounter']:
        """Count the iterations of ``solver``'s solves from now on; None if it cannot."""
        solver = getattr(solver, 'primary', solver)
        clarabel = getattr(solver, '_solver', None)
        if clarabel is not None and hasattr(clarabel, 'solve') and hasattr(clarabel, 'update'):
            counter = cls(clarabel.solve,
                          lambda solution, _: int(getattr(solution, 'iterations', 0)), clarabel)
            solver._solver = counter
            return counter
        if hasattr(solver, 'simplex_iterations'):
            counter = cls(solver.solve, lambda _, before: solver.simplex_iterations - before)
            solver.solve = counter.solve
            return counter
        return None

    def solve(self, *args, **kwargs):
        """Solve, and record the iterations and the wall time of the solve."""
        before = getattr(getattr(self._solve, '__self__', None), 'simplex_iterations', 0)
        start = time.perf_counter()
        result = self._solve(*args, **kwargs)
        self.solve_s.append(time.perf_counter() - start)
        self.iterations.append(self._iterations(result, before))
        return result

    def __getattr__(self, name):
        """Return the wrapped Clarabel solver's attribute (``update``, ...)."""
        if name == 'inner' or self.__dict__.get('inner') is None:
            raise AttributeError(name)
        return getattr(self.inner, name)
