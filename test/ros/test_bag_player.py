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
bag_player_node: a recording drives a controller.

The golden bag played in lockstep into a ``pgmpc_node`` gets back the recorded commands
(as ``pgmpc_replay`` finds them), also as a rosbag2 recording of a site (no ``/clock``,
messages logged at receive time, sqlite3); rate mode publishes every message, in order,
not faster than the recorded pace; each topic is offered with its recorded QoS.
"""

import importlib.util
from pathlib import Path
import sys
import time

from node_processes import finish, node_process
import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.cli.replay import DEFAULT_ATOL, DEFAULT_RTOL, read_recording
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.bag_player_node import BagPlayerNode, main, played_qos, read_frames
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.parameters import NodeConfigError
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.rosbag2 import StoragePlugin
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState


def _replay_tests():
    """Return test/cli/test_replay.py (its golden bag and its rosbag2-style recordings)."""
    if 'test_replay' in sys.modules:
        return sys.modules['test_replay']
    path = Path(__file__).resolve().parents[1] / 'cli' / 'test_replay.py'
    spec = importlib.util.spec_from_file_location('test_replay', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    sys.modules['test_replay'] = module
    return module


GOLDEN = _replay_tests().GOLDEN
rosbag2_style = _replay_tests().rosbag2_style


def _player_commands_match(player, bag, steps):
    """Assert the player got exactly the bag's recorded commands, within replay's tolerance."""
    recorded = read_recording(bag).commands
    assert len(recorded) == steps
    assert sorted(player.commands) == sorted(recorded)
    for stamp, u in recorded.items():
        np.testing.assert_allclose(player.commands[stamp], u, rtol=DEFAULT_RTOL,
                                   atol=DEFAULT_ATOL, err_msg=str(stamp))


def test_golden_bag_in_lockstep_gives_the_recorded_commands():
    with InProcessLoop(discovery='OFF') as loop:
        loop.node(PgmpcNode, parameters={'use_sim_time': True})
        player = loop.node(BagPlayerNode, parameters={'bag': str(GOLDEN),
                                                      'command_timeout': 60.0})
        assert loop.run([player], timeout_s=600.0).done
        assert player.missed == 0 and player.stale == 0
        assert player.k == len(read_frames(GOLDEN)) == 97     # the final state: no command
        _player_commands_match(player, GOLDEN, 96)


def test_a_rosbag2_site_recording_drives_the_controller(tmp_path):
    bag = rosbag2_style(tmp_path / 'site', StoragePlugin.SQLITE3, namespace='/site_007',
                        steps=12)
    assert interface.CLOCK not in bags.bag_topics(bag)     # the player makes the clock
    with InProcessLoop(discovery='OFF') as loop:
        loop.node(PgmpcNode, parameters={'use_sim_time': True}, namespace='/site_007')
        player = loop.node(BagPlayerNode, parameters={'bag': str(bag)},
                           namespace='/site_007')
        assert loop.run([player], timeout_s=300.0).done
        assert player.missed == 0
        _player_commands_match(player, bag, 12)


class _Listener:
    """Subscriptions to the played topics keeping each message's bytes, in arrival order."""

    def __init__(self, node):
        self.got = {t: [] for t in (interface.CLOCK, interface.STATE, interface.PRICE_FORECAST)}
        self.wall = []
        for topic, msg_type in ((interface.CLOCK, Clock), (interface.STATE, JointState),
                                (interface.PRICE_FORECAST, JointState)):
            profile = QoSProfile(depth=1000, reliability=qos.TOPIC_QOS[topic].reliability,
                                 durability=qos.TOPIC_QOS[topic].durability)
            node.create_subscription(msg_type, topic, lambda data, topic=topic:
                                     self._on(topic, data), profile, raw=True)

    def _on(self, topic, data):
        self.got[topic].append(bytes(data))
        self.wall.append(time.monotonic())


def test_rate_mode_publishes_every_message_in_order_at_the_recorded_pace():
    from rclpy.node import Node

    rate = 1800.0 * 32          # 32 steps a second: the 96 steps of the bag in 3 s
    with InProcessLoop(discovery='OFF') as loop:
        listener = _Listener(loop.node(Node, 'listener'))
        player = loop.node(BagPlayerNode, parameters={
            'bag': str(GOLDEN), 'mode': 'rate', 'rate': rate, 'wait_for_subscribers': 1})
        start = time.monotonic()
        assert loop.run([player], timeout_s=60.0).done
        loop.settle(0.5)
    frames = read_frames(GOLDEN)
    for topic, got in listener.got.items():
        played = [data for f in frames for t, data in f.messages if t == topic]
        assert got == played, topic
    assert len(listener.got[interface.STATE]) == 97
    span_s = (frames[-1].stamp_ns - frames[0].stamp_ns) * 1e-9 / rate
    assert listener.wall[-1] - start >= 0.95 * span_s      # not faster than the rate


