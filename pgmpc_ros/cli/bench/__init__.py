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
``pgmpc_bench``, the package's benchmark: what it measures, module by module.

Every part runs in one process on the default scenario (24 days, N = 48, 1152 steps) or
on its price profile tiled, so that the ratios compare runs made minutes apart on the
same machine. Ratios are the figures to read: on a shared machine the speed drifts
within seconds, which is why paired timings run by turns (a pass over a loop's problems
by one solver, then one by the other; a ROS loop right after its core loop) and repeated
timings report their best round or the median over rounds.

Modules, one per part of the report:

* :mod:`~pgmpc_ros.cli.bench.solve_latency`: per-step solve latency of the production
  solver and its peers, paths (a) to (g), on the problems of one closed loop;
* :mod:`~pgmpc_ros.cli.bench.peers`: the peers written for the benchmark, cvxpy rebuilt
  every step (b) and do-mpc (e); :mod:`~pgmpc_ros.cli.bench.codegen`: the C code CVXPYgen
  generates for (c)'s problem (g);
* :mod:`~pgmpc_ros.cli.bench.backends`: the HiGHS and Clarabel backends side by side;
* :mod:`~pgmpc_ros.cli.bench.horizon_scaling`: the production per-step cost against
  ``N`` and its fitted exponent;
* :mod:`~pgmpc_ros.cli.bench.warm_start`: warm against cold solves, the production
  backend (HiGHS) and the Clarabel backend;
* :mod:`~pgmpc_ros.cli.bench.full_horizon`: the full-horizon optimum, timed;
* :mod:`~pgmpc_ros.cli.bench.core_loop`: the full 1152-step PG-MPC core loop, timed;
* :mod:`~pgmpc_ros.cli.bench.year_backtest`: a backtest of three controllers over a year
  (17,520 steps), timed;
* :mod:`~pgmpc_ros.cli.bench.fleet_sites`: ``M`` sites in one process, core and ROS;
* :mod:`~pgmpc_ros.cli.bench.ros_loop`: the ROS lockstep loop against the core loop;
  :mod:`~pgmpc_ros.cli.bench.ros_floor`: the loop's messages alone, the floor under what
  ROS adds;
* :mod:`~pgmpc_ros.cli.bench.suite`: all parts in order, the configurations and the
  targets; :mod:`~pgmpc_ros.cli.bench.report`: the tables;
  :mod:`~pgmpc_ros.cli.bench.command`: the command line;
* :mod:`~pgmpc_ros.cli.bench.problems`, :mod:`~pgmpc_ros.cli.bench.passes`,
  :mod:`~pgmpc_ros.cli.bench.instruments` and :mod:`~pgmpc_ros.cli.bench.stats`: the
  problems timed, the timed passes over them, the solver wrappers that record them, the
  statistics.

``pgmpc_compare`` runs the production path, and its ``solve_ms_p50`` is the quantity the
latency table reports beside path (a) as (a) in the loop: the wall time of the
production solver's update and solve call that each ``Decision.solve_s`` carries.
"""

from pgmpc_ros.cli.bench.backends import BACKEND_ROWS
from pgmpc_ros.cli.bench.command import build_parser, main
from pgmpc_ros.cli.bench.fleet_sites import fleet, site_scenarios
from pgmpc_ros.cli.bench.instruments import IterationCounter
from pgmpc_ros.cli.bench.problems import pgmpc_loop, tiled_scenario
from pgmpc_ros.cli.bench.report import format_report
from pgmpc_ros.cli.bench.ros_loop import ROS_VARIANTS
from pgmpc_ros.cli.bench.solve_latency import PATHS
from pgmpc_ros.cli.bench.suite import FULL, QUICK, run_bench

__all__ = ['BACKEND_ROWS', 'build_parser', 'main', 'fleet', 'site_scenarios',
           'IterationCounter', 'pgmpc_loop', 'tiled_scenario', 'format_report',
           'ROS_VARIANTS', 'PATHS', 'FULL', 'QUICK', 'run_bench']
