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
``pgmpc_mismatch``: the controllers on a plant that differs from their model.

Example::

    pgmpc_mismatch                      # 24 days, eta2 0.93 vs 0.95, demand +-10%, prices 10%
    pgmpc_mismatch --steps 96 --eta2-plant 0.90 --controllers pgmpc,mpc --json

A progress bar over the closed-loop steps (two runs per controller: nominal and
mismatched) goes to stderr when it is a terminal (``--quiet``: none). Bad input gives a
one-line error on stderr and exit status 2.
"""

import argparse
import math
import sys
from typing import List

from pgmpc_ros.cli.args import (add_backend_argument, add_controllers_argument,
                                add_json_argument, add_prices_argument, add_steps_argument,
                                json_line, make_parser, parse_names, scenario_from_args,
                                usage_error, without_demand)
from pgmpc_ros.cli.progress import add_quiet_argument, progress_bar, step_hook
from pgmpc_ros.energy.mismatch import (config_dict, format_mismatch_table,
                                       MISMATCH_CONTROLLERS, mismatch_table, MismatchConfig)
from pgmpc_ros.energy.scenario import ScenarioError


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``pgmpc_mismatch``."""
    defaults = MismatchConfig()
    parser = make_parser('pgmpc_mismatch', __doc__)
    add_steps_argument(parser, default=None,
                       help_text='closed-loop steps (default: 1152 on a profile, the whole '
                                 'period of a timestamped file)')
    add_prices_argument(parser)
    parser.add_argument('--eta2-plant', type=float, default=defaults.eta2_plant,
                        help="the plant's large-battery efficiency (model: 0.95)")
    parser.add_argument('--demand-noise', type=float, default=defaults.demand_noise,
                        help='relative half-width of the uniform demand noise')
    parser.add_argument('--price-noise', type=float, default=defaults.price_noise,
                        help='relative standard deviation of the price forecast noise')
    parser.add_argument('--eta2-margin', type=float, default=defaults.eta2_margin,
                        help='efficiency uncertainty the safety check assumes (0: none)')
    parser.add_argument('--seed', type=int, default=defaults.seed, help='noise seed')
    add_controllers_argument(parser, MISMATCH_CONTROLLERS)
    add_backend_argument(parser, 'for pgmpc and mpc')
    add_json_argument(parser)
    add_quiet_argument(parser)
    return parser


def parse_controllers(text: str) -> List[str]:
    """Parse the comma list of controllers, keeping the default order."""
    return parse_names(text, MISMATCH_CONTROLLERS, '--controllers')


def config_from_args(ns: argparse.Namespace) -> MismatchConfig:
    """Build and validate the mismatch configuration the flags describe."""
    for flag, value in (('--eta2-plant', ns.eta2_plant), ('--demand-noise', ns.demand_noise),
                        ('--price-noise', ns.price_noise), ('--eta2-margin', ns.eta2_margin)):
        if not math.isfinite(value):
            raise ScenarioError(f'{flag} must be a finite number, got {value}')
    try:
        return MismatchConfig(eta2_plant=ns.eta2_plant, demand_noise=ns.demand_noise,
                              price_noise=ns.price_noise, eta2_margin=ns.eta2_margin,
                              seed=ns.seed)
    except ValueError as exc:
        message = str(exc)
        for name in ('eta2_plant', 'demand_noise', 'price_noise', 'eta2_margin', 'seed'):
            message = message.replace(name, '--' + name.replace('_', '-'))
        raise ScenarioError(message) from None


def main(args=None) -> int:
    """Run ``pgmpc_mismatch``; return the exit status."""
    try:
        ns = build_parser().parse_args(args)
        config = config_from_args(ns)
        names = parse_controllers(ns.controllers)
        scenario = without_demand(scenario_from_args(ns), ns.prices, 'pgmpc_mismatch')
    except ScenarioError as exc:
        return usage_error('pgmpc_mismatch', exc)
    with progress_bar(2 * len(names) * scenario.steps, 'mismatch', quiet=ns.quiet) as bar:
        rows = mismatch_table(scenario, config, names, backend=ns.backend,
                              progress=step_hook(bar))
    print(f'plant: eta2 {config.eta2_plant:g} (model {scenario.params.eta2:g}), demand '
          f'+-{100 * config.demand_noise:g}%, price forecast noise {100 * config.price_noise:g}%'
          f', safety eta2 margin {config.eta2_margin:g}, seed {config.seed}, '
          f'{scenario.steps} steps')
    print(format_mismatch_table(rows))
    if ns.json:
        print(json_line({'config': config_dict(config), 'steps': scenario.steps,
                         'rows': rows}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
