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

"""The CasADi/IPOPT backend against the cvxpy reference, and the nonlinear example."""

import casadi
import numpy as np
from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.core.pgmpc import PolicyController, PolicyGuidedMPC, SOLVED, x_f0
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.core.terminal import terminal_distance
from pgmpc_ros.energy.model import energy_ocp, grid_only_input, RulePolicy
from pgmpc_ros.energy.price_profile import default_prices, DEFAULT_X0
from pgmpc_ros.energy.runs import scenario_controller
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.energy.soc_battery import (eta2c, soc_battery_ocp, SocBatteryParams,
                                          SocRulePolicy)
from pgmpc_ros.solvers.casadi_solver import CasadiSolver, DEFAULT_EPS
from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver
from pgmpc_ros.solvers.factory import BACKENDS, make_solver
import pytest

PAPER_TERMINAL = TerminalIngredients(1680.0, 1.5)


def _objective_tol(ocp, terminal, reference):
    """Solver tolerance plus the smoothing bound ``gamma^N rho eps`` of the terminal cost."""
    smoothing = 0.0 if terminal is None else ocp.gamma ** ocp.N * terminal.rho * DEFAULT_EPS
    return 1e-6 * max(1.0, abs(reference)) + smoothing


@pytest.mark.parametrize('terminal', [PAPER_TERMINAL, TerminalIngredients(100.0, 3.0),
                                      TerminalIngredients(0.0, 1.5), None])
def test_single_horizon_objective_matches_cvxpy(terminal):
    scenario = default_scenario(steps=60)
    ocp, w = scenario.ocp, scenario.w
    policy = RulePolicy(scenario.params)
    casadi_solver, cvxpy_solver = CasadiSolver(ocp, terminal), CvxpySolver(ocp, terminal)
    for k, x in ((0, scenario.x0), (10, np.array([300.0, 2500.0]))):
        x_f = x_f0(ocp, policy, x, w[k:]) if terminal is not None else None
        a = casadi_solver.solve(x, w[k:k + ocp.N], x_f)
        b = cvxpy_solver.solve(x, w[k:k + ocp.N], x_f)
        assert a.ok and b.ok, (a.status, b.status)
        assert abs(a.objective - b.objective) <= _objective_tol(ocp, terminal, b.objective)
        if terminal is not None:
            assert terminal_distance(ocp, a.x[-1], x_f) <= terminal.tau + 1e-6


def test_closed_loop_totals_match_cvxpy_within_half_percent():
    scenario = default_scenario(steps=96)
    # Standard MPC from nearly empty batteries, so that its total is not zero.
    low = scenario.replace(x0=np.array([300.0, 2000.0]))
    for name, case in (('pgmpc', scenario), ('mpc', low)):
        totals = {}
        for backend in ('cvxpy', 'casadi'):
            result = simulate(case.ocp, scenario_controller(name, case, backend=backend),
                              case.x0, case.w, case.steps)
            assert result.max_violation <= 1e-6
            assert np.all(result.levels == SOLVED)
            totals[backend] = result.total_cost
        assert totals['cvxpy'] > 0.0
        assert abs(totals['casadi'] - totals['cvxpy']) <= 0.005 * totals['cvxpy'], totals


def test_infeasible_terminal_region_is_not_ok():
    ocp = energy_ocp(N=6)
    solver = CasadiSolver(ocp, TerminalIngredients(1.0, 1.5))
    w = np.linspace(1.0, 3.0, 6).reshape(-1, 1)
    plan = solver.solve(np.zeros(2), w, np.array([2400.0, 33600.0]))
    assert not plan.ok and plan.status == 'infeasible'
    assert np.all(np.isnan(plan.u)) and np.isnan(plan.objective)
    assert solver.solve(np.zeros(2), w, np.array([10.0, 10.0])).ok


def test_time_and_iteration_limits_are_not_ok():
    ocp = energy_ocp(N=24)
    w = np.linspace(1.0, 3.0, 24).reshape(-1, 1)
    x, x_f = np.array([100.0, 1000.0]), np.array([200.0, 1000.0])
    timed = CasadiSolver(ocp, PAPER_TERMINAL, time_limit=1e-6).solve(x, w, x_f)
    assert not timed.ok and timed.status == 'time_limit'
    capped = CasadiSolver(ocp, None, ipopt_options={'max_iter': 1}).solve(x, w)
    assert not capped.ok and capped.status == 'iteration_limit'


