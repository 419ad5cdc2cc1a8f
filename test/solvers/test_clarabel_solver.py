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

"""The production solver (Clarabel on a fixed pattern) against the cvxpy reference."""

import numpy as np
from pgmpc_ros.core.closed_loop import full_horizon_optimum, simulate
from pgmpc_ros.core.pgmpc import plan_violation, PolicyGuidedMPC, StandardMPC, x_f0
from pgmpc_ros.core.problem import EconomicOCP, LinearStructure, TerminalIngredients
from pgmpc_ros.core.terminal import terminal_distance
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, grid_only_input, RulePolicy
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver
from pgmpc_ros.solvers.elimination import eliminate_inputs
from pgmpc_ros.solvers.factory import make_solver, optimum_solver
import pytest

PARAMS = EnergyParams()
PI = RulePolicy(PARAMS)
TERMINAL = TerminalIngredients(tau=1680.0, rho=1.5)
RTOL = 1e-6


def close(a, b, w=None):
    """
    Return whether two objectives agree to RTOL relative.

    Optima can be ~0 (demand met from storage), so the scale is at least the cost of
    meeting the demand from the grid alone over the window ``w``.
    """
    floor = 1.0 if w is None else PARAMS.e_ref * float(np.sum(w))
    return abs(a - b) <= RTOL * max(abs(b), floor)


def random_case(rng, ocp, prices):
    """Return a random battery state, a random price window and its x_f(0)."""
    x = rng.uniform(ocp.x_lb, ocp.x_ub)
    k = int(rng.integers(0, prices.size - ocp.N - 1))
    w = (prices[k:k + ocp.N + 1] * rng.uniform(0.3, 3.0)).reshape(-1, 1)
    return x, w, x_f0(ocp, PI, x, w)


def test_demand_balance_eliminates_u1():
    elim = eliminate_inputs(energy_ocp(PARAMS, N=4))
    assert elim.pivots == (0,) and elim.free == (1, 2, 3, 4)
    v = np.array([3.0, 5.0, 7.0, 11.0])
    np.testing.assert_allclose(elim.u_c + elim.T @ v, [PARAMS.e_ref - 18.0, 3, 5, 7, 11])


def test_generic_elimination_satisfies_the_equalities():
    rng = np.random.default_rng(3)
    E = rng.standard_normal((2, 5))
    E = np.vstack([E, E[0] + 2 * E[1]])          # a dependent, consistent row
    e = rng.standard_normal(2)
    e = np.append(e, e[0] + 2 * e[1])
    B = rng.standard_normal((2, 5))
    ocp = EconomicOCP(n_x=2, n_u=5, n_w=1, f=None, l=None, x_lb=-np.ones(2),
                      x_ub=np.ones(2), u_lb=-np.ones(5), u_ub=np.ones(5), E=E, e=e,
                      gamma=1.0, N=3, terminal_idx=(0, 1),
                      linear=LinearStructure(A=np.eye(2), B=B, G=np.ones((1, 5))))
    elim = eliminate_inputs(ocp)
    assert len(elim.pivots) == 2 and elim.E_rest.shape[0] == 0
    for v in rng.standard_normal((5, 3)):
        np.testing.assert_allclose(E @ (elim.u_c + elim.T @ v), e, atol=1e-12)


@pytest.mark.parametrize('gamma', [1.0, 0.97])
def test_same_optimum_as_cvxpy_on_random_windows(gamma):
    ocp = energy_ocp(PARAMS, N=48, gamma=gamma)
    prices = default_scenario().prices
    rng = np.random.default_rng(11)
    fast, ref = ClarabelSolver(ocp, TERMINAL), CvxpySolver(ocp, TERMINAL)
    fast_mpc, ref_mpc = ClarabelSolver(ocp), CvxpySolver(ocp)
    for _ in range(40):
        x, w, x_f = random_case(rng, ocp, prices)
        for mine, theirs, centre, tau in ((fast, ref, x_f, TERMINAL.tau),
                                          (fast_mpc, ref_mpc, None, None)):
            a, b = mine.solve(x, w[:-1], centre), theirs.solve(x, w[:-1], centre)
            assert a.ok and b.ok and a.status == 'optimal'
            assert close(a.objective, b.objective, w[:-1]), (a.objective, b.objective)
            assert plan_violation(ocp, x, a.u, w, centre, tau) <= 1e-6
            np.testing.assert_allclose(a.x[0], x)
            assert a.u.shape == (48, 5) and a.x.shape == (49, 2)
            assert a.solve_s > 0.0


