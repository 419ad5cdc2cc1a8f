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
The full PG-MPC core loop: the default scenario's 1152 steps through ``simulate``, timed.

The controller ``pgmpc_compare`` runs (the production solver, the guide policy, the plan
check and the safety filter) on the default scenario (24 days, N = 48), built before the
clock starts; the wall time is that of :func:`~pgmpc_ros.core.closed_loop.simulate` alone,
over ``reps`` loops in a row, and the figure checked is their median. The process's CPU
time of each loop is beside it: on a shared machine the wall time also counts the other
jobs' turns on the cores, the CPU time does not.

``python_ms``: the Python of a step, the loop's wall time less the time inside HiGHS's
``run`` (``HighsSolver.run_s``, the primary of the production ``FallbackSolver``), over
its steps (median over the loops). It is all the rest: the controller (rollout, ``x_f``,
candidate, plan check), the solver's updates and reading of the solution, the loop's
model (and a solve the Clarabel fallback answered, none on this scenario). None for a
production backend without ``run_s``.
"""

import time
from typing import Callable

import numpy as np

from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.energy.runs import scenario_controller
from pgmpc_ros.energy.scenario import default_scenario


def core_loop(reps: int, tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Time ``reps`` full PG-MPC closed loops on the default scenario.

    Parameters
    ----------
    reps : int
        Loops timed (at least one).
    tick : callable
        Called once at the end.

    Returns
    -------
    dict
        ``steps``, ``wall_s`` and ``cpu_s`` (each loop), ``median_s``, ``cpu_median_s``,
        ``min_s``, ``per_step_ms`` (the
        median loop over its steps), ``python_ms`` (see the module docstring),
        ``total_cost`` and ``same_cost`` (every loop paid the same total).

    """
    scenario = default_scenario()
    walls, cpus, costs, python = [], [], [], []
    for _ in range(max(1, int(reps))):
        controller = scenario_controller('pgmpc', scenario)
        highs = getattr(controller.solver, 'primary', controller.solver)  # FallbackSolver's
        run_before = getattr(highs, 'run_s', None)
        start, cpu_start = time.perf_counter(), time.process_time()
        loop = simulate(scenario.ocp, controller, scenario.x0, scenario.w, scenario.steps)
        walls.append(time.perf_counter() - start)
        cpus.append(time.process_time() - cpu_start)
        costs.append(loop.total_cost)
        if run_before is not None:
            native = highs.run_s - run_before
            python.append((walls[-1] - native) * 1e3 / scenario.steps)
    tick('core loop')
    median = float(np.median(walls))
    return {'steps': scenario.steps, 'wall_s': walls, 'median_s': median, 'cpu_s': cpus,
            'cpu_median_s': float(np.median(cpus)),
            'min_s': float(min(walls)), 'per_step_ms': median * 1e3 / scenario.steps,
            'python_ms': float(np.median(python)) if python else None,
            'total_cost': costs[0], 'same_cost': bool(len(set(costs)) == 1)}
