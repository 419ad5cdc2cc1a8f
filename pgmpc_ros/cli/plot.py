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
``pgmpc_plot``: draw the paper's Figure 1 from the bags of ROS runs, or from core runs.

One bag per controller; the controller is read from the bag's ``controller`` metadata
or its name (``mpc``, ``policy``/``rule``, ``pgmpc``, ``optimum``), or given as
``NAME=BAG``. Without an ``optimum`` bag the full-horizon optimum is computed from the
bags' prices and initial state (``--no-optimum`` leaves it out). ``--from-core`` runs the
four core controllers on the scenario instead (no ROS needed).

Example::

    pgmpc_plot bags/mpc bags/policy bags/pgmpc -o figure1.png
    pgmpc_plot --from-core -o figure1.png

Bad input gives a one-line error on stderr and exit status 2.
"""

import argparse
from pathlib import Path
import sys

from pgmpc_ros.cli.args import (add_backend_argument, add_prices_argument, add_steps_argument,
                                add_terminal_arguments, add_x0_argument, make_parser,
                                scenario_from_args, usage_error)
from pgmpc_ros.cli.progress import add_quiet_argument, core_runs as run_core
from pgmpc_ros.energy.runs import CONTROLLERS
from pgmpc_ros.energy.scenario import Scenario, ScenarioError

IMAGE_SUFFIXES = ('.png', '.pdf', '.svg')


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_plot``."""
    parser = make_parser('pgmpc_plot', __doc__)
    parser.add_argument('bags', nargs='*', metavar='BAG',
                        help='rosbag2 directory of one run, or NAME=BAG')
    parser.add_argument('-o', '--output', required=True, metavar='IMAGE',
                        help='image to write (.png, .pdf or .svg)')
    parser.add_argument('--no-optimum', action='store_true',
                        help='do not compute the full-horizon optimum when no bag has it')
    core = parser.add_argument_group('--from-core: run the core controllers instead of bags')
    core.add_argument('--from-core', action='store_true',
                      help='run optimum, pgmpc, mpc and policy on the scenario below')
    add_steps_argument(core, default=None,
                       help_text='closed-loop steps (default: 1152 on a profile, the whole '
                                 'period of a timestamped file)')
    add_prices_argument(core)
    add_x0_argument(core)
    add_terminal_arguments(core)
    add_backend_argument(core)
    add_quiet_argument(parser)
    return parser


def core_runs(scenario: Scenario, backend: str = 'production', quiet: bool = False,
              optimum: bool = True) -> dict:
    """Run the core controllers (the optimum too unless ``optimum`` is False) under one bar."""
    names = [name for name in CONTROLLERS if optimum or name != 'optimum']
    return run_core(names, scenario, backend, quiet=quiet, desc='figure 1')


def _check(ns: argparse.Namespace) -> None:
    if Path(ns.output).suffix.lower() not in IMAGE_SUFFIXES:
        raise ScenarioError(f'-o must end in {", ".join(IMAGE_SUFFIXES)}, got {ns.output}')
    if ns.from_core and ns.bags:
        raise ScenarioError('give bags or --from-core, not both')
    if not ns.from_core and not ns.bags:
        raise ScenarioError('give at least one BAG, or --from-core')
    parent = Path(ns.output).resolve().parent
    if not parent.is_dir():
        raise ScenarioError(f'output directory {parent} does not exist')


def main(args=None) -> int:
    """Run ``pgmpc_plot``; return the exit status."""
    from pgmpc_ros import plotting
    from pgmpc_ros.bags import BagError
    try:
        ns = build_parser().parse_args(args)
        _check(ns)
        if ns.from_core:
            scenario = scenario_from_args(ns)
    except ScenarioError as exc:
        return usage_error('pgmpc_plot', exc)
    try:
        if ns.from_core:
            results = core_runs(scenario, ns.backend, ns.quiet, optimum=not ns.no_optimum)
            fig = plotting.figure1(scenario.prices, results, ns.output,
                                   p_bar=scenario.params.p_bar)
        else:
            fig = plotting.figure1_from_bags(ns.bags, ns.output,
                                             add_optimum=not ns.no_optimum)
    except (BagError, OSError, RuntimeError, ValueError) as exc:
        return usage_error('pgmpc_plot', exc)
    for ax in fig.axes[1:]:
        print(ax.get_title(loc='left'))
    print(f'wrote {ns.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
