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
pgmpc_replay: a recording fed to the controller built from a params file.

The golden bag (96 steps of the ROS closed loop, recorded by bag_recorder_node) replays
with exit 0 under the default config and with exit 1 under ``tau: 0.0``. Bags as rosbag2
writes them (``ros2 bag record``: no sidecar, messages logged at their receive time, a
site's namespace, MCAP and sqlite3) are made from it with rosbags' plain Writer.
"""

import json
from pathlib import Path
import re

import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.cli.replay import main
import pytest
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime
from rosbags.rosbag2 import StoragePlugin, Writer

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / 'test' / 'golden' / 'demo_pgmpc_96'
CONFIG = ROOT / 'config' / 'pgmpc.yaml'
#: The replayed topics of a recording (the rest of the golden bag is not needed).
REPLAYED = (interface.STATE, interface.PRICE_FORECAST, interface.COMMAND)


def run(capsys, *argv):
    """Run pgmpc_replay in-process; return (status, stdout lines, stderr)."""
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out.splitlines(), err


def params_with(tmp_path, name, **changes):
    """Return a copy of config/pgmpc.yaml with pgmpc_node's ``changes`` (text as given)."""
    text = CONFIG.read_text(encoding='utf-8')
    head, node, rest = re.split(r'(?m)^(/\*\*/pgmpc_node:\n)', text, maxsplit=1)
    section, sep, tail = rest.partition('\n/**/policy_node:')
    for key, value in changes.items():
        section, n = re.subn(rf'(?m)^(    {key}:) [^\n#]*', rf'\g<1> {value} ', section)
        if not n:
            section = section.replace('  ros__parameters:\n',
                                      f'  ros__parameters:\n    {key}: {value}\n', 1)
    path = tmp_path / name
    path.write_text(head + node + section + sep + tail, encoding='utf-8')
    return path


def _bad_states(ts, data: bytes, msgtype: str) -> list:
    """Return two states the node drops, of the stamp of ``data``: NaN, and misnamed."""
    nan, misnamed = ts.deserialize_cdr(data, msgtype), ts.deserialize_cdr(data, msgtype)
    nan.position = np.full_like(nan.position, np.nan)
    misnamed.name, misnamed.position = ['foo', 'bar'], np.zeros_like(misnamed.position)
    return [ts.serialize_cdr(msg, msgtype) for msg in (nan, misnamed)]


def rosbag2_style(out: Path, storage: StoragePlugin, namespace: str = '', steps: int = 24,
                  nudged_step: int = -1, bad_states_at=()):
    """
    Write the first ``steps`` steps of the golden bag as ``ros2 bag record`` would.

    No sidecar and no custom data; each message logged at a wall-clock receive time (not
    its stamp), a little later for each message; topics under ``namespace``. The command
    of ``nudged_step`` is changed by 1e-3 kW (its u1); the state of each step of
    ``bad_states_at`` comes after two of its stamp that the node drops (:func:`_bad_states`).
    """
    ts = bags.typestore()
    offer = Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                QosTime(9223372036, 854775807), QosTime(9223372036, 854775807),
                QosLiveliness.AUTOMATIC, QosTime(9223372036, 854775807), False)
    wall_ns = 1_790_000_000 * 10**9
    with Writer(out, version=9, storage_plugin=storage) as writer:
        conns = {t: writer.add_connection(namespace + t, interface.TOPIC_TYPES[t], typestore=ts,
                                          offered_qos_profiles=[offer]) for t in REPLAYED}
        for i, msg in enumerate(bags.read_messages(GOLDEN)):
            if msg.topic in conns and msg.t_ns < steps * 1800 * 10**9:
                data = msg.data
                if msg.topic == interface.COMMAND and msg.t_ns == nudged_step * 1800 * 10**9:
                    command = ts.deserialize_cdr(data, msg.msgtype)
                    command.position = command.position + np.eye(1, 5)[0] * 1e-3
                    data = ts.serialize_cdr(command, msg.msgtype)
                if (msg.topic == interface.STATE
                        and msg.t_ns in [k * 1800 * 10**9 for k in bad_states_at]):
                    for bad in _bad_states(ts, data, msg.msgtype):
                        writer.write(conns[msg.topic], wall_ns + i * 7_000_000 - 1, bad)
                writer.write(conns[msg.topic], wall_ns + i * 7_000_000, data)
    return out


def test_golden_bag_replays_with_the_default_params(capsys):
    status, out, err = run(capsys, GOLDEN, '--json')
    assert status == 0, err
    result = json.loads(out[-1])
    assert result['ok'] and result['steps_differing'] == 0
    assert result['steps_replayed'] == result['commands_compared'] == 96
    assert result['states_skipped'] == 1            # step 96: a state, no forecast
    assert result['controller'] == 'pgmpc' and result['max_abs_diff'] <= 1e-5
    assert Path(result['params_file']).name == 'pgmpc.yaml'
    assert any('96 recorded commands agree' in line for line in out)