def test_generic_linear_problem_matches_cvxpy():
    """A problem that is not the battery: every input enters the dynamics, A is not I."""
    rng = np.random.default_rng(8)
    A = np.array([[0.9, 0.1, 0.0], [0.0, 0.95, 0.05], [0.02, 0.0, 0.97]])
    B = rng.uniform(-1.0, 1.0, (3, 4))
    ocp = EconomicOCP(n_x=3, n_u=4, n_w=2, f=None, l=None, x_lb=-np.full(3, 20.0),
                      x_ub=np.array([20.0, np.inf, 20.0]), u_lb=np.zeros(4), u_ub=np.full(4, 3.0),
                      E=np.array([[1.0, 2.0, 0.0, -1.0]]), e=np.array([1.5]), gamma=0.95,
                      N=20, terminal_idx=(0, 2),
                      linear=LinearStructure(A=A, B=B, G=rng.uniform(0, 1, (2, 4))))
    terminal = TerminalIngredients(tau=6.0, rho=0.7)
    fast, ref = ClarabelSolver(ocp, terminal), CvxpySolver(ocp, terminal)
    solved = 0
    for _ in range(10):
        x = rng.uniform(-5.0, 5.0, 3)
        w = rng.uniform(0.0, 2.0, (20, 2))
        x_f = rng.uniform(-3.0, 3.0, 3)
        a, b = fast.solve(x, w, x_f), ref.solve(x, w, x_f)
        assert a.ok == b.ok
        if b.ok:
            solved += 1
            assert abs(a.objective - b.objective) <= RTOL * max(1.0, abs(b.objective))
            np.testing.assert_allclose(a.u @ ocp.E.T, 1.5, atol=1e-9)
            np.testing.assert_allclose(a.x[1:], a.x[:-1] @ A.T + a.u @ B.T, atol=1e-6)
    assert solved >= 5


def test_objective_is_the_cost_of_the_plan():
    ocp = energy_ocp(PARAMS, N=24)
    x, w, x_f = random_case(np.random.default_rng(5), ocp, default_scenario().prices)
    plan = ClarabelSolver(ocp, TERMINAL).solve(x, w[:-1], x_f)
    stage = sum(ocp.l(plan.x[k], plan.u[k], w[k]) for k in range(ocp.N))
    cost = stage + TERMINAL.rho * terminal_distance(ocp, plan.x[-1], x_f)
    assert abs(plan.objective - cost) <= 1e-5 * max(1.0, abs(cost))


def test_closed_loop_total_equals_the_reference_on_the_default_scenario():
    # Nearly empty batteries, so that the short episode costs something.
    scenario = default_scenario(steps=96).replace(x0=np.array([100.0, 1000.0]))
    ocp = scenario.ocp
    for make in (lambda s: PolicyGuidedMPC(ocp, PI, s(ocp, scenario.terminal),
                                           scenario.terminal,
                                           safe_input=lambda x, w: grid_only_input(PARAMS)),
                 lambda s: StandardMPC(ocp, s(ocp, None), PI)):
        totals = [simulate(ocp, make(solver), scenario.x0, scenario.w, scenario.steps)
                  for solver in (ClarabelSolver, CvxpySolver)]
        assert totals[1].total_cost > 100.0
        assert abs(totals[0].total_cost - totals[1].total_cost) <= 1e-6 * totals[1].total_cost
        assert totals[0].max_violation <= 1e-6
        assert np.all(totals[0].levels == 0)


def test_full_horizon_optimum_equals_the_reference():
    """The optimum of every table (optimum_solver, Clarabel) is the cvxpy reference's."""
    scenario = default_scenario()
    results = [full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, scenario.steps,
                                    solver_factory=factory)
               for factory in (optimum_solver, CvxpySolver)]
    assert isinstance(optimum_solver(scenario.ocp), ClarabelSolver)
    assert results[1].total_cost > 1000.0
    assert abs(results[0].total_cost - results[1].total_cost) <= 1e-9 * results[1].total_cost
    # its inputs applied through exact_input and its states rolled out through f
    assert results[0].max_violation <= 1e-8


