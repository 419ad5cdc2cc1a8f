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

from node_processes import finish, node_process, wait_for_log
import pytest


@pytest.mark.slow
@pytest.mark.parametrize('module', ['pgmpc_node', 'policy_node', 'plant_sim_node',
                                    'bag_recorder_node'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_node_process_stops_on_a_signal_without_a_traceback(ros_domain, tmp_path, module,
                                                              sig):
    extra = [('bag_dir', str(tmp_path / 'bag'))] if module == 'bag_recorder_node' else []
    proc = node_process(module, ros_domain, *extra)
    started = ''.join(wait_for_log(proc, module.replace('_node', '')))
    time.sleep(0.5)       # into its spin (the plant waits for a controller)
    assert proc.poll() is None, started + proc.communicate()[0]
    start = time.monotonic()
    status, out = finish(proc, sig, timeout=10.0)
    out = started + out
    assert time.monotonic() - start < 10.0, out
    # the plant stopped before its last step says so (130); the others end with 0
    assert status == (130 if module == 'plant_sim_node' else 0), out
    assert 'Traceback' not in out