def test_tau_zero_is_a_regression_naming_the_first_step(capsys, tmp_path):
    params = params_with(tmp_path, 'tau0.yaml', tau='0.0')
    status, out, err = run(capsys, GOLDEN, '--params-file', params, '--json')
    assert status == 1, err
    result = json.loads(out[-1])
    first = result['first_difference']
    assert not result['ok'] and result['steps_differing'] > 0
    recorded = bags.read_run(GOLDEN).u[first['step']]
    np.testing.assert_allclose(first['recorded'], recorded, rtol=0, atol=0)
    assert not np.allclose(first['replayed'], recorded, rtol=1e-6, atol=1e-5)
    line = next(line for line in out if 'regression at step' in line)
    assert f'step {first["step"]} ' in line and 'recorded u = [' in line
    assert 'replayed u = [' in line


@pytest.mark.parametrize('storage', [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_a_rosbag2_recording_of_a_site_replays(capsys, tmp_path, storage):
    bag = rosbag2_style(tmp_path / 'site_bag', storage, namespace='/site_007')
    assert not (bag / bags.SIDECAR).exists()
    # the site's own section is matched in its namespace, and overrides the wildcard one
    params = tmp_path / 'site.yaml'
    params.write_text(CONFIG.read_text(encoding='utf-8').replace(
        '/**/pgmpc_node:', '/site_007/pgmpc_node:'), encoding='utf-8')
    status, out, err = run(capsys, bag, '--params-file', params, '--json')
    assert status == 0, err
    result = json.loads(out[-1])
    assert result['namespace'] == '/site_007'
    assert result['steps_replayed'] == result['commands_compared'] == 24


def test_states_the_node_drops_do_not_hide_the_valid_one_of_their_step(capsys, tmp_path):
    """A NaN and a misnamed state before the valid one: replayed as the node acts on it."""
    bag = rosbag2_style(tmp_path / 'bag', StoragePlugin.MCAP, bad_states_at=(3, 7, 8))
    status, out, err = run(capsys, bag, '--json')
    assert status == 0, err
    result = json.loads(out[-1])
    assert result['steps_replayed'] == result['commands_compared'] == 24
    assert result['steps_differing'] == 0 and result['states_skipped'] == 0


def test_a_command_off_by_1e_3_kw_is_a_regression_unless_the_tolerance_allows_it(
        capsys, tmp_path):
    bag = rosbag2_style(tmp_path / 'bag', StoragePlugin.MCAP, steps=6, nudged_step=4)
    status, out, _ = run(capsys, bag, '--json')
    assert status == 1
    result = json.loads(out[-1])
    assert result['first_difference']['step'] == 4 and result['steps_differing'] == 1
    assert result['max_abs_diff'] == pytest.approx(1e-3, rel=1e-6)
    status, out, _ = run(capsys, bag, '--atol', '2e-3', '--json')
    assert status == 0 and json.loads(out[-1])['commands_compared'] == 6


def test_unknown_params_file_keys_are_warned_about(capsys, tmp_path):
    bag = rosbag2_style(tmp_path / 'bag', StoragePlugin.SQLITE3, steps=3)
    params = params_with(tmp_path, 'extra.yaml', taux='1.0', horizonn='3')
    status, _, err = run(capsys, bag, '--params-file', params)
    assert status == 0
    assert err.count('warning') == 1 and 'horizonn, taux' in err


@pytest.mark.parametrize('text, words', [
    ('', 'empty'),
    ('{}\n', 'empty'),
    ('5\n', 'must be a mapping'),
    ('[1, 2]\n', 'must be a mapping'),
    ('/**/pgmpc_node: 3\n', 'no ros__parameters'),
    ('/**/plant_sim_node:\n  ros__parameters: {steps: 3}\n', 'no section for /pgmpc_node'),
    ('/**/pgmpc_node:\n  ros__parameters:\n    tau: 1680\n', "expecting type 'DOUBLE'"),
    ('/**/pgmpc_node:\n  ros__parameters:\n    tau: -1.0\n', 'tau'),
    ('/**/pgmpc_node:\n  ros__parameters:\n    controller: pid\n', 'controller'),
    ('/**/pgmpc_node: [\n', 'not YAML'),
])
def test_bad_params_files_are_one_line_exit_2(capsys, tmp_path, text, words):
    params = tmp_path / 'bad.yaml'
    params.write_text(text, encoding='utf-8')
    status, out, err = run(capsys, GOLDEN, '--params-file', params)
    assert status == 2 and out == []
    assert len(err.strip().splitlines()) == 1 and err.startswith('pgmpc_replay: error: ')
    assert words in err


def test_bad_bags_and_flags_are_one_line_exit_2(capsys, tmp_path):
    no_command = tmp_path / 'no_command'
    with bags.BagWriter(no_command) as writer:
        writer.add_topic(interface.STATE, interface.TOPIC_TYPES[interface.STATE])
    for argv, words in (([tmp_path / 'missing'], 'not a bag directory'),
                        ([no_command], f'no {interface.COMMAND} topic'),
                        ([GOLDEN, '--rtol', '-1'], '--rtol and --atol'),
                        ([GOLDEN, '--atol', 'nan'], '--rtol and --atol'),
                        ([GOLDEN, '--params-file', tmp_path / 'none.yaml'], 'cannot read'),
                        ([], 'required: bag')):
        status, out, err = run(capsys, *argv)
        assert status == 2 and out == [], argv
        assert len(err.strip().splitlines()) == 1 and words in err, (argv, err)
