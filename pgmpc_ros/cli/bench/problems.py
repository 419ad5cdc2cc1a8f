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
The problems every benchmark times: the default scenario tiled, and one recorded loop.

All benchmarks solve the problems PG-MPC meets in closed loop on the default scenario
(24 days of half-hourly prices, N = 48) with the production solver. A benchmark that needs
more steps or another horizon tiles the default price profile (:func:`tiled_scenario`);
one that compares solvers records the loop's solve calls once (:func:`pgmpc_loop`) and
hands the same problems to each solver.
"""

from typing import Optional

import numpy as np

from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.core.solver import RecordingSolver
from pgmpc_ros.energy.runs import scenario_controller
from pgmpc_ros.energy.scenario import default_scenario, Scenario


def tiled_scenario(steps: int, N: int, x0: Optional[np.ndarray] = None,
                   shift: int = 0) -> Scenario:
    """
    Return the default scenario with ``N`` and the default profile tiled to ``steps + N``.

    Parameters
    ----------
    steps : int
        Closed-loop steps.
    N : int
        Horizon.
    x0 : numpy.ndarray, optional
        Initial state (default: the default scenario's).
    shift : int
        Steps the tiled profile is rolled by (sites of a fleet differ by it).

    Returns
    -------
    Scenario
        The default scenario itself where ``steps + N + 1`` prices fit in it unshifted.

    """
    base = default_scenario()
    episode = base.prices[:base.steps]
    rows = steps + N + 1
    if shift == 0 and rows <= base.prices.size:
        prices = base.prices[:rows]
    else:
        prices = np.roll(np.tile(episode, rows // episode.size + 2), -shift)[:rows]
    return base.replace(prices=prices, steps=steps, N=N,
                        x0=base.x0 if x0 is None else x0)


def pgmpc_loop(scenario: Scenario, solver=None):
    """
    Run a PG-MPC closed loop on ``scenario`` through a recording solver.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    solver : HorizonSolver, optional
        The solver recorded (default: the one ``scenario_controller`` gives, the production
        solver).

    Returns
    -------
    tuple
        ``(loop, recorder)``: the closed-loop result and the
        :class:`~pgmpc_ros.core.solver.RecordingSolver` with every solve call
        of the loop.

    """
    controller = scenario_controller('pgmpc', scenario)
    recorder = RecordingSolver(controller.solver if solver is None else solver)
    controller.solver = recorder
    loop = simulate(scenario.ocp, controller, scenario.x0, scenario.w, scenario.steps)
    return loop, recorder


def sample_calls(calls: list, count: int) -> list:
    """Return ``count`` of ``calls`` spread evenly over the loop (all when they are fewer)."""
    if len(calls) <= count:
        return list(calls)
    picks = np.unique(np.linspace(0, len(calls) - 1, count).round().astype(int))
    return [calls[i] for i in picks]
