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
Figures of the HiGHS backend beside the production Clarabel solver (printed, not asserted).

``python test/solvers/highs_figures.py [--steps 288] [--horizons 48,96,192,384,768]
[--rounds 2] [--full-steps 1152,11520]`` prints

* the per-step median solve time of a PG-MPC closed loop under each backend, per horizon
  (each figure the best of ``--rounds`` interleaved rounds: the machine is shared), and the
  two loops' totals;
* the 1152-step PG-MPC and standard MPC closed-loop totals under both backends;
* the full-horizon optimum through the cvxpy reference, Clarabel and HiGHS: wall time and
  peak RSS, each in a fresh process (``VmHWM``; ``base`` is the RSS after the imports of
  ``pgmpc_compare`` and the backend, before the solve).

Not collected by pytest: speed is measured here, never asserted.
"""

import argparse
import json
import subprocess
import sys
import time

import numpy as np
from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.energy.runs import scenario_controller
from pgmpc_ros.energy.scenario import default_scenario

#: Run in a fresh process per variant: what pgmpc_compare imports, then one optimum.
_OPTIMUM_CHILD = r"""
import json, sys, time
import numpy as np
import pgmpc_ros.cli.compare
from pgmpc_ros.core.closed_loop import full_horizon_optimum
from pgmpc_ros.energy.scenario import default_scenario
backend, steps = sys.argv[1], int(sys.argv[2])
if backend == 'cvxpy':
    from pgmpc_ros.solvers.factory import optimum_solver as factory
elif backend == 'clarabel':
    from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver as factory
else:
    from pgmpc_ros.solvers.highs_solver import HighsSolver as factory
base = default_scenario()
episode = base.prices[:base.steps]
prices = np.tile(episode, steps // episode.size + 2)[:steps + 2]
scenario = base.replace(prices=prices, steps=steps, N=1)


def status(key):
    for line in open('/proc/self/status'):
        if line.startswith(key):
            return int(line.split()[1]) / 1024.0


rss_base = status('VmRSS')
start = time.perf_counter()
result = full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, steps, factory)
print(json.dumps({'s': time.perf_counter() - start, 'cost': result.total_cost,
                  'violation': result.max_violation, 'base_mb': rss_base,
                  'peak_mb': status('VmHWM')}))
"""


def tiled(steps: int, N: int):
    """Return the default scenario with horizon ``N``, its profile tiled to ``steps + N``."""
    base = default_scenario()
    episode = base.prices[:base.steps]
    rows = steps + N + 1
    prices = np.tile(episode, rows // episode.size + 2)[:rows]
    return base.replace(prices=prices, steps=steps, N=N)


def loop(name: str, scenario, backend: str):
    """Return the closed loop of controller ``name`` under ``backend`` and its solver."""
    controller = scenario_controller(name, scenario, backend)
    return simulate(scenario.ocp, controller, scenario.x0, scenario.w, scenario.steps), \
        controller.solver


def per_step(horizons, steps: int, rounds: int) -> None:
    """Print the per-step p50 of PG-MPC under both backends per horizon."""
    print(f'PG-MPC per-step solve time, p50 over {steps} steps, best of {rounds} rounds')
    print(f'{"N":>5} {"clarabel ms":>12} {"highs ms":>10} {"highs/clar":>11} '
          f'{"total rel diff":>15} {"cuts":>5} {"resolves":>8}')
    best = {(N, b): float('inf') for N in horizons for b in ('clarabel', 'highs')}
    totals, cuts = {}, {}
    for _ in range(rounds):
        for N in horizons:
            scenario = tiled(steps, N)
            for backend in ('clarabel', 'highs'):
                result, solver = loop('pgmpc', scenario, backend)
                best[N, backend] = min(best[N, backend], result.solve_ms_p50)
                totals[N, backend] = result.total_cost
                if backend == 'highs':
                    cuts[N] = (solver.cuts_added, solver.resolves)
    for N in horizons:
        c, h = best[N, 'clarabel'], best[N, 'highs']
        diff = abs(totals[N, 'highs'] - totals[N, 'clarabel']) / abs(totals[N, 'clarabel'])
        print(f'{N:5d} {c:12.3f} {h:10.3f} {h / c:11.2f} {diff:15.2e} {cuts[N][0]:5d} '
              f'{cuts[N][1]:8d}')


def paper_loops() -> None:
    """Print the 1152-step closed-loop totals of PG-MPC and standard MPC, both backends."""
    scenario = default_scenario()
    print(f'\n{scenario.steps}-step closed loops (default scenario, N = {scenario.N})')
    for name in ('pgmpc', 'mpc'):
        runs = {}
        for backend in ('clarabel', 'highs'):
            start = time.perf_counter()
            result, _ = loop(name, scenario, backend)
            runs[backend] = (result, time.perf_counter() - start)
        (c, c_s), (h, h_s) = runs['clarabel'], runs['highs']
        print(f'{name:6s} clarabel {c.total_cost:.6f} ({c_s:.2f} s, p50 {c.solve_ms_p50:.3f} '
              f'ms)  highs {h.total_cost:.6f} ({h_s:.2f} s, p50 {h.solve_ms_p50:.3f} ms)  '
              f'diff {h.total_cost - c.total_cost:+.6f} '
              f'({abs(h.total_cost - c.total_cost) / c.total_cost:.2e} rel); max violation '
              f'{h.max_violation:.1e}; levels not solved: clarabel '
              f'{int(np.sum(c.levels != 0))}, highs {int(np.sum(h.levels != 0))}')


def optimum(full_steps) -> None:
    """Print time and peak RSS of the full-horizon optimum per backend, fresh processes."""
    print('\nfull-horizon optimum (fresh process each; RSS in MB)')
    for steps in full_steps:
        for backend in ('cvxpy', 'clarabel', 'highs'):
            if backend == 'cvxpy' and steps > 2304:
                print(f'{steps:6d} cvxpy    skipped (its DPP tensor grows as steps^2)')
                continue
            done = subprocess.run([sys.executable, '-c', _OPTIMUM_CHILD, backend, str(steps)],
                                  capture_output=True, text=True)
            if done.returncode != 0:
                print(f'{steps:6d} {backend:8s} failed: {done.stderr.strip().splitlines()[-1]}')
                continue
            r = json.loads(done.stdout.strip().splitlines()[-1])
            print(f'{steps:6d} {backend:8s} {r["s"]:7.2f} s  cost {r["cost"]:.6f}  base '
                  f'{r["base_mb"]:6.1f}  peak {r["peak_mb"]:6.1f}  violation '
                  f'{r["violation"]:.1e}')


def main(args=None) -> int:
    """Print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--steps', type=int, default=288)
    parser.add_argument('--horizons', default='48,96,192,384,768')
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--full-steps', default='1152,11520')
    ns = parser.parse_args(args)
    per_step([int(n) for n in ns.horizons.split(',')], ns.steps, ns.rounds)
    paper_loops()
    optimum([int(n) for n in ns.full_steps.split(',')])
    return 0


if __name__ == '__main__':
    sys.exit(main())
