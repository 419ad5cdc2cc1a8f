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

"""The PG-MPC fallback chain, forced level by level, and closed loops under injected faults."""

from collections import Counter
from dataclasses import replace

import numpy as np
from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.core.pgmpc import (CANDIDATE, POLICY, PolicyGuidedMPC, RECENTRED, SAFE,
                                  SOLVED, StandardMPC, x_f0)
from pgmpc_ros.core.problem import input_violation, state_violation
from pgmpc_ros.core.safety import safe_command
from pgmpc_ros.core.solver import failed_plan
from pgmpc_ros.energy.model import grid_only_input, RulePolicy
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.solvers.factory import make_solver
import pytest

SCENARIO = default_scenario(steps=60)
OCP, PARAMS, TERMINAL = SCENARIO.ocp, SCENARIO.params, SCENARIO.terminal
N = OCP.N
W = SCENARIO.w
X0 = np.array(SCENARIO.x0)
GRID = grid_only_input(PARAMS)
MODES = ('fail', 'raise', 'nan', 'violating', 'time_limit', 'infeasible')
#: Figures for the README: faults injected, steps survived, commands checked.
COUNTS = Counter()


class FlakySolver:
    """A real solver that fails on demand: ``faults(call_index) -> mode or None``."""

    def __init__(self, inner, faults):
        self.inner, self.faults, self.calls = inner, faults, 0

    def set_terminal(self, terminal):
        self.inner.set_terminal(terminal)

    def solve(self, x, w, x_f=None, warm_u=None):
        mode = self.faults(self.calls)
        self.calls += 1
        if mode is not None:
            COUNTS['solver faults injected'] += 1
            COUNTS[f'solver fault {mode}'] += 1
        if mode == 'raise':
            raise RuntimeError('solver process died')
        if mode in ('fail', 'time_limit', 'infeasible'):
            status = {'fail': 'solver_error', 'time_limit': 'time_limit',
                      'infeasible': 'infeasible'}[mode]
            return failed_plan(status, OCP.N, OCP.n_x, OCP.n_u, 0.0)
        plan = self.inner.solve(x, w, x_f, warm_u=warm_u)
        if mode == 'nan' and plan.ok:
            return replace(plan, u=plan.u * np.nan)
        if mode == 'violating' and plan.ok:
            u = plan.u.copy()
            u[0, 2] = 1e4                     # 'optimal' but far outside the bounds
            return replace(plan, u=u)
        return plan


class BrokenPolicy:
    """The rule policy until ``broken`` is set, then NaN, a wrong size or an exception."""

    def __init__(self):
        self.rule, self.broken = RulePolicy(PARAMS), None

    def __call__(self, x, w):
        if self.broken == 'nan':
            return np.full(OCP.n_u, np.nan)
        if self.broken == 'shape':
            return np.zeros(2)
        if self.broken == 'raise':
            raise TimeoutError('policy_node does not answer')
        return self.rule(x, w)


def controller(faults=lambda call: None, policy=None, backend='production', time_limit=None):
    solver = FlakySolver(make_solver(OCP, TERMINAL, backend, time_limit), faults)
    return PolicyGuidedMPC(OCP, policy or RulePolicy(PARAMS), solver, TERMINAL,
                           safe_input=lambda x, w: grid_only_input(PARAMS))


def assert_admissible(x, u, w_k):
    """Assert the command keeps U and its next state X (and passes the final check as is)."""
    COUNTS['commands checked'] += 1
    assert u.shape == (OCP.n_u,) and np.all(np.isfinite(u))
    assert input_violation(OCP, u, w_k) <= 1e-6
    assert state_violation(OCP, OCP.f(x, u, w_k)) <= 1e-6
    _, report = safe_command(OCP, x, u, w_k, GRID)
    assert report.action in ('passed', 'repaired'), report


def first_step(ctrl):
    ctrl.reset()
    decision = ctrl.step(X0, W[:N + 1])
    assert decision.level == SOLVED
    return decision, OCP.f(X0, decision.u, W[0])


