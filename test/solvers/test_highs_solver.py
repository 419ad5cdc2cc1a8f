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

"""The HiGHS backend (warm dual simplex, lazy cuts) against the production Clarabel solver."""

from dataclasses import replace

import numpy as np
from pgmpc_ros.core import theory
from pgmpc_ros.core.closed_loop import full_horizon_optimum, simulate
from pgmpc_ros.core.pgmpc import (FEASIBILITY_TOL, plan_violation, PolicyGuidedMPC, SOLVED,
                                  x_f0, x_f_update)
from pgmpc_ros.core.problem import EconomicOCP, LinearStructure, TerminalIngredients
from pgmpc_ros.core.terminal import terminal_distance
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, RulePolicy
from pgmpc_ros.energy.price_profile import default_prices, DEFAULT_X0
from pgmpc_ros.energy.runs import scenario_controller
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.energy.soc_battery import soc_battery_ocp
from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
from pgmpc_ros.solvers.factory import BACKENDS, make_solver
import pytest

# the production backend: highspy is a dependency
highs_solver = pytest.importorskip('pgmpc_ros.solvers.highs_solver')
HighsSolver = highs_solver.HighsSolver
CUT_TOL = highs_solver.CUT_TOL

PARAMS = EnergyParams()
PI = RulePolicy(PARAMS)
RTOL = 1e-6


def close(a, b, w):
    """
    Return whether two objectives agree to RTOL relative.

    Optima can be ~0 (demand met from storage), so the scale is at least the cost of
    meeting the demand from the grid alone over the window ``w``.
    """
    return abs(a - b) <= RTOL * max(abs(b), PARAMS.e_ref * float(np.sum(w)))


def follow_loop(terminal, steps, N=48):
    """
    Drive the closed loop with the Clarabel plans; solve each step with both solvers.

    Returns the worst relative objective difference, the worst plan violation of the HiGHS
    plans (with the slack they report) and the HiGHS solver.
    """
    scenario = default_scenario(steps=steps)
    ocp = scenario.ocp.with_horizon(N)
    w = default_scenario(steps=steps + N).w
    ref, mine = ClarabelSolver(ocp, terminal), HighsSolver(ocp, terminal)
    x = scenario.x0.copy()
    x_f = x_f0(ocp, PI, x, w[:N + 1]) if terminal is not None else None
    worst_obj, worst_viol = 0.0, 0.0
    for k in range(steps):
        window = w[k:k + N]
        a, b = ref.solve(x, window, x_f), mine.solve(x, window, x_f)
        assert a.ok and b.ok and b.status == 'optimal', (k, a.status, b.status)
        scale = max(abs(a.objective), PARAMS.e_ref * float(np.sum(window)))
        worst_obj = max(worst_obj, abs(a.objective - b.objective) / scale)
        tau = None if terminal is None else terminal.tau + b.terminal_slack
        worst_viol = max(worst_viol, plan_violation(ocp, x, b.u, window, x_f, tau))
        np.testing.assert_allclose(b.x[0], x)
        x = ocp.f(x, a.u[0], window[0])
        if terminal is not None:
            x_f = x_f_update(ocp, PI, a.x[-1], w[k + N])
    return worst_obj, worst_viol, mine


@pytest.mark.parametrize('terminal', [TerminalIngredients(1680.0, 1.5),
                                      TerminalIngredients(300.0, 0.2),
                                      TerminalIngredients(1680.0, 1.5, slack_penalty=50.0),
                                      None],
                         ids=['paper', 'small_tau', 'soft', 'standard_mpc'])
def test_same_objective_as_clarabel_along_a_closed_loop(terminal):
    worst_obj, worst_viol, solver = follow_loop(terminal, steps=300)
    assert worst_obj <= RTOL, worst_obj
    assert worst_viol <= FEASIBILITY_TOL, worst_viol
    if terminal is not None:
        assert solver.cuts_added > 0       # the initial polygon alone is not exact


def test_run_s_is_the_time_inside_highs_run_within_the_solve_time():
    scenario = default_scenario(steps=20)
    solver = HighsSolver(scenario.ocp, TerminalIngredients(1680.0, 1.5))
    x, x_f, solve_s = scenario.x0, x_f0(scenario.ocp, PI, scenario.x0, scenario.w[:49]), 0.0
    for k in range(20):
        plan = solver.solve(x, scenario.w[k:k + 48], x_f)
        assert plan.ok
        solve_s += plan.solve_s
        x = scenario.ocp.f(x, plan.u[0], scenario.w[k])
    assert 0.0 < solver.run_s <= solve_s


