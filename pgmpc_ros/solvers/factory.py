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
One place that builds a horizon solver by backend name.

``production`` is the path the controllers, ``pgmpc_compare`` and the nodes use. ``highs``
(:class:`~pgmpc_ros.solvers.highs_solver.HighsSolver`) needs the optional ``highspy``
(extra ``highs``).
"""

from typing import Optional

from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients

BACKENDS = ('production', 'clarabel', 'highs', 'cvxpy', 'casadi')

#: The backend of the full-horizon optimum (the benchmark row of every table).
OPTIMUM_BACKEND = 'cvxpy'


def make_solver(ocp: EconomicOCP, terminal: Optional[TerminalIngredients] = None,
                backend: str = 'production', time_limit: Optional[float] = None):
    """
    Build a horizon solver.

    Parameters
    ----------
    ocp : EconomicOCP
        The problem.
    terminal : TerminalIngredients or None
        PG-MPC terminal ingredients, or None for the standard MPC problem.
    backend : str
        One of :data:`BACKENDS`.
    time_limit : float or None
        Per-solve time budget in seconds.

    Returns
    -------
    HorizonSolver
        The solver.

    """
    if backend in ('production', 'clarabel'):
        from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
        return ClarabelSolver(ocp, terminal, time_limit=time_limit)
    if backend == 'highs':
        try:
            from pgmpc_ros.solvers.highs_solver import HighsSolver
        except ImportError as exc:
            raise ImportError(f'the highs backend needs highspy (pip install '
                              f'pgmpc_ros[highs]): {exc}') from exc
        return HighsSolver(ocp, terminal, time_limit=time_limit)
    if backend == 'cvxpy':
        from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver
        return CvxpySolver(ocp, terminal, time_limit=time_limit)
    if backend == 'casadi':
        from pgmpc_ros.solvers.casadi_solver import CasadiSolver
        return CasadiSolver(ocp, terminal, time_limit=time_limit)
    raise ValueError(f'unknown solver backend {backend!r}; choose one of {", ".join(BACKENDS)}')


def optimum_solver(ocp: EconomicOCP):
    """Return the solver of the full-horizon optimum (:data:`OPTIMUM_BACKEND`) for ``ocp``."""
    return make_solver(ocp, None, OPTIMUM_BACKEND)
