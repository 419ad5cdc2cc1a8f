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

"""The energy example: dynamics, cost, constraints and the guiding policy (Assumption 2)."""

from dataclasses import replace

from hypothesis import given, settings, strategies as st
import numpy as np
from pgmpc_ros.core.problem import (balance_residual, BALANCE_RTOL, exact_input,
                                    input_violation, is_exact_input, state_violation)
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, grid_only_input, RulePolicy
import pytest

PARAMS = EnergyParams()
OCP = energy_ocp(PARAMS)
#: Step data of one step: the balance of the example does not depend on it (``D = 0``).
W1 = np.array([1.0])


def test_dynamics_and_cost_follow_the_paper():
    x = np.array([1000.0, 20000.0])
    u = np.array([10.0, 20.0, 30.0, 12.0, 18.0])
    x_next = OCP.f(x, u, np.array([1.7]))
    assert x_next == pytest.approx([1000.0 + 0.99 * 20.0 - 12.0 / 0.99,
                                    20000.0 + 0.95 * 30.0 - 18.0 / 0.95])
    assert OCP.l(x, u, np.array([1.7])) == pytest.approx(1.7 * (10.0 + 20.0 + 30.0))
    # The linear structure the convex solvers use describes the same model.
    lin = OCP.linear
    assert lin.A @ x + lin.B @ u == pytest.approx(x_next)
    assert float(np.array([1.7]) @ lin.G @ u) == pytest.approx(OCP.l(x, u, np.array([1.7])))


def test_paper_numbers():
    assert (PARAMS.eta1, PARAMS.eta2, PARAMS.e_ref) == (0.99, 0.95, 40.0)
    assert list(OCP.x_ub) == [2400.0, 33600.0] and list(OCP.u_ub) == [100.0] * 5
    assert (PARAMS.p_bar, PARAMS.u3_bar, PARAMS.dt, OCP.N) == (2.0, 50.0, 0.5, 48)


def test_policy_as_specified():
    pi = RulePolicy(PARAMS)
    cheap = pi(np.array([0.0, 1000.0]), np.array([1.0]))
    assert list(cheap) == [40.0, 0.0, 50.0, 0.0, 0.0]
    near_full = pi(np.array([0.0, 33590.0]), np.array([1.0]))
    assert near_full[2] == pytest.approx(10.0 / 0.95)
    dear = pi(np.array([0.0, 20000.0]), np.array([2.0]))        # p = p_bar discharges
    assert list(dear) == [0.0, 0.0, 0.0, 0.0, 40.0]
    nearly_empty = pi(np.array([0.0, 10.0]), np.array([3.0]))
    assert list(nearly_empty) == pytest.approx([40.0 - 9.5, 0.0, 0.0, 0.0, 9.5])


@settings(max_examples=300, deadline=None)
@given(x1=st.floats(0.0, 2400.0), x2=st.floats(0.0, 33600.0), p=st.floats(0.0, 10.0))
def test_policy_satisfies_assumption_2(x1, x2, p):
    """pi(x) in U and f(x, pi(x)) in X for every x in X (paper, Assumption 2)."""
    x, w = np.array([x1, x2]), np.array([p])
    u = RulePolicy(PARAMS)(x, w)
    assert input_violation(OCP, u, w) <= 1e-9
    assert state_violation(OCP, OCP.f(x, u, w)) <= 1e-9


def test_grid_only_input_is_admissible_everywhere():
    u = grid_only_input(PARAMS)
    assert input_violation(OCP, u, W1) == 0.0
    for x in ([0.0, 0.0], [2400.0, 33600.0]):
        assert state_violation(OCP, OCP.f(np.array(x), u, np.array([1.0]))) == 0.0


def test_exact_input_removes_round_off_only():
    u = np.array([10.0 + 1e-9, 0.0, -1e-10, 10.0, 20.0 - 1e-9])
    exact = exact_input(OCP, u, W1)
    assert is_exact_input(OCP, exact, W1) and input_violation(OCP, exact, W1) < 1e-12
    assert exact == pytest.approx(u, abs=1e-8)


def test_exact_input_meets_the_balance_with_the_grid_input_at_its_bound():
    """The least-norm step would take u1 below 0: the batteries' inputs take the rest."""
    u = np.array([0.0, 0.0, 0.0, 20.0, 20.0 + 1e-7])
    exact = exact_input(OCP, u, W1)
    assert is_exact_input(OCP, exact, W1) and exact[0] == 0.0
    assert float(np.max(np.abs(exact - u))) < 1e-7
    assert exact_input(OCP, [np.nan, 0.0, 0.0, 20.0, 20.0], W1) is None
    assert exact_input(OCP, [40.0, 0.0, 0.0, 0.0], W1) is None


def _least_norm_reference(ocp, u):
    """Return the least-norm stage in plain numpy: clip, a solve with ``E E^T``, clip."""
    u = np.clip(np.asarray(u, dtype=float), ocp.u_lb, ocp.u_ub)
    u = u - ocp.E.T @ np.linalg.solve(ocp.E @ ocp.E.T, ocp.E @ u - ocp.e)
    return np.clip(u, ocp.u_lb, ocp.u_ub)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-50.0, 150.0), min_size=5, max_size=5),
       st.lists(st.lists(st.floats(-2.0, 2.0), min_size=5, max_size=5), min_size=1,
                max_size=2))
def test_exact_input_is_the_least_norm_correction_where_the_bounds_allow(u, rows):
    """Where no bound stops the least-norm correction the result is that correction."""
    E = np.array(rows)
    ocp = replace(OCP, E=E, e=E @ np.full(5, 10.0))
    try:
        expected = _least_norm_reference(ocp, u)
    except np.linalg.LinAlgError:
        with pytest.raises(np.linalg.LinAlgError):    # dependent rows: numpy says why
            exact_input(ocp, u, W1)
        return
    if np.linalg.cond(E @ E.T) > 1e8:
        return    # nearly dependent rows: two ways of solving may differ by much
    exact = exact_input(ocp, u, W1)
    assert exact is None or is_exact_input(ocp, exact, W1)
    if balance_residual(ocp, expected, W1) <= 1e-3 * BALANCE_RTOL:
        np.testing.assert_allclose(exact, expected, rtol=1e-9, atol=1e-9)


def test_exact_input_of_the_energy_example_is_always_found():
    rng = np.random.default_rng(3)
    for _ in range(200):
        u = rng.uniform(-5.0, 105.0, 5)
        exact = exact_input(OCP, u, W1)
        assert is_exact_input(OCP, exact, W1)
        expected = _least_norm_reference(OCP, u)
        if balance_residual(OCP, expected, W1) <= 1e-3 * BALANCE_RTOL:
            np.testing.assert_allclose(exact, expected, rtol=0, atol=1e-12)
        else:   # a bound stopped the correction: the bounded inputs stay where it left them
            assert exact[1] == expected[1] and exact[2] == expected[2]


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match='eta2'):
        EnergyParams(eta2=1.5)
    with pytest.raises(ValueError, match='e_ref'):
        EnergyParams(e_ref=200.0)
    with pytest.raises(ValueError, match='horizon'):
        energy_ocp(PARAMS, N=0)
    with pytest.raises(ValueError, match='gamma'):
        energy_ocp(PARAMS, gamma=0.0)
