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

"""run_node: every node's process ends on Ctrl-C or SIGTERM, quietly and soon."""

import signal
import time

from node_processes import finish, node_process, REPO, wait_for_log
import pytest
from rclpy.node import Node

GOLDEN = REPO / 'test' / 'golden' / 'demo_pgmpc_96'


@pytest.mark.slow
@pytest.mark.parametrize('module', ['pgmpc_node', 'policy_node', 'plant_sim_node',
                                    'bag_recorder_node', 'bag_player_node'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_node_process_stops_on_a_signal_without_a_traceback(ros_domain, tmp_path, module,
                                                              sig):
    extra = {'bag_recorder_node': [('bag_dir', str(tmp_path / 'bag'))],
             'bag_player_node': [('bag', str(GOLDEN))]}.get(module, [])
    proc = node_process(module, ros_domain, *extra)
    started = ''.join(wait_for_log(proc, module.replace('_node', '')))
    time.sleep(0.5)       # into its spin (the plant waits for a controller)
    assert proc.poll() is None, started + proc.communicate()[0]
    start = time.monotonic()
    status, out = finish(proc, sig, timeout=10.0)
    out = started + out
    assert time.monotonic() - start < 10.0, out
    # a plant or player stopped before its last step says so (130); the others end with 0
    assert status == (130 if module in ('plant_sim_node', 'bag_player_node') else 0), out
    assert 'Traceback' not in out


#: Steps of the episode before the Ctrl-C: long enough for the controller to hold a long
#: history (commands kept for late subscribers, counters), a few seconds of lockstep.
LONG_EPISODE = 300


@pytest.mark.slow
@pytest.mark.parametrize('run', range(5))
def test_ctrl_c_after_a_long_episode_ends_the_controller_quietly(ros_domain, run):
    controller = node_process('pgmpc_node', ros_domain, ('use_sim_time', 'true'))
    plant = node_process('plant_sim_node', ros_domain, ('steps', LONG_EPISODE),
                         ('use_sim_time', 'true'))
    try:
        plant_out, _ = plant.communicate(timeout=300)
    finally:
        if plant.poll() is None:
            plant.kill()
    assert plant.returncode == 0, plant_out
    assert f'steps={LONG_EPISODE} missed=0 rejected=0' in plant_out, plant_out
    time.sleep(0.15 * run)          # a Ctrl-C at a different moment of the idle spin
    if run % 2:                     # and twice, the second one during the clean-up
        controller.send_signal(signal.SIGINT)
        time.sleep(0.02 * run)
    status, out = finish(controller, signal.SIGINT, timeout=20.0)
    # a second Ctrl-C after the clean-up, while Python finalises, ends it by the signal
    assert status in ((0, 130, -signal.SIGINT) if run % 2 else (0, 130)), out
    assert 'Traceback' not in out and 'KeyboardInterrupt' not in out, out


class _BrokenOffImport:
    """A node whose construction a Ctrl-C broke off in a compiled module's import."""

    def __init__(self):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as stop:
            raise ImportError('initialization failed') from stop


class _MissingModule:
    """A node whose construction fails on an import that is missing (no Ctrl-C)."""

    def __init__(self):
        raise ImportError('No module named no_such_module')


class _StoppedAfterBuilt(Node):
    """A node built quietly, then a Ctrl-C before its spin is set up (outside any guard)."""

    def __init__(self):
        super().__init__('stopped_after_built')
        self.armed = True

    @property
    def context(self):
        if getattr(self, 'armed', False):
            self.armed = False
            raise KeyboardInterrupt
        return super().context


def test_a_ctrl_c_between_building_and_spinning_is_a_quiet_stop(ros_isolated):
    from pgmpc_ros.nodes.main import run_node

    assert run_node(_StoppedAfterBuilt, 'node', ['node']) == 0


def test_a_ctrl_c_that_broke_off_an_import_while_building_is_a_stop(ros_isolated):
    from pgmpc_ros.nodes.main import run_node, STOPPED_STATUS

    assert run_node(_BrokenOffImport, 'node', ['node']) == STOPPED_STATUS
    with pytest.raises(ImportError, match='no_such_module'):
        run_node(_MissingModule, 'node', ['node'])


@pytest.mark.parametrize('delay_s', [0.3, 0.8])
def test_ctrl_c_while_the_node_modules_load_ends_quietly(ros_domain, delay_s):
    """The console scripts' entry (nodes/launch.py): a Ctrl-C during the imports is 130."""
    import subprocess
    import sys
    proc = subprocess.Popen(
        [sys.executable, '-c', 'import sys; from pgmpc_ros.nodes.launch import pgmpc_node; '
         'sys.exit(pgmpc_node())'], env=ros_domain, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    time.sleep(delay_s)
    status, out = finish(proc, signal.SIGINT, timeout=20.0)
    assert status in (0, 130), out
    assert 'Traceback' not in out and 'KeyboardInterrupt' not in out, out
