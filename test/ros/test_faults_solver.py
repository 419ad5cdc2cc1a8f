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
Fault injection on pgmpc_node's solver.

A time budget too small to solve, and a solver that raises, returns NaN, returns a plan
outside the constraints, runs out of time or reports the problem infeasible at chosen calls.
"""

from dataclasses import replace
import math

from fault_harness import audit, report, run_loop
import numpy as np
from pgmpc_ros.core.solver import failed_plan
from pgmpc_ros.energy.runs import run
from pgmpc_ros.energy.scenario import default_scenario

STEPS = 30


def test_tiny_solve_time_limit_falls_back_to_the_policy_every_step(ros_isolated, tmp_path):
    loop = run_loop(tmp_path / 'bag', STEPS,
                    pgmpc={'solver_time_limit': 1e-6})
    figures = audit(loop, STEPS)
    node = loop.pgmpc
    statuses = [v for _, m, v in loop.probe.statuses() if 'fallback_level' in v]
    assert len(statuses) == STEPS and loop.run.missed == 0
    # No solve finished within 1 us: pi(x) (admissible) was applied at every step, the
    # centre was re-computed each step, and the loop is the policy's closed loop.
    assert {v['fallback_level'] for v in statuses} == {'policy'}
    assert all(v['solve_status'] != 'optimal' for v in statuses)
    assert statuses[-1]['solver_time_limit'] == '1e-06'
    assert node.controller.recentre_count == STEPS - 1
    core = run('policy', default_scenario(steps=STEPS))
    assert math.isclose(loop.run.total_cost, core.total_cost, rel_tol=1e-12)
    assert figures['violating'] == 0
    report('solver_time_limit', solves=STEPS, faults=STEPS, survived=STEPS, **figures)


class FlakySolver:
    """The node's own solver, with a fault at chosen calls (call number -> fault)."""

    def __init__(self, solver, faults):
        self.solver, self.faults, self.calls = solver, faults, 0

    def set_terminal(self, terminal):
        self.solver.set_terminal(terminal)

    def solve(self, x, w, x_f=None, warm_u=None):
        fault = self.faults.get(self.calls)
        self.calls += 1
        if fault == 'raise':
            raise RuntimeError('injected solver crash')
        plan = self.solver.solve(x, w, x_f, warm_u=warm_u)
        if fault == 'nan':
            return replace(plan, u=np.full_like(plan.u, np.nan))
        if fault == 'violating':
            return replace(plan, u=plan.u * 3.0)
        if fault in ('time_limit', 'infeasible'):
            return failed_plan(fault, plan.u.shape[0], plan.x.shape[1], plan.u.shape[1],
                               plan.solve_s)
        return plan


# call -> fault; one call per step, two at a re-centring (the infeasible call at step 20).
SOLVER_FAULTS = {5: 'raise', 8: 'nan', 11: 'violating', 14: 'time_limit', 20: 'infeasible',
                 25: 'raise', 26: 'raise'}
EXPECTED = {5: 'candidate', 8: 'candidate', 11: 'candidate', 14: 'candidate',
            20: 'recentred', 24: 'candidate', 25: 'candidate'}


def test_solver_faults_fall_back_along_the_chain(ros_isolated, tmp_path):
    def flaky(loop, nodes):
        controller = nodes['pgmpc'].controller
        controller.solver = FlakySolver(controller.solver, SOLVER_FAULTS)

    loop = run_loop(tmp_path / 'bag', STEPS, between=flaky)
    figures = audit(loop, STEPS)
    statuses = [v for _, m, v in loop.probe.statuses() if 'fallback_level' in v]
    levels = {int(v['step']): v['fallback_level'] for v in statuses}
    assert len(levels) == STEPS and loop.run.missed == 0
    assert {k: levels[k] for k in EXPECTED} == EXPECTED
    assert {k for k, level in levels.items() if level != 'solved'} == set(EXPECTED)
    assert statuses[5]['solve_status'].startswith('solver_exception')
    assert statuses[20]['recentre_count'] == '1'
    # Every published command passed the final check unchanged or with round-off only.
    assert all(v['safety_action'] in ('passed', 'repaired') for v in statuses)
    assert figures['violating'] == 0
    report('solver_faults', solves=loop.pgmpc.controller.solver.calls,
           faults=len(SOLVER_FAULTS), survived=len(SOLVER_FAULTS), **figures)
