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
The iteration counter of the benchmarks.

(The benchmarks record a closed loop's problems with
:class:`pgmpc_ros.core.solver.RecordingSolver`, the core's one recording solver.)

:class:`IterationCounter` sits inside a production solver, in place of its
``clarabel.DefaultSolver``, and counts the interior-point iterations of each solve: a
per-step cost that grows faster than ``N`` is then told apart as more iterations or
dearer ones.
"""

import time
from typing import List, Optional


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
