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
The optional soft terminal constraint: ``|x(N) - x_f| <= tau + s``.

``TerminalIngredients.slack_penalty = 0`` is the paper's hard constraint; ``> 0`` adds the
slack ``s >= 0`` with ``slack_penalty * s`` in the cost. Checked on the three backends:
penalty 0 is exactly the hard problem, a large penalty gives the hard solution when that is
feasible, a window where the hard constraint is infeasible solves with ``s = |x(N) - x_f| -
tau``, Clarabel and the cvxpy reference agree, hard/soft switches in ``set_terminal``, and
the read-only node parameter ``terminal_slack_penalty``.
"""

from dataclasses import replace

import numpy as np
from pgmpc_ros.core.pgmpc import (Decision, plan_violation, PolicyGuidedMPC, RECENTRED, SOLVED,
                                  x_f0)
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.core.terminal import terminal_distance
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, grid_only_input, RulePolicy
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.solvers.casadi_solver import CasadiSolver, DEFAULT_EPS
from pgmpc_ros.solvers.clarabel_solver import ClarabelSolver
from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver
import pytest

PARAMS = EnergyParams()
PI = RulePolicy(PARAMS)
SOLVERS = {'clarabel': ClarabelSolver, 'cvxpy': CvxpySolver, 'casadi': CasadiSolver}
RTOL = 1e-6

# A window where the terminal constraint binds: dear power (discharging pays), but the
# centre asks to charge x2 by 1000. Its multiplier lies between 3 and 10.
BIND_OCP = energy_ocp(PARAMS, N=48)
BIND_X = np.array([1200.0, 16800.0])
BIND_W = np.full((48, 1), 3.0)
BIND_XF = BIND_X + np.array([0.0, 1000.0])
BIND_TAU, BIND_RHO = 50.0, 0.1

# A window where it cannot hold: x2 rises by at most 12 * 95 in 12 steps.
FAR_OCP = energy_ocp(PARAMS, N=12)
FAR_X = np.array([100.0, 100.0])
FAR_W = np.full((12, 1), 2.0)
FAR_XF = np.array([100.0, 30000.0])


def objective_tol(name, ocp, terminal, reference):
    """Solver tolerance, plus CasADi's smoothing of the terminal cost (its module doc)."""
    tol = RTOL * max(1.0, abs(reference))
    if name == 'casadi':
        weight = ocp.gamma ** ocp.N * terminal.rho
        if terminal.tau == 0.0:
            weight += terminal.slack_penalty
        tol += weight * DEFAULT_EPS
    return tol


def plan_cost(ocp, terminal, plan, w, x_f):
    """Return ``V_N`` of a plan with the slack penalty, evaluated from its trajectory."""
    stage = sum(ocp.gamma ** k * float(ocp.l(plan.x[k], plan.u[k], w[k])) for k in range(ocp.N))
    dist = terminal_distance(ocp, plan.x[-1], x_f)
    return (stage + ocp.gamma ** ocp.N * terminal.rho * dist
            + terminal.slack_penalty * plan.terminal_slack)


def test_terminal_ingredients_take_numbers_only():
    for bad in ({'tau': '1680'}, {'rho': None}, {'slack_penalty': True}):
        values = dict({'tau': 1680.0, 'rho': 1.5}, **bad)
        with pytest.raises(TypeError, match='must be a number'):
            TerminalIngredients(**values)
    assert TerminalIngredients(np.float64(1.0), 2).rho == 2.0


def test_slack_penalty_is_validated():
    hard = TerminalIngredients(100.0, 1.5)
    assert hard.slack_penalty == 0.0 and not hard.soft
    soft = TerminalIngredients(100.0, 1.5, 20)
    assert soft.slack_penalty == 20.0 and isinstance(soft.slack_penalty, float) and soft.soft
    assert replace(soft, tau=5.0).slack_penalty == 20.0
    for bad in (-1e-9, float('nan'), float('inf'), -float('inf')):
        with pytest.raises(ValueError, match='slack_penalty'):
            TerminalIngredients(100.0, 1.5, bad)


