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
A backtest of a year: three controllers over 17,520 half-hourly steps, timed.

:func:`~pgmpc_ros.energy.backtest.backtest` runs PG-MPC, standard economic MPC and the
guide policy each as one continuous closed loop over the period, then the perfect-foresight
optimum of the whole period (one program, the production solver) and the monthly figures.
The period is the default price profile tiled to a year (the default site, N = 48, perfect
forecast, the fixed guide policy): what is timed is the engine, not a market. The figure
checked is the wall time of the whole call; the process's CPU time is beside it.
"""

import time
from typing import Callable

from pgmpc_ros.cli.bench.problems import tiled_scenario
from pgmpc_ros.energy.backtest import backtest, BACKTEST_CONTROLLERS, Period

#: Half-hourly steps of a year.
YEAR_STEPS = 17520
#: The horizon of the backtest.
BACKTEST_N = 48


def year_backtest(steps: int, tick: Callable[[str], None] = lambda text: None) -> dict:
    """
    Time a backtest of the three controllers over ``steps`` steps of the tiled profile.

    Parameters
    ----------
    steps : int
        Closed-loop steps (:data:`YEAR_STEPS` for the target).
    tick : callable
        Called once at the end.

    Returns
    -------
    dict
        ``steps``, ``N``, ``wall_s`` and ``cpu_s`` (the whole backtest: wall and the
        process's CPU time), ``months``, ``grid_only``,
        ``optimum_cost``, ``optimum_s`` and ``controllers``: per controller its loop's
        ``wall_s``, ``cost``, ``capture`` and ``max_violation``.

    """
    period = Period(tiled_scenario(steps, BACKTEST_N))
    start, cpu_start = time.perf_counter(), time.process_time()
    report = backtest(period, BACKTEST_CONTROLLERS)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    controllers = {}
    for name in BACKTEST_CONTROLLERS:
        figures = report.total.controllers[name]
        controllers[name] = {'wall_s': report.runs[name].wall_s, 'cost': figures.cost,
                             'capture': figures.capture,
                             'max_violation': figures.max_violation}
    tick('backtest')
    return {'steps': steps, 'N': BACKTEST_N, 'wall_s': wall, 'cpu_s': cpu,
            'months': len(report.months),
            'grid_only': report.total.grid_only, 'optimum_cost': report.total.optimum,
            'optimum_s': report.optimum.wall_s, 'controllers': controllers}
