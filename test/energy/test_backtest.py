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

"""Backtests on the shipped Belgian prices: monthly figures, capture, local-time months."""

from datetime import datetime, timedelta, timezone
from zoneinfo import ZoneInfo

import numpy as np
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.energy.backtest import (backtest, capture, market_period, month_slices,
                                       report_json)
from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.model import EnergyParams
from pgmpc_ros.energy.prices import load_price_series
from pgmpc_ros.energy.shipped import config_file, MARKET_EXCERPT
from pgmpc_ros.energy.site_config import SiteConfig
import pytest

BRUSSELS = ZoneInfo('Europe/Brussels')
SERIES = load_price_series(config_file(MARKET_EXCERPT), scale=0.001)
GUIDE = {'pgmpc_node': {'p_bar_mode': 'trailing_quantile', 'p_bar_window': 336,
                        'p_bar_quantile': 0.45}}
SITE = SiteConfig(params=EnergyParams(), x0=(0.0, 0.0), forecast='day_ahead',
                  terminal=TerminalIngredients(1680.0, 0.2), sections=GUIDE)


def local(text: str) -> datetime:
    return datetime.fromisoformat(text)


def test_shipped_excerpt_is_the_first_half_of_2023_with_negative_prices():
    assert SERIES.start == local('2023-01-01T00:00:00+01:00')
    assert SERIES.steps == 2 * 4343 and SERIES.dt_s == 1800.0
    assert SERIES.prices.min() < 0.0
    readme = config_file('be_day_ahead_excerpt.md').read_text()
    assert 'Source: ENTSO-E Transparency Platform' in readme


def test_months_split_in_local_time():
    # Local midnight of 1 April is 22:00 UTC: a UTC split would put 4 more steps in March.
    period = market_period(SERIES, SITE, local('2023-03-31T20:00:00+02:00'),
                           local('2023-04-01T04:00:00+02:00'))
    months = period.months()
    assert months == ('2023-03',) * 8 + ('2023-04',) * 8
    assert month_slices(months) == {'2023-03': slice(0, 8), '2023-04': slice(8, 16)}
    with pytest.raises(ValueError, match='not contiguous'):
        month_slices(['2023-03', '2023-04', '2023-03'])


def test_capture_equals_its_definition_per_month_and_in_total():
    start, end = local('2023-01-30T00:00:00+01:00'), local('2023-02-02T00:00:00+01:00')
    period = market_period(SERIES, SITE, start, end)
    assert period.history.size == 2 * 24 * 29     # the prices before the period
    report = backtest(period)
    prices = SERIES.prices[2 * 24 * 29:2 * 24 * 32]
    assert np.array_equal(period.prices, prices)
    # the month of each step from its UTC instant, independently of the code under test
    months = np.array([(start + timedelta(minutes=30 * k)).astimezone(BRUSSELS)
                       .strftime('%Y-%m') for k in range(prices.size)])
    assert [m.label for m in report.months] == ['2023-01', '2023-02']
    for figures in [*report.months, report.total]:
        mask = np.ones(prices.size, bool) if figures.label == 'total' \
            else months == figures.label
        grid = float(np.sum(prices[mask]) * 40.0)
        best = float(np.sum(report.optimum.stage_costs[mask]))
        assert figures.grid_only == pytest.approx(grid, rel=1e-12)
        assert figures.optimum == pytest.approx(best, rel=1e-12)
        for name, f in figures.controllers.items():
            cost = float(np.sum(report.runs[name].stage_costs[mask]))
            assert f.cost == pytest.approx(cost, rel=1e-12)
            assert f.capture == pytest.approx((grid - cost) / (grid - best), rel=1e-12)
            assert f.capture == capture(figures.grid_only, f.cost, figures.optimum)
            assert f.max_violation <= 1e-6
    total = report.total
    assert total.optimum <= min(f.cost for f in total.controllers.values()) + 1e-6
    assert sum(m.grid_only for m in report.months) == pytest.approx(total.grid_only)
    record = report_json(report)
    assert list(record) == ['months', 'total']
    assert list(record['months'][0]) == ['month', 'grid_only', 'optimum', 'pgmpc', 'mpc',
                                         'policy']
    assert list(record['total']) == ['grid_only', 'optimum', 'pgmpc', 'mpc', 'policy']
    assert list(record['total']['pgmpc']) == ['cost', 'capture', 'max_violation']


def test_capture_is_meaningful_with_negative_costs():
    # grid only earns 10, the optimum earns 30: a controller earning 20 captured half
    assert capture(-10.0, -20.0, -30.0) == pytest.approx(0.5)
    assert capture(100.0, 100.0, 40.0) == 0.0
    assert np.isnan(capture(5.0, 5.0, 5.0))


def test_periods_off_the_grid_or_without_a_full_window_are_errors():
    with pytest.raises(ScenarioError, match='--start .* is not a step'):
        market_period(SERIES, SITE, local('2023-01-01T00:10:00+01:00'))
    with pytest.raises(ScenarioError, match='no step with a full window'):
        market_period(SERIES, SITE, SERIES.instant(SERIES.steps - 10))
    # the end of the file shortens the period to the steps with a full window
    tail = market_period(SERIES, SITE, SERIES.instant(SERIES.steps - 60))
    assert tail.scenario.steps == 60 - SITE.N
    assert tail.scenario.start == SERIES.instant(SERIES.steps - 60).astimezone(timezone.utc)
