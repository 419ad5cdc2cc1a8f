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

"""The production solver: HiGHS, and Clarabel when a HiGHS solve fails (forced for real)."""

import numpy as np
from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.core.pgmpc import SOLVED, x_f0
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.energy.model import RulePolicy
from pgmpc_ros.energy.runs import scenario_controller
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.solvers import highs_solver
from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
from pgmpc_ros.solvers.factory import make_solver
from pgmpc_ros.solvers.fallback_solver import FallbackSolver
from pgmpc_ros.solvers.highs_solver import HighsSolver
import pytest

SCENARIO = default_scenario(steps=40)
OCP, TERMINAL = SCENARIO.ocp, SCENARIO.terminal
N = OCP.N
X0 = np.array(SCENARIO.x0)
W = SCENARIO.w


@pytest.fixture
def no_simplex_iterations(monkeypatch):
    """Make every HiGHS solve fail: LPs built from here on get an iteration limit of 0."""
    monkeypatch.setitem(highs_solver.HIGHS_OPTIONS, 'simplex_iteration_limit', 0)


def test_production_is_highs_with_clarabel_behind_it():
    solver = make_solver(OCP, TERMINAL, 'production')
    assert isinstance(solver, FallbackSolver)
    assert isinstance(solver.primary, HighsSolver)
    assert isinstance(solver.fallback, ClarabelSolver)
    assert isinstance(make_solver(OCP, None, 'production').primary, HighsSolver)


def test_a_failed_highs_solve_is_solved_by_clarabel(request):
    x_f = x_f0(OCP, RulePolicy(SCENARIO.params), X0, W)
    by_highs = HighsSolver(OCP, TERMINAL).solve(X0, W[:N], x_f)
    assert by_highs.ok
    request.getfixturevalue('no_simplex_iterations')
    solver = make_solver(OCP, TERMINAL, 'production')
    assert solver.primary.solve(X0, W[:N], x_f).status == 'max_iter'   # the real failure
    plan = solver.solve(X0, W[:N], x_f)
    assert plan.ok and solver.fallbacks == 1 and solver.last_failure == 'max_iter'
    by_clarabel = ClarabelSolver(OCP, TERMINAL).solve(X0, W[:N], x_f)
    np.testing.assert_array_equal(plan.u, by_clarabel.u)
    assert plan.objective == by_clarabel.objective
    assert plan.objective == pytest.approx(by_highs.objective, rel=1e-7)
    assert plan.solve_s >= by_clarabel.solve_s * 0.1 > 0.0


def test_an_infeasible_problem_is_an_answer_not_a_failure():
    solver = make_solver(OCP, TerminalIngredients(0.0, 1.5), 'production')
    # x2 rises by at most 48 * 95 in 48 steps: 30000 is out of reach
    plan = solver.solve(np.array([100.0, 100.0]), W[:N], np.array([100.0, 30000.0]))
    assert not plan.ok and plan.status == 'infeasible' and solver.fallbacks == 0


def test_a_closed_loop_without_highs_is_the_clarabel_closed_loop(no_simplex_iterations):
    controller = scenario_controller('pgmpc', SCENARIO, 'production')
    run = simulate(OCP, controller, X0, W, SCENARIO.steps)
    assert np.all(run.levels == SOLVED)
    assert controller.solver.fallbacks == SCENARIO.steps
    assert controller.solver.last_failure == 'max_iter'
    clarabel = simulate(OCP, scenario_controller('pgmpc', SCENARIO, 'clarabel'), X0, W,
                        SCENARIO.steps)
    np.testing.assert_array_equal(run.inputs, clarabel.inputs)


@pytest.mark.parametrize('name', ['pgmpc', 'mpc'])
def test_a_reset_controller_repeats_its_run_bit_for_bit(name):
    """Reset forgets the HiGHS basis and cuts: the second run is a fresh solver's."""
    controller = scenario_controller(name, SCENARIO, 'production')
    first = simulate(OCP, controller, X0, W, SCENARIO.steps)
    cuts = controller.solver.primary.n_cuts
    again = simulate(OCP, controller, X0, W, SCENARIO.steps)
    np.testing.assert_array_equal(first.inputs, again.inputs)
    fresh = simulate(OCP, scenario_controller(name, SCENARIO, 'production'), X0, W,
                     SCENARIO.steps)
    np.testing.assert_array_equal(first.inputs, fresh.inputs)
    assert controller.solver.primary.n_cuts == cuts
