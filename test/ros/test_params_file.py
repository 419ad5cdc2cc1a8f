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

"""Params files read as rcl reads them: section keys, refused files, unknown keys."""

from pathlib import Path

from pgmpc_ros.nodes import params_file
from pgmpc_ros.nodes.pgmpc_node import SPECS
import pytest

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'pgmpc.yaml'


@pytest.mark.parametrize('key, fqn, matches', [
    ('/**', '/pgmpc_node', True),
    ('/**', '/site_1/pgmpc_node', True),
    ('/**/pgmpc_node', '/pgmpc_node', True),
    ('/**/pgmpc_node', '/a/b/pgmpc_node', True),
    ('pgmpc_node', '/pgmpc_node', True),
    ('/pgmpc_node', '/pgmpc_node', True),
    ('pgmpc_node', '/site_1/pgmpc_node', False),
    ('/site_1/pgmpc_node', '/site_1/pgmpc_node', True),
    ('/site_1/pgmpc_node', '/site_2/pgmpc_node', False),
    ('/*/pgmpc_node', '/site_2/pgmpc_node', True),
    ('/*/pgmpc_node', '/pgmpc_node', False),
    ('/**/plant_sim_node', '/pgmpc_node', False),
    ('/**/pgmpc', '/pgmpc_node', False),
])
def test_section_keys_name_nodes_as_rcl_does(key, fqn, matches):
    assert bool(params_file.key_pattern(key).match(fqn)) is matches


def test_the_package_config_names_each_node_and_declares_every_key():
    data = params_file.load(CONFIG)
    values = params_file.node_parameters(data, '/site_9/pgmpc_node')
    assert values['tau'] == 1680.0 and values['controller'] == 'pgmpc'
    assert params_file.unknown_keys(values, [s.name for s in SPECS]) == []
    assert params_file.unknown_keys({'tau': 1.0, 'taux': 2.0, 'use_sim_time': True},
                                    ['tau']) == ['taux']


def test_later_sections_override_earlier_ones(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters: {tau: 1.0, rho: 2.0}\n'
                    '/site_1/pgmpc_node:\n  ros__parameters: {tau: 3.0}\n')
    data = params_file.load(path)
    assert params_file.node_parameters(data, '/site_1/pgmpc_node') == {'tau': 3.0, 'rho': 2.0}
    assert params_file.node_parameters(data, '/pgmpc_node') == {'tau': 1.0, 'rho': 2.0}
    assert not params_file.names_node({'/a/x': {}}, '/pgmpc_node')


@pytest.mark.parametrize('text, words', [
    ('', 'is empty'), ('{}\n', 'is empty'), ('# only a comment\n', 'is empty'),
    ('5\n', 'not a int'), ('[1]\n', 'not a list'), ('hello\n', 'not a str'),
    ('/**/pgmpc_node: 3\n', 'no ros__parameters'),
    ('/**/pgmpc_node:\n  tau: 1.0\n', 'no ros__parameters'),
    ('a: [\n', 'is not YAML'),
])
def test_files_rcl_would_accept_silently_are_refused(tmp_path, text, words):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(params_file.ParamsFileError, match=words) as err:
        params_file.load(path)
    assert '\n' not in str(err.value)
    with pytest.raises(params_file.ParamsFileError, match='cannot read'):
        params_file.load(tmp_path / 'missing.yaml')


def test_params_files_of_a_command_line():
    args = ['pgmpc_node', '--ros-args', '-p', 'tau:=1.0', '--params-file', 'a.yaml',
            '-r', '__ns:=/s', '--', '--params-file', 'not_ros.yaml',
            '--ros-args', '--params-file', 'b.yaml']
    assert params_file.params_files(args) == ['a.yaml', 'b.yaml']
    assert params_file.params_files(['x', '--params-file', 'c.yaml']) == []
