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
A price file with a ``demand`` column in the nodes: the ROS closed loop equals the core's.

The plant meets each step's demand ``e(k)`` and publishes ``e(k..k+N)`` in the forecast's
``effort``; pgmpc_node and policy_node plan and answer with ``demand: true``. A forecast or
query of the other form is rejected with the reason.
"""

import math

import demand_files
import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.energy.model import energy_ocp, EnergyParams
from pgmpc_ros.energy.prices import load_price_series
from pgmpc_ros.energy.runs import run
from pgmpc_ros.energy.scenario import Scenario
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.policy_node import PolicyNode
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

STEPS = 30
N = 12
X0 = [1200.0, 6720.0]


def write_demand_file(path, days: int = 2):
    """Write half-hour rows of timestamp, price and demand; return the path."""
    demand_files.write_demand_file(path, 48 * days, seed=11)
    return path


@pytest.fixture
def demand_file(tmp_path):
    """Return a two-day demand file and its series."""
    path = write_demand_file(tmp_path / 'demand.csv')
    return path, load_price_series(path)


def run_ros(path, controller: str, policy_source: str, forecast: str):
    """Run the plant on ``path`` with pgmpc_node (or policy_node in control); return the plant."""
    with InProcessLoop(discovery='OFF') as loop:
        if controller != 'policy':
            loop.node(PgmpcNode, parameters={
                'controller': controller, 'policy_source': policy_source, 'demand': True,
                'horizon': N, 'use_sim_time': True})
        loop.node(PolicyNode, parameters={
            'mode': 'control' if controller == 'policy' else 'guide', 'demand': True,
            'use_sim_time': True}, background=policy_source == 'topic')
        plant = loop.node(PlantSimNode, parameters={
            'steps': STEPS, 'horizon': N + 1, 'command_timeout': 60.0, 'price_csv': str(path),
            'forecast': forecast})
        assert loop.run([plant], timeout_s=120.0).done, 'loop did not finish'
    return plant


@pytest.mark.parametrize('controller, policy_source, forecast', [
    ('pgmpc', 'inline', 'perfect'), ('pgmpc', 'topic', 'perfect'),
    ('pgmpc', 'inline', 'day_ahead'), ('mpc', 'inline', 'perfect'),
    ('policy', 'inline', 'perfect')])
def test_demand_loop_equals_the_core(ros_isolated, demand_file, controller, policy_source,
                                     forecast):
    path, series = demand_file
    plant = run_ros(path, controller, policy_source, forecast)
    scenario = Scenario(prices=series.prices, x0=np.array(X0), steps=STEPS, N=N,
                        start=series.start, forecast=forecast, demand=series.demand)
    core = run(controller, scenario)
    ros = plant.result()
    assert ros.missed == 0 and sum(ros.rejected.values()) == 0
    assert math.isclose(ros.total_cost, core.total_cost, rel_tol=1e-9, abs_tol=1e-9)
    np.testing.assert_allclose(ros.states, core.states, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ros.inputs, core.inputs, rtol=1e-9, atol=1e-9)
    # every command met its own step's demand, which is not e_ref
    met = ros.inputs[:, 0] + ros.inputs[:, 3] + ros.inputs[:, 4]
    np.testing.assert_allclose(met, series.demand[:STEPS], rtol=0, atol=1e-6)
    assert np.ptp(series.demand[:STEPS]) > 10.0


def test_plant_publishes_the_demand_and_checks_each_step_balance(ros_isolated, demand_file):
    path, series = demand_file
    e = series.demand
    forecasts = []
    with InProcessLoop(discovery='OFF') as loop:
        plant = loop.node(PlantSimNode, parameters={
            'steps': 2, 'horizon': N + 1, 'price_csv': str(path), 'command_timeout': 30.0,
            'wait_for_controller': False})
        sender = loop.node(Node, 'commander')
        sender.create_subscription(JointState, interface.PRICE_FORECAST, forecasts.append,
                                   qos.FORECAST_QOS)
        pub = sender.create_publisher(JointState, interface.COMMAND, qos.COMMAND_QOS)
        assert loop.spin_until(lambda: pub.get_subscription_count() > 0 and forecasts, 10.0)
        # step 0: meets e_ref, not the step's demand e(0): rejected, grid-only applied
        pub.publish(conv.command_msg(np.array([40.0, 0.0, 0.0, 0.0, 0.0]),
                                     conv.stamp_of_step(0, 1800.0, plant.origin_s)))
        assert loop.spin_until(lambda: plant.k == 1, 10.0)
        # step 1: meets e(1) from both sources: accepted
        valid = np.array([e[1] - 5.0, 0.0, 0.0, 3.0, 2.0])
        pub.publish(conv.command_msg(valid, conv.stamp_of_step(1, 1800.0, plant.origin_s)))
        assert loop.spin_until(lambda: plant.done, 10.0)
    run = plant.result()
    assert run.rejected['balance'] == 1 and sum(run.rejected.values()) == 1
    np.testing.assert_array_equal(run.inputs, [[e[0], 0.0, 0.0, 0.0, 0.0], valid])
    ocp = energy_ocp(EnergyParams(), N, demand=True)
    assert run.stage_costs[0] == ocp.l(np.array(X0), run.inputs[0], series.w[0])
    # the forecast of step 0: prices in position, demands in effort
    first = forecasts[0]
    np.testing.assert_array_equal(first.position, series.prices[:N + 1])
    np.testing.assert_array_equal(first.effort, e[:N + 1])


def _forecast_bytes(prices, demand, step: int = 0):
    return serialize_message(conv.forecast_msg(prices, conv.stamp_of_step(step, 1800.0),
                                               demand))


@pytest.mark.parametrize('demand, kind, prices, effort, words', [
    (True, 'forecast_demand', np.full(N + 1, 1.0), None, 'carries no demand'),
    (False, 'forecast_demand', np.full(N + 1, 1.0), np.full(N + 1, 30.0), 'carries 13 demands'),
    (True, 'forecast_demand', np.full(N + 1, 1.0), np.full(N, 30.0), '12 demands (effort) for 13'),
    (True, 'forecast_finite', np.full(N + 1, 1.0),
     np.r_[np.full(4, 30.0), np.nan, np.full(N - 4, 30.0)], 'row 4 is not finite'),
])
def test_pgmpc_node_rejects_a_forecast_of_the_other_demand_form(
        ros_context, demand, kind, prices, effort, words):
    node = PgmpcNode(context=ros_context, parameter_overrides=[
        Parameter('demand', value=demand), Parameter('horizon', value=N)])
    try:
        node._on_forecast(_forecast_bytes(prices, effort))
        assert node.gate.counts[kind] == 1 and node.gate.rejected == 1
        assert words in node.gate.last_reason
        assert node.status_counters().as_dict()[f'rejected_{kind}'] == 1
        assert node._pairs.forecast_before(conv.stamp_of_step(1, 1800.0)) is None
        # the form it plans with is taken: (p, e) rows with demand
        good = np.full(N + 1, 30.0) if demand else None
        node._on_forecast(_forecast_bytes(prices, good))
        assert node.gate.rejected == 1
        held = node._pairs.forecast_before(conv.stamp_of_step(1, 1800.0))[1]
        assert held.reshape(-1, node.ocp.n_w).shape == (N + 1, 2 if demand else 1)
    finally:
        node.destroy_node()


def test_policy_node_answers_only_queries_of_its_demand_form(ros_context):
    nodes = [PolicyNode(context=ros_context, parameter_overrides=[
        Parameter('demand', value=demand)]) for demand in (True, False)]
    with_demand, without = nodes
    answers = {id(node): [] for node in nodes}
    for node in nodes:
        node._answer_pub.publish = answers[id(node)].append
    x = np.array([1200.0, 6720.0])
    try:
        # a demand 25 and a price above p_bar: the large battery covers the step's demand
        with_demand._on_query(conv.query_msg(x, np.array([3.0, 25.0]), (0, 0), 'q-e'))
        with_demand._on_query(conv.query_msg(x, np.array([3.0]), (0, 0), 'q-p'))
        without._on_query(conv.query_msg(x, np.array([3.0, 25.0]), (0, 0), 'q-e'))
        without._on_query(conv.query_msg(x, np.array([3.0]), (0, 0), 'q-p'))
        assert [a.header.frame_id for a in answers[id(with_demand)]] == ['q-e']
        assert [a.header.frame_id for a in answers[id(without)]] == ['q-p']
        np.testing.assert_array_equal(conv.vector_of(answers[id(with_demand)][0]),
                                      [0.0, 0.0, 0.0, 0.0, 25.0])
        np.testing.assert_array_equal(conv.vector_of(answers[id(without)][0]),
                                      [0.0, 0.0, 0.0, 0.0, 40.0])
        assert with_demand.ignored == 1 and without.ignored == 1
    finally:
        for node in nodes:
            node.destroy_node()


def test_a_forecast_without_demand_is_the_prices_alone():
    """No demand: ``effort`` stays empty, the bytes are those of the prices' vector."""
    prices = np.linspace(-0.5, 2.0, N + 1)
    stamp = conv.stamp_of_step(3, 1800.0)
    plain = conv.forecast_msg(prices, stamp)
    assert len(plain.effort) == 0
    assert serialize_message(plain) == serialize_message(conv.vector_msg(prices, stamp))
    reused = conv.ReusedVector()(prices, stamp)
    assert serialize_message(reused) == serialize_message(plain)
    demand = np.linspace(10.0, 90.0, N + 1)
    got_stamp, w = conv.stamped_forecast(serialize_message(conv.forecast_msg(prices, stamp,
                                                                             demand)), True)
    assert got_stamp == stamp
    np.testing.assert_array_equal(w.reshape(-1, 2), np.column_stack([prices, demand]))
