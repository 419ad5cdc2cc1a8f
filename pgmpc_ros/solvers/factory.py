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

``production`` is the path the controllers, ``pgmpc_compare`` and the nodes use: HiGHS
(:class:`~pgmpc_ros.solvers.highs_solver.HighsSolver`, a warm-started dual simplex, two to
three times faster per step than Clarabel at N = 48) with Clarabel
(:class:`~pgmpc_ros.solvers.clarabel_solver.ClarabelSolver`) as the fallback when a HiGHS
solve fails (:class:`~pgmpc_ros.solvers.fallback_solver.FallbackSolver`). ``highs`` and
``clarabel`` are each of them alone. The full-horizon optimum is Clarabel's
(:func:`optimum_solver`): one interior-point solve of a long program beats a cold simplex.
"""

from typing import Optional

from pgmpc_ros.core.problem import EconomicOCP, TerminalIngredients

BACKENDS = ('production', 'clarabel', 'highs', 'cvxpy', 'casadi')

#: The backend of the full-horizon optimum (the benchmark row of every table): the
#: production solver's conic program, not the cvxpy reference, whose canonicalisation of a
#: 1152-step program takes about 270 MB and 0.6-0.9 s where Clarabel takes 0.1 s.
OPTIMUM_BACKEND = 'clarabel'
#: Clarabel's stopping rules for the full-horizon optimum: its inputs are applied through
#: ``exact_input`` and its states rolled out again through ``f``, which adds up the
#: residuals of thousands of dynamics rows. With the defaults (1e-8) the rolled-out states
#: of the 11,520-step optimum leave ``X`` by 2.4e-6; with these, by 2.3e-8 (1152 steps:
#: 2.9e-7 and 2.3e-9), in no more solve time (fewer of its steps are ill-conditioned).
OPTIMUM_SETTINGS = {'tol_feas': 1e-10, 'tol_gap_abs': 1e-10, 'tol_gap_rel': 1e-10}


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
    if backend == 'production':
        from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
        from pgmpc_ros.solvers.fallback_solver import FallbackSolver
        from pgmpc_ros.solvers.highs_solver import HighsSolver
        return FallbackSolver(HighsSolver(ocp, terminal, time_limit=time_limit),
                              ClarabelSolver(ocp, terminal, time_limit=time_limit))
    if backend == 'clarabel':
        from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
        return ClarabelSolver(ocp, terminal, time_limit=time_limit)
    if backend == 'highs':
        from pgmpc_ros.solvers.highs_solver import HighsSolver
        return HighsSolver(ocp, terminal, time_limit=time_limit)
    if backend == 'cvxpy':
        from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver
        return CvxpySolver(ocp, terminal, time_limit=time_limit)
    if backend == 'casadi':
        from pgmpc_ros.solvers.casadi_solver import CasadiSolver
        return CasadiSolver(ocp, terminal, time_limit=time_limit)
    raise ValueError(f'unknown solver backend {backend!r}; choose one of {", ".join(BACKENDS)}')


def optimum_solver(ocp: EconomicOCP):
    """
    Return the solver of the full-horizon optimum for ``ocp``.

    :data:`OPTIMUM_BACKEND` with :data:`OPTIMUM_SETTINGS`, without warm starts (the
    program is solved once).
    """
    from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
    return ClarabelSolver(ocp, None, settings=OPTIMUM_SETTINGS, warm_start_min_n=None)
