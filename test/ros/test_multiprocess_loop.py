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
The three nodes (and the recorder) as separate OS processes over DDS on loopback.

plant_sim_node, policy_node (``mode: guide``), pgmpc_node (``policy_source: topic``) and
bag_recorder_node run as four processes with ``--params-file config/pgmpc.yaml``, a unique
``ROS_DOMAIN_ID`` and localhost-only discovery, and complete a 48-step lockstep loop. The
plant's total equals the core closed loop's on the same scenario within 1e-6 relative.
A plant and a pgmpc_node started in a namespace (``-r __ns:=/site_b``) run their loop there.
"""

import re
import subprocess
import time

from node_processes import finish, node_process
import numpy as np
from pgmpc_ros import bags, interface
import pytest

STEPS = 48

pytestmark = pytest.mark.slow


def test_three_processes_complete_48_steps(ros_domain, tmp_path):
    from pgmpc_ros.energy.prices import write_prices
    from pgmpc_ros.energy.runs import run
    from pgmpc_ros.energy.scenario import default_scenario

    scenario = default_scenario(STEPS)
    prices = tmp_path / 'prices.csv'
    write_prices(prices, scenario.prices)
    x0 = '[' + ', '.join(repr(float(v)) for v in scenario.x0) + ']'
    bag = tmp_path / 'loop_bag'
    terminal = [('tau', repr(float(scenario.terminal.tau))),
                ('rho', repr(float(scenario.terminal.rho)))]
    procs = {
        'bag_recorder_node': node_process('bag_recorder_node', ros_domain,
                                          ('bag_dir', bag), ('label', 'pgmpc')),
        'policy_node': node_process('policy_node', ros_domain, ('mode', 'guide'),
                                    ('use_sim_time', 'true')),
        'pgmpc_node': node_process('pgmpc_node', ros_domain, ('policy_source', 'topic'),
                                   ('use_sim_time', 'true'), ('horizon', scenario.N),
                                   *terminal),
    }
    time.sleep(2.0)  # let the others start; the plant waits for the controller anyway
    # and for the recorder: step 0 is published once pgmpc_node and the recorder have
    # matched the state topic (under load discovery took longer than the 2 s above, and
    # the recorder missed states 0 to 2)
    plant = node_process('plant_sim_node', ros_domain, ('steps', STEPS), ('x0', x0),
                         ('price_csv', prices), ('wait_for_subscribers', 2),
                         ('horizon', scenario.N + 1), ('command_timeout', 30.0))
    try:
        out, _ = plant.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        plant.kill()
        out, _ = plant.communicate(timeout=10)
        logs = {name: finish(p)[1] for name, p in procs.items()}
        pytest.fail(f'the loop did not finish in 240 s; plant:\n{out}\n'
                    + '\n'.join(f'--- {n}:\n{text}' for n, text in logs.items()))
    finally:
        time.sleep(0.5)  # the recorder takes the last messages
        results = {name: finish(p) for name, p in procs.items()}
    assert plant.returncode == 0, f'plant_sim_node exited {plant.returncode}:\n{out}'
    last = [line for line in out.splitlines() if line.strip()][-1]
    match = re.search(r'total_cost=([-+0-9.eE]+|nan|inf)', last)
    assert match, f'the last log line has no total_cost=: {last!r}'
    assert 'missed=0' in last, last
    for name, (status, text) in results.items():
        assert status == 0, f'{name} exited {status}:\n{text}'
    ros_total = float(match.group(1))
    core_total = run('pgmpc', scenario).total_cost
    assert ros_total == pytest.approx(core_total, rel=1e-6)

    # the recorder process saw the whole loop, each message at its step
    data = bags.read_topics(bag)
    assert data[interface.COMMAND].steps.tolist() == list(range(STEPS))
    assert data[interface.STATE].steps.tolist() == list(range(STEPS + 1))
    assert len(data[interface.POLICY_QUERY].steps) >= STEPS
    answers, queries = data[interface.POLICY_ANSWER], data[interface.POLICY_QUERY]
    assert answers.steps.tolist() == queries.steps.tolist()
    run_bag = bags.read_run(bag)
    assert run_bag.total_cost == pytest.approx(ros_total, rel=1e-12)
    assert np.all(np.diff(run_bag.cost_steps) == 1)


def test_a_site_in_a_namespace_runs_as_processes(ros_domain):
    """Run plant and pgmpc processes in /site_b: the loop completes, the root stays empty."""
    from pgmpc_ros.energy.runs import run
    from pgmpc_ros.energy.scenario import default_scenario
    import rclpy
    from rclpy.context import Context

    steps, site = 24, '/site_b'
    pgmpc = node_process('pgmpc_node', ros_domain, ('use_sim_time', 'true'), namespace=site)
    plant = None
    context = Context()
    rclpy.init(args=[], context=context)
    try:
        probe = rclpy.create_node('root_probe', context=context)
        deadline = time.monotonic() + 30.0
        names = set()
        wanted = {f'{site}/pgmpc/command', f'{site}/pgmpc/plan', f'{site}/pgmpc/x_f'}
        # discovery announces a process's publishers one by one: wait for all of them
        while not wanted <= names and time.monotonic() < deadline:
            time.sleep(0.1)
            names = {name for name, _ in probe.get_topic_names_and_types()}
        probe.destroy_node()
        plant = node_process('plant_sim_node', ros_domain, ('steps', steps),
                             ('command_timeout', 30.0), namespace=site)
        try:
            out, _ = plant.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            plant.kill()
            out, _ = plant.communicate(timeout=10)
    finally:
        rclpy.try_shutdown(context=context)
        status, pgmpc_out = finish(pgmpc)
    assert wanted <= names
    assert not names & {interface.COMMAND, interface.PLAN, interface.X_F, interface.STATE}
    assert plant is not None and plant.returncode == 0, out
    assert status == 0, pgmpc_out
    last = [line for line in out.splitlines() if line.strip()][-1]
    assert 'missed=0' in last and 'rejected=0' in last, last
    total = float(re.search(r'total_cost=([-+0-9.eE]+)', last).group(1))
    assert total == pytest.approx(run('pgmpc', default_scenario(steps)).total_cost, rel=1e-9)
