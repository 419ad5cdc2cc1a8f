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

"""The serialized messages the nodes publish are the messages the ``*_msg`` builders make."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.nodes import conversions as conv
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

STAMPS = [(0, 0), (1800, 0), (2_000_000_000, 999_999_999), (7, 5)]


def same_as_rclpy(data: bytes, msg, msgtype: str):
    """Check ``data`` deserializes (rclpy, rosbags) to ``msg`` and is as long as rclpy's."""
    back = deserialize_message(data, type(msg))
    assert back == msg
    # rclpy's own bytes may end in padding of its size estimate; ours in at most 3 bytes
    assert len(data) <= len(serialize_message(msg)) + 3
    bags.typestore().deserialize_cdr(data, msgtype)       # strict about the length
    return back


@pytest.mark.parametrize('stamp', STAMPS)
@pytest.mark.parametrize('n', [0, 1, 2, 3, 5, 49])
@pytest.mark.parametrize('names,frame_id', [
    ((), ''), (('x1', 'x2'), ''), (('u1', 'u2', 'u3'), 'abc'), (('a',), 'qq'),
    (('long name é',), 'query-17')])
def test_vector_cdr_is_vector_msg(stamp, n, names, frame_id):
    values = np.random.default_rng(n).normal(size=n) * 1e3
    msg = conv.vector_msg(values, stamp, names, frame_id)
    back = same_as_rclpy(conv.vector_cdr(values, stamp, names, frame_id), msg,
                         'sensor_msgs/msg/JointState')
    np.testing.assert_array_equal(conv.vector_of(back), values)   # bit for bit


@pytest.mark.parametrize('stamp', STAMPS)
@pytest.mark.parametrize('n', [0, 1, 2, 5, 49])
@pytest.mark.parametrize('names,frame_id', [
    ((), ''), (('x1', 'x2'), ''), (('u1', 'u2', 'u3'), 'abc'), (('long name é',), 'q-17')])
def test_stamped_vector_reads_what_rclpy_writes(stamp, n, names, frame_id):
    values = np.random.default_rng(n + 7).normal(size=n) * 1e3
    msg = conv.vector_msg(values, stamp, names, frame_id)
    msg.velocity = [1.0, 2.0]          # fields after position are skipped, whatever they hold
    for data in (serialize_message(msg), conv.vector_cdr(values, stamp, names, frame_id)):
        got_stamp, got = conv.stamped_vector(data)
        assert got_stamp == stamp
        np.testing.assert_array_equal(got, values)                 # bit for bit
        assert got.flags.writeable
    got_stamp, got = conv.stamped_vector(msg)                       # a message works too
    assert got_stamp == stamp and np.array_equal(got, values)


def test_stamped_vector_rejects_what_is_not_a_joint_state():
    good = conv.state_cdr(np.array([1.0, 2.0]), (1800, 0))
    for bad in (b'', good[:4], good[:20], good[:-9], b'\x00\x01\x00\x00' + b'\xff' * 40,
                b'\x00\x00\x00\x00garbage'):
        with pytest.raises(ValueError, match='JointState'):
            conv.stamped_vector(bad)


def test_named_builders():
    x, u, p = np.array([1200.5, 6720.25]), np.array([1.0, -2.5, 3.0]), np.linspace(0, 1, 49)
    stamp = (1800, 0)
    for data, msg in ((conv.state_cdr(x, stamp), conv.state_msg(x, stamp)),
                      (conv.command_cdr(u, stamp), conv.command_msg(u, stamp)),
                      (conv.forecast_cdr(p, stamp), conv.forecast_msg(p, stamp))):
        same_as_rclpy(data, msg, 'sensor_msgs/msg/JointState')
    same_as_rclpy(conv.clock_cdr(stamp), conv.clock_msg(stamp), 'rosgraph_msgs/msg/Clock')
    same_as_rclpy(conv.cost_cdr(1234.5678), conv.cost_msg(1234.5678), 'std_msgs/msg/Float64')
    assert isinstance(deserialize_message(conv.clock_cdr(stamp), Clock), Clock)
    assert deserialize_message(conv.cost_cdr(-0.1), Float64).data == -0.1


@pytest.mark.parametrize('rows,n_x,n_u', [(49, 2, 3), (2, 2, 5), (1, 2, 3), (7, 1, 1)])
def test_plan_cdr_is_plan_msg(rows, n_x, n_u):
    rng = np.random.default_rng(rows)
    plan_x, plan_u = rng.normal(size=(rows, n_x)), rng.normal(size=(rows - 1, n_u))
    msg = conv.plan_msg(plan_x, plan_u)
    data = conv.plan_cdr(plan_x, plan_u)
    back = deserialize_message(data, Float64MultiArray)
    assert back.layout == msg.layout
    np.testing.assert_array_equal(conv.plan_of(back), conv.plan_of(msg))   # NaN row too
    bags.typestore().deserialize_cdr(data, 'std_msgs/msg/Float64MultiArray')


