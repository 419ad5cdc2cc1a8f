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

"""The messages the nodes exchange carry their arrays bit for bit through serialization."""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.nodes import conversions as conv
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

STAMPS = [(0, 0), (1800, 0), (2_000_000_000, 999_999_999), (7, 5)]


def through_the_wire(msg):
    """Return ``msg`` serialized by rclpy and read back."""
    return deserialize_message(serialize_message(msg), type(msg))


@pytest.mark.parametrize('stamp', STAMPS)
@pytest.mark.parametrize('n', [0, 1, 2, 5, 49])
@pytest.mark.parametrize('names,frame_id', [
    ((), ''), (('x1', 'x2'), ''), (('u1', 'u2', 'u3'), 'abc'), (('long name é',), 'q-17')])
def test_stamped_vector_reads_a_vector_msg_bit_for_bit(stamp, n, names, frame_id):
    values = np.random.default_rng(n + 7).normal(size=n) * 1e3
    msg = conv.vector_msg(values, stamp, names, frame_id)
    back = through_the_wire(msg)
    assert back == msg and list(back.name) == list(names)
    msg.velocity = [1.0, 2.0]          # fields after position do not matter
    for given in (serialize_message(msg), msg):
        got_stamp, got = conv.stamped_vector(given)
        assert got_stamp == stamp
        np.testing.assert_array_equal(got, values)                 # bit for bit
        assert got.flags.writeable


def test_stamped_vector_rejects_what_is_not_a_joint_state():
    good = serialize_message(conv.state_msg(np.array([1.0, 2.0]), (1800, 0)))
    for bad in (b'', good[:4], good[:20], good[:-9], b'\x00\x01\x00\x00' + b'\xff' * 40,
                b'\x00\x00\x00\x00garbage'):
        with pytest.raises(ValueError, match='not a serialized JointState'):
            conv.stamped_vector(bad)


def test_named_builders():
    x, u, p = np.array([1200.5, 6720.25]), np.array([1.0, -2.5, 3.0]), np.linspace(0, 1, 49)
    stamp = (1800, 0)
    state = through_the_wire(conv.state_msg(x, stamp))
    assert list(state.name) == interface.STATE_NAMES and conv.stamp_of(state) == stamp
    np.testing.assert_array_equal(conv.vector_of(state), x)
    command = through_the_wire(conv.command_msg(u, stamp))
    assert list(command.name) == interface.INPUT_NAMES
    forecast = through_the_wire(conv.forecast_msg(p, stamp))
    assert list(forecast.name) == [] and conv.step_of(forecast, 1800.0) == 1
    np.testing.assert_array_equal(conv.vector_of(forecast), p)
    clock = through_the_wire(conv.clock_msg(stamp))
    assert (clock.clock.sec, clock.clock.nanosec) == stamp
    assert through_the_wire(conv.cost_msg(-0.1)) == Float64(data=-0.1)


def test_a_query_and_its_answer_share_stamp_and_id():
    x, w = np.array([1200.0, 6720.0]), np.array([3.5])
    query = through_the_wire(conv.query_msg(x, w, (3600, 0), 'tok-q3'))
    got_x, got_w = conv.query_of(query, 2)
    np.testing.assert_array_equal(got_x, x)
    np.testing.assert_array_equal(got_w, w)
    answer = conv.answer_msg(np.arange(5.0), query)
    assert answer.header == query.header and list(answer.name) == interface.INPUT_NAMES


@pytest.mark.parametrize('rows,n_x,n_u', [(49, 2, 3), (2, 2, 5), (1, 2, 3), (7, 1, 1)])
def test_plan_msg_keeps_the_table(rows, n_x, n_u):
    rng = np.random.default_rng(rows)
    plan_x, plan_u = rng.normal(size=(rows, n_x)), rng.normal(size=(rows - 1, n_u))
    back = through_the_wire(conv.plan_msg(plan_x, plan_u))
    assert isinstance(back, Float64MultiArray)
    table = conv.plan_of(back)
    np.testing.assert_array_equal(table[:, :n_x], plan_x)
    np.testing.assert_array_equal(table[:-1, n_x:], plan_u)
    assert np.all(np.isnan(table[-1, n_x:]))


@pytest.mark.parametrize('stamp', STAMPS)
@pytest.mark.parametrize('level', [DiagnosticStatus.OK, DiagnosticStatus.WARN,
                                   DiagnosticStatus.ERROR])
def test_diagnostics_msg_writes_each_value_as_text(stamp, level):
    values = {'step': 12, 'controller': 'pgmpc', 'solve_status': '', 'solve_ms': 1.25,
              'terminal_distance': float('nan'), 'x': None, 'ü': 'é' * 5, 'abc': 'abcd',
              'count_solved': 10 ** 12, 'ab': -0.0, 'flag': True, 3: 0.1 + 0.2}
    msg = conv.diagnostics_msg(stamp, 'pgmpc_node: controller', level, 'message é', values,
                               hardware_id='hw')
    back = through_the_wire(msg)
    assert isinstance(back, DiagnosticArray) and back.status[0].level == level
    assert conv.stamp_of(back) == stamp
    assert conv.diagnostic_values(back) == {
        'step': '12', 'controller': 'pgmpc', 'solve_status': '', 'solve_ms': '1.25',
        'terminal_distance': 'nan', 'x': '', 'ü': 'ééééé', 'abc': 'abcd',
        'count_solved': '1000000000000', 'ab': '-0.0', 'flag': 'True',
        '3': '0.30000000000000004'}


def test_a_stamped_message_has_its_stamp_where_the_recorder_reads_it():
    stamp = (3600, 250)
    for msg in (conv.state_msg(np.zeros(2), stamp), conv.command_msg(np.zeros(3), stamp),
                conv.diagnostics_msg(stamp, 'n', DiagnosticStatus.OK, '', {'a': 1})):
        assert bags.stamp_ns_of_cdr(serialize_message(msg)) == 3600 * 10 ** 9 + 250
    assert deserialize_message(serialize_message(conv.state_msg(np.zeros(2), stamp)),
                               JointState).name == interface.STATE_NAMES
