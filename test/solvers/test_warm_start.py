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

"""The production solver's warm start: the same optima as the cold solve, fewer iterations."""

import types

import numpy as np
from pgmpc_ros.cli.bench import IterationCounter, pgmpc_loop
from pgmpc_ros.core.pgmpc import plan_violation
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.solvers.clarabel_solver import (ClarabelSolver, warm_row_weights,
                                               WARM_START_MIN_N)
import pytest


def pgmpc_problems(N: int, steps: int, terminal=None):
    """
    Return the scenario and the problems a cold PG-MPC loop of ``steps`` steps solved.

    Each problem is ``(x, w, x_f, warm_u, plan)`` (``core.solver.RecordingSolver``).
    """
    scenario = default_scenario().replace(N=N, steps=steps)
    if terminal is not None:
        scenario = scenario.replace(terminal=terminal)
    _, recorder = pgmpc_loop(scenario, ClarabelSolver(scenario.ocp, scenario.terminal,
                                                      warm_start_min_n=None))
    return scenario, recorder.calls


def test_warm_row_weights_shift_one_step_and_stay_bounded():
    steps = 3
    # inputs: 2 rows per step, states: 1 row per step; values by step
    s_u = np.array([[1.0, 4.0], [0.25, 1.0], [9.0, 1e-9]])
    z_u = np.array([[1.0, 1.0], [4.0, 1.0], [1.0, 1e-9]])
    s_x = np.array([[2.0], [8.0], [0.5]])
    z_x = np.array([[2.0], [0.5], [2.0]])
    r = warm_row_weights(((s_u, z_u), (s_x, z_x)), steps, floor=1e-3, cap=1e6)
    raw_u = np.sqrt(np.maximum(z_u, 1e-3) / np.maximum(s_u, 1e-3))
    raw_x = np.sqrt(np.maximum(z_x, 1e-3) / np.maximum(s_x, 1e-3))
    # step k takes the previous step k + 1; the last step keeps its rows
    shifted = np.concatenate([raw_u[[1, 2, 2]].ravel(), raw_x[[1, 2, 2]].ravel()])
    np.testing.assert_allclose(r, shifted / np.exp(np.mean(np.log(shifted))))
    assert np.mean(np.log(r)) == pytest.approx(0.0, abs=1e-12)
    # slacks and multipliers below the floor count as the floor: the new step 1 has
    # sqrt(1 / 9) and sqrt(1e-3 / 1e-3) = 1 before the normalisation
    assert r[3] / r[2] == pytest.approx(3.0)
    # a tight cap bounds every weight
    capped = warm_row_weights(((s_u, z_u), (s_x, z_x)), steps, floor=1e-3, cap=1.5)
    assert np.all(capped <= 1.5) and np.all(capped >= 1.0 / 1.5)
    assert capped.max() == pytest.approx(1.5)


@pytest.mark.parametrize('terminal', [None, TerminalIngredients(1680.0, 1.5, 50.0)],
                         ids=['hard', 'soft'])
def test_warm_start_gives_the_cold_optimum_in_fewer_iterations(terminal):
    N, steps = 192, 12
    scenario, calls = pgmpc_problems(N, steps, terminal)
    ocp = scenario.ocp
    cold = ClarabelSolver(ocp, scenario.terminal, warm_start_min_n=None)
    warm = ClarabelSolver(ocp, scenario.terminal)           # N >= WARM_START_MIN_N
    assert N >= WARM_START_MIN_N
    counts = [IterationCounter.attach(solver).iterations for solver in (cold, warm)]
    continuing = 0
    for x, w, x_f, warm_u, _ in calls:
        a, b = cold.solve(x, w, x_f, warm_u), warm.solve(x, w, x_f, warm_u)
        continuing += warm_u is not None
        assert a.ok and b.ok and b.status == 'optimal'
        assert abs(b.objective - a.objective) <= 1e-7 * max(1.0, abs(a.objective))
        full_w = np.vstack([w, w[-1:]])
        assert plan_violation(ocp, x, b.u, full_w, x_f, scenario.terminal.tau
                              + b.terminal_slack) <= 1e-6
        np.testing.assert_allclose(b.x[0], x)
    # every solve that continued the run (the candidate given) was warm, none failed
    assert continuing == steps - 1
    assert warm.warm_solves == continuing and warm.warm_fallbacks == 0
    assert cold.warm_solves == 0
    assert len(counts[1]) == len(counts[0]) == steps
    assert np.median(counts[1]) < 0.75 * np.median(counts[0]), counts