@pytest.mark.parametrize('N', [24, 96])
def test_same_objective_at_other_horizons(N):
    worst_obj, worst_viol, _ = follow_loop(TerminalIngredients(1680.0, 1.5), steps=60, N=N)
    assert worst_obj <= RTOL and worst_viol <= FEASIBILITY_TOL


@pytest.mark.parametrize('name', ['pgmpc', 'mpc'])
def test_closed_loop_total_equals_clarabel_on_the_default_scenario(name):
    scenario = default_scenario(steps=288)
    runs = {backend: simulate(scenario.ocp, scenario_controller(name, scenario, backend),
                              scenario.x0, scenario.w, scenario.steps)
            for backend in ('clarabel', 'highs')}
    ref, mine = runs['clarabel'], runs['highs']
    assert ref.total_cost > 1000.0
    assert abs(mine.total_cost - ref.total_cost) <= 1e-5 * ref.total_cost
    assert mine.max_violation <= FEASIBILITY_TOL
    assert np.all(mine.levels == SOLVED)


def test_full_horizon_optimum_equals_clarabel():
    scenario = default_scenario()
    results = [full_horizon_optimum(scenario.ocp, scenario.x0, scenario.w, scenario.steps,
                                    solver_factory=factory)
               for factory in (HighsSolver, ClarabelSolver)]
    assert results[1].total_cost > 1000.0
    assert abs(results[0].total_cost - results[1].total_cost) <= 1e-6 * results[1].total_cost
    assert results[0].max_violation <= FEASIBILITY_TOL


def test_the_returned_plan_meets_the_true_norm():
    """The cut loop ends only when t is the Euclidean distance; the region is the ball."""
    ocp = energy_ocp(PARAMS, N=48)
    x = np.array([1200.0, 16800.0])
    w = np.full((48, 1), 3.0)                 # dear power: discharging pays
    # the centre pulls to a charged large battery: the plan ends on the region's boundary
    x_f = x + np.array([700.0, 4000.0])
    terminal = TerminalIngredients(tau=500.0, rho=0.1)
    solver = HighsSolver(ocp, terminal)
    plan = solver.solve(x, w, x_f)
    assert plan.ok
    distance = terminal_distance(ocp, plan.x[-1], x_f)
    assert distance == pytest.approx(500.0, abs=1e-3)          # the constraint binds
    assert distance <= 500.0 + CUT_TOL + 1e-9
    assert solver.cuts_added > 0 and solver.resolves == solver.cuts_added
    stage = sum(ocp.l(plan.x[k], plan.u[k], w[k]) for k in range(ocp.N))
    assert plan.objective == pytest.approx(stage + terminal.rho * distance, rel=1e-9)
    assert close(plan.objective, ClarabelSolver(ocp, terminal).solve(x, w, x_f).objective, w)
    # the cuts stay: the same problem again needs none
    cuts = solver.cuts_added
    again = solver.solve(x, w, x_f)
    assert solver.cuts_added == cuts and again.objective == pytest.approx(plan.objective)


def test_random_states_and_centres_give_feasible_plans_and_bounded_cuts():
    """
    Jumps between unrelated problems: many simplex iterations and a new cut nearly each time.

    The values stay within the core's tolerance (drifting basis factors are refactorised)
    and the cut rows stay bounded (the ones not binding go beyond MAX_ADDED_CUTS).
    """
    ocp = energy_ocp(PARAMS, N=48)
    prices = default_scenario().prices
    terminal = TerminalIngredients(tau=300.0, rho=0.3)
    mine, ref = HighsSolver(ocp, terminal), ClarabelSolver(ocp, terminal)
    rng = np.random.default_rng(0)
    most = 16 + highs_solver.MAX_ADDED_CUTS
    for i in range(800):
        x = rng.uniform(ocp.x_lb, ocp.x_ub)
        k = int(rng.integers(0, prices.size - ocp.N - 1))
        w = (prices[k:k + ocp.N + 1] * rng.uniform(0.3, 3.0)).reshape(-1, 1)
        x_f = x_f0(ocp, PI, x, w)
        plan = mine.solve(x, w[:-1], x_f)
        assert plan.ok
        assert plan_violation(ocp, x, plan.u, w[:-1], x_f, terminal.tau) <= FEASIBILITY_TOL
        assert mine.n_cuts <= most
        if i % 8 == 0:
            assert close(plan.objective, ref.solve(x, w[:-1], x_f).objective, w[:-1])
    assert mine.cuts_added > most                  # some were dropped


