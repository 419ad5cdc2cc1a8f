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
``pgmpc_bench``: solve latency of the solver paths, backends, scaling, loops, fleet, ROS.

Example::

    pgmpc_bench                  # the full benchmark on the default scenario (minutes)
    pgmpc_bench --quick --json   # a smoke run (< 1 min); the last line is one JSON object
    pgmpc_bench --reps 9         # more repetitions of the ROS/core loop pair (default 5)

What each part measures is in the docstring of its module (:mod:`pgmpc_ros.cli.bench`).
A progress bar over the parts goes to stderr when it is a terminal (``--quiet``: none).
Bad input gives a one-line error on stderr and exit status 2.
"""

import argparse
import sys

from pgmpc_ros.cli.args import (add_json_argument, add_steps_argument, check_at_least,
                                json_line, make_parser, parse_int_list, usage_error)
from pgmpc_ros.cli.bench.report import format_report
from pgmpc_ros.cli.bench.suite import bench_units, FULL, QUICK, run_bench
from pgmpc_ros.cli.progress import add_quiet_argument, progress_bar
from pgmpc_ros.energy.scenario import ScenarioError

PROG = 'pgmpc_bench'


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_bench``."""
    parser = make_parser(PROG, __doc__)
    add_steps_argument(parser, default=None,
                       help_text='closed-loop steps timed for (a), (c), (f) and the loops '
                                 '(default 1152; --quick 48)')
    parser.add_argument('--horizons', default=None,
                        help='horizons of the scaling fit (default 24,48,96,192,384)')
    parser.add_argument('--sites', default=None, help='fleet sizes (default 10,100)')
    parser.add_argument('--sample', type=int, default=None,
                        help='problems sampled for the slow paths (b), (d), (e) (default 60)')
    parser.add_argument('--quick', action='store_true',
                        help='a smoke run in under a minute (no CVXPYgen row)')
    parser.add_argument('--no-ros', action='store_true', help='skip the ROS lockstep loop')
    parser.add_argument('--reps', type=int, default=None,
                        help='repetitions of the ROS and core loops (default 5; --quick 1)')
    add_json_argument(parser, 'print the results as one JSON object on the last line')
    add_quiet_argument(parser)
    return parser


def options(ns: argparse.Namespace) -> dict:
    """
    Return the keyword arguments of ``run_bench`` the flags give, defaults filled in.

    Raises
    ------
    ScenarioError
        A count below 1 or a list that is not integers ``>= 1``.

    """
    cfg = QUICK if ns.quick else FULL

    def given(value, default):
        return default if value is None else value

    return {'steps': check_at_least(given(ns.steps, cfg['steps']), '--steps'),
            'horizons': (parse_int_list(ns.horizons, '--horizons')
                         if ns.horizons is not None else list(cfg['horizons'])),
            'sites': (parse_int_list(ns.sites, '--sites')
                      if ns.sites is not None else list(cfg['sites'])),
            'sample': check_at_least(given(ns.sample, cfg['sample']), '--sample'),
            'reps': check_at_least(given(ns.reps, cfg['reps']), '--reps'),
            'quick': ns.quick, 'with_ros': not ns.no_ros}


def main(args=None) -> int:
    """Run ``pgmpc_bench``; return the exit status."""
    try:
        ns = build_parser().parse_args(args)
        kwargs = options(ns)
    except ScenarioError as exc:
        return usage_error(PROG, exc)
    cfg = QUICK if ns.quick else FULL
    total = bench_units(cfg['scale_rounds'], kwargs['sites'], kwargs['with_ros'],
                        kwargs['reps'])
    with progress_bar(total, 'bench', quiet=ns.quiet, unit='part') as bar:
        def progress(text: str) -> None:
            bar.set_postfix_str(text)
            bar.update(1)

        res = run_bench(progress=progress, **kwargs)
    print(format_report(res))
    if ns.json:
        print(json_line(res))
    return 0


if __name__ == '__main__':
    sys.exit(main())
