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

"""Day-ahead forecasts: the 13:00 publication rule, hour-for-hour repetition, closed loops."""

from datetime import datetime, timedelta, timezone

import numpy as np
from pgmpc_ros.energy.errors import ScenarioError
from pgmpc_ros.energy.forecast import (forecast_mode, forecast_prices, Forecaster,
                                       known_until, OnForecast, time_zone)
from pgmpc_ros.energy.model import EnergyParams
from pgmpc_ros.energy.prices import parse_instant, PriceSeries
from pgmpc_ros.energy.runs import on_forecast, run, scenario_controller
from pgmpc_ros.energy.scenario import Scenario
import pytest

BRUSSELS = time_zone('Europe/Brussels')
#: Local midnight of a winter day (UTC+1) in Brussels.
MIDNIGHT = datetime(2024, 1, 10, tzinfo=timezone(timedelta(hours=1)))


def series_from(start, days, dt_s=1800.0):
    steps = int(days * 86400 / dt_s)
    return PriceSeries(start, dt_s, np.arange(steps, dtype=float))


def test_prices_of_the_next_day_are_known_from_13_00_local_time():
    series = series_from(MIDNIGHT, 3)
    forecaster = Forecaster(series, 48, 'day_ahead')
    at_1230, at_1300 = 25, 26
    assert series.instant(at_1230).astimezone(BRUSSELS).strftime('%H:%M') == '12:30'
    assert forecaster.known_end(at_1230) == 48         # to the end of day D
    assert forecaster.known_end(at_1300) == 96         # to the end of day D + 1
    window = forecast_prices(series, at_1230, 48, 'day-ahead')
    # steps 25..47 are known; 48..73 repeat day D hour for hour: step 48 + m shows step m
    np.testing.assert_array_equal(window[:23], np.arange(25, 48))
    np.testing.assert_array_equal(window[23:], np.arange(0, 26))
    np.testing.assert_array_equal(forecast_prices(series, at_1300, 48, 'day_ahead'),
                                  np.arange(26, 75))


def test_beyond_the_known_days_the_last_known_day_repeats():
    series = series_from(MIDNIGHT, 4)
    forecaster = Forecaster(series, 96, 'day_ahead')
    k = 30                                              # 15:00 of day D: known to D + 1
    idx = forecaster.indices(k)
    np.testing.assert_array_equal(idx[:66], np.arange(30, 96))
    np.testing.assert_array_equal(idx[66:], np.arange(48, 79))   # day D + 2 shows D + 1


def test_perfect_forecast_is_the_realised_window():
    series = series_from(MIDNIGHT, 2)
    forecaster = Forecaster(series, 48, 'perfect')
    assert forecaster.steps == 96 - 48
    np.testing.assert_array_equal(forecaster.window(10)[:, 0], np.arange(10, 59))
    with pytest.raises(ScenarioError, match='no window of 49 rows'):
        forecaster.window(48)


def test_known_until_crosses_daylight_saving_in_utc():
    before = parse_instant('2022-03-26T12:59:00+01:00')
    after = parse_instant('2022-03-26T13:00:00+01:00')
    assert known_until(before, BRUSSELS) == parse_instant('2022-03-27T00:00:00+01:00')
    # the 23-hour day 2022-03-27 ends at local midnight in summer time
    assert known_until(after, BRUSSELS) == parse_instant('2022-03-28T00:00:00+02:00')
    assert known_until(after, BRUSSELS) - known_until(before, BRUSSELS) == timedelta(hours=23)


def test_the_day_after_a_25_hour_day_repeats_it_by_wall_clock_time():
    # 2022-10-30 has 25 hours; at 13:00 on 10-29 both days are known, 10-31 repeats 10-30
    start = parse_instant('2022-10-29T00:00:00+02:00')
    series = series_from(start, 3 + 1 / 24)
    forecaster = Forecaster(series, 96, 'day_ahead')
    k = 26                                              # 13:00 on 10-29
    idx = forecaster.indices(k)
    first_unknown = forecaster.known_end(k)
    assert first_unknown == 48 + 50                     # 10-29 (48 steps), 10-30 (50)
    local = [series.instant(i).astimezone(BRUSSELS) for i in range(series.steps)]
    for j in range(first_unknown - k, 97):
        target, shown = local[k + j], local[idx[j]]
        assert shown.date().isoformat() == '2022-10-30'
        assert (shown.hour, shown.minute) == (target.hour, target.minute)


def test_modes_and_zones_are_checked():
    assert forecast_mode('day-ahead') == 'day_ahead' and forecast_mode('Perfect') == 'perfect'
    with pytest.raises(ScenarioError, match='perfect or day-ahead'):
        forecast_mode('oracle')
    with pytest.raises(ScenarioError, match='unknown time zone'):
        time_zone('Mars/Olympus')
    with pytest.raises(ScenarioError, match='horizon'):
        Forecaster(series_from(MIDNIGHT, 1), -1)


def negative_price_scenario(forecast):
    """Four days of a daily cycle at a changing level, a night below zero each day."""
    k = np.arange(4 * 48 + 48)
    level = 1.0 + 0.4 * (k // 48 % 3)
    prices = level * (1.5 + 1.2 * np.sin(2 * np.pi * (k - 14) / 48)) - 1.2 * (k % 48 < 8)
    assert prices.min() < 0.0
    return Scenario(prices=prices, x0=[1200.0, 6720.0], steps=4 * 48, start=MIDNIGHT,
                    forecast=forecast, params=EnergyParams(p_bar=1.0))


@pytest.mark.parametrize('forecast', ['perfect', 'day_ahead'])
def test_closed_loops_on_negative_prices_are_feasible_and_pay_realised_prices(forecast):
    scenario = negative_price_scenario(forecast)
    for name in ('pgmpc', 'mpc', 'policy'):
        result = run(name, scenario)
        assert result.max_violation <= 1e-6
        realised = scenario.prices[:scenario.steps] * result.inputs[:, :3].sum(axis=1)
        np.testing.assert_allclose(result.stage_costs, realised, rtol=0, atol=1e-9)


def test_day_ahead_controllers_plan_on_the_forecast():
    scenario = negative_price_scenario('day_ahead')
    controller = on_forecast(scenario_controller('mpc', scenario), scenario)
    assert isinstance(controller, OnForecast)
    assert on_forecast(controller.controller, scenario.replace(forecast='perfect')) is \
        controller.controller
    perfect = run('mpc', scenario.replace(forecast='perfect'))
    ahead = run('mpc', scenario)
    # the forecasts differ from the realised prices after the publication: so do the plans
    assert not np.allclose(perfect.inputs, ahead.inputs)
    optimum = run('optimum', scenario)
    assert optimum.total_cost <= min(perfect.total_cost, ahead.total_cost) + 1e-6