@pytest.mark.parametrize('mode', ['fail', 'raise', 'nan', 'violating', 'time_limit'])
def test_a_failed_solve_applies_the_candidate_without_recentring(mode):
    ctrl = controller(faults=lambda call: mode if call == 1 else None)
    first, x1 = first_step(ctrl)
    candidate = ctrl.candidate.copy()
    decision = ctrl.step(x1, W[1:N + 2])
    assert decision.level == CANDIDATE
    assert np.allclose(decision.u, candidate[0], atol=1e-9)
    assert ctrl.recentre_count == 0 and ctrl.solver.calls == 2   # no second solve
    assert decision.status != 'optimal'
    assert_admissible(x1, decision.u, W[1])
    COUNTS['faults survived'] += 1


@pytest.mark.filterwarnings('ignore:Solution may be inaccurate')
@pytest.mark.parametrize('backend, status', [('cvxpy', 'user_limit'),
                                             ('production', 'time_limit')])
def test_a_real_time_limit_falls_back(backend, status):
    ctrl = controller(backend=backend)
    _, x1 = first_step(ctrl)
    ctrl.solver = FlakySolver(make_solver(OCP, TERMINAL, backend, time_limit=1e-9),
                              lambda call: None)
    decision = ctrl.step(x1, W[1:N + 2])
    assert decision.status == status
    assert decision.level == CANDIDATE and ctrl.recentre_count == 0
    assert_admissible(x1, decision.u, W[1])
    COUNTS['faults survived'] += 1


def far_from_plan(x):
    """Return a state inside X whose large battery is 12000 away from ``x``'s."""
    return x + np.array([0.0, -12000.0 if x[1] > 12000.0 else 12000.0])


def test_an_unreachable_terminal_region_is_recentred_and_counted():
    ctrl = controller()
    _, x1 = first_step(ctrl)
    kicked = far_from_plan(x1)
    decision = ctrl.step(kicked, W[1:N + 2])
    assert decision.level == RECENTRED and ctrl.recentre_count == 1
    assert decision.status == 'optimal'
    assert np.allclose(decision.x_f, x_f0(OCP, ctrl.policy, kicked, W[1:N + 2]))
    assert decision.terminal_distance <= TERMINAL.tau + 1e-6
    assert_admissible(kicked, decision.u, W[1])
    COUNTS['faults survived'] += 1


def test_an_infeasible_report_recentres_and_solves_again():
    ctrl = controller(faults=lambda call: 'infeasible' if call == 1 else None)
    _, x1 = first_step(ctrl)
    decision = ctrl.step(x1, W[1:N + 2])
    assert decision.level == RECENTRED and ctrl.recentre_count == 1
    assert ctrl.solver.calls == 3
    assert_admissible(x1, decision.u, W[1])


def test_the_candidate_survives_a_small_disturbance_but_not_a_large_one():
    ctrl = controller(faults=lambda call: 'fail' if call >= 1 else None)
    _, x1 = first_step(ctrl)
    saved = (ctrl.x_f.copy(), ctrl.candidate.copy())
    small = x1 - np.array([0.0, 100.0])
    decision = ctrl.step(small, W[1:N + 2])
    assert decision.level == CANDIDATE
    assert_admissible(small, decision.u, W[1])
    ctrl.x_f, ctrl.candidate = saved
    large = far_from_plan(x1)    # zeta now ends farther than tau from x_f
    decision = ctrl.step(large, W[1:N + 2])
    assert decision.level == POLICY
    assert np.array_equal(decision.u, RulePolicy(PARAMS)(large, W[1]))
    assert ctrl.x_f is None and ctrl.candidate is None     # re-centre at the next step
    assert_admissible(large, decision.u, W[1])
    again = ctrl.step(OCP.f(large, decision.u, W[1]), W[2:N + 3])
    assert ctrl.recentre_count == 1 and again.level in (RECENTRED, POLICY)
    COUNTS['faults survived'] += 2