def test_the_long_optimum_keeps_the_constraints_when_rolled_out():
    """11,520 steps (the default profile tiled): rolled out, within 1e-6 of X (2.3e-8)."""
    base = default_scenario()
    scenario = base.replace(prices=np.tile(base.prices[:base.steps], 11), steps=11520)
    result = full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, 11520,
                                  optimum_solver)
    assert result.max_violation <= 1e-7
    assert result.total_cost > 1e5


def test_unreachable_centre_with_zero_radius_is_not_ok():
    ocp = energy_ocp(PARAMS, N=12)
    solver = ClarabelSolver(ocp, TerminalIngredients(tau=0.0, rho=1.5))
    x = np.array([100.0, 100.0])
    w = np.full((12, 1), 2.0)
    # x2 can rise by at most 12 * 95 in 12 steps: 30000 is out of reach.
    plan = solver.solve(x, w, np.array([100.0, 30000.0]))
    assert not plan.ok and plan.status != 'optimal'
    assert np.all(np.isnan(plan.u)) and np.isnan(plan.objective)
    assert CvxpySolver(ocp, TerminalIngredients(0.0, 1.5)).solve(
        x, w, np.array([100.0, 30000.0])).ok is False
    # The same solver recovers when the centre is reachable again.
    assert solver.solve(x, w, np.array([100.0, 900.0])).ok


def test_set_terminal_is_a_data_update():
    ocp = energy_ocp(PARAMS, N=48)
    x = np.array([1200.0, 16800.0])
    w = np.full((48, 1), 3.0)                 # dear power: discharging pays
    x_f = x + np.array([0.0, 1000.0])         # ... but the centre asks to charge
    solver = ClarabelSolver(ocp, TERMINAL)
    inner = solver._solver
    before = solver.solve(x, w, x_f)
    changed = TerminalIngredients(tau=50.0, rho=4.0)
    solver.set_terminal(changed)
    after = solver.solve(x, w, x_f)
    assert solver._solver is inner
    assert before.ok and after.ok
    assert terminal_distance(ocp, before.x[-1], x_f) > 100.0
    assert terminal_distance(ocp, after.x[-1], x_f) <= 50.0 + 1e-6
    assert after.objective > before.objective + 1.0
    assert close(after.objective, CvxpySolver(ocp, changed).solve(x, w, x_f).objective)
    solver.set_terminal(TERMINAL)
    assert close(solver.solve(x, w, x_f).objective, before.objective)
    with pytest.raises(ValueError):
        ClarabelSolver(ocp).set_terminal(TERMINAL)


def test_bad_calls_and_time_limit():
    ocp = energy_ocp(PARAMS, N=48)
    x, w, x_f = random_case(np.random.default_rng(4), ocp, default_scenario().prices)
    with pytest.raises(ValueError):
        ClarabelSolver(ocp, TERMINAL).solve(x, w[:-1])
    with pytest.raises(ValueError):
        ClarabelSolver(ocp).solve(x, w[:10])
    plan = ClarabelSolver(ocp, TERMINAL, time_limit=1e-7).solve(x, w[:-1], x_f)
    assert not plan.ok and plan.status == 'time_limit'


def test_factory_clarabel_is_the_production_fallback():
    ocp = energy_ocp(PARAMS, N=8)
    assert isinstance(make_solver(ocp, TERMINAL, 'production').fallback, ClarabelSolver)
    assert isinstance(make_solver(ocp, None, 'clarabel'), ClarabelSolver)
    assert isinstance(make_solver(ocp, TERMINAL, 'cvxpy'), CvxpySolver)


@pytest.mark.parametrize('scale', [100.0, 1e6])
def test_prices_in_other_units_give_the_same_closed_loop(scale):
    """
    Prices 100x or 1e6x (EUR/MWh, or a currency with small units): the same optimum.

    Clarabel stops on criteria relative to the data; without dividing the cost down to
    ``COST_MAX`` its plans at these scales break the constraints by up to 5e-6 kWh and the
    controller falls back to the policy.
    """
    from pgmpc_ros.core.pgmpc import SOLVED
    from pgmpc_ros.energy.runs import run
    from pgmpc_ros.energy.scenario import default_scenario

    nominal = default_scenario(steps=240)
    scaled = nominal.replace(prices=nominal.prices * scale)
    a, b = run('mpc', nominal), run('mpc', scaled)
    assert np.all(np.asarray(b.levels) == SOLVED)
    # (the LP has ties, so the plans may split the energy differently at the same cost)
    assert b.total_cost / scale == pytest.approx(a.total_cost, rel=1e-7)
    assert b.max_violation <= 1e-6
