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

"""
A market price file in the nodes: the ROS closed loop equals the core's in both forecast modes.

The plant reads an hourly file with negative prices (EUR/MWh, scaled), starts its clock at
the first step's real UNIX time and publishes what the controller may know; the controller
plans on it and the plant pays the realised price.
"""

import math

import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.energy.price_profile import DEFAULT_X0
from pgmpc_ros.energy.prices import load_price_series, parse_instant
from pgmpc_ros.energy.runs import run
from pgmpc_ros.energy.scenario import Scenario
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.spinning import make_executor, spin_until, stop_executor
import pytest
from rclpy.parameter import Parameter

STEPS = 40
SCALE = 0.01
#: 10:00 local time: the loop crosses the 13:00 publication of the next day's prices.
START = '2024-03-05T10:00:00+01:00'


def hourly_file(path):
    """Write four days of hourly prices in EUR/MWh, with a negative night each day."""
    rows = []
    for h in range(96):
        day, hour = divmod(h, 24)
        price = (1.0 + 0.3 * day) * (180.0 + 150.0 * math.sin(2 * math.pi * (hour - 8) / 24))
        price -= 120.0 * (hour < 5)
        rows.append(f'2024-03-0{4 + day}T{hour:02d}:00:00+01:00,{price:.2f}\n')
    path.write_text('timestamp,price_eur_per_mwh\n' + ''.join(rows))
    return path


def params(**values):
    """Return ``Parameter`` overrides."""
    return [Parameter(k, value=v) for k, v in values.items()]


@pytest.mark.parametrize('forecast', ['perfect', 'day_ahead'])
def test_market_file_loop_equals_core(ros_context, tmp_path, forecast):
    path = hourly_file(tmp_path / 'prices.csv')
    series = load_price_series(path, scale=SCALE, start=parse_instant(START))
    assert series.prices.min() < 0.0
    scenario = Scenario(prices=series.prices, x0=np.array(DEFAULT_X0), steps=STEPS,
                        start=series.start, forecast=forecast)
    forecaster = scenario.forecaster()
    realised = [np.array_equal(forecaster.window(k)[:, 0], series.prices[k:k + 49])
                for k in range(STEPS)]
    # day-ahead: before 13:00 the next day is a repetition of today, not the realised one
    assert all(realised) == (forecast == 'perfect')
    pgmpc = PgmpcNode(context=ros_context, parameter_overrides=params(use_sim_time=True))
    plant = PlantSimNode(context=ros_context, parameter_overrides=params(
        steps=STEPS, command_timeout=60.0, price_csv=str(path), price_scale=SCALE,
        price_start=START, forecast=forecast))
    nodes = [pgmpc, plant]
    executor = make_executor(ros_context)
    for node in nodes:
        executor.add_node(node)
    try:
        assert plant.origin_s == int(series.epoch_s(0))
        assert spin_until(executor, lambda: plant.done, timeout_s=120.0), 'loop did not finish'
    finally:
        stop_executor(executor, nodes)
    core = run('pgmpc', scenario)
    ros = plant.result()
    assert ros.missed == 0 and sum(ros.rejected.values()) == 0
    assert math.isclose(ros.total_cost, core.total_cost, rel_tol=1e-6, abs_tol=1e-9)
    np.testing.assert_allclose(ros.states, core.states, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ros.inputs, core.inputs, rtol=1e-9, atol=1e-9)
    # the plant paid the realised prices
    np.testing.assert_allclose(ros.stage_costs,
                               series.prices[:STEPS] * ros.inputs[:, :3].sum(axis=1),
                               rtol=0, atol=1e-9)
    # the stamps are the site's real time: step 0 at 10:00 local time
    assert conv.stamp_of_step(0, 1800.0, plant.origin_s) == (
        int(parse_instant(START).timestamp()), 0)
    assert interface.step_of_stamp(*conv.stamp_of_step(7, 1800.0, plant.origin_s), 1800.0,
                                   plant.origin_s) == 7
