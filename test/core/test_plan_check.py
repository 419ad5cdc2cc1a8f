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
The controllers' check of a plan: the round-off of its re-prediction passes, violations do not.

A solver returns states that meet the dynamics to its residual; predicting the states again
from the inputs adds these residuals up over the horizon. The constructed case: a real
optimal plan whose inputs carry such residuals (a few 1e-8 per step on a discharge input,
taken off the grid input so that ``E u = e`` still holds), so that its re-predicted battery
ends 1.2e-6 below empty while the solver's states are inside ``X``.
"""

from dataclasses import replace

import numpy as np
from pgmpc_ros.core.pgmpc import (_within_feasibility_tol, FEASIBILITY_TOL, in_U_N,
                                  plan_violation, POLICY, PolicyGuidedMPC, predict,
                                  prediction_tolerance, SOLVED)
from pgmpc_ros.core.problem import state_sequence_violation
from pgmpc_ros.energy.model import grid_only_input, RulePolicy
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.solvers.factory import make_solver
import pytest

SCENARIO = default_scenario(steps=4)
OCP, PARAMS, TERMINAL = SCENARIO.ocp, SCENARIO.params, SCENARIO.terminal
N = OCP.N
W = SCENARIO.w
#: The small battery empty: the optimal plan from here ends with it empty again.
X0 = np.array([0.0, SCENARIO.x0[1]])


def drifted(plan_u: np.ndarray, total: float) -> np.ndarray:
    """
    Return ``plan_u`` with ``x1``'s discharge ``u4`` raised by ``total / eta1`` in all.

    Spread over the steps ``1..N-1`` whose grid input ``u1`` can give it back (the first
    step is left alone: its next state is where the applied input leads).
    """
    u = plan_u.copy()
    steps = [j for j in range(1, N) if u[j, 0] > 1.0 and u[j, 3] < PARAMS.u_max - 1.0]
    delta = total * PARAMS.eta1 / len(steps)
    u[steps, 3] += delta
    u[steps, 0] -= delta
    return u


class DriftingSolver:
    """The production solver whose plans carry ``total`` of accumulated dynamics residual."""

    def __init__(self, inner, total):
        self.inner, self.total = inner, total

    def set_terminal(self, terminal):
        self.inner.set_terminal(terminal)

    def solve(self, x, w, x_f=None, warm_u=None):
        plan = self.inner.solve(x, w, x_f, warm_u=warm_u)
        return replace(plan, u=drifted(plan.u, self.total)) if plan.ok else plan


def controller(total):
    solver = DriftingSolver(make_solver(OCP, TERMINAL), total)
    return PolicyGuidedMPC(OCP, RulePolicy(PARAMS), solver, TERMINAL,
                           safe_input=lambda x, w_k: grid_only_input(PARAMS))


def test_an_optimal_plan_is_not_rejected_over_accumulated_round_off():
    decision = controller(1.2e-6).step(X0, W[:N + 1])
    assert decision.level == SOLVED
    # the constructed case is the one of the report: the solver's states inside X, the
    # re-predicted ones past FEASIBILITY_TOL, the first one exact
    assert state_sequence_violation(OCP, decision.plan_x) <= 1e-7
    x_f = decision.x_f
    assert plan_violation(OCP, X0, decision.plan_u, W, None, None) > 1.1e-6
    assert plan_violation(OCP, X0, decision.plan_u, W, x_f, TERMINAL.tau) > FEASIBILITY_TOL
    assert in_U_N(OCP, X0, decision.plan_u, W, x_f, TERMINAL.tau)
    x1 = OCP.f(X0, decision.u, W[0])
    assert state_sequence_violation(OCP, x1[None, :]) <= FEASIBILITY_TOL


def test_a_plan_far_outside_x_is_still_rejected():
    # 0.1 kWh below empty at the end of the horizon: no round-off, a wrong plan
    decision = controller(0.1).step(X0, W[:N + 1])
    assert decision.level == POLICY
    assert decision.status.startswith('rejected_')


def test_the_tolerance_grows_along_the_prediction_from_feasibility_tol():
    states = np.array([[0.0, 1e4], [1.0, 2e4], [2.0, 3e4], [3.0, 3e4]])
    tol = prediction_tolerance(states)
    assert tol[0] == FEASIBILITY_TOL
    np.testing.assert_allclose(np.diff(tol), 1e-8 * 3e4)
    assert prediction_tolerance(np.zeros((3, 2)))[1] == pytest.approx(FEASIBILITY_TOL + 1e-8)


def test_the_first_state_and_the_inputs_keep_feasibility_tol():
    # grid only (f(x, u) = x) but for one discharge that takes x1 2e-6 below empty
    x = np.array([0.5e-6, 6720.0])
    grid = np.tile(grid_only_input(PARAMS), (N, 1))

    def discharging_at(j):
        u = grid.copy()
        u[j, 3] = 2.5e-6 * PARAMS.eta1
        u[j, 0] -= u[j, 3]
        return u
    later, first = discharging_at(1), discharging_at(0)
    assert predict(OCP, x, later, W)[1, 0] == x[0]
    assert predict(OCP, x, first, W)[1, 0] < -FEASIBILITY_TOL
    assert in_U_N(OCP, x, later, W, None, None)
    assert not in_U_N(OCP, x, first, W, None, None)
    outside = grid.copy()
    outside[5, 2] = PARAMS.u_max + 2e-6
    assert not in_U_N(OCP, x, outside, W, None, None)
    assert not in_U_N(OCP, x, grid * np.nan, W, None, None)
    assert not in_U_N(OCP, x, grid[:, :4], W, None, None)


def test_the_one_pass_common_case_predicts_as_predict_does():
    plan_u = controller(0.0).step(X0, W[:N + 1]).plan_u
    last = _within_feasibility_tol(OCP, X0, plan_u, W)
    assert last is not None
    assert np.array_equal(last, predict(OCP, X0, plan_u, W)[-1])     # the same bits
    # beyond FEASIBILITY_TOL (here the first state, 2e-6 below empty) it leaves the plan
    # to the full check, which rejects it
    u = np.tile(grid_only_input(PARAMS), (N, 1))
    u[0, 3] = 2e-6 * PARAMS.eta1
    u[0, 0] -= u[0, 3]
    assert _within_feasibility_tol(OCP, np.array([0.0, 6720.0]), u, W) is None
    assert not in_U_N(OCP, np.array([0.0, 6720.0]), u, W, None, None)
