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

"""The final command check and the input validation of pgmpc_ros.core.safety."""

from collections import Counter

from hypothesis import assume, given, HealthCheck, settings, strategies as st
import numpy as np
from pgmpc_ros.core.problem import (balance_residual, BALANCE_RTOL, EconomicOCP,
                                    input_sequence_violation, input_violation, is_exact_input,
                                    pivot_columns, state_sequence_violation, state_violation)
from pgmpc_ros.core.safety import (check_forecast, check_stamp_ahead, check_state,
                                   check_state_values, next_state_violation, REPAIR_TOL,
                                   safe_command, SafetyFilter, STATE_TOL)
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, grid_only_input
import pytest

PARAMS = EnergyParams()
OCP = energy_ocp(PARAMS, N=4)
GRID = grid_only_input(PARAMS)
PESSIMISTIC = energy_ocp(EnergyParams(eta2=0.92), N=4).f
#: Figures for the README: commands checked and how many came out violating a constraint.
COUNTS = Counter()

garbage_number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
    st.sampled_from([0.0, -0.0, 100.0, 40.0, -1e-12, 100.0 + 1e-9, 1e300, -1e300]))


@st.composite
def imbalanced_command(draw):
    """Draw a command of ``U`` and push one input off by a drawn amount (round-off to 50)."""
    u4, u5 = draw(st.floats(0.0, 40.0)), draw(st.floats(0.0, 40.0))
    u = [max(0.0, PARAMS.e_ref - u4 - u5), draw(st.floats(0.0, 100.0)),
         draw(st.floats(0.0, 100.0)), u4, u5]
    i = draw(st.integers(0, 4))
    u[i] += draw(st.sampled_from([1e-12, 1e-9, 1e-7, 1e-3, 1.0, 50.0, -1e-9, -1.0, -50.0]))
    return u


garbage_command = st.one_of(
    st.lists(garbage_number, min_size=5, max_size=5),
    st.lists(garbage_number, min_size=0, max_size=8),
    imbalanced_command())
state = st.tuples(
    st.one_of(st.floats(0.0, PARAMS.x1_max), st.sampled_from([0.0, 2400.0]), st.floats(0, 50)),
    st.one_of(st.floats(0.0, PARAMS.x2_max), st.sampled_from([0.0, 33600.0]),
              st.floats(0.0, 50.0), st.floats(33550.0, 33600.0)))
price = st.floats(0.0, 10.0)


def _assert_admissible(ocp, x, u, models=()):
    """Assert bounds exactly, E u = e to round-off, next state within the bounds."""
    COUNTS['commands checked'] += 1
    ok = (u.shape == (ocp.n_u,) and np.all(np.isfinite(u))
          and np.all(u >= ocp.u_lb) and np.all(u <= ocp.u_ub)
          and balance_residual(ocp, u, np.zeros(ocp.n_w)) <= BALANCE_RTOL
          and next_state_violation(ocp, np.asarray(x, float), u, np.zeros(ocp.n_w),
                                   models) <= STATE_TOL)
    COUNTS['commands violating a constraint'] += int(not ok)
    assert ok, (x, u)


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x=state, u=garbage_command, p=price, pessimistic=st.booleans())
def test_garbage_commands_always_come_out_admissible(x, u, p, pessimistic):
    models = (PESSIMISTIC,) if pessimistic else ()
    out, report = safe_command(OCP, x, u, [p], GRID, models=models)
    COUNTS['garbage commands tried'] += 1
    COUNTS[f'action {report.action}'] += 1
    assert report.safe
    _assert_admissible(OCP, x, out, models)
    if report.action in ('fallback', 'blended'):
        assert report.reason


valid_battery = st.tuples(st.floats(0.0, 100.0), st.floats(0.0, 100.0),
                          st.floats(0.0, 40.0), st.floats(0.0, 40.0))


