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
``pgmpc_nonlinear``: PG-MPC on the nonlinear battery that only the CasADi backend solves.

The large battery of :mod:`pgmpc_ros.energy.soc_battery` charges less well the fuller it is,
``eta2c(x2) = 0.99 - 0.08 x2 / 33600``, so the dynamics are bilinear. PG-MPC and standard
MPC are solved with CasADi/IPOPT; the guiding policy is the state-of-charge aware rule
policy. Prices and ``x(0)`` are the default scenario's.

Example::

    pgmpc_nonlinear --steps 192 --json

Bad input gives a one-line error on stderr and exit status 2.
"""

import sys
import time
from typing import Dict, Optional

import numpy as np

from pgmpc_ros.cli.args import (add_horizon_argument, add_json_argument, add_prices_argument,
                                add_steps_argument, add_terminal_arguments, add_x0_argument,
                                json_line, make_parser, scenario_from_args, usage_error,
                                without_demand)
from pgmpc_ros.cli.progress import add_quiet_argument, progress_bar, step_hook
from pgmpc_ros.core.closed_loop import ClosedLoopResult, simulate
from pgmpc_ros.core.pgmpc import PolicyController, PolicyGuidedMPC, StandardMPC
from pgmpc_ros.energy.forecast import Forecaster, OnForecast
from pgmpc_ros.energy.model import grid_only_input
from pgmpc_ros.energy.scenario import ScenarioError
from pgmpc_ros.energy.soc_battery import soc_battery_ocp, SocBatteryParams, SocRulePolicy
from pgmpc_ros.solvers.casadi_solver import CasadiSolver

PROG = 'pgmpc_nonlinear'
NAMES = ('pgmpc', 'mpc', 'policy')


def build_parser():
    """Return the command-line parser of ``pgmpc_nonlinear``."""
    parser = make_parser(PROG, __doc__)
    add_prices_argument(parser)
    add_x0_argument(parser)
    add_steps_argument(parser, default=None,
                       help_text='closed-loop steps (default: 1152 on a profile, the whole '
                                 'period of a timestamped file)')
    add_horizon_argument(parser)
    add_terminal_arguments(parser)
    add_json_argument(parser)
    add_quiet_argument(parser)
    return parser


def run_nonlinear(prices: np.ndarray, x0: np.ndarray, steps: int, N: int, terminal,
                  quiet: bool = True, forecaster: Optional[Forecaster] = None
                  ) -> Dict[str, ClosedLoopResult]:
    """
    Run PG-MPC, standard MPC and the rule policy on the state-of-charge dependent battery.

    Parameters
    ----------
    prices : numpy.ndarray
        ``p(k)``, at least ``steps + N`` entries.
    x0 : numpy.ndarray
        Initial state.
    steps, N : int
        Closed-loop steps and horizon.
    terminal : TerminalIngredients
        ``tau`` and ``rho``.
    quiet : bool
        No progress bar.
    forecaster : Forecaster, optional
        What the controllers plan on (None: the realised prices).

    Returns
    -------
    dict
        Controller name -> closed-loop result.

    """
    params = SocBatteryParams()
    ocp, policy = soc_battery_ocp(params, N=N), SocRulePolicy(params)
    if prices.size < steps + N:
        raise ScenarioError(f'the price file has {prices.size} rows, {steps + N} needed')
    x_max = np.array([params.energy.x1_max, params.energy.x2_max])
    if x0.shape != (2,) or np.any(x0 < 0.0) or np.any(x0 > x_max):
        raise ScenarioError(f'x0 must lie in [0, {x_max.tolist()}], got {x0.tolist()}')
    w = prices[:steps + N].reshape(-1, 1)

    def safe_input(x, w_k):
        return grid_only_input(params.energy)
    controllers = {
        'pgmpc': PolicyGuidedMPC(ocp, policy, CasadiSolver(ocp, terminal), terminal,
                                 safe_input=safe_input),
        'mpc': StandardMPC(ocp, CasadiSolver(ocp, None), policy, safe_input=safe_input),
        'policy': PolicyController(policy),
    }
    results = {}
    with progress_bar(steps * len(controllers), desc=PROG, quiet=quiet) as bar:
        for name, controller in controllers.items():
            if forecaster is not None:
                controller = OnForecast(controller, forecaster)
            results[name] = simulate(ocp, controller, x0, w, steps, progress=step_hook(bar))
    return results


def main(args=None) -> int:
    """Run ``pgmpc_nonlinear``; return the exit status."""
    try:
        ns = build_parser().parse_args(args)
        sc = without_demand(scenario_from_args(ns), ns.prices, 'pgmpc_nonlinear')
        start = time.perf_counter()
        results = run_nonlinear(sc.prices, sc.x0, sc.steps, sc.N, sc.terminal, ns.quiet,
                                None if sc.forecast == 'perfect' else sc.forecaster())
    except ScenarioError as exc:
        return usage_error(PROG, exc)
    policy_cost = results['policy'].total_cost
    print(f'nonlinear battery (eta2c = 0.99 - 0.08 x2/x2_max), CasADi/IPOPT, '
          f'{sc.steps} steps, N={sc.N}, tau={sc.terminal.tau:g}, rho={sc.terminal.rho:g}')
    print(f'{"controller":<10} {"total cost":>12} {"vs policy":>10} {"max violation":>14} '
          f'{"solve p50 [ms]":>15}')
    for name, res in results.items():
        p50 = f'{res.solve_ms_p50:15.1f}' if res.solve_ms_p50 is not None else f'{"-":>15}'
        versus = (f'{100.0 * (res.total_cost / policy_cost - 1.0):+9.1f}%'
                  if policy_cost > 0.0 else f'{"-":>10}')    # no % of a zero cost
        print(f'{name:<10} {res.total_cost:12.1f} {versus} {res.max_violation:14.2e} {p50}')
    print(f'wall {time.perf_counter() - start:.1f} s')
    if ns.json:
        print(json_line({name: {'cost': r.total_cost, 'max_violation': r.max_violation,
                                'solve_ms_p50': r.solve_ms_p50, 'wall_s': r.wall_s}
                         for name, r in results.items()}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
