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
The full-horizon optimum, the lower bound of every closed loop's cost, timed.

:func:`~pgmpc_ros.core.closed_loop.full_horizon_optimum` solves one program over the whole
run. The production solver solves it over ``steps`` steps of the default profile (tiled);
the cvxpy reference is timed beside the production solver on ``ref_steps`` only: its DPP
parameter tensor grows as ``steps^2`` (at 11520 steps numpy would ask for about 25 GiB).
"""

import time
from typing import Callable

from pgmpc_ros.cli.bench.problems import tiled_scenario
from pgmpc_ros.core.closed_loop import full_horizon_optimum
from pgmpc_ros.solvers.factory import optimum_solver


def full_horizon(steps: int, ref_steps: int,
                 tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Time the full-horizon optimum over ``steps`` steps (default profile tiled).

    Parameters
    ----------
    steps : int
        Steps of the production solver's program.
    ref_steps : int
        Steps of the program both solvers solve.
    tick : callable
        Called with a label after each solve.

    Returns
    -------
    dict
        ``steps``, ``ref_steps``; ``production_s``, ``production_ref_s``, ``cvxpy_ref_s``
        and the ``_cost`` of each; ``cost`` and ``max_violation`` of the production
        solver's ``steps``-step optimum.

    """
    from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver
    out = {'steps': steps, 'ref_steps': ref_steps}
    for label, n, factory in (('production', steps, optimum_solver),
                              ('production_ref', ref_steps, optimum_solver),
                              ('cvxpy_ref', ref_steps, CvxpySolver)):
        scenario = tiled_scenario(n, 1)
        start = time.perf_counter()
        result = full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, n,
                                      solver_factory=factory)
        out[f'{label}_s'] = time.perf_counter() - start
        out[f'{label}_cost'] = result.total_cost
        if label == 'production':
            out['cost'], out['max_violation'] = result.total_cost, result.max_violation
        tick(f'full horizon {label}')
    return out
