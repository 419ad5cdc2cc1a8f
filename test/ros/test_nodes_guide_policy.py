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

"""The nodes run the tuned parameter file; the trailing-quantile policy's node parameters."""

import argparse
from datetime import datetime

import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.cli import tune as tune_cli
from pgmpc_ros.core.problem import TerminalIngredients
from pgmpc_ros.energy.backtest import market_period
from pgmpc_ros.energy.model import EnergyParams
from pgmpc_ros.energy.policies import TrailingQuantilePolicy
from pgmpc_ros.energy.prices import load_price_series
from pgmpc_ros.energy.shipped import config_file, MARKET_EXCERPT
from pgmpc_ros.energy.site_config import SiteConfig
from pgmpc_ros.energy.tuning import tune
from pgmpc_ros.nodes.parameters import NodeConfigError
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.policy_node import PolicyNode
import pytest
from rclpy.parameter import Parameter
import yaml

NODE_CLASSES = {'plant_sim_node': PlantSimNode, 'pgmpc_node': PgmpcNode,
                'policy_node': PolicyNode}


@pytest.fixture(scope='module')
def tuned_file(tmp_path_factory):
    series = load_price_series(config_file(MARKET_EXCERPT), scale=0.001)
    site = SiteConfig(params=EnergyParams(), x0=(0.0, 0.0), forecast='day_ahead',
                      terminal=TerminalIngredients(1680.0, 0.3))
    period = market_period(series, site, datetime.fromisoformat('2023-02-06T00:00:00+01:00'),
                           datetime.fromisoformat('2023-02-07T00:00:00+01:00'))
    result = tune(period, windows=(96,), quantiles=(0.35, 0.5),
                  taus=(840.0,), rhos=(0.3,))
    out = tmp_path_factory.mktemp('tuned') / 'tuned.yaml'
    ns = argparse.Namespace(prices=str(config_file(MARKET_EXCERPT)), price_scale=0.001,
                            output=str(out))
    tune_cli.write_tuned(ns, None, period, result)
    return out, result


def overrides(path, node: str):
    data = yaml.safe_load(path.read_text())
    section = data[f'/**/{node}']['ros__parameters']
    return [Parameter(name, value=value) for name, value in section.items()]


def test_the_tuned_file_starts_the_three_nodes(ros_context, tuned_file):
    path, result = tuned_file
    started = {}
    try:
        for name, cls in NODE_CLASSES.items():
            started[name] = cls(context=ros_context, parameter_overrides=overrides(path, name))
        controller = started['pgmpc_node']
        assert isinstance(controller.policy, TrailingQuantilePolicy)
        assert (controller.policy.window, controller.policy.quantile) == (
            result.guide.window, result.guide.quantile)
        assert (controller.terminal.tau, controller.terminal.rho) == (result.tau, result.rho)
        assert started['policy_node'].get_parameter('p_bar_mode').value == 'fixed'
    finally:
        for node in started.values():
            node.destroy_node()


def test_trailing_quantile_runs_in_every_mode_of_the_nodes(ros_context):
    trailing = [Parameter('p_bar_mode', value='trailing_quantile'),
                Parameter('p_bar_window', value=48), Parameter('p_bar_quantile', value=0.5)]
    with pytest.raises(NodeConfigError, match='p_bar_mode must be one of'):
        PgmpcNode(context=ros_context,
                  parameter_overrides=[Parameter('p_bar_mode', value='adaptive')])
    topic = Parameter('policy_source', value='topic')
    nodes = [PgmpcNode(context=ros_context, parameter_overrides=[*trailing, topic])]
    try:
        for mode in ('guide', 'control'):
            given = [*trailing, Parameter('mode', value=mode)]
            nodes.append(PolicyNode(context=ros_context, parameter_overrides=given))
            policy = nodes[-1].policy
            assert isinstance(policy, TrailingQuantilePolicy)
            assert policy.window == 48 and policy.quantile == 0.5
            assert np.isfinite(policy.p_bar)
        # mode guide hears the step prices on the forecast topic
        topics = {sub.topic_name for sub in nodes[1].subscriptions}
        assert interface.PRICE_FORECAST in topics, topics
    finally:
        for node in nodes:
            node.destroy_node()


def test_mode_guide_answers_a_query_with_the_threshold_of_its_step(ros_context):
    from pgmpc_ros.nodes import conversions as conv
    trailing = [Parameter('p_bar_mode', value='trailing_quantile'),
                Parameter('p_bar_window', value=2), Parameter('p_bar_quantile', value=0.5)]
    node = PolicyNode(context=ros_context, parameter_overrides=trailing)
    answers = []
    node._answer_pub.publish = answers.append
    x, w = np.array([100.0, 5000.0]), np.array([0.15])
    try:
        forecast = [conv.vector_msg([p, 9.0, 9.0], (1800 * k, 0)) for k, p in
                    enumerate([0.1, 0.3, 0.5])]
        node._on_guide_forecast(forecast[0])
        # the query of step 1 comes before step 1's forecast: it waits for p(1)
        node._on_query(conv.query_msg(x, w, (1800, 0), 'q1'))
        assert answers == [] and node.policy.p_bar == 0.1
        node._on_guide_forecast(forecast[1])
        assert [a.header.frame_id for a in answers] == ['q1'] and node.policy.p_bar == 0.2
        # the rollout price 0.15 is below p_bar(1) = 0.2 (not below p_bar(0) = 0.1): charge
        np.testing.assert_array_equal(conv.vector_of(answers[0]), [40.0, 0.0, 50.0, 0.0, 0.0])
        node._on_guide_forecast(forecast[1])            # the same step again: heard once
        assert node.policy.p_bar == 0.2
        node._on_query(conv.query_msg(x, w, (0, 0), 'late'))   # waits, then has passed
        node._on_guide_forecast(forecast[2])
        assert node.policy.p_bar == 0.4 and len(answers) == 1 and node.ignored == 1
    finally:
        node.destroy_node()