def test_set_terminal_changes_tau_and_rho_like_cvxpy():
    ocp = energy_ocp(N=12)
    w = np.linspace(1.0, 3.0, 12).reshape(-1, 1)
    x, x_f = np.array([100.0, 1000.0]), np.array([150.0, 1100.0])
    a, b = CasadiSolver(ocp, PAPER_TERMINAL), CvxpySolver(ocp, PAPER_TERMINAL)
    for terminal in (TerminalIngredients(5.0, 3.0), TerminalIngredients(0.0, 2.0),
                     TerminalIngredients(40.0, 0.5)):
        a.set_terminal(terminal)
        b.set_terminal(terminal)
        pa, pb = a.solve(x, w, x_f), b.solve(x, w, x_f)
        assert pa.ok and pb.ok
        assert abs(pa.objective - pb.objective) <= _objective_tol(ocp, terminal, pb.objective)
        assert terminal_distance(ocp, pa.x[-1], x_f) <= terminal.tau + 1e-6
    with pytest.raises(ValueError, match='without terminal'):
        CasadiSolver(ocp).set_terminal(PAPER_TERMINAL)


def test_warm_start_gives_the_same_optimum():
    scenario = default_scenario(steps=60)
    ocp, w = scenario.ocp, scenario.w[:scenario.N]
    policy = RulePolicy(scenario.params)
    x_f = x_f0(ocp, policy, scenario.x0, w)
    cold = CasadiSolver(ocp, PAPER_TERMINAL).solve(scenario.x0, w, x_f)
    guess = np.tile(grid_only_input(scenario.params), (ocp.N, 1))
    warm = CasadiSolver(ocp, PAPER_TERMINAL).solve(scenario.x0, w, x_f, warm_u=guess)
    assert cold.ok and warm.ok
    assert abs(cold.objective - warm.objective) <= 1e-6 * abs(cold.objective) + 1e-3


def test_factory_builds_the_casadi_backend():
    assert 'casadi' in BACKENDS
    assert isinstance(make_solver(energy_ocp(N=4), None, 'casadi'), CasadiSolver)


def test_soc_model_accepts_casadi_symbols():
    ocp = soc_battery_ocp(N=4)
    x, u, w = casadi.SX.sym('x', 2), casadi.SX.sym('u', 5), casadi.SX.sym('w', 1)
    fun = casadi.Function('f', [x, u, w], [ocp.f(x, u, w), ocp.l(x, u, w)])
    x_n, u_n, w_n = np.array([100.0, 30000.0]), np.array([10.0, 5.0, 50.0, 20.0, 10.0]), [2.5]
    f_sym, l_sym = fun(x_n, u_n, w_n)
    assert np.allclose(np.array(f_sym).ravel(), ocp.f(x_n, u_n, w_n))
    assert float(l_sym) == pytest.approx(ocp.l(x_n, u_n, w_n))
    params = SocBatteryParams()
    assert eta2c(params, 0.0) == pytest.approx(0.99)
    assert eta2c(params, params.energy.x2_max) == pytest.approx(0.91)


def test_cvxpy_refuses_the_nonlinear_example():
    ocp = soc_battery_ocp(N=8)
    assert ocp.linear is None
    with pytest.raises(ValueError, match='linear structure'):
        CvxpySolver(ocp, PAPER_TERMINAL)
    for backend in (b for b in BACKENDS if b != 'casadi'):  # the convex backends
        with pytest.raises(ValueError, match='linear structure'):
            make_solver(ocp, PAPER_TERMINAL, backend)


def test_soc_rule_policy_keeps_the_battery_in_bounds():
    params = SocBatteryParams()
    ocp, policy = soc_battery_ocp(params, N=4), SocRulePolicy(params)
    x2_max = params.energy.x2_max
    for x2 in (0.0, 1.0, 0.5 * x2_max, x2_max - 10.0, x2_max):
        for price in (0.5, 3.0):
            u = policy(np.array([0.0, x2]), np.array([price]))
            x_next = ocp.f(np.array([0.0, x2]), u, np.array([price]))
            assert np.all(u >= 0.0) and np.all(u <= params.energy.u_max)
            assert u[0] + u[3] + u[4] == pytest.approx(params.energy.e_ref)
            assert -1e-9 <= x_next[1] <= x2_max + 1e-9


def test_pgmpc_on_the_nonlinear_example_beats_the_policy():
    params, steps = SocBatteryParams(), 96
    ocp, policy = soc_battery_ocp(params, N=48), SocRulePolicy(params)
    w = default_prices()[:steps + ocp.N].reshape(-1, 1)
    x0 = np.array(DEFAULT_X0)
    controller = PolicyGuidedMPC(ocp, policy, CasadiSolver(ocp, PAPER_TERMINAL),
                                 PAPER_TERMINAL,
                                 safe_input=lambda x, w_k: grid_only_input(params.energy))
    result = simulate(ocp, controller, x0, w, steps)
    baseline = simulate(ocp, PolicyController(policy), x0, w, steps)
    assert np.all(result.levels == SOLVED)
    assert result.max_violation <= 1e-6
    assert result.total_cost <= baseline.total_cost + 1e-6
