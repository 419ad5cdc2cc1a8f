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
The three nodes in one process close the loop in lockstep and match the core exactly.

Each test has its own Context with DDS discovery OFF (fixture ``ros_context``).
"""

from dataclasses import fields
import math
import time

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
from pgmpc_ros.energy.runs import run
from pgmpc_ros.energy.scenario import default_scenario
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.pgmpc_node import listened, PgmpcNode, StatusCounters
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.policy_node import PolicyNode
import pytest
from ros_helpers import DT, Probe


STEPS = 48
COUNTERS = [f.name for f in fields(StatusCounters)]


def run_loop(controller='pgmpc', policy_source='inline', steps=STEPS):
    """Run plant, policy and (unless controller is 'policy') pgmpc nodes; return them."""
    scenario = default_scenario(steps=steps)
    pgmpc = None
    with InProcessLoop(discovery='OFF') as loop:
        if controller != 'policy':
            pgmpc = loop.node(PgmpcNode, parameters={
                'controller': controller, 'policy_source': policy_source,
                'use_sim_time': True})
        # a topic policy is asked from inside pgmpc_node's callback: its own thread answers
        policy = loop.node(PolicyNode, parameters={
            'mode': 'control' if controller == 'policy' else 'guide', 'use_sim_time': True},
            background=policy_source == 'topic')
        probe = loop.node(Probe)
        plant = loop.node(PlantSimNode, parameters={'steps': steps, 'command_timeout': 60.0})
        assert loop.run([plant], timeout_s=120.0).done, 'loop did not finish'
        loop.spin_until(lambda: len(probe.diagnostics) >= steps, timeout_s=5.0)
    return scenario, plant, pgmpc, policy, probe


def assert_matches_core(scenario, plant, name):
    """Assert the ROS run equals ``run(name, scenario)`` of the core."""
    core = run(name, scenario)
    ros = plant.result()
    assert ros.missed == 0 and sum(ros.rejected.values()) == 0
    assert ros.inputs.shape == core.inputs.shape
    assert math.isclose(ros.total_cost, core.total_cost, rel_tol=1e-6, abs_tol=1e-9)
    np.testing.assert_allclose(ros.states, core.states, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ros.inputs, core.inputs, rtol=1e-9, atol=1e-9)
    return core


@pytest.mark.parametrize('policy_source', ['inline', 'topic'])
def test_pgmpc_loop_equals_core(ros_isolated, policy_source):
    scenario, plant, pgmpc, policy, probe = run_loop('pgmpc', policy_source)
    core = assert_matches_core(scenario, plant, 'pgmpc')
    if policy_source == 'topic':
        assert policy.answered == pgmpc.topic_policy.queries >= 2 * STEPS
    else:
        assert policy.answered == 0
    # One command per step, stamped with its step, as the plant applied it.
    steps = [conv.step_of(m, DT) for m in probe.commands]
    assert steps == list(range(STEPS))
    np.testing.assert_array_equal(np.array([conv.vector_of(m) for m in probe.commands]),
                                  plant.result().inputs)
    # The centres x_f(k) are the core's.
    np.testing.assert_allclose(np.array([conv.vector_of(m) for m in probe.x_f]),
                               core.centres, rtol=1e-9, atol=1e-9)
    # Plans: N + 1 rows of [x, u], the first row is the state, no input on the last.
    plan = conv.plan_of(probe.plans[0])
    assert plan.shape == (scenario.N + 1, 7)
    np.testing.assert_array_equal(plan[0, :2], scenario.x0)
    assert np.all(np.isnan(plan[-1, 2:])) and np.all(np.isfinite(plan[:-1]))
    # Diagnostics: solved every step, terminal distance within tau.
    assert len(probe.diagnostics) == STEPS
    last = conv.diagnostic_values(probe.diagnostics[-1])
    assert probe.diagnostics[-1].status[0].level == DiagnosticStatus.OK
    assert last['fallback_level'] == 'solved' and last['count_solved'] == str(STEPS)
    assert last['step'] == str(STEPS - 1)
    assert float(last['terminal_distance']) <= scenario.terminal.tau + 1e-6
    assert float(last['solve_ms']) > 0.0 and last['solve_status'].startswith('optimal')
    # ... and every counter of the node after the step's values, each with its own value.
    keys = [v.key for v in probe.diagnostics[-1].status[0].values]
    assert keys[-len(COUNTERS):] == COUNTERS
    assert len(keys) == len(set(keys)) == 10 + len(COUNTERS)
    assert last['terminal_slack'] == '0.0'          # the hard terminal constraint
    assert last['input_accepted'] == str(2 * STEPS) and last['input_rejected'] == '0'
    assert last['safety_passed'] == str(STEPS) and last['rejected_state_stale'] == '0'
    assert float(last['tau']) == scenario.terminal.tau


def test_mpc_controller_equals_core(ros_isolated):
    scenario, plant, pgmpc, _, probe = run_loop('mpc')
    assert_matches_core(scenario, plant, 'mpc')
    assert pgmpc.level_counts[0] == STEPS
    assert len(probe.x_f) == 0, 'standard MPC has no terminal centre'
    assert len(probe.plans) == STEPS


def test_policy_node_control_mode_equals_core(ros_isolated):
    scenario, plant, _, policy, _ = run_loop('policy')
    assert_matches_core(scenario, plant, 'policy')
    assert policy.commands == STEPS


def test_streams_are_built_only_while_someone_listens(ros_isolated):
    """Without a listener no plan, x_f or status is built; a late listener gets every step."""
    steps, join = 24, 8
    scenario = default_scenario(steps=steps)
    built = []
    with InProcessLoop(discovery='OFF') as loop:
        pgmpc = loop.node(PgmpcNode, parameters={'use_sim_time': True})
        plant = loop.node(PlantSimNode, parameters={'steps': steps, 'command_timeout': 60.0})
        original = pgmpc._diagnostics
        pgmpc._diagnostics = lambda stamp, *rest: built.append(pgmpc._step(stamp)) or \
            original(stamp, *rest)
        assert loop.spin_until(lambda: plant.k >= join, timeout_s=60.0)
        assert built == [] and pgmpc.steps_done >= join
        probe = Probe(context=loop.context)
        # not spinning, the loop stands still until all three streams have matched
        streams = (pgmpc._plan_pub, pgmpc._x_f_pub, pgmpc._diag_pub)
        deadline = time.monotonic() + 10.0
        while not all(map(listened, streams)) and time.monotonic() < deadline:
            time.sleep(0.005)
        matched_at = plant.k
        loop.add(probe)
        assert loop.run([plant], timeout_s=60.0).done
        loop.spin_until(lambda: len(probe.diagnostics) >= len(built), timeout_s=5.0)
    # the loop is the core's all the same, and the probe got each step since it matched
    assert_matches_core(scenario, plant, 'pgmpc')
    assert built == list(range(matched_at, steps)) and matched_at >= join
    assert [conv.step_of(m, DT) for m in probe.x_f] == built
    assert len(probe.plans) == len(built)
    assert [int(conv.diagnostic_values(m)['step']) for m in probe.diagnostics] == built
    assert pgmpc.level_counts[0] == steps     # counted without a listener as well


def test_timer_trigger_on_sim_time_solves_each_due_step_once(ros_isolated):
    """A sim-time timer never fires at t = 0: step 0 times out, then one solve per step."""
    with InProcessLoop(discovery='OFF') as loop:
        pgmpc = loop.node(PgmpcNode, parameters={'trigger': 'timer', 'use_sim_time': True})
        plant = loop.node(PlantSimNode, parameters={'steps': 6, 'command_timeout': 0.5})
        assert loop.run([plant], timeout_s=60.0).done
    run = plant.result()
    assert run.missed == 1 and pgmpc.steps_done == 5
    np.testing.assert_array_equal(run.inputs[0], plant.grid_only)
    assert not np.array_equal(run.inputs[1], plant.grid_only)