@settings(max_examples=400, deadline=None)
@given(x=state, battery=valid_battery, p=price)
def test_a_valid_command_passes_unchanged(x, battery, p):
    u2, u3, u4, u5 = battery
    assume(u4 + u5 <= PARAMS.e_ref)
    u = np.array([PARAMS.e_ref - u4 - u5, u2, u3, u4, u5])
    assume(state_violation(OCP, OCP.f(np.array(x), u, [p])) == 0.0)
    out, report = safe_command(OCP, x, u, [p], GRID)
    COUNTS['valid commands tried'] += 1
    assert report.action in ('passed', 'repaired')
    assert np.max(np.abs(out - u)) <= 1e-12
    _assert_admissible(OCP, x, out)


@settings(max_examples=200, deadline=None)
@given(x=state, battery=valid_battery, noise=st.floats(-1e-7, 1e-7))
def test_round_off_is_repaired_not_replaced(x, battery, noise):
    u2, u3, u4, u5 = battery
    assume(u4 + u5 <= PARAMS.e_ref)
    u = np.array([PARAMS.e_ref - u4 - u5, u2, u3, u4, u5])
    assume(state_violation(OCP, OCP.f(np.array(x), u, [1.0])) == 0.0)
    noisy = u + noise * np.array([1.0, -1.0, 0.5, 1.0, -0.5])
    out, report = safe_command(OCP, x, noisy, [1.0], GRID)
    COUNTS['round-off commands tried'] += 1
    assert report.action in ('passed', 'repaired'), report
    assert np.max(np.abs(out - noisy)) <= 1e-6
    _assert_admissible(OCP, x, out)


def test_a_command_draining_below_zero_is_blended_to_the_bound():
    x = np.array([1200.0, 20.0])
    u = np.array([0.0, 0.0, 0.0, 20.0, 20.0])          # x2+ = 20 - 20 / 0.95 < 0
    out, report = safe_command(OCP, x, u, [1.0], GRID)
    assert report.action == 'blended' and 0.0 < report.alpha < 1.0
    assert 'leave the bounds' in report.reason
    _assert_admissible(OCP, x, out)
    assert OCP.f(x, out, [1.0])[1] == pytest.approx(0.0, abs=1e-9)
    # The pessimistic model (eta2 = 0.92) is checked too: it discharges less.
    out_p, report_p = safe_command(OCP, x, u, [1.0], GRID, models=(PESSIMISTIC,))
    assert report_p.alpha < report.alpha
    assert PESSIMISTIC(x, out_p, [1.0])[1] >= 0.0
    _, plain = safe_command(OCP, x, u, [1.0], GRID, blend=False)
    assert plain.action == 'fallback'


def test_fallbacks_are_tried_in_order_and_an_unsafe_one_is_skipped():
    x = np.array([1200.0, 10.0])
    bad_fallback = np.array([0.0, 0.0, 0.0, 0.0, 40.0])  # empties x2 below zero
    out, report = safe_command(OCP, x, [np.nan] * 5, [1.0], [bad_fallback, GRID])
    assert report.action == 'fallback' and report.fallback_index == 1
    assert np.array_equal(out, GRID)


def test_no_safe_fallback_is_reported_unsafe():
    x = np.array([1200.0, 10.0])
    out, report = safe_command(OCP, x, [np.inf] * 5, [1.0], [[0.0, 0.0, 0.0, 0.0, 40.0]])
    assert report.action == 'unsafe' and not report.safe
    assert 'no fallback' in report.reason
    assert input_violation(OCP, out, [1.0]) <= 1e-12   # in U, but the caller must not publish
    _, bad_state = safe_command(OCP, [np.nan, 1.0], GRID, [1.0], GRID)
    assert bad_state.action == 'unsafe' and not bad_state.safe


