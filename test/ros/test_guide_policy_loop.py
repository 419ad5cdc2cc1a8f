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

"""The trailing-quantile guide policy in the nodes: the ROS closed loop equals the core's."""

import math

import numpy as np
from pgmpc_ros.energy.backtest import closed_loop, Period
from pgmpc_ros.energy.policies import GuideSettings
from pgmpc_ros.energy.price_profile import DEFAULT_X0
from pgmpc_ros.energy.prices import load_price_series, parse_instant
from pgmpc_ros.energy.runs import run
from pgmpc_ros.energy.scenario import default_scenario, Scenario
from pgmpc_ros.energy.shipped import config_file, MARKET_EXCERPT
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.policy_node import PolicyNode
from pgmpc_ros.nodes.spinning import make_executor, spin_until, stop_executor
from rclpy.parameter import Parameter

STEPS = 40
#: 10:00 local time: the loop crosses the 13:00 publication of the next day's prices.
START = '2023-02-06T10:00:00+01:00'
GUIDE = GuideSettings('trailing_quantile', 12, 0.4)


def test_trailing_quantile_loop_equals_the_backtest(ros_context):
    path = config_file(MARKET_EXCERPT)
    series = load_price_series(path, scale=0.001, start=parse_instant(START))
    scenario = Scenario(prices=series.prices, x0=np.array(DEFAULT_X0), steps=STEPS,
                        start=series.start, forecast='day_ahead')
    pgmpc = PgmpcNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('p_bar_mode', value=GUIDE.mode),
        Parameter('p_bar_window', value=GUIDE.window),
        Parameter('p_bar_quantile', value=GUIDE.quantile)])
    plant = PlantSimNode(context=ros_context, parameter_overrides=[
        Parameter('steps', value=STEPS), Parameter('command_timeout', value=60.0),
        Parameter('price_csv', value=str(path)), Parameter('price_scale', value=0.001),
        Parameter('price_start', value=START), Parameter('forecast', value='day_ahead')])
    nodes = [pgmpc, plant]
    executor = make_executor(ros_context)
    for node in nodes:
        executor.add_node(node)
    try:
        assert spin_until(executor, lambda: plant.done, timeout_s=120.0), 'loop did not finish'
    finally:
        stop_executor(executor, nodes)
    core = closed_loop('pgmpc', Period(scenario.replace(guide=GUIDE)))
    ros = plant.result()
    assert ros.missed == 0 and sum(ros.rejected.values()) == 0
    # the node's threshold followed the prices it heard: the last 12 realised ones
    assert pgmpc.policy.p_bar == np.quantile(series.prices[STEPS - 12:STEPS], 0.4)
    assert math.isclose(ros.total_cost, core.total_cost, rel_tol=1e-6, abs_tol=1e-9)
    np.testing.assert_allclose(ros.states, core.states, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ros.inputs, core.inputs, rtol=1e-9, atol=1e-9)


def test_trailing_quantile_over_the_policy_topic_equals_the_core_loop(ros_isolated):
    """policy_node (mode guide) hears each step's price on the forecast topic, answers causally."""
    from test_nodes_loop import assert_matches_core
    steps = 48
    scenario = default_scenario(steps=steps).replace(guide=GUIDE)
    trailing = {'p_bar_mode': GUIDE.mode, 'p_bar_window': GUIDE.window,
                'p_bar_quantile': GUIDE.quantile}
    with InProcessLoop(discovery='OFF') as loop:
        pgmpc = loop.node(PgmpcNode, parameters={'policy_source': 'topic', 'use_sim_time': True,
                                                 **trailing})
        policy = loop.node(PolicyNode, parameters={'mode': 'guide', **trailing},
                           background=True)
        plant = loop.node(PlantSimNode, parameters={'steps': steps, 'command_timeout': 60.0})
        assert loop.run([plant], timeout_s=120.0).done, 'loop did not finish'
    core = assert_matches_core(scenario, plant, 'pgmpc')
    assert policy.ignored == 0 and policy.answered == pgmpc.topic_policy.queries >= 2 * steps
    # the threshold of the last step: the quantile of the last 12 realised prices
    assert policy.policy.p_bar == np.quantile(scenario.prices[steps - 12:steps], 0.4)
    fixed = run('pgmpc', scenario.replace(guide=GuideSettings()))
    assert not math.isclose(core.total_cost, fixed.total_cost, rel_tol=1e-6)
