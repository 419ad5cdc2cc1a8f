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
The nodes' command lines: ``--help``, unknown ROS arguments, params files rcl accepts silently.

``--help`` prints the README's parameter table and starts nothing (no node, no bag); an
unknown ROS argument, an empty params file or a bare scalar is one line and exit 2; a
params-file key the node does not declare is one WARN naming it.
"""

import importlib
import os
import subprocess
import sys
import time

from pgmpc_ros.nodes import params_file, reference
from pgmpc_ros.nodes.main import warn_unknown_parameters
import pytest

NODES = ('pgmpc_node', 'plant_sim_node', 'policy_node', 'bag_recorder_node', 'bag_player_node')


def _main(program):
    return importlib.import_module(f'pgmpc_ros.nodes.{program}').main


@pytest.mark.parametrize('program', NODES)
@pytest.mark.parametrize('flag', [['--help'], ['-h'], ['--ros-args', '--help'],
                                  ['--ros-args', '-p', 'steps:=3', '-h']])
def test_help_prints_the_parameter_table_and_starts_nothing(
        ros_isolated, capfd, tmp_path, monkeypatch, program, flag):
    monkeypatch.chdir(tmp_path)        # a recorder that started would write its bag here
    assert _main(program)([program] + flag) == 0
    out, err = capfd.readouterr()
    assert out.startswith(f'usage: {program} ') and 'Traceback' not in err
    specs = dict(reference.node_specs()).get(program)
    if specs is not None:             # the very table the README holds (test_readme)
        assert reference.parameter_table(specs) in out
    assert list(tmp_path.iterdir()) == []
    import rclpy
    assert not rclpy.ok()             # rclpy was never initialised


@pytest.mark.parametrize('program', NODES)
def test_an_unknown_ros_argument_is_one_line_exit_2(ros_isolated, capfd, program):
    assert _main(program)([program, '--ros-args', '--no-such-flag']) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f'{program}: error: unknown ROS arguments')
    assert '--no-such-flag' in err[0]


@pytest.mark.parametrize('program', NODES)
@pytest.mark.parametrize('text, words', [
    ('', 'is empty'), ('# nothing\n', 'is empty'), ('5\n', 'must be a mapping'),
    ('[a, b]\n', 'must be a mapping'), ('/**/pgmpc_node: 3\n', 'no ros__parameters'),
])
def test_a_params_file_that_sets_nothing_is_one_line_exit_2(ros_isolated, capfd, tmp_path,
                                                            program, text, words):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    assert _main(program)([program, '--ros-args', '--params-file', str(path)]) == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f'{program}: error: '), err
    assert words in err[0] and f'params file {path}' in err[0]


def test_unknown_params_file_keys_are_one_warning(ros_context, tmp_path, caplog):
    from pgmpc_ros.nodes.policy_node import PolicyNode

    path = tmp_path / 'p.yaml'
    path.write_text('/**/policy_node:\n  ros__parameters:\n    p_bar: 2.0\n    p_barr: 3.0\n'
                    '    use_sim_time: false\n/**:\n  ros__parameters:\n    mdoe: guide\n'
                    '/**/pgmpc_node:\n  ros__parameters:\n    taux: 1.0\n')
    node = PolicyNode(context=ros_context)
    warnings = []
    node.get_logger().warning = lambda text, **kw: warnings.append(text)
    try:
        warn_unknown_parameters(node, [params_file.load(path)])
    finally:
        node.destroy_node()
    assert len(warnings) == 1
    assert warnings[0].endswith('ignored: mdoe, p_barr'), warnings    # not pgmpc's taux


def test_a_running_node_warns_once_about_a_typo(ros_domain, tmp_path):
    path = tmp_path / 'typo.yaml'
    path.write_text('/**/policy_node:\n  ros__parameters:\n    p_barr: 3.0\n')
    proc = subprocess.Popen([sys.executable, '-m', 'pgmpc_ros.nodes.policy_node', '--ros-args',
                             '--params-file', str(path)], env=ros_domain,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline, lines = time.monotonic() + 60, []
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if 'p_barr' in line:
                break
    finally:
        proc.send_signal(2)
        out, _ = proc.communicate(timeout=30)
    lines += out.splitlines(keepends=True)
    warned = [ln for ln in lines if 'p_barr' in ln]
    assert len(warned) == 1 and '[WARN]' in warned[0], lines
    assert proc.returncode == 0 and not any('Traceback' in ln for ln in lines), lines
    assert os.environ.get('ROS_DOMAIN_ID') == ros_domain['ROS_DOMAIN_ID']