def _two_row_ocp():
    """Four inputs, two balances ``u0 + u1 = 1`` and ``2 u2 + u3 = 3``, a scalar state."""
    return EconomicOCP(
        n_x=1, n_u=4, n_w=1, f=lambda x, u, w: x + u[1] - u[3], l=lambda x, u, w: 0.0,
        x_lb=[0.0], x_ub=[5.0], u_lb=np.zeros(4), u_ub=np.full(4, 2.0),
        E=[[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 2.0, 1.0]], e=[1.0, 3.0], gamma=1.0, N=1,
        terminal_idx=(0,))


def test_pivots_are_one_per_row():
    assert pivot_columns(OCP.E) == (0,)
    assert pivot_columns(_two_row_ocp().E) == (0, 2)
    with pytest.raises(ValueError, match='dependent rows'):
        pivot_columns(np.array([[1.0, 1.0], [2.0, 2.0]]))


@settings(max_examples=300, deadline=None)
@given(x=st.floats(0.0, 5.0), u=garbage_command)
def test_garbage_on_a_problem_with_two_balances(x, u):
    ocp = _two_row_ocp()
    safe = np.array([1.0, 0.0, 1.5, 0.0])      # f(x, safe) = x
    out, report = safe_command(ocp, [x], u[:4], [0.0], safe)
    COUNTS['garbage commands tried'] += 1
    assert report.safe and is_exact_input(ocp, out, [0.0])
    _assert_admissible(ocp, [x], out)


def test_check_state_reasons():
    ok = check_state([1200.0, 16800.0], 10, 9, 10, 2, OCP)
    assert ok.ok and ok.reason == ''
    cases = {
        'entries': ([1.0, 2.0, 3.0], 10, 9),
        'not finite': ([np.nan, 1.0], 10, 9),
        'outside': ([1200.0, 33600.1], 10, 9),
        'stale': ([1200.0, 16800.0], 7, 6),
        'ahead': ([1200.0, 16800.0], 13, 9),
        'backwards': ([1200.0, 16800.0], 9, 10),
        'numbers': (['a', 'b'], 10, 9),
    }
    for word, (x, stamp, last) in cases.items():
        verdict = check_state(x, stamp, last, 10, 2, OCP)
        COUNTS['bad states tried'] += 1
        assert not verdict.ok and word in verdict.reason, (word, verdict)
    assert check_state([-1e-9, 33600.0 + 1e-9], 10, None, 10, 2, OCP).ok   # round-off


def test_a_state_just_outside_says_its_value_in_full_and_by_how_much():
    verdict = check_state_values([1200.0, 33600.01], OCP)
    assert not verdict.ok
    assert verdict.reason == ('state x2 = 33600.01 is outside [0, 33600] by 0.01'), verdict
    assert check_state_values([1200.0, 33600.0], OCP).ok
    within = check_state([1200.0, 33600.5], 10, 9, 10, 2, OCP, tol=1.0)   # a tolerant gate
    assert within.ok and within.excess == 0.5
    assert check_state([1200.0, 6720.0], 10, 9, 10, 2, OCP).excess == 0.0


def test_a_stamp_too_far_ahead_is_refused_for_states_and_forecasts():
    assert check_stamp_ahead('forecast', 12, 10, 2).ok
    verdict = check_stamp_ahead('forecast', 13, 10, 2)
    assert not verdict.ok and verdict.reason == 'forecast stamp step 13 is ahead of now 10'
    assert check_stamp_ahead('state', -100, 10, 2).ok       # old stamps are not its concern


def test_check_forecast_reasons():
    assert check_forecast(np.ones(49), 49).ok
    cases = {'not finite': [1.0, np.nan, 1.0], 'rows': [1.0, 2.0],
             'numbers': ['x', 1.0, 2.0]}
    for word, prices in cases.items():
        verdict = check_forecast(prices, 3)
        COUNTS['bad forecasts tried'] += 1
        assert not verdict.ok and word in verdict.reason, (word, verdict)
    assert not check_forecast(np.ones(5), 2, n_w=2).ok
    assert check_forecast([-1.0, 2.0], 2).ok       # market prices fall below zero


