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

"""The nodes on sim time follow the plant's ``/clock`` through rclpy's own time source."""

from pgmpc_ros import interface
from pgmpc_ros.nodes import conversions as conv, qos
from pgmpc_ros.nodes.bag_recorder_node import BagRecorderNode
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.policy_node import PolicyNode
import pytest
from rclpy.node import Node
from rosgraph_msgs.msg import Clock


def clock_subscriptions(node) -> list:
    return [sub for sub in node.subscriptions if sub.topic_name == interface.CLOCK]


@pytest.mark.parametrize('cls', [PgmpcNode, PlantSimNode, PolicyNode, BagRecorderNode])
def test_the_package_nodes_on_sim_time_follow_clock(ros_isolated, tmp_path, cls):
    args = (str(tmp_path / 'bag'),) if cls is BagRecorderNode else ()
    with InProcessLoop(discovery='OFF') as loop:
        node = loop.node(cls, *args, parameters={'use_sim_time': True})
        source = loop.node(Node, 'clock_source')
        pub = source.create_publisher(Clock, interface.CLOCK, qos.CLOCK_QOS)
        assert loop.spin_until(lambda: pub.get_subscription_count() >= 1, 5.0, 0.02)
        for stamp in ((1800, 5), (3600, 0)):
            pub.publish(conv.clock_msg(stamp))
            assert loop.spin_until(
                lambda: node.get_clock().now().seconds_nanoseconds() == stamp, 5.0, 0.02)
        assert node.get_clock().ros_time_is_active
        # the time source's subscription; the recorder also records /clock
        assert len(clock_subscriptions(node)) == (2 if cls is BagRecorderNode else 1)


def test_use_sim_time_for_the_whole_process_reaches_the_controller_not_its_policy_client(
        ros_isolated):
    with InProcessLoop(discovery='OFF', args=['--ros-args', '-p', 'use_sim_time:=true']) as loop:
        node = loop.node(PgmpcNode, parameters={'policy_source': 'topic'})
        assert node.get_parameter('use_sim_time').value
        assert len(clock_subscriptions(node)) == 1
        client = node._policy_client
        assert not client.get_parameter('use_sim_time').value
        assert clock_subscriptions(client) == []
