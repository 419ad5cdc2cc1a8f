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
Check the nodes' parameters and ``config/pgmpc.yaml``.

Runtime tau/rho through the parameter services, read-only N, configuration errors, and
the defaults in code equal to the YAML.

Each test has its own Context with DDS discovery OFF (fixture ``ros_context``).
"""

from pathlib import Path

from pgmpc_ros.nodes import bag_player_node, pgmpc_node, plant_sim_node, policy_node
from pgmpc_ros.nodes.bag_player_node import BagPlayerNode
from pgmpc_ros.nodes.parameters import defaults, NodeConfigError
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.policy_node import PolicyNode
from pgmpc_ros.nodes.spinning import make_executor, stop_executor
import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
import yaml


CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'pgmpc.yaml'
NODES = {'plant_sim_node': (PlantSimNode, plant_sim_node.SPECS),
         'pgmpc_node': (PgmpcNode, pgmpc_node.SPECS),
         'policy_node': (PolicyNode, policy_node.SPECS),
         'bag_player_node': (BagPlayerNode, bag_player_node.SPECS)}
#: Parameters a node cannot start without (the YAML leaves them to the command line).
REQUIRED = {'bag_player_node': {
    'bag': str(Path(__file__).resolve().parents[1] / 'golden' / 'demo_pgmpc_96')}}


def yaml_parameters():
    """Return node name -> ros__parameters of the shipped YAML (keys ``/**/<node>``)."""
    data = yaml.safe_load(CONFIG.read_text())
    assert all(key.startswith('/**/') for key in data), 'a key without /**/ misses namespaces'
    return {name[len('/**/'):]: section['ros__parameters'] for name, section in data.items()}


@pytest.fixture
def pgmpc_with_client(ros_context):
    """Yield ``(node, set_parameters)`` where the setter goes through the service."""
    node = PgmpcNode(context=ros_context)
    client_node = Node('param_client', context=ros_context)
    client = AsyncParameterClient(client_node, 'pgmpc_node')
    executor = make_executor(ros_context)
    executor.add_node(node)
    executor.add_node(client_node)
    assert client.wait_for_services(timeout_sec=10.0)

    def set_parameters(**values):
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done()
        return future.result().results

    try:
        yield node, set_parameters
    finally:
        stop_executor(executor, [node, client_node])
        client_node.destroy_node()
        node.destroy_node()


def test_tau_rho_change_at_runtime(pgmpc_with_client):
    node, set_parameters = pgmpc_with_client
    results = set_parameters(tau=840.0, rho=1.0)
    assert all(r.successful for r in results)
    assert (node.terminal.tau, node.terminal.rho) == (840.0, 1.0)
    assert node.controller.terminal == node.terminal
    assert node.controller.solver.terminal == node.terminal
    assert node.get_parameter('tau').value == 840.0


@pytest.mark.parametrize('change, reason', [
    ({'tau': -1.0}, ''),                 # outside the declared range
    ({'rho': 2e4}, ''),                  # above RHO_MAX: the solvers' numerics
    ({'rho': 0.0}, 'rho'),               # in range, but rho must be > 0
    ({'tau': float('nan')}, 'tau'),      # not finite
    ({'tau': 'wide'}, 'type'),           # wrong type
    ({'rho': 2}, 'type'),                # an integer is not a double
    ({'horizon': 24}, 'read-only'),      # N is read-only
])
def test_invalid_runtime_change_is_rejected_and_changes_nothing(pgmpc_with_client, change,
                                                                reason):
    node, set_parameters = pgmpc_with_client
    before = (node.terminal, node.controller.solver.terminal, node.ocp.N)
    results = set_parameters(**change)
    assert len(results) == 1 and not results[0].successful
    assert results[0].reason and reason in results[0].reason
    assert (node.terminal, node.controller.solver.terminal, node.ocp.N) == before
    for name in change:
        assert node.get_parameter(name).value == defaults(pgmpc_node.SPECS)[name]


def test_tau_rho_change_on_standard_mpc_is_refused_with_the_reason(ros_context):
    """Standard MPC has no terminal ingredients: a change would do nothing, so it is refused."""
    node = PgmpcNode(context=ros_context,
                     parameter_overrides=[Parameter('controller', value='mpc')])
    try:
        results = node.set_parameters([Parameter('tau', value=840.0)])
        assert not results[0].successful and 'controller mpc' in results[0].reason
        assert node.get_parameter('tau').value == defaults(pgmpc_node.SPECS)['tau']
        assert node.terminal.tau == defaults(pgmpc_node.SPECS)['tau']
    finally:
        node.destroy_node()


def test_yaml_holds_exactly_the_code_defaults():
    config = yaml_parameters()
    assert set(config) == set(NODES)
    for name, (_, specs) in NODES.items():
        assert config[name] == defaults(specs), name


@pytest.mark.parametrize('name', sorted(NODES))
def test_nodes_declare_the_yaml_values(ros_context, name):
    cls, _ = NODES[name]
    required = REQUIRED.get(name, {})
    node = cls(context=ros_context,
               parameter_overrides=[Parameter(k, value=v) for k, v in required.items()])
    try:
        expected = {**yaml_parameters()[name], **required}
        declared = {p: node.get_parameter(p).value for p in expected}
        assert {k: list(v) if isinstance(v, (list, tuple)) or hasattr(v, 'tolist') else v
                for k, v in declared.items()} == expected
        described = node.describe_parameters(list(expected))
        assert all(d.description for d in described)
        read_write = {d.name for d in described if not d.read_only}
        assert read_write == ({'tau', 'rho'} if name == 'pgmpc_node' else set())
    finally:
        node.destroy_node()


def test_params_file_is_applied(ros_isolated, tmp_path):
    config = yaml_parameters()
    config['pgmpc_node'].update(tau=840.0, controller='mpc')
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump({k: {'ros__parameters': v} for k, v in config.items()}))
    context = Context()
    rclpy.init(args=['--ros-args', '--params-file', str(path)], context=context)
    try:
        node = PgmpcNode(context=context)
        assert node.terminal.tau == 840.0 and node.controller_name == 'mpc'
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('overrides, text', [
    ({'controller': 'lqr'}, 'controller'),
    ({'policy_source': 'remote'}, 'policy_source'),
    ({'policy_class': 'no_such_module:Policy'}, 'no_such_module'),
    ({'solver_backend': 'gurobi'}, 'gurobi'),
    ({'eta2': 1.0, 'e_ref': 100.5}, 'e_ref'),
])
def test_bad_configuration_is_one_clear_error(ros_context, overrides, text):
    with pytest.raises((NodeConfigError, rclpy.exceptions.ParameterException)) as info:
        PgmpcNode(context=ros_context,
                  parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    assert text in str(info.value)
    assert len(str(info.value).splitlines()) == 1


@pytest.mark.parametrize('namespace', ['', '/site_007'])
def test_yaml_reaches_a_node_in_any_namespace(ros_isolated, tmp_path, namespace):
    import rclpy
    from rclpy.context import Context
    changed = tmp_path / 'changed.yaml'
    text = CONFIG.read_text()
    assert text.count('tau: 1680.0') == 1
    changed.write_text(text.replace('tau: 1680.0', 'tau: 1234.5'))
    args = ['pgmpc_node', '--ros-args', '--params-file', str(changed)]
    if namespace:
        args += ['-r', f'__ns:={namespace}']
    context = Context()
    rclpy.init(args=args, context=context)
    try:
        node = PgmpcNode(context=context)
        assert node.get_namespace() == (namespace or '/')
        assert node.get_parameter('tau').value == 1234.5 == node.terminal.tau
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('program', ['pgmpc_node', 'plant_sim_node', 'policy_node',
                                     'bag_recorder_node'])
def test_a_params_file_rcl_cannot_read_is_a_line_and_exit_2(ros_isolated, capfd, tmp_path,
                                                            program):
    import importlib
    main = importlib.import_module(f'pgmpc_ros.nodes.{program}').main
    broken = tmp_path / 'broken.yaml'
    broken.write_text(f'{program}:\n  ros__parameters:\n    tau: [1\n')
    for path, words in ((tmp_path / 'missing.yaml', 'Error opening YAML file'),
                        (broken, 'Error parsing')):
        status = main([program, '--ros-args', '--params-file', str(path)])
        err = capfd.readouterr().err.strip().splitlines()
        assert status == 2
        # rcl logs its own "[ERROR] [rcl]: Failed to parse global arguments" first
        assert not any('Traceback' in line for line in err), err
        assert err[-1].startswith(f'{program}: error: '), err
        assert str(path) in err[-1] and words in err[-1] and '/project/src' not in err[-1]


@pytest.mark.parametrize('program, cls', [('pgmpc_node', 'PgmpcNode'),
                                          ('policy_node', 'PolicyNode'),
                                          ('plant_sim_node', 'PlantSimNode')])
def test_a_shutdown_while_the_node_is_built_is_exit_130_without_a_traceback(
        ros_isolated, capfd, monkeypatch, program, cls):
    """Ctrl-C during the (seconds long, under load) constructor: rcl fails on a dead context."""
    import importlib
    import rclpy
    module = importlib.import_module(f'pgmpc_ros.nodes.{program}')

    from std_msgs.msg import Float64

    def interrupted(**kwargs):
        node = rclpy.node.Node('half_built')
        rclpy.try_shutdown()                 # what rclpy's SIGINT handler does
        node.create_publisher(Float64, 'x', 1)   # rcl refuses: the context is invalid
        return node

    monkeypatch.setattr(module, cls, interrupted)
    assert module.main([program]) == 130
    assert 'Traceback' not in capfd.readouterr().err
