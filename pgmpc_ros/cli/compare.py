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

Bad input gives a one-line error on stderr and exit status 2.
"""

import argparse
import json
import sys
from typing import Dict, List, Optional

import numpy as np

from pgmpc_ros.core.closed_loop import ClosedLoopResult
from pgmpc_ros.core.price_profile import default_prices, DEFAULT_X0
from pgmpc_ros.core.runs import CONTROLLERS, run
from pgmpc_ros.core.scenario import (load_prices, make_terminal, PAPER_GAMMA, PAPER_HORIZON,
                                     PAPER_RHO, PAPER_STEPS, PAPER_TAU, Scenario, ScenarioError)
from pgmpc_ros.solvers.factory import BACKENDS

#: The paper's totals (section IV), printed beside ours on the paper's settings.
PAPER_TOTALS = {'optimum': 50527.0, 'pgmpc': 53245.0, 'policy': 70532.0, 'mpc': 78104.0}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit status 2."""

    def error(self, message):
        raise ScenarioError(message)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_compare``."""
    parser = _Parser(prog='pgmpc_compare', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--prices', metavar='CSV',
                        help='price CSV with a header "price" (default: the embedded profile)')
    parser.add_argument('--x0', metavar='X1,X2', help='initial battery energies')
    parser.add_argument('--steps', type=int, default=PAPER_STEPS, help='closed-loop steps')
    parser.add_argument('--horizon', type=int, default=PAPER_HORIZON, help='horizon N')
    parser.add_argument('--tau', type=float, default=PAPER_TAU, help='terminal radius tau')
    parser.add_argument('--rho', type=float, default=PAPER_RHO, help='terminal weight rho')
    parser.add_argument('--gamma', type=float, default=PAPER_GAMMA, help='discount in (0, 1]')
    parser.add_argument('--controllers', default=','.join(CONTROLLERS),
                        help='comma list of ' + ', '.join(CONTROLLERS))
    parser.add_argument('--backend', default='production', choices=BACKENDS,
                        help='solver backend for pgmpc and mpc (default: production)')
    parser.add_argument('--json', action='store_true',
                        help='end with one JSON line of the results')
    return parser


def parse_x0(text: Optional[str]) -> np.ndarray:
    """Parse ``X1,X2`` (None gives the default initial state)."""
    if text is None:
        return np.array(DEFAULT_X0)
    parts = text.split(',')
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ScenarioError(f'--x0 must be two numbers X1,X2, got {text!r}') from None
    if len(values) != 2 or not all(np.isfinite(values)):
        raise ScenarioError(f'--x0 must be two finite numbers X1,X2, got {text!r}')
    return np.array(values)


def parse_controllers(text: str) -> List[str]:
    """Parse the comma list of controllers, keeping the paper's order."""
    names = [n.strip() for n in text.split(',') if n.strip()]
    unknown = [n for n in names if n not in CONTROLLERS]
    if not names or unknown:
        raise ScenarioError(
            f'--controllers takes a comma list of {", ".join(CONTROLLERS)}, got {text!r}')
    return [n for n in CONTROLLERS if n in names]


def scenario_from_args(ns: argparse.Namespace) -> Scenario:
    """Build and validate the scenario the flags describe."""
    prices = default_prices() if ns.prices is None else load_prices(ns.prices)
    return Scenario(prices=prices, x0=parse_x0(ns.x0), steps=ns.steps, N=ns.horizon,
                    gamma=ns.gamma, terminal=make_terminal(ns.tau, ns.rho))


def is_paper_setting(ns: argparse.Namespace) -> bool:
    """Return whether the flags are the paper's setting on the default profile."""
    return (ns.prices is None and ns.x0 is None and ns.steps == PAPER_STEPS
            and ns.horizon == PAPER_HORIZON and ns.tau == PAPER_TAU and ns.rho == PAPER_RHO
            and ns.gamma == PAPER_GAMMA)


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
        print(f'pgmpc_compare: error: {exc}', file=sys.stderr)
        return 2
    results = {name: run(name, scenario, backend=ns.backend) for name in names}
    print(format_table(results, is_paper_setting(ns)))
    if ns.json:
        print(json.dumps({name: summary(res) for name, res in results.items()}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