def teardown_module():
    """Print the figures the README quotes (run with ``-s`` to see them)."""
    print('\nsafety figures: ' + ', '.join(f'{k} = {v}' for k, v in sorted(COUNTS.items())))


def _numpy_reference(ocp, u, x):
    """Return the checks as numpy expressions (what the plain-Python versions must equal)."""
    with np.errstate(over='ignore', invalid='ignore'):
        u_viol = max(0.0, float(np.max(ocp.u_lb - u)), float(np.max(u - ocp.u_ub)),
                     float(np.max(np.abs(ocp.E @ u - ocp.e))))
        x_viol = max(0.0, float(np.max(ocp.x_lb - x)), float(np.max(x - ocp.x_ub)))
        scale = max(1.0, float(np.max(np.abs(ocp.e))), float(np.max(np.abs(ocp.E) @ np.abs(u))))
        residual = float(np.max(np.abs(ocp.E @ u - ocp.e))) / scale
    return u_viol, x_viol, residual


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=5, max_size=5),
       st.lists(st.floats(-1e5, 1e5), min_size=2, max_size=2))
def test_plain_python_checks_equal_their_numpy_expressions(u_list, x_list):
    u, x = np.array(u_list), np.array(x_list)
    u_viol, x_viol, residual = _numpy_reference(OCP, u, x)
    assert input_violation(OCP, u, [1.0]) == pytest.approx(u_viol, rel=1e-12, abs=1e-9)
    assert state_violation(OCP, x) == pytest.approx(x_viol, rel=1e-12, abs=1e-12)
    assert balance_residual(OCP, u, [1.0]) == pytest.approx(residual, rel=1e-9, abs=1e-15)
    exact = bool(np.all(u >= OCP.u_lb) and np.all(u <= OCP.u_ub) and residual <= BALANCE_RTOL)
    assert is_exact_input(OCP, u, [1.0]) == exact or abs(residual - BALANCE_RTOL) < 1e-15


def test_scalar_data_follows_replace():
    from dataclasses import replace
    other = replace(OCP, u_ub=np.full(5, 7.0), E=np.array([[0.0, 2.0, 0.0, 0.0, 1.0]]),
                    e=np.array([3.0]))
    assert other.scalar.u_ub == (7.0,) * 5
    assert other.scalar.E == (((1, 2.0), (4, 1.0)),)
    assert OCP.scalar.E == (((0, 1.0), (3, 1.0), (4, 1.0)),)
    assert input_violation(other, np.array([0.0, 1.0, 0.0, 0.0, 1.0]), [1.0]) == 0.0


@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 100.0), st.floats(0.0, 100.0), st.floats(0.0, 20.0),
       st.floats(0.0, 20.0), st.floats(0.0, 2400.0), st.floats(0.0, 33600.0))
def test_the_fast_path_gives_what_the_full_path_gives(u2, u3, u4, u5, x1, x2):
    """A command that passes unchanged: the shortcut and the full check agree exactly."""
    u = np.array([40.0 - u4 - u5, u2, u3, u4, u5])
    x, w_k = np.array([x1, x2]), np.array([1.5])
    for models in ((), (PESSIMISTIC,)):
        check = SafetyFilter(OCP, models, REPAIR_TOL)
        fast = check._unchanged_if_safe(x, u, w_k)
        full = check._full_check(x, u, w_k, GRID)
        if fast is None:
            assert full[1].action != 'passed' or full[1].change != 0.0
            continue
        COUNTS['fast path'] += 1
        np.testing.assert_array_equal(fast[0], full[0])
        assert fast[1] == full[1]


def _rows_reference(ocp, rows, lb, ub, E=None, e=None):
    """Return the largest violation over ``rows``, one numpy expression: inf unless all finite."""
    if rows.size == 0:
        return 0.0
    if not np.all(np.isfinite(rows)):
        return float('inf')
    worst = max(0.0, float(np.max(lb - rows)), float(np.max(rows - ub)))
    if E is not None and E.shape[0]:
        worst = max(worst, float(np.max(np.abs(rows @ E.T - e))))
    return worst