def test_topics_are_offered_with_their_recorded_qos(ros_context):
    offered = bags.bag_offered_qos(GOLDEN)
    state = played_qos(interface.STATE, offered[interface.STATE])
    assert state.reliability == ReliabilityPolicy.RELIABLE and state.depth == 1
    assert state.durability == DurabilityPolicy.TRANSIENT_LOCAL
    clock = played_qos(interface.CLOCK, offered[interface.CLOCK])
    assert clock.reliability == ReliabilityPolicy.BEST_EFFORT
    # offers that disagree: rosbag2's default; none recorded: the package's own profile
    infinite = bags.INFINITE_DURATION
    volatile = Qos(QosHistory.KEEP_LAST, 5, QosReliability.RELIABLE, QosDurability.VOLATILE,
                   infinite, infinite, QosLiveliness.AUTOMATIC, infinite, False)
    mixed = played_qos(interface.STATE, [offered[interface.STATE][0], volatile])
    assert mixed.durability == DurabilityPolicy.VOLATILE and mixed.depth == 10
    assert played_qos(interface.STATE, []) == qos.STATE_QOS
    node = BagPlayerNode(context=ros_context, parameter_overrides=_params(bag=str(GOLDEN)))
    try:
        (info,) = node.get_publishers_info_by_topic(interface.STATE)
        assert info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    finally:
        node.destroy_node()


def _params(**values):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


def test_without_a_controller_each_step_times_out_and_the_bag_plays_on(tmp_path):
    bag = rosbag2_style(tmp_path / 'bag', StoragePlugin.MCAP, steps=4)
    with InProcessLoop(discovery='OFF') as loop:
        player = loop.node(BagPlayerNode, parameters={
            'bag': str(bag), 'command_timeout': 0.05, 'wait_for_controller': False})
        assert loop.run([player], timeout_s=30.0).done
    assert player.missed == 4 and player.commands == {}


def test_waiting_for_a_controller_no_step_times_out(tmp_path):
    bag = rosbag2_style(tmp_path / 'bag', StoragePlugin.MCAP, steps=4)
    with InProcessLoop(discovery='OFF') as loop:
        player = loop.node(BagPlayerNode, parameters={'bag': str(bag), 'command_timeout': 0.05})
        # four steps would time out in 0.2 s; held for a controller, the first stays playing
        assert not loop.run([player], timeout_s=0.5).done
    assert player.missed == 0 and player.k == 0


def test_bad_bags_are_one_line_exit_2(ros_isolated, tmp_path, capfd):
    no_state = tmp_path / 'no_state'
    with bags.BagWriter(no_state) as writer:
        writer.add_topic(interface.COMMAND, interface.TOPIC_TYPES[interface.COMMAND])
    for params, words in (([f'bag:={GOLDEN}', 'mode:=fast'], 'mode must be one of'),
                          ([], 'give the recording'),
                          ([f'bag:={tmp_path / "none"}'], 'not a bag directory'),
                          ([f'bag:={no_state}'], f'no {interface.STATE} topic')):
        argv = ['bag_player_node', '--ros-args']
        for param in params:
            argv += ['-p', param]
        assert main(argv) == 2, params
        err = capfd.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], (params, err)


def test_a_bag_without_a_state_message_is_refused(ros_context, tmp_path):
    empty = tmp_path / 'empty'
    with bags.BagWriter(empty) as writer:
        writer.add_topic(interface.STATE, interface.TOPIC_TYPES[interface.STATE])
    with pytest.raises(bags.BagError, match='no /plant/state message'):
        BagPlayerNode(context=ros_context, parameter_overrides=_params(bag=str(empty)))
    with pytest.raises(NodeConfigError, match='give the recording'):
        BagPlayerNode(context=ros_context)


@pytest.mark.slow
def test_the_player_process_drives_a_controller_process(ros_domain):
    controller = node_process('pgmpc_node', ros_domain, ('use_sim_time', 'true'))
    player = node_process('bag_player_node', ros_domain, ('bag', str(GOLDEN)))
    try:
        out, _ = player.communicate(timeout=300)
    finally:
        if player.poll() is None:
            player.kill()
        status, controller_out = finish(controller)
    assert player.returncode == 0, out
    # across processes the latched state and forecast reach the controller (transient local)
    assert 'done: 97 stamps played, 96 commands received, missed=0 stale=0' in out, out
    assert status == 0 and 'Traceback' not in out + controller_out, controller_out