@pytest.mark.parametrize('broken', ['nan', 'shape', 'raise'])
def test_an_invalid_policy_gives_the_safe_input(broken):
    policy = BrokenPolicy()
    ctrl = controller(faults=lambda call: 'fail' if call >= 1 else None, policy=policy)
    _, x1 = first_step(ctrl)
    policy.broken = broken
    large = far_from_plan(x1)
    decision = ctrl.step(large, W[1:N + 2])
    assert decision.level == SAFE and np.array_equal(decision.u, GRID)
    assert_admissible(large, decision.u, W[1])
    # With no centre to be had (the policy is still broken) it stays safe.
    decision = ctrl.step(large, W[2:N + 3])
    assert decision.level == SAFE and decision.status == 'no_centre'
    COUNTS['faults survived'] += 2


def test_a_policy_failing_after_a_solve_keeps_the_solved_input():
    policy = BrokenPolicy()
    ctrl = controller(policy=policy)
    ctrl.reset()
    ctrl.step(X0, W[:N + 1])
    policy.broken = 'raise'
    decision = ctrl.step(OCP.f(X0, ctrl.candidate[0], W[0]), W[1:N + 2])
    assert decision.level == SOLVED and ctrl.x_f is None and ctrl.candidate is None


def test_standard_mpc_falls_back_to_the_policy_on_any_fault():
    for call, mode in enumerate(MODES):
        solver = FlakySolver(make_solver(OCP, None), lambda c, m=mode: m)
        decision = StandardMPC(OCP, solver, RulePolicy(PARAMS)).step(X0, W[:N + 1])
        assert decision.level == POLICY, mode
        assert_admissible(X0, decision.u, W[0])


def test_closed_loop_survives_random_faults_and_disturbances():
    """60 steps: a third of the solves fail at random, the battery is kicked, the policy dies."""
    rng = np.random.default_rng(7)
    fault_of_call = {c: MODES[int(rng.integers(len(MODES)))] for c in range(400)
                     if rng.random() < 0.3}
    policy = BrokenPolicy()
    ctrl = controller(faults=fault_of_call.get, policy=policy)
    kicks = {10: -9000.0, 25: 6000.0, 40: -15000.0}

    def plant(k, x, u, w_k):
        assert_admissible(x, u, w_k)
        policy.broken = 'raise' if 30 <= k < 36 else None
        x_next = OCP.f(x, u, w_k) + np.array([0.0, kicks.get(k, 0.0)])
        if k in kicks:
            COUNTS['disturbances injected'] += 1
        return np.clip(x_next, OCP.x_lb, OCP.x_ub)    # a kick cannot leave the battery

    result = simulate(OCP, ctrl, X0, W, SCENARIO.steps, plant=plant)
    assert result.max_violation <= 1e-6
    levels = set(result.levels.tolist())
    assert {SOLVED, CANDIDATE} <= levels and ctrl.recentre_count >= 1
    COUNTS['closed-loop steps survived'] += SCENARIO.steps
    COUNTS['recentres'] += ctrl.recentre_count
    for level in sorted(levels):
        COUNTS[f'steps at level {level}'] += int(np.sum(result.levels == level))


def teardown_module():
    """Print the figures the README quotes (run with ``-s`` to see them)."""
    print('\nfallback figures: ' + ', '.join(f'{k} = {v}' for k, v in sorted(COUNTS.items())))


@pytest.mark.parametrize('name', ['pgmpc', 'mpc'])
def test_an_inadmissible_policy_input_is_never_applied(name):
    """A failing solve and a policy that breaks X: the safe input, or an error without one."""
    from pgmpc_ros.core.pgmpc import SAFE
    from pgmpc_ros.energy.model import grid_only_input
    from pgmpc_ros.energy.runs import scenario_controller
    from pgmpc_ros.energy.scenario import default_scenario

    class Greedy:
        def __call__(self, x, w):
            return np.array([0.0, 0.0, 0.0, 100.0, 0.0])    # breaks the balance

    scenario = default_scenario(steps=4)
    controller = scenario_controller(name, scenario, policy=Greedy(), time_limit=1e-9)
    decision = controller.step(scenario.x0, scenario.w[:scenario.N + 1])
    assert decision.level == SAFE
    np.testing.assert_array_equal(decision.u, grid_only_input(scenario.params))
    controller.safe_input = None
    with pytest.raises(ValueError, match='not admissible'):
        controller.reset()
        controller.step(scenario.x0, scenario.w[:scenario.N + 1])