def test_no_warm_start_below_the_threshold_or_without_the_candidate():
    scenario, calls = pgmpc_problems(48, 8)
    assert 48 < WARM_START_MIN_N
    default = ClarabelSolver(scenario.ocp, scenario.terminal)
    never = ClarabelSolver(scenario.ocp, scenario.terminal, warm_start_min_n=None)
    for x, w, x_f, warm_u, _ in calls:
        a, b = default.solve(x, w, x_f, warm_u), never.solve(x, w, x_f, warm_u)
        assert np.array_equal(a.u, b.u) and a.objective == b.objective
    assert default.warm_solves == 0
    # at a long horizon, a solve without the candidate (a fresh start) is cold
    scenario, calls = pgmpc_problems(WARM_START_MIN_N, 3)
    solver = ClarabelSolver(scenario.ocp, scenario.terminal)
    for x, w, x_f, _, _ in calls:
        assert solver.solve(x, w, x_f).ok
    assert solver.warm_solves == 0


class ReportsOnScaledRows:
    """A ClarabelSolver's Clarabel solver, but a solve on scaled rows reports ``word``."""

    def __init__(self, owner: ClarabelSolver, word: str):
        self.owner, self.inner, self.word = owner, owner._solver, word
        self.time_limits = []

    def update(self, **data):
        if 'settings' in data:
            self.time_limits.append(data['settings'].time_limit)
        self.inner.update(**data)

    def solve(self):
        solution = self.inner.solve()
        if not self.owner._A_scaled:
            return solution
        return types.SimpleNamespace(status=self.word, x=solution.x, s=solution.s,
                                     z=solution.z, obj_val=solution.obj_val)


def test_a_warm_solve_that_does_not_end_solved_is_solved_again_cold():
    scenario, calls = pgmpc_problems(WARM_START_MIN_N, 5)
    cold = ClarabelSolver(scenario.ocp, scenario.terminal, warm_start_min_n=None)
    warm = ClarabelSolver(scenario.ocp, scenario.terminal)
    warm._solver = ReportsOnScaledRows(warm, 'MaxIterations')
    for x, w, x_f, warm_u, _ in calls:
        a, b = cold.solve(x, w, x_f, warm_u), warm.solve(x, w, x_f, warm_u)
        assert b.ok and b.status == 'optimal'
        # the cold solve after the failed warm one is the cold solver's (Clarabel's
        # equilibration is computed again after A changed: equal to its tolerance, not
        # bit for bit; inputs range over 0..100)
        np.testing.assert_allclose(b.u, a.u, rtol=0.0, atol=1e-6)
        assert b.objective == pytest.approx(a.objective, rel=1e-10)
    assert warm.warm_solves == warm.warm_fallbacks == len(calls) - 1 > 0
    # without a time limit the settings are never touched
    assert warm._solver.time_limits == []


def test_the_cold_solve_again_gets_the_time_the_warm_one_left():
    scenario, calls = pgmpc_problems(WARM_START_MIN_N, 3)
    solver = ClarabelSolver(scenario.ocp, scenario.terminal, time_limit=30.0)
    solver._solver = ReportsOnScaledRows(solver, 'InsufficientProgress')
    for x, w, x_f, warm_u, _ in calls:
        assert solver.solve(x, w, x_f, warm_u).ok
    assert solver.warm_fallbacks == 2
    # per cold solve again: the time left (under the limit), then the limit restored
    limits = solver._solver.time_limits
    assert len(limits) == 4 and limits[1] == limits[3] == 30.0
    assert 0.0 < limits[0] < 30.0 and 0.0 < limits[2] < 30.0


def test_a_warm_solve_out_of_time_is_not_solved_again():
    scenario, calls = pgmpc_problems(WARM_START_MIN_N, 3)
    solver = ClarabelSolver(scenario.ocp, scenario.terminal, time_limit=30.0)
    solver._solver = ReportsOnScaledRows(solver, 'MaxTime')
    x, w, x_f, _, _ = calls[0]
    assert solver.solve(x, w, x_f).ok
    x, w, x_f, warm_u, _ = calls[1]
    plan = solver.solve(x, w, x_f, warm_u)
    assert not plan.ok and plan.status == 'time_limit'
    assert solver.warm_solves == 1 and solver.warm_fallbacks == 0
    assert solver._solver.time_limits == []
    # the failed solve left nothing to start from: the next one is cold, and solved
    x, w, x_f, warm_u, _ = calls[2]
    assert solver.solve(x, w, x_f, warm_u).ok and solver.warm_solves == 1


def test_a_failed_solve_forgets_the_previous_solution():
    scenario, calls = pgmpc_problems(WARM_START_MIN_N, 3)
    solver = ClarabelSolver(scenario.ocp, scenario.terminal)
    x, w, x_f, _, _ = calls[0]
    assert solver.solve(x, w, x_f).ok and solver._previous is not None
    # x2 can rise by at most N * 95: a centre far above the capacity is out of reach
    unreachable = np.array([x_f[0], 1e6])
    plan = solver.solve(x, w, unreachable, warm_u=calls[1][3])
    assert not plan.ok and solver._previous is None
    # the next continuing solve has nothing to start from: it is cold, and right
    x, w, x_f, warm_u, _ = calls[1]
    solves = solver.warm_solves
    assert solver.solve(x, w, x_f, warm_u).ok and solver.warm_solves == solves
