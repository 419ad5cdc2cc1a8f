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

"""read_clock_raw: a node on sim time follows /clock read as bytes, as rclpy's would."""

import struct
import time

from builtin_interfaces.msg import Time
from pgmpc_ros import interface
from pgmpc_ros.nodes import conversions as conv, qos
from pgmpc_ros.nodes.bag_recorder_node import BagRecorderNode
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.policy_node import PolicyNode
from pgmpc_ros.nodes.sim_clock import read_clock_raw
from pgmpc_ros.nodes.spinning import spin_until
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

SIM_TIME = [Parameter('use_sim_time', value=True)]


def clock_subscriptions(node) -> list:
    return [sub for sub in node.subscriptions if sub.topic_name == interface.CLOCK]


@pytest.mark.parametrize('stamp', [(0, 0), (1800, 5), (2**31 - 1, 999_999_999), (-3, 7)])
def test_clock_stamp_reads_serialized_clocks(stamp):
    typed = serialize_message(Clock(clock=Time(sec=stamp[0], nanosec=stamp[1])))
    assert conv.clock_stamp(typed) == stamp
    assert conv.clock_stamp(conv.clock_cdr(stamp)) == stamp
    big_endian = b'\x00\x00\x00\x00' + struct.pack('>iI', *stamp)
    assert conv.clock_stamp(big_endian) == stamp


@pytest.mark.parametrize('data', [b'', b'\x00\x01\x00\x00\x01', b'not a clock'])
def test_clock_stamp_rejects_other_bytes(data):
    with pytest.raises(ValueError):
        conv.clock_stamp(data)


@pytest.fixture
def clock_rig(ros_context):
    """Yield ``(node on sim time, /clock publisher, executor)``, the publisher matched."""
    node = Node('follower', context=ros_context, parameter_overrides=SIM_TIME)
    source = Node('clock_source', context=ros_context)
    pub = source.create_publisher(Clock, interface.CLOCK, qos.CLOCK_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(source)
    assert spin_until(executor, lambda: pub.get_subscription_count() == 1, timeout_s=5.0,
                      period_s=0.02)
    try:
        yield node, pub, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        source.destroy_node()


def follows(node, executor, pub, message, stamp) -> bool:
    """Publish ``message`` until the node's clock reads ``stamp`` (best effort), or 3 s."""
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        pub.publish(message)
        if spin_until(executor, lambda: node.get_clock().now().seconds_nanoseconds() == stamp,
                      timeout_s=0.2, period_s=0.02):
            return True
    return False


def test_a_node_on_sim_time_follows_clock_read_raw(clock_rig):
    node, pub, executor = clock_rig
    assert read_clock_raw(node)
    assert read_clock_raw(node)            # a second call changes nothing
    subs = clock_subscriptions(node)
    assert len(subs) == 1 and subs[0].raw
    assert follows(node, executor, pub, Clock(clock=Time(sec=1800, nanosec=5)), (1800, 5))
    assert follows(node, executor, pub, conv.clock_cdr((3600, 0)), (3600, 0))
    assert node.get_clock().ros_time_is_active


def test_a_tick_it_cannot_hold_leaves_the_clock(clock_rig):
    node, pub, executor = clock_rig
    assert read_clock_raw(node)
    assert follows(node, executor, pub, conv.clock_cdr((1800, 0)), (1800, 0))
    for bad in (Clock(clock=Time(sec=-5, nanosec=0)), b'\x00\x01\x00\x00\x01'):
        pub.publish(bad)
        spin_until(executor, lambda: False, timeout_s=0.3, period_s=0.02)
        assert node.get_clock().now().seconds_nanoseconds() == (1800, 0)
    assert follows(node, executor, pub, conv.clock_cdr((5400, 0)), (5400, 0))


def test_use_sim_time_can_still_be_switched_at_runtime(clock_rig):
    node, pub, executor = clock_rig
    assert read_clock_raw(node)
    assert node.set_parameters([Parameter('use_sim_time', value=False)])[0].successful
    assert clock_subscriptions(node) == []
    assert abs(node.get_clock().now().nanoseconds * 1e-9 - time.time()) < 60.0
    assert node.set_parameters([Parameter('use_sim_time', value=True)])[0].successful
    assert len(clock_subscriptions(node)) == 1          # rclpy's own, typed
    assert follows(node, executor, pub, Clock(clock=Time(sec=7200, nanosec=0)), (7200, 0))


def test_a_node_on_wall_time_gets_no_clock_subscription(ros_context):
    node = Node('wall', context=ros_context)
    try:
        assert not read_clock_raw(node)
        assert clock_subscriptions(node) == []
    finally:
        node.destroy_node()


@pytest.mark.parametrize('cls', [PgmpcNode, PlantSimNode, PolicyNode, BagRecorderNode])
def test_the_package_nodes_on_sim_time_read_clock_raw(ros_context, tmp_path, cls):
    kwargs = {'bag_dir': str(tmp_path / 'bag')} if cls is BagRecorderNode else {}
    node = cls(context=ros_context, parameter_overrides=SIM_TIME, **kwargs)
    try:
        clocks = clock_subscriptions(node)
        # the recorder also records /clock (a raw subscription of its own)
        assert len(clocks) == (2 if cls is BagRecorderNode else 1)
        assert all(sub.raw for sub in clocks)
    finally:
        node.destroy_node()


def test_use_sim_time_for_the_whole_process_reaches_the_controller_not_its_policy_client(
        ros_isolated):
    import rclpy
    from rclpy.context import Context
    context = Context()
    rclpy.init(args=['--ros-args', '-p', 'use_sim_time:=true'], context=context)
    node = None
    try:
        node = PgmpcNode(context=context,
                         parameter_overrides=[Parameter('policy_source', value='topic')])
        assert node.get_parameter('use_sim_time').value
        clocks = clock_subscriptions(node)
        assert len(clocks) == 1 and clocks[0].raw
        client = node._policy_client
        assert not client.get_parameter('use_sim_time').value
        assert clock_subscriptions(client) == []
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