@pytest.mark.parametrize('tau', [0.0, 1680.0])
def test_the_paper_guarantees_hold_with_highs(tau):
    """Cost decrease and transient bound at every step (section III), d = 0, gamma = 0.97."""
    ocp = energy_ocp(PARAMS, N=24, gamma=0.97)
    w = default_prices().reshape(-1, 1)
    steps, x0 = 80, np.array(DEFAULT_X0)
    end = theory.tail_end(w.shape[0], steps, ocp.N, ocp.gamma)
    estimate = theory.lipschitz_estimate(ocp, PI, w, n_pairs=150, seed=3, margin=0.5,
                                         k_max=steps + ocp.N, end=end)
    terminal = TerminalIngredients(tau, 1.5 if tau == 0.0 else estimate.L)
    d_claim = theory.policy_approximation_error(estimate, terminal)
    assert d_claim == 0.0
    controller = PolicyGuidedMPC(ocp, PI, HighsSolver(ocp, terminal), terminal)
    trace = theory.trace_pgmpc(controller, x0, w, steps)
    assert np.all(trace.levels == SOLVED)
    decrease = theory.check_cost_decrease(ocp, PI, terminal, trace, w, d_claim, end)
    transient = theory.check_transient_bound(ocp, PI, x0, trace.stage_costs, w, d_claim, end,
                                             Vbar=decrease.Vbar)
    assert decrease.holds() and transient.holds()
    assert np.max(decrease.objective_gap) <= theory.CHECK_RTOL * decrease.scale


def test_initial_directions_are_unit_and_bound_the_norm():
    rng = np.random.default_rng(2)
    for n_t in (1, 2, 3, 8):
        g = highs_solver.initial_directions(n_t)
        np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0)
        for d in rng.standard_normal((20, n_t)):
            # an outer approximation: the largest cut is at most the norm, and bounded below
            assert np.max(g @ d) <= np.linalg.norm(d) + 1e-12
            assert np.max(g @ d) >= np.max(np.abs(d)) - 1e-12
    assert highs_solver.initial_directions(2).shape == (highs_solver.INITIAL_CUTS, 2)


def test_unreachable_centre_is_infeasible_and_the_solver_recovers():
    ocp = energy_ocp(PARAMS, N=12)
    terminal = TerminalIngredients(tau=0.0, rho=1.5)
    solver = HighsSolver(ocp, terminal)
    x = np.array([100.0, 100.0])
    w = np.full((12, 1), 2.0)
    # x2 can rise by at most 12 * 95 in 12 steps: 30000 is out of reach.
    plan = solver.solve(x, w, np.array([100.0, 30000.0]))
    assert not plan.ok and plan.status == 'infeasible'
    assert np.all(np.isnan(plan.u)) and np.all(np.isnan(plan.x)) and np.isnan(plan.objective)
    reachable = np.array([100.0, 900.0])
    plan = solver.solve(x, w, reachable)
    assert plan.ok
    assert terminal_distance(ocp, plan.x[-1], reachable) <= CUT_TOL
    assert close(plan.objective, ClarabelSolver(ocp, terminal).solve(x, w, reachable).objective,
                 w)


def test_pgmpc_with_an_infeasible_centre_falls_back_without_an_exception():
    scenario = default_scenario(steps=4)
    controller = scenario_controller('pgmpc', scenario, 'highs')
    controller.step(scenario.x0, scenario.w[:49])
    controller.x_f = np.array([0.0, 33600.0])     # unreachable within tau = 1680
    decision = controller.step(scenario.x0, scenario.w[1:50])
    assert controller.recentre_count == 1 and decision.status == 'optimal'
    assert decision.terminal_slack == 0.0


def test_soft_terminal_uses_the_slack_like_clarabel():
    ocp = energy_ocp(PARAMS, N=12)
    terminal = TerminalIngredients(tau=10.0, rho=1.5, slack_penalty=100.0)
    x, w, x_f = np.array([1200.0, 6720.0]), np.full((12, 1), 2.0), np.array([2400.0, 0.0])
    plan = HighsSolver(ocp, terminal).solve(x, w, x_f)
    ref = ClarabelSolver(ocp, terminal).solve(x, w, x_f)
    assert plan.ok and ref.ok
    assert plan.terminal_slack > 1000.0
    assert plan.terminal_slack == pytest.approx(ref.terminal_slack, rel=1e-6)
    assert abs(plan.objective - ref.objective) <= RTOL * abs(ref.objective)
    assert terminal_distance(ocp, plan.x[-1], x_f) <= 10.0 + plan.terminal_slack + CUT_TOL


