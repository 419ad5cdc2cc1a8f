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

"""InProcessLoop: its own Context, the nodes spun, the run timed, everything torn down."""

import os

from pgmpc_ros.nodes.in_process import DISCOVERY_ENV, discovery_range, InProcessLoop
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
import pytest
from rclpy.node import Node
from std_msgs.msg import Float64


def test_a_loop_runs_its_plants_and_tears_everything_down(ros_isolated):
    taken = []
    with InProcessLoop(discovery='OFF') as loop:
        context = loop.context
        plant = loop.node(PlantSimNode, parameters={
            'steps': 3, 'command_timeout': 0.05, 'wait_for_controller': False})
        assert loop.executor.get_nodes() == [plant] and loop.nodes == [plant]
        timing = loop.run([plant], on_step=taken.append)
        assert timing.done and timing is loop.timing and taken == [0, 1, 2]
        assert 0.0 < timing.wall_s < 10.0 and timing.cpu_s > 0.0
    assert loop.context is None and not context.ok() and loop.nodes == []
    assert list(plant.publishers) == [] == list(plant.subscriptions)    # destroyed


def test_a_run_stops_at_its_timeout_unfinished(ros_isolated):
    with InProcessLoop(discovery='OFF') as loop:
        plant = loop.node(PlantSimNode, parameters={'steps': 3, 'command_timeout': 0.05})
        timing = loop.run([plant], timeout_s=0.3)     # no controller: the plant waits
        assert not timing.done and not plant.done and 0.3 <= timing.wall_s < 5.0


def test_background_nodes_answer_a_callback_that_waits_and_nodes_can_be_removed(ros_isolated):
    import threading
    got = threading.Event()
    with InProcessLoop(discovery='OFF') as loop:
        echo = loop.node(Node, 'echo', background=True)
        echo.create_subscription(Float64, '/question', lambda m: got.set(), 10)
        asker = loop.node(Node, 'asker')
        ask = asker.create_publisher(Float64, '/question', 10)
        assert loop.spin_until(lambda: ask.get_subscription_count() == 1, 5.0, 0.02)
        ask.publish(Float64(data=1.0))
        assert got.wait(5.0)      # taken by the background thread while this one waits
        assert echo not in loop.executor.get_nodes()
        assert loop.spinner(echo).pause()
        loop.remove(echo)
        assert loop.nodes == [asker] and list(echo.subscriptions) == []


def test_the_context_is_shut_down_when_the_body_raises(ros_isolated):
    with pytest.raises(RuntimeError, match='inside'):
        with InProcessLoop(discovery='OFF') as loop:
            node = loop.node(Node, 'n')
            node.create_publisher(Float64, '/x', 10)
            context = loop.context
            raise RuntimeError('inside')
    assert not context.ok() and list(node.publishers) == []


def test_discovery_range_is_set_only_while_the_context_starts(monkeypatch):
    monkeypatch.delenv(DISCOVERY_ENV, raising=False)
    with discovery_range(None):
        assert os.environ[DISCOVERY_ENV] == 'LOCALHOST'
    assert DISCOVERY_ENV not in os.environ
    monkeypatch.setenv(DISCOVERY_ENV, 'SUBNET')
    with discovery_range('OFF'):
        assert os.environ[DISCOVERY_ENV] == 'OFF'
    assert os.environ[DISCOVERY_ENV] == 'SUBNET'
    with discovery_range(None):
        assert os.environ[DISCOVERY_ENV] == 'SUBNET'
