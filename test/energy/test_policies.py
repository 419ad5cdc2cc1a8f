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

"""The trailing-quantile guide policy: its threshold, causality and Assumption 2."""

from hypothesis import given, settings, strategies as st
import numpy as np
from pgmpc_ros.core.pgmpc import PolicyController
from pgmpc_ros.core.problem import input_violation, state_violation
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, RulePolicy
from pgmpc_ros.energy.policies import (guide_policy, guide_settings, GuideSettings,
                                       make_policy, ObservingController, RULE_POLICY_CLASS,
                                       TrailingQuantilePolicy)
import pytest

PARAMS = EnergyParams()
OCP = energy_ocp(PARAMS)


def test_threshold_is_the_quantile_of_the_last_window_prices():
    rng = np.random.default_rng(3)
    prices = rng.normal(0.1, 0.08, 200)
    policy = TrailingQuantilePolicy(PARAMS, window=24, quantile=0.3)
    assert policy.p_bar == PARAMS.p_bar          # nothing seen yet
    for k, p in enumerate(prices):
        policy.observe(p)
        assert policy.p_bar == pytest.approx(np.quantile(prices[max(0, k - 23):k + 1], 0.3))


def test_threshold_is_causal_and_history_seeds_it():
    a = np.linspace(-0.05, 0.3, 60)
    b = a.copy()
    b[40:] = 5.0                                  # the futures differ after step 39
    pa = TrailingQuantilePolicy(PARAMS, 10, 0.5, history=[0.2] * 10)
    pb = TrailingQuantilePolicy(PARAMS, 10, 0.5, history=[0.2] * 10)
    assert pa.p_bar == 0.2
    for k in range(40):
        pa.observe(a[k])
        pb.observe(b[k])
        assert pa.p_bar == pb.p_bar
    pa.reset()
    assert pa.p_bar == 0.2


def test_rule_with_the_current_threshold():
    policy = TrailingQuantilePolicy(PARAMS, 4, 0.5)
    for p in (0.1, 0.2, 0.3, 0.4):
        policy.observe(p)
    x = np.array([100.0, 5000.0])
    assert policy.p_bar == pytest.approx(0.25)
    assert list(policy(x, np.array([0.2]))) == list(RulePolicy(
        EnergyParams(p_bar=0.25))(x, np.array([0.2])))
    assert list(policy(x, np.array([0.2]))) == [40.0, 0.0, 50.0, 0.0, 0.0]    # charges
    assert list(policy(x, np.array([0.3]))) == [0.0, 0.0, 0.0, 0.0, 40.0]     # discharges


@settings(max_examples=200, deadline=None)
@given(x1=st.floats(0.0, 2400.0), x2=st.floats(0.0, 33600.0),
       seen=st.lists(st.floats(-0.5, 1.0), min_size=1, max_size=30),
       price=st.floats(-0.5, 1.0), q=st.floats(0.0, 1.0))
def test_assumption_2_for_every_threshold(x1, x2, seen, price, q):
    policy = TrailingQuantilePolicy(PARAMS, 12, q)
    for p in seen:
        policy.observe(p)
    x = np.array([x1, x2])
    u = policy(x, np.array([price]))
    assert input_violation(OCP, u, np.array([price])) <= 1e-9
    assert state_violation(OCP, OCP.f(x, u, np.array([price]))) <= 1e-9


def test_observing_controller_tells_the_policy_each_price():
    policy = TrailingQuantilePolicy(PARAMS, 3, 1.0)
    controller = ObservingController(PolicyController(policy), policy)
    controller.reset()
    for p in (0.4, 0.1, 0.2, 0.3):
        controller.step(np.array([0.0, 1000.0]), np.array([[p], [9.0]]))
    assert policy.p_bar == pytest.approx(0.3)     # max of the last three, not the 9.0 ahead
    controller.reset()                            # a fresh controller, the same market
    assert policy.p_bar == pytest.approx(0.3)
    policy.reset()
    assert policy.p_bar == PARAMS.p_bar


def test_settings_from_parameters_and_bad_values():
    assert guide_settings({}) == GuideSettings('fixed')
    assert guide_settings({'p_bar_mode': 'trailing_quantile', 'p_bar_window': 96,
                           'p_bar_quantile': 0.45}) == GuideSettings('trailing_quantile', 96,
                                                                     0.45)
    assert isinstance(make_policy(PARAMS, 'fixed'), RulePolicy)
    assert isinstance(guide_policy(RULE_POLICY_CLASS, PARAMS, GuideSettings()), RulePolicy)
    guide = GuideSettings('trailing_quantile', 9, 0.2)
    tracking = guide_policy(RULE_POLICY_CLASS, PARAMS, guide)
    assert (tracking.window, tracking.quantile) == (9, 0.2)
    with pytest.raises(ValueError, match='sets the threshold of the rule policy'):
        guide_policy('pgmpc_ros.energy.model:grid_only_input', PARAMS,
                     GuideSettings('trailing_quantile'))
    assert isinstance(make_policy(PARAMS, 'trailing_quantile', 10, 0.5),
                      TrailingQuantilePolicy)
    for bad, words in [({'p_bar_mode': 'adaptive'}, 'p_bar_mode'),
                       ({'p_bar_window': 0}, 'p_bar_window'),
                       ({'p_bar_window': 4.0}, 'p_bar_window'),
                       ({'p_bar_quantile': 1}, 'p_bar_quantile'),
                       ({'p_bar_quantile': 1.5}, 'p_bar_quantile')]:
        with pytest.raises(ValueError, match=words):
            guide_settings(bad)