def test_set_terminal_updates_and_switches_between_hard_and_soft():
    ocp = energy_ocp(PARAMS, N=48)
    x, w = np.array([1200.0, 16800.0]), np.full((48, 1), 3.0)
    x_f = x + np.array([0.0, 1000.0])
    first = TerminalIngredients(tau=1680.0, rho=1.5)
    solver = HighsSolver(ocp, first)
    inner = solver._h
    solver.solve(x, w, x_f)
    for terminal in (TerminalIngredients(50.0, 4.0), TerminalIngredients(50.0, 4.0, 2.0),
                     TerminalIngredients(80.0, 0.5, 3.0), first):
        solver.set_terminal(terminal)
        plan = solver.solve(x, w, x_f)
        fresh = ClarabelSolver(ocp, terminal).solve(x, w, x_f)
        assert plan.ok and close(plan.objective, fresh.objective, w), terminal
    assert solver._h is not inner          # hard -> soft rebuilt the LP
    with pytest.raises(ValueError, match='without terminal'):
        HighsSolver(ocp).set_terminal(first)


def test_generic_linear_problem_matches_clarabel():
    """Not the battery: A is not I, three states with a norm over two, a kept equality."""
    rng = np.random.default_rng(8)
    A = np.array([[0.9, 0.1, 0.0], [0.0, 0.95, 0.05], [0.02, 0.0, 0.97]])
    B = rng.uniform(-1.0, 1.0, (3, 4))
    for terminal_idx in ((0, 2), (0, 1, 2)):
        ocp = EconomicOCP(n_x=3, n_u=4, n_w=2, f=None, l=None, x_lb=-np.full(3, 20.0),
                          x_ub=np.array([20.0, np.inf, 20.0]), u_lb=np.zeros(4),
                          u_ub=np.full(4, 3.0), E=np.array([[1.0, 2.0, 0.0, -1.0]]),
                          e=np.array([1.5]), gamma=0.95, N=20, terminal_idx=terminal_idx,
                          linear=LinearStructure(A=A, B=B, G=rng.uniform(0, 1, (2, 4))))
        terminal = TerminalIngredients(tau=6.0, rho=0.7)
        mine, ref = HighsSolver(ocp, terminal), ClarabelSolver(ocp, terminal)
        solved = 0
        for _ in range(10):
            x, w = rng.uniform(-5.0, 5.0, 3), rng.uniform(0.0, 2.0, (20, 2))
            x_f = rng.uniform(-3.0, 3.0, 3)
            a, b = mine.solve(x, w, x_f), ref.solve(x, w, x_f)
            assert a.ok == b.ok
            if b.ok:
                solved += 1
                assert abs(a.objective - b.objective) <= RTOL * max(1.0, abs(b.objective))
                np.testing.assert_allclose(a.u @ ocp.E.T, 1.5, atol=1e-9)
                np.testing.assert_allclose(a.x[1:], a.x[:-1] @ A.T + a.u @ B.T, atol=1e-6)
                assert terminal_distance(ocp, a.x[-1], x_f) <= 6.0 + CUT_TOL
        assert solved >= 5


@pytest.mark.parametrize('scale', [100.0, 1e6])
def test_prices_in_other_units_give_the_same_closed_loop(scale):
    """Prices 100x or 1e6x (EUR/MWh, a currency with small units): the same loop, feasible."""
    # nearly empty batteries, so that the short episode costs something
    nominal = default_scenario(steps=240).replace(x0=np.array([100.0, 1000.0]))
    # rho and the policy's threshold are prices too: all scaled, the same loop
    scaled = nominal.replace(prices=nominal.prices * scale, terminal=TerminalIngredients(
        nominal.terminal.tau, nominal.terminal.rho * scale),
        params=replace(PARAMS, p_bar=PARAMS.p_bar * scale))
    a, b = (simulate(s.ocp, scenario_controller('pgmpc', s, 'highs'), s.x0, s.w, s.steps)
            for s in (nominal, scaled))
    assert a.total_cost > 100.0
    assert np.all(b.levels == SOLVED) and b.max_violation <= FEASIBILITY_TOL
    assert b.total_cost / scale == pytest.approx(a.total_cost, rel=1e-6)


def test_bad_calls_time_limit_and_factory():
    ocp = energy_ocp(PARAMS, N=48)
    terminal = TerminalIngredients(1680.0, 1.5)
    x, w = np.array([1200.0, 16800.0]), np.full((48, 1), 2.0)
    with pytest.raises(ValueError, match='x_f'):
        HighsSolver(ocp, terminal).solve(x, w)
    with pytest.raises(ValueError, match='48 rows'):
        HighsSolver(ocp).solve(x, w[:10])
    with pytest.raises(ValueError, match='time_limit'):
        HighsSolver(ocp, time_limit=0.0)
    with pytest.raises(ValueError, match='linear structure'):
        HighsSolver(soc_battery_ocp(N=8), terminal)
    # a budget used up by the data updates: reported, not raised
    plan = HighsSolver(ocp, terminal, time_limit=1e-12).solve(x, w, x)
    assert not plan.ok and plan.status == 'time_limit'
    assert 'highs' in BACKENDS
    assert isinstance(make_solver(ocp, terminal, 'highs'), HighsSolver)
