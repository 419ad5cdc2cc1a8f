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
``pgmpc_compare``: run the paper's controllers on a scenario and print its table.

Example::

    pgmpc_compare                       # the default 24-day scenario, all four controllers
    pgmpc_compare --controllers pgmpc,mpc --tau 840 --rho 1.0 --json
    pgmpc_compare --prices be_day_ahead.csv --price-scale 0.001 --params-file site.yaml \
        --start 2023-03-01T00:00+01:00 --end 2023-03-08T00:00+01:00 --forecast day-ahead

A progress bar over the closed-loop steps goes to stderr when it is a terminal (``--quiet``:
none); stdout carries only the table and, with ``--json``, the JSON line last. Bad input
gives a one-line error on stderr and exit status 2.
"""

import argparse
import sys
from typing import Dict, List, Optional

import numpy as np
from pgmpc_ros.cli.args import (add_backend_argument, add_controllers_argument,
                                add_horizon_argument, add_json_argument,
                                add_prices_argument, add_steps_argument,
                                add_terminal_arguments, add_x0_argument, json_line,
                                make_parser, parse_names, scenario_from_args, usage_error)
from pgmpc_ros.cli.progress import add_quiet_argument, core_runs
from pgmpc_ros.core.closed_loop import ClosedLoopResult
from pgmpc_ros.energy.runs import CONTROLLERS
from pgmpc_ros.energy.scenario import default_scenario, PAPER_GAMMA, Scenario, ScenarioError

#: The paper's totals (section IV), printed beside ours on the paper's settings.
PAPER_TOTALS = {'optimum': 50527.0, 'pgmpc': 53245.0, 'policy': 70532.0, 'mpc': 78104.0}


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_compare``."""
    parser = make_parser('pgmpc_compare', __doc__)
    add_prices_argument(parser)
    add_x0_argument(parser)
    add_steps_argument(parser, default=None,
                       help_text='closed-loop steps (default: 1152 on a profile, the whole '
                                 'period of a timestamped file)')
    add_horizon_argument(parser)
    add_terminal_arguments(parser)
    parser.add_argument('--gamma', type=float, default=None,
                        help=f"discount in (0, 1] (default: --params-file's, else "
                             f'{PAPER_GAMMA:g})')
    add_controllers_argument(parser, CONTROLLERS)
    add_backend_argument(parser, 'for pgmpc and mpc')
    add_json_argument(parser)
    add_quiet_argument(parser)
    return parser


def parse_controllers(text: str) -> List[str]:
    """Parse the comma list of controllers, keeping the paper's order."""
    return parse_names(text, CONTROLLERS, '--controllers')


def is_paper_setting(scenario: Scenario) -> bool:
    """Return whether ``scenario`` is the paper's setting (the default scenario)."""
    paper = default_scenario()
    return (scenario.steps == paper.steps and scenario.N == paper.N
            and scenario.gamma == paper.gamma and scenario.terminal == paper.terminal
            and scenario.params == paper.params and scenario.forecast == paper.forecast
            and scenario.guide == paper.guide and scenario.demand is None
            and np.array_equal(scenario.x0, paper.x0)
            and np.array_equal(scenario.prices, paper.prices))


def summary(result: ClosedLoopResult) -> Dict[str, Optional[float]]:
    """Return the JSON record of one run."""
    return {'cost': result.total_cost, 'max_violation': result.max_violation,
            'solve_ms_p50': result.solve_ms_p50, 'wall_s': result.wall_s}


def format_table(results: Dict[str, ClosedLoopResult], paper: bool) -> str:
    """Return the paper's table: controller, cost, % above optimum, violation, solve p50."""
    optimum = results.get('optimum')
    header = f'{"controller":<10} {"total cost":>12} {"% above opt":>12} ' \
             f'{"max violation":>14} {"solve p50 [ms]":>15}'
    if paper:
        header += f' {"paper cost":>11} {"vs paper":>9}'
    lines = [header, '-' * len(header)]
    for name, res in results.items():
        above = (f'{100.0 * (res.total_cost / optimum.total_cost - 1.0):11.1f}%'
                 if optimum is not None and optimum.total_cost > 1e-6 else f'{"-":>12}')
        p50 = res.solve_ms_p50
        line = (f'{name:<10} {res.total_cost:12.1f} {above} {res.max_violation:14.2e} '
                + (f'{p50:15.2f}' if p50 is not None else f'{"-":>15}'))
        if paper:
            ref = PAPER_TOTALS[name]
            line += f' {ref:11.0f} {100.0 * (res.total_cost / ref - 1.0):+8.1f}%'
        lines.append(line)
    return '\n'.join(lines)


def main(args=None) -> int:
    """Run ``pgmpc_compare``; return the exit status."""
    try:
        ns = build_parser().parse_args(args)
        scenario = scenario_from_args(ns)
        names = parse_controllers(ns.controllers)
    except ScenarioError as exc:
        return usage_error('pgmpc_compare', exc)
    try:
        results = core_runs(names, scenario, ns.backend, quiet=ns.quiet, desc='compare')
    except RuntimeError as exc:    # the full-horizon program not solved (e.g. prices 1e9)
        return usage_error('pgmpc_compare', exc, status=1)
    print(format_table(results, is_paper_setting(scenario)))
    if ns.json:
        print(json_line({name: summary(res) for name, res in results.items()}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