@pytest.mark.parametrize('stamp', STAMPS)
@pytest.mark.parametrize('level', [DiagnosticStatus.OK, DiagnosticStatus.WARN,
                                   DiagnosticStatus.ERROR])
def test_diagnostics_cdr_is_diagnostics_msg(stamp, level):
    values = {'step': 12, 'controller': 'pgmpc', 'solve_status': '', 'solve_ms': 1.25,
              'terminal_distance': float('nan'), 'x': None, 'ü': 'é' * 5, 'abc': 'abcd',
              'count_solved': 10 ** 12, 'ab': -0.0}
    for k in range(len(values) + 1):
        part = dict(list(values.items())[:k])
        msg = conv.diagnostics_msg(stamp, 'pgmpc_node: controller', level, 'message é',
                                   part, hardware_id='hw' * k)
        data = conv.diagnostics_cdr(stamp, 'pgmpc_node: controller', level, 'message é',
                                    part, hardware_id='hw' * k)
        back = same_as_rclpy(data, msg, 'diagnostic_msgs/msg/DiagnosticArray')
        assert conv.diagnostic_values(back) == {str(key): conv._text(v) for key, v in
                                                part.items()}
    assert isinstance(back, DiagnosticArray)


def test_stamped_cdr_has_its_stamp_where_the_recorder_reads_it():
    stamp = (3600, 250)
    for data in (conv.state_cdr(np.zeros(2), stamp), conv.command_cdr(np.zeros(3), stamp),
                 conv.diagnostics_cdr(stamp, 'n', DiagnosticStatus.OK, '', {'a': 1})):
        assert bags.stamp_ns_of_cdr(data) == 3600 * 10 ** 9 + 250
    assert deserialize_message(conv.state_cdr(np.zeros(2), stamp), JointState).name == \
        interface.STATE_NAMES


def test_diagnostics_cdr_cache_keeps_types_apart():
    # values equal in Python but written differently must not share cached bytes
    for value in (1, True, 1.0, 0, False, 0.0, -0.0, None, '', '1', 'True', 2 ** 40, 1, True):
        msg = conv.diagnostics_msg((1, 0), 'n', DiagnosticStatus.OK, 'm', {'v': value, 3: value})
        data = conv.diagnostics_cdr((1, 0), 'n', DiagnosticStatus.OK, 'm', {'v': value, 3: value})
        back = same_as_rclpy(data, msg, 'diagnostic_msgs/msg/DiagnosticArray')
        assert conv.diagnostic_values(back) == {'v': conv._text(value), '3': conv._text(value)}


def test_diagnostic_encoder_re_encodes_only_what_changed_and_stays_exact():
    """One encoder over many steps: every message equals the one built afresh."""
    encoder = conv.DiagnosticEncoder('site_1/pgmpc_node: controller', 'hw')
    steps = [
        {'step': 0, 'ms': 0.5, 'kind': 'solved', 'count': 1, 'flag': True, 'none': None},
        {'step': 1, 'ms': 0.5, 'kind': 'solved', 'count': 1, 'flag': True, 'none': None},
        {'step': 2, 'ms': -0.0, 'kind': 'safe é', 'count': 2, 'flag': False, 'none': None},
        {'step': 3, 'ms': 0.0, 'kind': 'safe é', 'count': 2.0, 'flag': 0, 'none': ''},
        {'other': 'layout'},                        # a new layout: every pair anew
        {'step': 5, 'ms': 1e-300, 'kind': '', 'count': 2, 'flag': 1, 'none': None},
    ]
    levels = [DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR]
    for k, values in enumerate(steps):
        stamp, level = (k * 1800, 0), levels[k % 3]
        data = encoder.encode(stamp, level, f'message {k}', tuple(values),
                              list(values.values()))
        msg = conv.diagnostics_msg(stamp, 'site_1/pgmpc_node: controller', level,
                                   f'message {k}', values, hardware_id='hw')
        back = same_as_rclpy(data, msg, 'diagnostic_msgs/msg/DiagnosticArray')
        assert conv.diagnostic_values(back) == {key: conv._text(v) for key, v in values.items()}


def test_diagnostic_encoder_rejects_values_that_do_not_match_the_keys():
    encoder = conv.DiagnosticEncoder('n')
    keys = ('a', 'b', 'c')
    assert conv.diagnostic_values(deserialize_message(
        encoder.encode((1, 0), DiagnosticStatus.OK, 'm', keys, [1, 2, 3]),
        DiagnosticArray)) == {'a': '1', 'b': '2', 'c': '3'}
    for values in ([1, 2], [1, 2, 3, 4], []):
        with pytest.raises(ValueError, match=f'{len(values)} values for 3 keys'):
            encoder.encode((1, 0), DiagnosticStatus.OK, 'm', keys, values)
