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

"""Tuning on a history: the paper's order, the cheapest cell of each stage, determinism."""

from datetime import datetime

import numpy as np
from pgmpc_ros.cli.cells import CellEngine
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.energy.backtest import market_period
from pgmpc_ros.energy.model import EnergyParams
from pgmpc_ros.energy.prices import load_price_series
from pgmpc_ros.energy.shipped import config_file, MARKET_EXCERPT
from pgmpc_ros.energy.site_config import SiteConfig
from pgmpc_ros.energy.tuning import rho_grid, tune, tuned_sections
import pytest

SERIES = load_price_series(config_file(MARKET_EXCERPT), scale=0.001)
SITE = SiteConfig(params=EnergyParams(), x0=(0.0, 0.0), forecast='day_ahead',
                  terminal=TerminalIngredients(1680.0, 0.3))
PERIOD = market_period(SERIES, SITE, datetime.fromisoformat('2023-02-06T00:00:00+01:00'),
                       datetime.fromisoformat('2023-02-08T00:00:00+01:00'))
GRIDS = {'windows': (48, 336), 'quantiles': (0.3, 0.5), 'taus': (840.0, 3360.0),
         'rhos': (0.1, 0.3)}


@pytest.fixture(scope='module')
def result():
    with CellEngine(workers=2) as pool:
        return tune(PERIOD, pool.run, **GRIDS)


def test_stages_run_in_the_papers_order_and_keep_the_cheapest(result):
    cells = result.cells
    policy, by_tau, by_rho = cells[:4], cells[4:6], cells[6:]
    assert [c.cell.controller for c in policy] == ['policy'] * 4
    assert [(c.cell.guide.window, c.cell.guide.quantile) for c in policy] == [
        (48, 0.3), (48, 0.5), (336, 0.3), (336, 0.5)]
    assert result.guide == min(policy, key=lambda c: c.cost).cell.guide
    # tau at the site's rho, then rho at the chosen tau (the cell already run is reused)
    assert [(c.cell.tau, c.cell.rho) for c in by_tau] == [(840.0, 0.3), (3360.0, 0.3)]
    assert result.tau == min(by_tau, key=lambda c: c.cost).cell.tau
    assert [(c.cell.tau, c.cell.rho) for c in by_rho] == [(result.tau, 0.1)]
    candidates = [*by_rho, *[c for c in by_tau if c.cell.tau == result.tau]]
    assert result.cost == min(c.cost for c in candidates)
    assert all(c.cell.guide == result.guide for c in [*by_tau, *by_rho])
    assert all(c.max_violation <= 1e-6 for c in cells)
    assert result.optimum <= result.cost <= result.grid_only


def test_tuning_is_deterministic_in_and_out_of_a_pool(result):
    again = tune(PERIOD, **GRIDS)          # in this process
    assert again == result


def test_rho_grid_follows_the_price_level_and_tuned_sections():
    assert rho_grid(np.array([-0.2, 0.1, 0.3]), (1.0, 2.0)) == (0.2, 0.4)
    result = tune(PERIOD, windows=(96,), quantiles=(0.4,), taus=(1680.0,), rhos=(0.3,))
    sections = tuned_sections(result, 'day_ahead')
    assert sections['pgmpc_node'] == {'p_bar_mode': 'trailing_quantile', 'p_bar_window': 96,
                                      'p_bar_quantile': 0.4, 'tau': 1680.0, 'rho': 0.3}
    assert sections['plant_sim_node'] == {'forecast': 'day_ahead'}
