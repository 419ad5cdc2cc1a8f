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
The whole benchmark in one call: its configurations, its parts in order, its targets.

:func:`run_bench` runs the parts one after the other in one process, so that every
ratio compares runs made minutes apart on the same machine:
:mod:`~pgmpc_ros.cli.bench.solve_latency` (paths (a) to (g), (g) the CVXPYgen row),
:mod:`~pgmpc_ros.cli.bench.backends` (HiGHS and Clarabel side by side),
:mod:`~pgmpc_ros.cli.bench.horizon_scaling`, :mod:`~pgmpc_ros.cli.bench.warm_start`,
:mod:`~pgmpc_ros.cli.bench.full_horizon`, :mod:`~pgmpc_ros.cli.bench.core_loop`,
:mod:`~pgmpc_ros.cli.bench.year_backtest`, :mod:`~pgmpc_ros.cli.bench.fleet_sites` and
:mod:`~pgmpc_ros.cli.bench.ros_loop`.

The targets it checks (:func:`targets`), each printed with its figure, met or not:

* the production path's p50 at least 10x faster than straightforward cvxpy DPP +
  Clarabel, ``(c)/(a) >= 10``, by both the wall and the thread CPU time ratio (on a
  loaded machine the wall ratio grows with the other jobs' share of the cores);
* the production path at least 3x faster than the C code CVXPYgen generates for the same
  problem, ``(g)/(a) >= 3`` (None when the row was skipped);
* the per-step cost linear in ``N``: the fitted wall and CPU exponents both ``<= 1.1``
  (the per-iteration exponent beside them);
* the full 1152-step PG-MPC core loop in at most 0.6 s (median wall time of its
  repetitions; the CPU time beside it);
* a backtest of three controllers over 17,520 steps in at most 60 s (wall; the CPU time
  beside it; None in a configuration that backtests fewer steps);
* the ROS lockstep loop within 1.5x of the core loop, by all three of its ratios
  (median wall, median CPU, fastest over fastest);
* the HiGHS over Clarabel per-step p50 and the time of the full-horizon optimum (11520
  steps in the full configuration), reported without a bound.
"""

from typing import Callable, List, Optional, Sequence

from pgmpc_ros.cli.bench.backends import backends
from pgmpc_ros.cli.bench.core_loop import core_loop
from pgmpc_ros.cli.bench.fleet_sites import fleet
from pgmpc_ros.cli.bench.full_horizon import full_horizon
from pgmpc_ros.cli.bench.horizon_scaling import horizon_scaling
from pgmpc_ros.cli.bench.ros_loop import ros_lockstep
from pgmpc_ros.cli.bench.solve_latency import latency, LATENCY_N, ratios
from pgmpc_ros.cli.bench.warm_start import warm_start
from pgmpc_ros.cli.bench.year_backtest import year_backtest, YEAR_STEPS

DEFAULT_HORIZONS = (24, 48, 96, 192, 384)
DEFAULT_SITES = (10, 100)
FULL_STEPS = 11520
#: The bounds of the targets.
C_OVER_A_MIN = 10.0
CODEGEN_OVER_A_MIN = 3.0
EXPONENT_MAX = 1.1
CORE_LOOP_MAX_S = 0.6
BACKTEST_MAX_S = 60.0
ROS_OVER_CORE_MAX = 1.5
#: The smoke configuration (``--quick``, under a minute).
QUICK = {'steps': 48, 'horizons': (24, 48, 96), 'sites': (2, 4), 'sample': 4,
         'scale_steps': 6, 'scale_rounds': 2, 'full_steps': 480, 'ref_steps': 240,
         'periods': 2, 'ros_steps': 24, 'reps': 1, 'backtest_steps': 480}
#: The full configuration: the default scenario's 1152 steps, the horizons up to 384.
FULL = {'steps': 1152, 'horizons': DEFAULT_HORIZONS, 'sites': DEFAULT_SITES, 'sample': 60,
        'scale_steps': 48, 'scale_rounds': 5, 'full_steps': FULL_STEPS, 'ref_steps': 1152,
        'periods': 24, 'ros_steps': None, 'reps': 5, 'backtest_steps': YEAR_STEPS}


def bench_units(rounds: int, sites: Sequence[int], with_ros: bool, reps: int) -> int:
    """Return how many times :func:`run_bench` calls ``progress`` (a bar's total)."""
    return 9 + rounds + 4 + len(sites) + (reps if with_ros else 0)


def _at_most(value: Optional[float], bound: float) -> Optional[bool]:
    """Return ``value <= bound``, or None when there is no value."""
    return None if value is None else bool(value <= bound)


def targets(lat: dict, scaling: dict, full: dict, ros: dict, side: dict, core: dict,
            year: dict) -> dict:
    """
    Return the benchmark's targets and whether each is met, from the parts' results.

    Parameters
    ----------
    lat, scaling, full, ros, side, core, year : dict
        The results of ``latency``, ``horizon_scaling``, ``full_horizon``,
        ``ros_lockstep``, ``backends``, ``core_loop`` and ``year_backtest``.

    Returns
    -------
    dict
        The ratios, exponents and times checked and a bool per bound (None where the
        figure was not taken: the CVXPYgen row skipped, the ROS loop not timed, a
        backtest shorter than a year).

    """
    r = ratios(lat['paths'])
    paths = lat['paths']
    cpu_ratio = paths['c']['cpu_p50_ms'] / paths['a']['cpu_p50_ms']
    ros_ratios = [ros.get(key) for key in ('ratio', 'cpu_ratio', 'min_ratio')]
    exponents = (scaling['exponent'], scaling['cpu_exponent'])
    backtest_s = year['wall_s'] if year['steps'] == YEAR_STEPS else None
    return {
        'c_over_a_p50': r.get('c'),
        'c_over_a_p50_at_least_10': bool(min(r['c'], cpu_ratio) >= C_OVER_A_MIN),
        'c_over_a_cpu_p50': cpu_ratio,
        'codegen_over_a_p50': r.get('g'),
        'codegen_over_a_p50_at_least_3': (None if r.get('g') is None
                                          else bool(r['g'] >= CODEGEN_OVER_A_MIN)),
        'horizon_exponent': exponents[0],
        'horizon_cpu_exponent': exponents[1],
        'horizon_exponents_at_most_1_1': bool(max(exponents) <= EXPONENT_MAX),
        'horizon_iteration_exponent': scaling['iteration_exponent'],
        'core_loop_s': core['median_s'], 'core_loop_cpu_s': core['cpu_median_s'],
        'core_loop_at_most_0_6': bool(core['median_s'] <= CORE_LOOP_MAX_S),
        'backtest_s': backtest_s,
        'backtest_cpu_s': year['cpu_s'] if backtest_s is not None else None,
        'backtest_at_most_60': _at_most(backtest_s, BACKTEST_MAX_S),
        'ros_over_core': ros_ratios[0],
        'ros_over_core_cpu': ros_ratios[1],
        'ros_over_core_min': ros_ratios[2],
        'ros_over_core_at_most_1_5': (None if None in ros_ratios
                                      else bool(max(ros_ratios) <= ROS_OVER_CORE_MAX)),
        'highs_over_clarabel_p50': side['highs_over_clarabel_p50'],
        'full_horizon_s': full['production_s'],
    }


def run_bench(steps: int, horizons: Sequence[int], sites: Sequence[int], sample: int,
              quick: bool, with_ros: bool = True, reps: Optional[int] = None,
              progress: Callable[[str], None] = lambda text: None) -> dict:
    """
    Run every part of the benchmark and return the results as one dict.

    Parameters
    ----------
    steps : int
        Closed-loop steps of the latency part, of the backends side by side and of the
        ROS loop (quick: 24 for the ROS).
    horizons : sequence of int
        Horizons of the scaling fit.
    sites : sequence of int
        Fleet sizes.
    sample : int
        Problems sampled for the slow paths (b), (d), (e).
    quick : bool
        The smoke configuration (:data:`QUICK`).
    with_ros : bool
        Time the ROS lockstep loop.
    reps : int, optional
        Repetitions of the ROS and core loops (default: quick 1, else 5).
    progress : callable
        Called with a label after each unit of work (:func:`bench_units` of them).

    Returns
    -------
    dict
        ``latency``, ``ratios``, ``backends``, ``horizons``, ``warm_start``,
        ``full_horizon``, ``core_loop``, ``backtest``, ``fleet``, ``ros``, ``targets``,
        ``notes``, ``quick``.

    """
    cfg = QUICK if quick else FULL
    reps = cfg['reps'] if reps is None else reps
    notes: List[str] = []
    lat = latency(steps, sample, notes, quick, tick=progress)
    side = backends(steps, LATENCY_N, tick=progress)
    if 'skipped' in side['rows']['highs']:
        notes.append(f'HiGHS backend skipped: {side["rows"]["highs"]["skipped"]}')
    scaling = horizon_scaling(horizons, cfg['scale_steps'], cfg['scale_rounds'],
                              tick=progress)
    warm = warm_start(horizons, cfg['scale_steps'], tick=progress)
    full = full_horizon(cfg['full_steps'], cfg['ref_steps'], tick=progress)
    core = core_loop(reps, tick=progress)
    year = year_backtest(cfg['backtest_steps'], tick=progress)
    fleets = []
    if with_ros and sites:
        fleet(1, 2, notes=[])        # node set-up and first-call costs out of the figures
    for m in sites:
        fleets.append(fleet(m, cfg['periods'], with_ros, notes))
        progress(f'fleet M = {m}')
    ros = {'skipped': '--no-ros'}
    if with_ros:
        ros = ros_lockstep(cfg['ros_steps'] or steps, reps, notes, tick=progress)
    return {'latency': lat, 'ratios': ratios(lat['paths']), 'backends': side,
            'horizons': scaling, 'warm_start': warm, 'full_horizon': full, 'core_loop': core,
            'backtest': year, 'fleet': fleets, 'ros': ros,
            'targets': targets(lat, scaling, full, ros, side, core, year), 'notes': notes,
            'quick': quick}
