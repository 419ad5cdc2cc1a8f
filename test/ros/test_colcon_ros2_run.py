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
The ROS path: ``colcon build``, then ``ros2 run pgmpc_ros pgmpc_node`` with the YAML.

colcon builds the package into a temporary workspace. ``pgmpc_node`` is resolved through the
ament index exactly as ``ros2 run`` does (``get_package_prefix`` with ``AMENT_PREFIX_PATH``
set to the install prefix, then ``<prefix>/lib/pgmpc_ros/pgmpc_node``), started with
``--ros-args --params-file config/pgmpc.yaml`` plus a second YAML that changes tau and rho,
and its tau and rho are read back through its ``get_parameters`` service.
"""

import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import time

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
PACKAGE = 'pgmpc_ros'

pytestmark = pytest.mark.slow


def _find_colcon():
    found = shutil.which('colcon') or shutil.which('colcon', path=str(Path(sys.executable).parent))
    if found is None:
        pytest.skip('colcon is not installed (pip install colcon-common-extensions)')
    return found


@pytest.fixture(scope='module')
def install_prefix(tmp_path_factory):
    """Colcon-build the package into a temporary workspace; return the install base."""
    colcon = _find_colcon()
    ws = tmp_path_factory.mktemp('colcon_ws')
    cmd = [colcon, '--log-base', str(ws / 'log'), 'build', '--base-paths', str(REPO),
           '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install'),
           '--packages-select', PACKAGE, '--event-handlers', 'console_cohesion+']
    proc = subprocess.run(cmd, cwd=ws, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f'colcon build failed:\n{proc.stdout}\n{proc.stderr}'
    return ws / 'install'


def _ros2_run_env(install: Path, domain_env: dict) -> dict:
    """Return the environment ``source install/setup.bash`` gives (the parts ros2 run uses)."""
    env = dict(domain_env)
    prefix = install / PACKAGE
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(prefix)] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p])
    site = sorted(prefix.glob('lib/python*/site-packages'))
    assert site, f'no site-packages under {prefix}'
    env['PYTHONPATH'] = os.pathsep.join(
        [str(site[0])] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    return env


def _resolve_like_ros2_run(env: dict, executable: str) -> Path:
    """Return ``<prefix>/lib/<pkg>/<exe>`` as ``ros2 run`` resolves it (ament index)."""
    code = ('import ament_index_python as a, sys; '
            f'print(a.get_package_prefix({PACKAGE!r}))')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                         text=True, timeout=60, check=True).stdout.strip()
    path = Path(out) / 'lib' / PACKAGE / executable
    assert path.is_file() and os.access(path, os.X_OK), f'{path} is not an executable'
    return path


def _changed_yaml(installed_yaml: Path, tmp_path: Path, tau: float, rho: float) -> Path:
    """Return a copy of the installed YAML with pgmpc_node's tau and rho changed."""
    text = installed_yaml.read_text(encoding='utf-8')
    text, n_tau = re.subn(r'(?m)^(\s+tau:\s*)[-+0-9.eE]+', rf'\g<1>{tau!r}', text)
    text, n_rho = re.subn(r'(?m)^(\s+rho:\s*)[-+0-9.eE]+', rf'\g<1>{rho!r}', text)
    assert n_tau == 1 and n_rho == 1, 'tau and rho must each appear once in config/pgmpc.yaml'
    path = tmp_path / 'changed.yaml'
    path.write_text(text, encoding='utf-8')
    return path


def _get_parameters(names, timeout_s=60.0):
    """Return {name: value} from /pgmpc_node's get_parameters service (own Context)."""
    from rcl_interfaces.srv import GetParameters
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import parameter_value_to_python

    context = Context()
    rclpy.init(context=context)
    try:
        node = Node('param_reader', context=context)
        client = node.create_client(GetParameters, '/pgmpc_node/get_parameters')
        assert client.wait_for_service(timeout_sec=timeout_s), \
            '/pgmpc_node/get_parameters did not appear'
        future = client.call_async(GetParameters.Request(names=list(names)))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        executor.shutdown()
        assert future.done(), 'get_parameters did not answer'
        values = future.result().values
        node.destroy_node()
        return {n: parameter_value_to_python(v) for n, v in zip(names, values)}
    finally:
        rclpy.try_shutdown(context=context)


def test_build_layout_and_index(install_prefix):
    prefix = install_prefix / PACKAGE
    marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file()
    installed_yaml = prefix / 'share' / PACKAGE / 'config' / 'pgmpc.yaml'
    assert installed_yaml.read_text() == (REPO / 'config' / 'pgmpc.yaml').read_text()
    for exe in ('pgmpc_node', 'plant_sim_node', 'policy_node', 'bag_recorder_node',
                'bag_player_node'):
        assert os.access(prefix / 'lib' / PACKAGE / exe, os.X_OK), exe


def test_ros2_run_pgmpc_node_reads_params_file(install_prefix, ros_domain, tmp_path):
    env = _ros2_run_env(install_prefix, ros_domain)
    exe = _resolve_like_ros2_run(env, 'pgmpc_node')
    assert exe == install_prefix / PACKAGE / 'lib' / PACKAGE / 'pgmpc_node'
    # (in a venv with the package installed editable, its import finder still takes
    # precedence over the install's PYTHONPATH entry; on a ROS machine it is the install)
    installed_yaml = install_prefix / PACKAGE / 'share' / PACKAGE / 'config' / 'pgmpc.yaml'
    changed = _changed_yaml(installed_yaml, tmp_path, tau=1234.5, rho=2.25)
    proc = subprocess.Popen(
        [str(exe), '--ros-args', '--params-file', str(REPO / 'config' / 'pgmpc.yaml'),
         '--params-file', str(changed)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        try:
            values = _get_parameters(['tau', 'rho', 'horizon'])
        except AssertionError:
            proc.kill()
            raise AssertionError(f'pgmpc_node output:\n{proc.communicate(timeout=10)[0]}')
        config = yaml.safe_load(installed_yaml.read_text())
        horizon = config['/**/pgmpc_node']['ros__parameters']['horizon']
        assert values == {'tau': 1234.5, 'rho': 2.25, 'horizon': horizon}
        assert proc.poll() is None, 'pgmpc_node exited early'
        proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 20
        while proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert proc.returncode == 0, f'pgmpc_node exit status {proc.returncode}'
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
