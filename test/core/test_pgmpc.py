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

"""PG-MPC as the paper defines it: x_f(0), the x_f update, the candidate zeta, V_f and X_f."""

import numpy as np
from pgmpc_ros.core.closed_loop import simulate
from pgmpc_ros.core.pgmpc import (plan_violation, PolicyGuidedMPC, predict, SOLVED, x_f0,
                                  x_f_update, zeta)
from pgmpc_ros.core.policy import phi_pi
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.core.terminal import terminal_distance, V_f, X_f
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, RulePolicy
from pgmpc_ros.solvers.cvxpy_solver import CvxpySolver
import pytest

N = 24
OCP = energy_ocp(EnergyParams(), N=N)
PI = RulePolicy(EnergyParams())
TERMINAL = TerminalIngredients(tau=600.0, rho=1.5)


def prices(steps, seed=1):
    """Return a profile with a daily cycle and a cheap and a dear stretch."""
    rng = np.random.default_rng(seed)
    k = np.arange(steps)
    return (1.8 + 0.8 * np.sin(2 * np.pi * k / 48) + 0.6 * np.sign(np.sin(2 * np.pi * k / 150))
            + 0.1 * rng.standard_normal(steps)).clip(0.05).reshape(-1, 1)


def test_initial_centre_is_the_policy_rollout():
    x, w = np.array([1200.0, 16800.0]), prices(N + 1)
    states, _ = phi_pi(OCP, PI, x, w[:N])
    assert np.array_equal(x_f0(OCP, PI, x, w), states[N])


def test_terminal_cost_and_region():
    x, x_f = np.array([3.0, 4.0]), np.zeros(2)
    assert terminal_distance(OCP, x, x_f) == pytest.approx(5.0)
    assert V_f(OCP, TERMINAL, x, x_f) == pytest.approx(7.5)
    assert X_f(OCP, TerminalIngredients(5.0, 1.0), x, x_f)
    assert not X_f(OCP, TerminalIngredients(4.9, 1.0), x, x_f)
    assert not X_f(OCP, TerminalIngredients(1e9, 1.0), np.array([-1.0, 0.0]), x_f)


def test_one_step_follows_the_definitions():
    """x_f+ = f(x0(N), pi(x0(N))), zeta is feasible for z+ (Lemma 1), V_N^0 is V_N."""
    w = prices(N + 2)
    x = np.array([1200.0, 16800.0])
    controller = PolicyGuidedMPC(OCP, PI, CvxpySolver(OCP, TERMINAL), TERMINAL)
    decision = controller.step(x, w[:N + 1])
    assert decision.level == SOLVED
    x0_N = decision.plan_x[N]
    assert np.allclose(decision.x_f, x_f0(OCP, PI, x, w))
    assert np.array_equal(decision.x_f_next, x_f_update(OCP, PI, x0_N, w[N]))
    assert terminal_distance(OCP, x0_N, decision.x_f) <= TERMINAL.tau + 1e-6
    # The objective the solver reports is V_N(x, x_f, u0) of the paper.
    stages = sum(OCP.gamma ** k * OCP.l(decision.plan_x[k], decision.plan_u[k], w[k])
                 for k in range(N))
    v_n = stages + OCP.gamma ** N * V_f(OCP, TERMINAL, x0_N, decision.x_f)
    assert controller.solver.solve(x, w[:N], decision.x_f).objective == pytest.approx(v_n)
    # The candidate for z+ is the shifted plan plus pi at its end, and it lies in U_N(z+).
    candidate = zeta(PI, decision.plan_u, x0_N, w[N])
    assert np.array_equal(candidate, controller.candidate)
    x_next = OCP.f(x, decision.u, w[0])
    assert plan_violation(OCP, x_next, candidate, w[1:], decision.x_f_next,
                          TERMINAL.tau) <= 1e-6
    assert np.allclose(predict(OCP, x_next, candidate, w[1:])[N], decision.x_f_next)


def test_tau_zero_pins_the_terminal_state_and_mpc_is_a_relaxation():
    w = prices(N + 1, seed=3)
    x = np.array([600.0, 5000.0])
    x_f = x_f0(OCP, PI, x, w)
    pinned = CvxpySolver(OCP, TerminalIngredients(0.0, 1.0)).solve(x, w[:N], x_f)
    assert pinned.ok and terminal_distance(OCP, pinned.x[N], x_f) <= 1e-5
    free = CvxpySolver(OCP).solve(x, w[:N])
    assert free.ok and free.objective <= pinned.objective + 1e-6


def test_set_terminal_changes_parameters_only():
    w = prices(N + 1, seed=4)
    x = np.array([1200.0, 3000.0])
    solver = CvxpySolver(OCP, TerminalIngredients(0.0, 1.0))
    problem = solver._problem
    x_f = x_f0(OCP, PI, x, w)
    tight = solver.solve(x, w[:N], x_f)
    solver.set_terminal(TerminalIngredients(2000.0, 0.1))
    loose = solver.solve(x, w[:N], x_f)
    assert solver._problem is problem
    assert loose.objective < tight.objective - 1.0


def test_closed_loop_never_falls_back_and_keeps_constraints():
    steps = 96
    w = prices(steps + N)
    controller = PolicyGuidedMPC(OCP, PI, CvxpySolver(OCP, TERMINAL), TERMINAL)
    result = simulate(OCP, controller, np.array([1200.0, 16800.0]), w, steps)
    assert np.all(result.levels == SOLVED)
    assert result.max_violation <= 1e-6
    assert result.centres.shape == (steps, 2)
    assert result.total_cost == pytest.approx(
        sum(OCP.l(result.states[k], result.inputs[k], w[k]) for k in range(steps)))


def test_step_needs_the_whole_window():
    controller = PolicyGuidedMPC(OCP, PI, CvxpySolver(OCP, TERMINAL), TERMINAL)
    with pytest.raises(ValueError, match='rows of step data'):
        controller.step(np.array([0.0, 0.0]), prices(N))


def _recursion(f, x, u, w):
    """Return ``phi_hat`` by the definition: ``x(j + 1) = f(x(j), u(j), w(j))``."""
    states = [np.asarray(x, dtype=float)]
    for j in range(len(u)):
        states.append(np.asarray(f(states[-1], u[j], w[j]), dtype=float))
    return np.array(states)


def test_predict_is_the_recursion_through_f():
    """With A = I, with another A, and without a linear structure (through f itself)."""
    from dataclasses import replace
    from pgmpc_ros.core.problem import LinearStructure
    from pgmpc_ros.energy.soc_battery import soc_battery_ocp

    rng = np.random.default_rng(21)
    A = np.array([[0.98, 0.01], [0.0, 0.97]])
    B = OCP.linear.B
    leaky = replace(OCP, f=lambda x, u, w: A @ x + B @ u,
                    linear=LinearStructure(A=A, B=B, G=OCP.linear.G))
    nonlinear = soc_battery_ocp(N=N)
    assert OCP.linear.integrator and not leaky.linear.integrator and nonlinear.linear is None
    for ocp in (OCP, leaky, nonlinear):
        for _ in range(20):
            x = rng.uniform(0.0, 2400.0, 2)
            u = rng.uniform(0.0, 100.0, (N, 5))
            w = rng.uniform(0.0, 5.0, (N + 1, 1))
            states = predict(ocp, x, u, w)
            assert states.shape == (N + 1, 2) and np.array_equal(states[0], x)
            np.testing.assert_allclose(states, _recursion(ocp.f, x, u, w), rtol=1e-12,
                                       atol=1e-9)
        assert predict(ocp, x, u[:0], w).tolist() == [x.tolist()]
