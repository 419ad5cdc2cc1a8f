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

"""A balance ``E u = e + D w(k)`` that follows the step data: every backend alike."""

import numpy as np
from pgmpc_ros.core.pgmpc import x_f0
from pgmpc_ros.core.problem import balance_rhs, balance_rhs_sequence, TerminalIngredients
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, RulePolicy
from pgmpc_ros.solvers.casadi_solver import DEFAULT_EPS
from pgmpc_ros.solvers.factory import make_solver
import pytest

PARAMS = EnergyParams()
N = 12
OCP = energy_ocp(PARAMS, N=N, demand=True)
TERMINAL = TerminalIngredients(tau=400.0, rho=1.5)
BACKENDS = ('highs', 'clarabel', 'production', 'cvxpy', 'casadi')
RTOL = 1e-6


def _data(seed):
    """Return ``N + 1`` rows of random ``(p(k), e(k))``: prices about 0..4, demands 5..95."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.5, 4.0, N + 1), rng.uniform(5.0, 95.0, N + 1)])


def _tol(backend, terminal, reference):
    """Return the objective tolerance: RTOL, and CasADi's smoothing of the norm."""
    smoothing = 0.0
    if backend == 'casadi' and terminal is not None:
        smoothing = OCP.gamma ** N * terminal.rho * DEFAULT_EPS
    return RTOL * max(1.0, abs(reference)) + smoothing


def test_the_balance_of_a_step_is_e_plus_d_w():
    w = _data(0)
    assert balance_rhs(OCP, w[3]) == pytest.approx([w[3, 1]], abs=0.0)
    np.testing.assert_array_equal(balance_rhs_sequence(OCP, w, N), w[:N, 1:])
    constant = energy_ocp(PARAMS, N=N)
    assert balance_rhs(constant, [7.0]) is constant.e      # D = 0: e itself, whatever w is


@pytest.mark.parametrize('terminal', [None, TERMINAL])
@pytest.mark.parametrize('seed', [1, 2])
def test_every_backend_gives_the_same_objective_and_meets_each_stage_balance(terminal, seed):
    w = _data(seed)
    x = np.array([1200.0, 16800.0])
    x_f = None if terminal is None else x_f0(OCP, RulePolicy(PARAMS), x, w)
    plans = {}
    for backend in BACKENDS:
        solver = make_solver(OCP, terminal, backend)
        plan = solver.solve(x, w[:N]) if terminal is None else solver.solve(x, w[:N], x_f)
        assert plan.ok, (backend, plan.status)
        # E u(j) = e(j): the demand of its own stage
        np.testing.assert_allclose(plan.u @ OCP.E.T, w[:N, 1:], rtol=0.0, atol=1e-6)
        assert np.all(plan.u >= -1e-6) and np.all(plan.u <= PARAMS.u_max + 1e-6)
        cost = sum(float(OCP.l(plan.x[j], plan.u[j], w[j])) for j in range(N))
        if terminal is None:
            assert plan.objective == pytest.approx(cost, rel=1e-6, abs=1e-6)
        plans[backend] = plan
    reference = plans['highs'].objective
    for backend, plan in plans.items():
        assert abs(plan.objective - reference) <= _tol(backend, terminal, reference), backend


def test_a_constant_demand_column_gives_the_problem_without_one():
    """``e(k) = E_ref`` at every step: the same optimum as the constant balance."""
    w = _data(3)
    w[:, 1] = PARAMS.e_ref
    x = np.array([600.0, 3000.0])
    with_column = make_solver(OCP, None, 'production').solve(x, w[:N])
    without = make_solver(energy_ocp(PARAMS, N=N), None, 'production').solve(x, w[:N, :1])
    assert with_column.objective == pytest.approx(without.objective, rel=1e-9)
    np.testing.assert_allclose(with_column.u, without.u, atol=1e-6)
