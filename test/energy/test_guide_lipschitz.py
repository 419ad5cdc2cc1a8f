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

"""The guide in force at each step and the analytic bound on ``L`` with its thresholds."""

import numpy as np
from pgmpc_ros.energy.lipschitz import rule_policy_lipschitz_bound
from pgmpc_ros.energy.model import EnergyParams
from pgmpc_ros.energy.policies import GuideSettings
from pgmpc_ros.energy.price_profile import DEFAULT_X0
from pgmpc_ros.energy.runs import guide_by_step, guide_threshold
from pgmpc_ros.energy.scenario import Scenario
import pytest

PARAMS = EnergyParams()
PRICES = np.array([3.0, -1.0, 0.5, 4.0, 2.5, -2.0, 1.0, 3.5, 0.2, 1.5, 2.2, 0.8])


def test_bound_with_per_step_thresholds():
    # a constant threshold sequence is the fixed rule's bound
    fixed = rule_policy_lipschitz_bound(PARAMS, PRICES, 0.9, 6)
    assert rule_policy_lipschitz_bound(PARAMS, PRICES, 0.9, 6,
                                       [PARAMS.p_bar] * 7) == pytest.approx(fixed)
    # B(k) with the threshold of step k only: above every price at step 0 (charge), below
    # at steps 1 and 2 (discharge)
    p_bar = [10.0, -10.0, -10.0]
    expected = max(max(0.9 ** j * abs(p) / PARAMS.eta2 for j, p in enumerate(PRICES)),
                   *(max(0.9 ** j * PARAMS.eta2 * abs(p) for j, p in enumerate(PRICES[k:]))
                     for k in (1, 2)))
    assert rule_policy_lipschitz_bound(PARAMS, PRICES, 0.9, 2, p_bar) == pytest.approx(expected)
    with pytest.raises(ValueError, match='thresholds has 2 steps, the bound covers 3'):
        rule_policy_lipschitz_bound(PARAMS, PRICES, 0.9, 2, p_bar[:2])


def test_guide_by_step_feeds_the_guide_each_realised_price_after_its_history():
    history = [5.0, 6.0, 7.0]
    scenario = Scenario(PRICES, DEFAULT_X0, steps=4, N=4, params=PARAMS, history=history,
                        guide=GuideSettings('trailing_quantile', 4, 0.5))
    guides = guide_by_step(scenario, 6)
    record = history + list(PRICES)
    expected = [float(np.median(record[k:k + 4])) for k in range(7)]
    assert [guide_threshold(pi) for pi in guides] == pytest.approx(expected)
    # each entry decides with its own threshold: p(1) = -1 is below p_bar(1) = 4.5 (charge)
    x = np.array(DEFAULT_X0)
    assert guides[1](x, PRICES[1:2])[2] > 0.0
    fixed = guide_by_step(scenario.replace(guide=GuideSettings()), 6)
    assert [guide_threshold(pi) for pi in fixed] == [PARAMS.p_bar] * 7