@pytest.mark.parametrize('name', sorted(SOLVERS))
def test_zero_penalty_is_exactly_the_hard_problem(name):
    """Built soft and switched to penalty 0, a solver gives the hard solution bit for bit."""
    make = SOLVERS[name]
    hard = TerminalIngredients(BIND_TAU, BIND_RHO)
    fresh = make(BIND_OCP, hard)
    switched = make(BIND_OCP, replace(hard, slack_penalty=0.5))
    switched.set_terminal(TerminalIngredients(BIND_TAU, BIND_RHO, 0.0))
    a = fresh.solve(BIND_X, BIND_W, BIND_XF)
    b = switched.solve(BIND_X, BIND_W, BIND_XF)
    assert a.ok and b.ok and a.terminal_slack == 0.0 == b.terminal_slack
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.objective == b.objective
    # The hard constraint binds here: the plan ends on the boundary of X_f.
    assert terminal_distance(BIND_OCP, a.x[-1], BIND_XF) == pytest.approx(BIND_TAU, abs=1e-5)
    # ... and the hard problem where it is infeasible stays infeasible.
    assert not make(FAR_OCP, TerminalIngredients(0.0, 1.5)).solve(FAR_X, FAR_W, FAR_XF).ok
    if name == 'clarabel':   # no slack column without the option
        soft = ClarabelSolver(BIND_OCP, replace(hard, slack_penalty=0.5))
        assert fresh.n_variables == soft.n_variables - 1 and fresh._s_col is None


@pytest.mark.parametrize('name', sorted(SOLVERS))
def test_penalty_above_the_multiplier_gives_the_hard_solution(name):
    make = SOLVERS[name]
    hard_terminal = TerminalIngredients(BIND_TAU, BIND_RHO)
    hard = make(BIND_OCP, hard_terminal).solve(BIND_X, BIND_W, BIND_XF)
    soft_terminal = replace(hard_terminal, slack_penalty=1e3)
    soft = make(BIND_OCP, soft_terminal).solve(BIND_X, BIND_W, BIND_XF)
    assert hard.ok and soft.ok
    assert soft.terminal_slack <= 1e-7
    assert terminal_distance(BIND_OCP, soft.x[-1], BIND_XF) <= BIND_TAU + 1e-6
    tol = objective_tol(name, BIND_OCP, soft_terminal, hard.objective)
    assert abs(soft.objective - hard.objective) <= tol
    # A cheap slack is used instead: the plan leaves X_f and the cost falls.
    cheap_terminal = replace(hard_terminal, slack_penalty=0.5)
    cheap = make(BIND_OCP, cheap_terminal).solve(BIND_X, BIND_W, BIND_XF)
    assert cheap.ok and cheap.terminal_slack > 1000.0
    assert cheap.objective < hard.objective - 1000.0
    dist = terminal_distance(BIND_OCP, cheap.x[-1], BIND_XF)
    assert cheap.terminal_slack == pytest.approx(dist - BIND_TAU, rel=1e-6)
    assert abs(cheap.objective - plan_cost(BIND_OCP, cheap_terminal, cheap, BIND_W,
                                           BIND_XF)) <= 1e-5 * abs(cheap.objective)


@pytest.mark.parametrize('name', sorted(SOLVERS))
@pytest.mark.parametrize('tau', [0.0, 50.0])
def test_soft_constraint_solves_where_the_hard_one_is_infeasible(name, tau):
    make = SOLVERS[name]
    assert not make(FAR_OCP, TerminalIngredients(tau, 1.5)).solve(FAR_X, FAR_W, FAR_XF).ok
    terminal = TerminalIngredients(tau, 1.5, 5.0)
    plan = make(FAR_OCP, terminal).solve(FAR_X, FAR_W, FAR_XF)
    assert plan.ok and plan.status == 'optimal'
    dist = terminal_distance(FAR_OCP, plan.x[-1], FAR_XF)
    assert plan.terminal_slack > 20000.0
    assert plan.terminal_slack == pytest.approx(dist - tau, rel=1e-8)
    # The plan keeps every other constraint and gets as close to x_f as the model allows:
    # x2 charged at the full rate (eta2 * u_max per step) from the first step on.
    assert plan_violation(FAR_OCP, FAR_X, plan.u, np.vstack([FAR_W, FAR_W[:1]]), None,
                          None) <= 1e-6
    x2_max_reach = FAR_X[1] + FAR_OCP.N * PARAMS.eta2 * PARAMS.u_max
    assert plan.x[-1][1] == pytest.approx(x2_max_reach, rel=1e-7)
    assert abs(plan.objective - plan_cost(FAR_OCP, terminal, plan, FAR_W, FAR_XF)) \
        <= 1e-6 * abs(plan.objective)