@settings(max_examples=300, deadline=None)
@given(st.lists(st.lists(garbage_number, min_size=5, max_size=5), max_size=6),
       st.lists(st.lists(garbage_number, min_size=3, max_size=3), max_size=6))
def test_violations_of_many_rows_are_the_rows_checked_one_by_one(u_rows, x_rows):
    """Rows with NaN or inf give inf, also against an infinite bound; no rows give 0."""
    ocp = EconomicOCP(
        n_x=3, n_u=5, n_w=1, f=None, l=None, x_lb=[0.0, -np.inf, -5.0],
        x_ub=[2400.0, np.inf, 5.0], u_lb=np.zeros(5), u_ub=[100.0, np.inf, 100.0, 40.0, 40.0],
        E=OCP.E, e=OCP.e, gamma=1.0, N=1, terminal_idx=(0,))
    U = np.array(u_rows, dtype=float).reshape(-1, 5)
    X = np.array(x_rows, dtype=float).reshape(-1, 3)
    W = np.ones((U.shape[0], 1))
    assert input_sequence_violation(ocp, U, W) == _rows_reference(ocp, U, ocp.u_lb, ocp.u_ub,
                                                                  ocp.E, ocp.e)
    assert state_sequence_violation(ocp, X) == _rows_reference(ocp, X, ocp.x_lb, ocp.x_ub)
    if U.size:
        assert input_sequence_violation(ocp, U[:, :4], W) == float('inf')     # wrong shape


def test_a_state_already_outside_may_not_be_pushed_further_out():
    """x1 = -0.5 (a reading within a node's tolerance): grid-only keeps it and is safe."""
    x = np.array([-0.5, 6720.0])
    grid = grid_only_input(PARAMS)
    u, report = safe_command(OCP, x, grid, [3.0], grid)
    assert report.action == 'passed' and report.safe
    assert report.state_violation == pytest.approx(0.5)
    # drawing from battery 1 would take it further out: moved back toward grid-only
    draw = np.array([30.0, 0.0, 0.0, 10.0, 0.0])
    u, report = safe_command(OCP, x, draw, [3.0], grid)
    assert report.safe and report.action in ('blended', 'fallback')
    assert OCP.f(x, u, [3.0])[0] >= -0.5 - 1e-9
    # charging it brings it back: passed as it is
    charge = np.array([40.0, 10.0, 0.0, 0.0, 0.0])
    u, report = safe_command(OCP, x, charge, [3.0], grid)
    assert report.action == 'passed' and OCP.f(x, u, [3.0])[0] > 0.0


def test_one_filter_checks_many_commands_as_fresh_calls_do():
    """The filter keeps no state between commands: reused, it gives what each call gives."""
    check = SafetyFilter(OCP, (PESSIMISTIC,))
    x = np.array([1200.0, 10.0])
    commands = [[40.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 20.0, 20.0],
                [40.0 + 1e-9, 0.0, 0.0, 0.0, 0.0], [np.nan] * 5, [1.0, 2.0],
                [0.0, 0.0, 0.0, 0.0, 40.0], [20.0, 100.0, 100.0, 10.0, 10.0]]
    actions = set()
    for u in commands * 2:
        out, report = check.command(x, u, [1.0], GRID)
        fresh_out, fresh = safe_command(OCP, x, u, [1.0], GRID, models=(PESSIMISTIC,))
        np.testing.assert_array_equal(out, fresh_out)
        assert repr(report) == repr(fresh) and report.safe      # repr: NaN fields compare
        _assert_admissible(OCP, x, out, (PESSIMISTIC,))
        actions.add(report.action)
    assert {'passed', 'repaired', 'blended', 'fallback'} <= actions
