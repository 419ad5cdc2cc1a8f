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

"""A time-varying demand ``e(k)``: step data ``(p(k), e(k))``, balance ``u1 + u4 + u5 = e(k)``."""

import demand_files
import numpy as np
from pgmpc_ros.core.problem import input_violation, is_exact_input, state_violation
from pgmpc_ros.core.safety import safe_command
from pgmpc_ros.energy.backtest import backtest, grid_only_costs, market_period
from pgmpc_ros.energy.model import energy_ocp, EnergyParams, grid_only_input, RulePolicy
from pgmpc_ros.energy.policies import TrailingQuantilePolicy
from pgmpc_ros.energy.prices import load_price_series
from pgmpc_ros.energy.scenario import ScenarioError
from pgmpc_ros.energy.site_config import site_scenario, SiteConfig
from pgmpc_ros.nodes.command_check import CommandCheck
import pytest

PARAMS = EnergyParams()
OCP = energy_ocp(PARAMS, N=8, demand=True)
STEPS = 4 * 48


def write_demand_file(path, steps=STEPS, seed=0):
    """Write ``steps`` half-hour rows of timestamp, price and demand (10..90 per step)."""
    return demand_files.write_demand_file(path, steps, seed)


def test_the_demand_problem_has_two_data_columns_and_a_balance_on_the_second():
    assert OCP.n_w == 2 and OCP.varying_balance
    assert np.array_equal(OCP.linear.G[1], np.zeros(5))
    u = np.array([20.0, 0.0, 0.0, 5.0, 5.0])
    assert input_violation(OCP, u, [1.0, 30.0]) == 0.0
    assert input_violation(OCP, u, [1.0, 40.0]) == pytest.approx(10.0)
    assert not energy_ocp(PARAMS).varying_balance and energy_ocp(PARAMS).n_w == 1


@pytest.mark.parametrize('policy', [RulePolicy(PARAMS), TrailingQuantilePolicy(PARAMS, 6, 0.5)])
def test_the_guide_policies_meet_the_demand_of_the_step(policy):
    rng = np.random.default_rng(1)
    for _ in range(300):
        x = rng.uniform([0.0, 0.0], PARAMS.x_max)
        w_k = np.array([rng.uniform(-1.0, 4.0), rng.uniform(0.0, PARAMS.u_max)])
        if hasattr(policy, 'observe'):
            policy.observe(float(w_k[0]))
        u = policy(x, w_k)
        assert input_violation(OCP, u, w_k) <= 1e-9
        assert state_violation(OCP, OCP.f(x, u, w_k)) <= 1e-9
    assert grid_only_input(PARAMS, [1.0, 55.0])[0] == 55.0
    assert grid_only_input(PARAMS, [1.0])[0] == PARAMS.e_ref


def test_the_safety_filter_repairs_to_the_demand_of_the_step():
    x, w_k = np.array([1200.0, 16800.0]), np.array([1.0, 63.0])
    u = np.array([53.0 + 3e-7, 0.0, 0.0, 5.0, 5.0])
    out, report = safe_command(OCP, x, u, w_k, grid_only_input(PARAMS, w_k))
    assert report.safe and report.action == 'repaired'
    assert is_exact_input(OCP, out, w_k) and abs(out[0] + out[3] + out[4] - 63.0) <= 1e-12
    # a command for E_ref (40) is no repair of a step whose demand is 63: the grid-only one
    out, report = safe_command(OCP, x, [30.0, 0.0, 0.0, 5.0, 5.0], w_k,
                               grid_only_input(PARAMS, w_k))
    assert report.action == 'fallback' and np.array_equal(out, [63.0, 0.0, 0.0, 0.0, 0.0])


def test_the_plant_check_uses_the_balance_of_the_step():
    check = CommandCheck(OCP, 1e-6)
    x = np.array([1200.0, 16800.0])
    assert check(x, np.array([50.0, 0.0, 0.0, 0.0, 0.0]), np.array([1.0, 50.0])) == ('', '')
    kind, reason = check(x, np.array([40.0, 0.0, 0.0, 0.0, 0.0]), np.array([1.0, 50.0]))
    assert kind == 'balance' and 'demand balance' in reason


def test_grid_only_pays_each_step_its_own_demand():
    w = np.array([[1.0, 10.0], [2.0, 20.0], [-1.0, 5.0]])
    np.testing.assert_array_equal(grid_only_costs(PARAMS, w), [10.0, 40.0, -5.0])
    np.testing.assert_array_equal(grid_only_costs(PARAMS, w[:, :1]), [40.0, 80.0, -40.0])


def test_a_demand_outside_what_the_grid_can_meet_is_refused(tmp_path):
    path = tmp_path / 'demand.csv'
    write_demand_file(path, steps=60)
    series = load_price_series(path)
    site = SiteConfig()
    bad = series.demand.copy()
    bad[7] = PARAMS.u_max + 1.0
    from dataclasses import replace
    with pytest.raises(ScenarioError, match='step 7 is outside'):
        site_scenario(site, replace(series, demand=bad), steps=8)


@pytest.mark.parametrize('forecast', ['perfect', 'day_ahead'])
def test_a_backtest_on_a_demand_file_meets_each_step_balance(tmp_path, forecast):
    path = tmp_path / 'demand.csv'
    prices, demand = write_demand_file(path)
    from dataclasses import replace
    site = replace(SiteConfig(), N=12, forecast=forecast)
    series = load_price_series(path)
    report = backtest(market_period(series, site))
    steps = STEPS - site.N
    for name, run in {**report.runs, 'optimum': report.optimum}.items():
        balance = run.inputs[:, 0] + run.inputs[:, 3] + run.inputs[:, 4]
        assert np.max(np.abs(balance - demand[:steps])) <= 1e-9, name
        assert run.max_violation <= 1e-6, name
    assert report.total.grid_only == pytest.approx(float(np.sum(prices[:steps] * demand[:steps])))
    assert report.total.optimum <= min(f.cost for f in report.total.controllers.values()) + 1e-6