@pytest.mark.parametrize('gamma', [1.0, 0.97])
def test_clarabel_and_cvxpy_agree_on_soft_problems(gamma):
    ocp = energy_ocp(PARAMS, N=48, gamma=gamma)
    prices = default_scenario().prices
    rng = np.random.default_rng(21)
    cases = [TerminalIngredients(tau, rho, penalty) for tau, rho, penalty in
             ((1680.0, 1.5, 0.5), (100.0, 0.5, 5.0), (0.0, 1.5, 2.0), (50.0, 0.1, 1e4))]
    solvers = [(ClarabelSolver(ocp, t), CvxpySolver(ocp, t)) for t in cases]
    slacked = 0
    for _ in range(10):
        x = rng.uniform(ocp.x_lb, ocp.x_ub)
        k = int(rng.integers(0, prices.size - ocp.N - 1))
        w = (prices[k:k + ocp.N + 1] * rng.uniform(0.3, 3.0)).reshape(-1, 1)
        # Move the centre away from phi_pi(N; x), so that some slacks are needed.
        x_f = np.clip(x_f0(ocp, PI, x, w) + rng.normal(0.0, [600.0, 8000.0]),
                      ocp.x_lb, ocp.x_ub)
        for terminal, (fast, ref) in zip(cases, solvers):
            a, b = fast.solve(x, w[:-1], x_f), ref.solve(x, w[:-1], x_f)
            assert a.ok and b.ok, (a.status, b.status)
            scale = max(abs(b.objective), PARAMS.e_ref * float(np.sum(w[:-1])))
            assert abs(a.objective - b.objective) <= RTOL * scale, (a.objective, b.objective)
            for plan in (a, b):
                dist = terminal_distance(ocp, plan.x[-1], x_f)
                assert dist <= (terminal.tau + plan.terminal_slack) * (1 + 1e-8) + 1e-6
                assert plan.terminal_slack >= 0.0
            # The production plan keeps the core's feasibility tolerance (the controller
            # would reject it otherwise), however large the penalty term.
            assert plan_violation(ocp, x, a.u, w, None, None) <= 1e-6
            slacked += a.terminal_slack > 1.0
    assert slacked >= 5   # the soft constraint was exercised, not only its inactive case


@pytest.mark.parametrize('name', sorted(SOLVERS))
def test_set_terminal_switches_between_hard_and_soft(name):
    make = SOLVERS[name]
    hard = TerminalIngredients(0.0, 1.5)
    solver = make(FAR_OCP, hard)
    assert not solver.solve(FAR_X, FAR_W, FAR_XF).ok
    solver.set_terminal(replace(hard, slack_penalty=5.0))      # hard -> soft: rebuilt
    first = solver.solve(FAR_X, FAR_W, FAR_XF)
    assert first.ok and first.terminal_slack > 20000.0
    solver.set_terminal(replace(hard, slack_penalty=50.0))     # soft -> soft: values only
    dearer = solver.solve(FAR_X, FAR_W, FAR_XF)
    assert dearer.ok
    assert dearer.terminal_slack == pytest.approx(first.terminal_slack, rel=1e-8)
    assert dearer.objective - first.objective == pytest.approx(
        45.0 * first.terminal_slack, rel=1e-6)
    solver.set_terminal(hard)                                  # soft -> hard: rebuilt
    assert not solver.solve(FAR_X, FAR_W, FAR_XF).ok
    assert solver.solve(FAR_X, FAR_W, np.array([100.0, 900.0])).ok


def test_clarabel_soft_to_soft_is_a_data_update():
    solver = ClarabelSolver(FAR_OCP, TerminalIngredients(0.0, 1.5, 5.0))
    inner = solver._solver
    solver.set_terminal(TerminalIngredients(10.0, 2.0, 7.0))
    assert solver._solver is inner and solver.solve(FAR_X, FAR_W, FAR_XF).ok
    solver.set_terminal(TerminalIngredients(10.0, 2.0))
    assert solver._solver is not inner


def test_soft_pgmpc_keeps_a_centre_the_hard_one_must_give_up():
    """After a disturbance the hard controller re-centres; the soft one pays the slack."""
    w = np.full((FAR_OCP.N + 1, 1), 2.0)
    for penalty, level, recentred in ((0.0, RECENTRED, 1), (5.0, SOLVED, 0)):
        terminal = TerminalIngredients(0.0, 1.5, penalty)
        controller = PolicyGuidedMPC(FAR_OCP, PI, ClarabelSolver(FAR_OCP, terminal), terminal,
                                     safe_input=lambda x, w_k: grid_only_input(PARAMS))
        assert controller.step(FAR_X, w).level == SOLVED     # x_f = phi_pi(N; x)
        controller.x_f = FAR_XF.copy()                       # now out of reach
        decision = controller.step(FAR_X, w)
        assert decision.level == level and controller.recentre_count == recentred
        if penalty:
            np.testing.assert_array_equal(decision.x_f, FAR_XF)
            assert decision.terminal_distance > 20000.0
            # the step's plan ends outside X_f: reported (tau = 0, so all of it is slack)
            assert decision.terminal_slack == decision.terminal_distance
        else:
            assert decision.terminal_distance <= 1e-6          # the new centre is reached
            assert decision.terminal_slack == 0.0
        assert plan_violation(FAR_OCP, FAR_X, decision.plan_u, w, None, None) <= 1e-6


