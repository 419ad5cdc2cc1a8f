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

"""A site's parameter file (the nodes' format) read into the energy example's data."""

from pathlib import Path

import numpy as np
from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.model import cost_shift, energy_ocp, EnergyParams
from pgmpc_ros.energy.site_config import load_site, site_scenario, SiteConfig
import pytest

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'pgmpc.yaml'

SITE = """
/**:
  ros__parameters:
    eta2: 0.9
/site_007/plant_sim_node:
  ros__parameters:
    x0: [100.0, 2000.0]
    dt: 900.0
    horizon: 25
    forecast: day_ahead
    price_csv: prices.csv
/site_007/pgmpc_node:
  ros__parameters:
    p_bar: 0.08
    horizon: 24
    tau: 500.0
    rho: 0.2
    controller: mpc
    p_bar_mode: trailing_quantile
"""


def test_shipped_config_is_the_code_defaults():
    site = load_site(CONFIG)
    default = SiteConfig()
    assert site.params == default.params and site.N == default.N
    assert site.terminal == default.terminal and site.gamma == default.gamma
    assert site.x0 == default.x0
    assert site.forecast == 'perfect' and site.dt_s == 1800.0
    assert load_site(None) == default


def test_site_file_sets_model_policy_horizon_terminal_and_x0(tmp_path):
    path = tmp_path / 'site.yaml'
    path.write_text(SITE)
    site = load_site(path)
    assert site.params == EnergyParams(eta2=0.9, p_bar=0.08, dt=0.25)
    assert site.N == 24 and site.terminal.tau == 500.0 and site.terminal.rho == 0.2
    assert site.x0 == (100.0, 2000.0)
    assert site.controller == 'mpc' and site.forecast == 'day_ahead'
    assert site.price_csv == 'prices.csv' and site.dt_s == 900.0
    assert site.sections['pgmpc_node']['p_bar_mode'] == 'trailing_quantile'
    assert site.replace(N=12).N == 12 and site.source == str(path)


@pytest.mark.parametrize('text, message', [
    ('a: [1, 2', ':1: '),
    ('- 1\n- 2\n', 'not a parameter file'),
    ('pgmpc_node:\n  rho: 1.0\n', 'no ros__parameters'),
    ('pgmpc_node:\n  ros__parameters:\n    rho: 1\n', 'pgmpc_node.rho must be written as a '
     'double (1.0)'),
    ('pgmpc_node:\n  ros__parameters:\n    rho: fast\n', 'pgmpc_node.rho must be a finite'),
    ('pgmpc_node:\n  ros__parameters:\n    rho: -1.0\n', 'rho must be > 0'),
    ('pgmpc_node:\n  ros__parameters:\n    eta1: 1.5\n', 'eta1 must lie in (0, 1]'),
    ('plant_sim_node:\n  ros__parameters:\n    horizon: 12\n', 'plant_sim_node.horizon = 12 '
     'must be at least pgmpc_node.horizon + 1 = 49'),
    ('plant_sim_node:\n  ros__parameters:\n    u_max: 50.0\n', 'plant_sim_node.u_max = 50 '
     'differs'),
    ('plant_sim_node:\n  ros__parameters:\n    x0: [1.0]\n', 'x0 must be two finite'),
    ('plant_sim_node:\n  ros__parameters:\n    x0: [1.0, 1.0e9]\n', 'outside the battery'),
    ('plant_sim_node:\n  ros__parameters:\n    forecast: psychic\n', 'perfect or day-ahead'),
    ('pgmpc_node:\n  ros__parameters:\n    controller: pid\n', 'pgmpc or mpc'),
])
def test_bad_site_files_are_one_line_naming_the_file(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_site(path)
    assert str(info.value).startswith(str(path)) and message in str(info.value)
    assert len(str(info.value).splitlines()) == 1


def test_missing_site_file():
    with pytest.raises(ScenarioError, match='parameter file not found'):
        load_site('/nonexistent/site.yaml')


def test_cost_shift_bounds_the_stage_cost_below_tightly():
    params = EnergyParams()
    ocp = energy_ocp(params, N=4)
    p_min = -0.3
    c = cost_shift(params, p_min)
    assert c == pytest.approx(0.3 * 3 * params.u_max)
    assert cost_shift(params, 0.5) == 0.0
    rng = np.random.default_rng(3)
    x = np.zeros(2)
    for _ in range(200):
        u = rng.uniform(0.0, params.u_max, 5)
        p = rng.uniform(p_min, 2.0)
        assert ocp.l(x, u, np.array([p])) + c >= -1e-12
    worst = np.array([params.u_max] * 3 + [0.0, 0.0])
    assert ocp.l(x, worst, np.array([p_min])) + c == pytest.approx(0.0, abs=1e-12)


def test_site_scenario_runs_the_site_on_a_series(tmp_path):
    from pgmpc_ros.energy.prices import load_price_series
    path = tmp_path / 'site.yaml'
    path.write_text(SITE)
    prices = tmp_path / 'p.csv'
    prices.write_text('timestamp,price\n' + ''.join(
        f'2024-01-0{1 + h // 24}T{h % 24:02d}:00:00+01:00,{50.0 + h}\n' for h in range(48)))
    site = load_site(path)
    series = load_price_series(prices, scale=0.001, dt_s=site.dt_s)
    scenario = site_scenario(site, series)
    assert scenario.steps == 4 * 48 - 24 and scenario.N == 24
    assert scenario.forecast == 'day_ahead' and scenario.start == series.start
    np.testing.assert_array_equal(scenario.x0, site.x0)
    with pytest.raises(ScenarioError, match='steps of 1800 s'):
        site_scenario(site, load_price_series(prices))