def test_node_parameter_is_read_only_and_reaches_the_solver(ros_context):
    from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
    from rclpy.exceptions import ParameterException
    from rclpy.parameter import Parameter

    default = PgmpcNode(context=ros_context)
    try:
        assert default.get_parameter('terminal_slack_penalty').value == 0.0
        assert default.controller.solver.terminal.slack_penalty == 0.0
        assert not default.controller.solver._soft
    finally:
        default.destroy_node()
    node = PgmpcNode(context=ros_context, parameter_overrides=[
        Parameter('terminal_slack_penalty', value=5.0), Parameter('tau', value=0.0),
        Parameter('horizon', value=12)])
    try:
        solver = node.controller.solver
        assert node.terminal == TerminalIngredients(0.0, 1.5, 5.0)
        assert node.controller.terminal == node.terminal == solver.terminal
        (described,) = node.describe_parameters(['terminal_slack_penalty'])
        assert described.read_only and described.description
        result = node.set_parameters([Parameter('terminal_slack_penalty', value=1.0)])
        assert not result[0].successful and 'read-only' in result[0].reason
        assert solver.terminal.slack_penalty == 5.0
        # The node's own solver solves the soft problem where the hard one is infeasible.
        plan = solver.solve(FAR_X, FAR_W, FAR_XF)
        assert plan.ok and plan.terminal_slack > 20000.0
        # A runtime change of tau keeps the (read-only) penalty.
        assert node.set_parameters([Parameter('tau', value=50.0)])[0].successful
        assert solver.terminal == TerminalIngredients(50.0, 1.5, 5.0)
    finally:
        node.destroy_node()
    with pytest.raises(ParameterException):
        PgmpcNode(context=ros_context,
                  parameter_overrides=[Parameter('terminal_slack_penalty', value=-1.0)])


def test_a_step_that_used_the_slack_is_a_warning_in_diagnostics(ros_context):
    """The node reports the slack of a step and marks it WARN: no guarantee for that step."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from pgmpc_ros.core.safety import safe_command
    from pgmpc_ros.nodes.pgmpc_node import PgmpcNode

    node = PgmpcNode(context=ros_context)
    try:
        u = grid_only_input(PARAMS)
        _, report = safe_command(node.ocp, np.array([1200.0, 6720.0]), u, [1.0], u)
        statuses = {}
        for slack in (0.0, 12.5):
            decision = Decision(u=u, level=SOLVED, status='solved', solve_s=1e-3,
                                terminal_distance=1680.0 + slack, terminal_slack=slack)
            msg = node._diagnostics((1800, 0), decision, report)
            assert isinstance(msg, DiagnosticArray)
            (status,) = msg.status
            statuses[slack] = status
        values = {kv.key: kv.value for kv in statuses[12.5].values}
        assert float(values['terminal_slack']) == 12.5
        assert statuses[12.5].level == DiagnosticStatus.WARN
        assert 'outside X_f' in statuses[12.5].message
        assert statuses[0.0].level == DiagnosticStatus.OK
    finally:
        node.destroy_node()


def test_a_large_slack_penalty_does_not_scale_the_prices_down():
    """The cost scaling (COST_MAX) looks at the prices only: the same optima as the reference."""
    from pgmpc_ros.core.pgmpc import x_f0

    scenario = default_scenario(steps=240)
    ocp = scenario.ocp
    terminal = replace(scenario.terminal, slack_penalty=1e6)
    production, reference = ClarabelSolver(ocp, terminal), CvxpySolver(ocp, terminal)
    x = np.array(scenario.x0, float)
    for k in range(0, 200, 40):
        w = scenario.w[k:k + ocp.N + 1]
        x_f = x_f0(ocp, PI, x, w)
        a, b = production.solve(x, w[:ocp.N], x_f), reference.solve(x, w[:ocp.N], x_f)
        assert a.ok and b.ok
        assert a.objective == pytest.approx(b.objective, rel=1e-7, abs=1e-4), k
