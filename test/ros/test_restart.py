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
Restart: pgmpc_node dies mid-episode and a fresh one takes over.

* In one process (:mod:`fault_harness`): the controller node is destroyed at
  step ``DOWN``; the lockstep plant times out and applies grid-only while it is gone; a new
  ``PgmpcNode`` is started in the same Context once the plant reached step ``BACK``. The new
  node acts on the plant's latched state at once, re-initialises its centre from it
  (``x_f = phi_pi(N; x)``, the paper's initial step) and the loop completes; every command
  of both nodes is in the bag and keeps the constraints.
* As OS processes over DDS (``ROS_DOMAIN_ID`` of its own, localhost discovery): the
  pgmpc_node process is SIGKILLed mid-run and started again; the plant finishes, status 0.
"""

import re
import signal
import time

from fault_harness import audit, command_violation, make_pgmpc, report, run_loop
from node_processes import finish, node_process
import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.core.pgmpc import x_f0
from pgmpc_ros.energy.model import grid_only_input, RulePolicy
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes.in_process import InProcessLoop
import pytest
from ros_helpers import deep, DT

STEPS = 24
DOWN, BACK = 10, 12
#: Short plant timeout: a step without a controller costs this many wall seconds.
COMMAND_TIMEOUT = 2.0


def test_pgmpc_node_restarted_mid_episode_reinitialises_and_completes(ros_isolated,
                                                                      tmp_path):
    nodes_seen = {}

    def kill_and_restart(loop, nodes):
        plant = nodes['plant']
        assert loop.spin_until(lambda: plant.k >= DOWN, 60.0)
        nodes_seen['old'] = nodes.pop('pgmpc')
        loop.remove(nodes_seen['old'])
        assert loop.spin_until(lambda: plant.k >= BACK, 60.0)
        nodes['pgmpc'] = nodes_seen['new'] = make_pgmpc(loop)
        # Run to the end here, until the recorder holds every command (and centre) the probe
        # got: it checkpoints every step and, on a loaded machine, may lag the probe.
        probe, recorder = nodes['probe'], nodes['recorder']

        def recorded():
            counts = recorder.counts
            return plant.done and all(counts.get(topic, 0) >= len(probe.commands)
                                      for topic in (interface.COMMAND, interface.X_F))
        assert loop.spin_until(recorded, 120.0)

    loop = run_loop(tmp_path / 'bag', STEPS,
                    plant={'command_timeout': COMMAND_TIMEOUT}, between=kill_and_restart)
    figures = audit(loop, STEPS)
    old, new = nodes_seen['old'], nodes_seen['new']
    assert loop.pgmpc is new and old is not new
    run, plant = loop.run, loop.plant

    # Who commanded what: the old node up to its death, nobody, then the new node to the end.
    commanded = [conv.step_of(m, DT) for m in loop.probe.commands]
    last_old, first_new = old._last_step, commanded[old.steps_done]
    assert old.steps_done == last_old + 1 and DOWN - 1 <= last_old <= DOWN + 1
    assert commanded == list(range(last_old + 1)) + list(range(first_new, STEPS))
    assert first_new >= BACK and new.steps_done == STEPS - first_new
    assert figures['commands'] == old.steps_done + new.steps_done
    # The steps without a controller were missed and got the grid-only input.
    gap = range(last_old + 1, first_new)
    assert len(gap) >= BACK - DOWN - 1 and run.missed == len(gap)
    assert figures['rejected_by_plant'] == 0
    grid = grid_only_input(plant.params)
    for k in gap:
        np.testing.assert_array_equal(run.inputs[k], grid)

    # The new node's first step started afresh from the plant's state of that step.
    data = bags.read_topics(loop.bag_dir, [interface.X_F])[interface.X_F]
    by_step = dict(zip(data.steps.tolist(), data.values))
    assert set(by_step) == set(commanded)
    N = new.ocp.N
    w = plant.prices[first_new:first_new + N + 1].reshape(-1, 1)
    expected = x_f0(new.ocp, RulePolicy(new.params), run.states[first_new], w)
    np.testing.assert_allclose(by_step[first_new], expected, rtol=0.0, atol=1e-9)
    # ... not the centre the old controller would have carried on with.
    assert old.controller.x_f is not None
    assert not np.allclose(by_step[first_new], old.controller.x_f)
    diagnostics = [v for _, _, v in loop.probe.statuses() if 'fallback_level' in v]
    first = next(v for v in diagnostics if int(v['step']) == first_new)
    assert first['fallback_level'] == 'solved' and first['safety_action'] == 'passed'
    assert new.level_counts[0] == new.steps_done      # solved at every step after restart

    assert figures['violating'] == 0
    report('pgmpc_node_restart', faults=1, survived=1, down_steps=len(gap),
           first_new_step=first_new, **figures)


def test_plant_restarted_with_its_clock_back_at_zero_is_commanded_at_once(ros_isolated):
    """
    A new plant (its steps and ``/clock`` back at 0) is commanded from its first tick on.

    The first plant runs ``first`` steps; a new ``plant_sim_node`` then starts from the last
    state, its clock back at step 0. The controller sees its clock go back and starts
    afresh; otherwise every new state would be rejected as going backwards (the last
    accepted one is of step ``first``) and the plant would apply grid-only after each
    timeout.
    """
    from pgmpc_ros.nodes.plant_sim_node import PlantSimNode

    first, second = 6, 5
    with InProcessLoop(discovery='OFF') as loop:
        controller = make_pgmpc(loop)
        plant = loop.node(PlantSimNode, parameters={'steps': first,
                                                    'command_timeout': COMMAND_TIMEOUT})
        assert loop.run([plant], 60.0).done
        assert plant.missed == 0 and controller.steps_done == first
        x_end = [float(v) for v in plant.result().states[-1]]
        loop.remove(plant)
        again = loop.node(PlantSimNode, parameters={
            'steps': second, 'command_timeout': COMMAND_TIMEOUT, 'x0': x_end})
        assert loop.run([again], 60.0).done
    run = again.result()
    # Its clock back at 0 is a time like any other once the clock has run: step 0 of the
    # new plant is commanded (its state is not rejected as going backwards). The old
    # controller's latched last command may reach the new plant: ignored as stale.
    assert run.missed == 0 and sum(run.rejected.values()) == 0
    assert run.inputs.shape[0] == second
    assert controller.clock_resets == 1
    assert controller.ledger.lost == 0 and controller.ledger.last_commanded == second - 1
    assert controller.steps_done == first + second
    assert controller.level_counts[0] == controller.steps_done     # all solved


# OS processes ----------------------------------------------------------------------------

PROC_STEPS = 40
KILL_AT = 8             # SIGKILL once the plant published the state of this step
PROC_TIMEOUT = 2.0      # the plant's command_timeout in the process test


def _kill_and_restart_processes(env):
    """
    Run the plant and pgmpc_node processes, SIGKILL the controller, start a new one.

    Returns what a probe in this process received (topic -> messages), the processes'
    ``(status, output)`` by name, the problem met (None) and the step of the kill.
    """
    from pgmpc_ros.nodes import qos
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    seen = {interface.COMMAND: [], interface.STATE: []}

    def steps(topic):
        return [conv.step_of(m, DT) for m in seen[topic]]

    outputs, problem, killed_at, controllers = {}, None, None, []
    with InProcessLoop() as loop:      # the fixture's domain, localhost discovery
        probe = loop.node(Node, 'restart_probe')
        for topic, profile in ((interface.COMMAND, qos.COMMAND_QOS),
                               (interface.STATE, qos.STATE_QOS)):
            probe.create_subscription(JointState, topic, seen[topic].append, deep(profile))
        # The plant first: it publishes step 0 and waits for a controller. Once the probe
        # holds that state it is matched with the plant and receives every later state.
        plant = node_process('plant_sim_node', env, ('steps', PROC_STEPS),
                             ('command_timeout', PROC_TIMEOUT))
        try:
            if not loop.spin_until(lambda: 0 in steps(interface.STATE), 60.0, 0.01):
                return seen, outputs, 'the probe did not receive the state of step 0', None
            controllers.append(node_process('pgmpc_node', env, ('use_sim_time', 'true')))
            if not loop.spin_until(lambda: KILL_AT in steps(interface.STATE), 60.0, 0.001):
                return seen, outputs, f'the plant did not reach step {KILL_AT}', None
            controllers[0].send_signal(signal.SIGKILL)
            killed_at = max(steps(interface.STATE))
            outputs['killed pgmpc_node'] = finish(controllers[0])
            # Restart once the plant has timed out at least once without a controller.
            loop.spin_until(lambda: killed_at + 2 in steps(interface.STATE), 30.0)
            controllers.append(node_process('pgmpc_node', env, ('use_sim_time', 'true')))
            if not loop.spin_until(lambda: PROC_STEPS in steps(interface.STATE), 90.0):
                problem = 'the plant did not reach its last step'
            loop.spin_until(lambda: plant.poll() is not None, 20.0)
            loop.settle(0.3)
        finally:
            outputs['plant_sim_node'] = finish(plant)
            if controllers:
                outputs['pgmpc_node'] = finish(controllers[-1])
    return seen, outputs, problem, killed_at


@pytest.mark.slow
def test_sigkilled_pgmpc_process_restarted_the_plant_finishes(ros_domain):
    """
    SIGKILL the pgmpc_node process at step ``KILL_AT``, start a new one: the plant finishes.

    The probe (in this process) is matched with the plant before the plant steps, so it
    holds every state. Discovery of each pgmpc_node process by the probe can lag its first
    commands by up to a DDS announcement period (seconds, while a step takes milliseconds),
    so the commands it saw are a subset, checked as such. The plant's transitions tell
    what it applied: grid-only exactly on the steps without a command in time (its
    ``missed``), a command on every other step.
    """
    from pgmpc_ros.energy.model import energy_ocp, EnergyParams
    from pgmpc_ros.energy.price_profile import default_prices, DEFAULT_X0

    start = time.monotonic()
    seen, outputs, problem, killed_at = _kill_and_restart_processes(ros_domain)
    wall_s = time.monotonic() - start

    def steps(topic):
        return [conv.step_of(m, DT) for m in seen[topic]]

    logs = '\n'.join(f'--- {name} (exit {status}):\n{text}'
                     for name, (status, text) in outputs.items())
    assert problem is None, f'{problem}\n{logs}'
    assert outputs['killed pgmpc_node'][0] == -signal.SIGKILL, logs
    assert outputs['plant_sim_node'][0] == 0, logs
    assert outputs['pgmpc_node'][0] == 0, logs
    done = [line for line in outputs['plant_sim_node'][1].splitlines() if 'done:' in line]
    assert done, logs
    assert f'steps={PROC_STEPS} ' in done[-1] and 'rejected=0' in done[-1], done[-1]
    missed = int(re.search(r'missed=(\d+)', done[-1]).group(1))

    # What the plant applied, from its states: grid-only or a command, step by step.
    states = dict(zip(steps(interface.STATE),
                      (conv.vector_of(m) for m in seen[interface.STATE])))
    assert sorted(states) == list(range(PROC_STEPS + 1))
    np.testing.assert_array_equal(states[0], DEFAULT_X0)
    params = EnergyParams()
    ocp, prices, grid = energy_ocp(params, N=48), default_prices(), grid_only_input(params)
    # A command without battery flow (an exact simplex vertex) moves the state as grid only
    # does: a step whose command the probe saw doing that is a commanded step.
    flowless = {k for k, msg in zip(steps(interface.COMMAND), seen[interface.COMMAND])
                if np.array_equal(ocp.f(states[k], conv.vector_of(msg), prices[k:k + 1]),
                                  states[k])}
    grid_steps = [k for k in range(PROC_STEPS) if k not in flowless
                  and np.array_equal(ocp.f(states[k], grid, prices[k:k + 1]), states[k + 1])]
    # One block of grid-only steps while no controller ran: the killed process commanded
    # every step before it, the restarted one every step after it (rejected=0: accepted).
    assert len(grid_steps) == missed >= 1
    assert grid_steps == list(range(grid_steps[0], grid_steps[-1] + 1))
    assert KILL_AT <= grid_steps[0] <= killed_at + 3
    assert PROC_STEPS - 1 - grid_steps[-1] >= PROC_STEPS // 2, 'the new process took over'
    # Every command the probe saw keeps the constraints at the plant's state of its step,
    # and was applied; only the first and the last step of the gap may hold one that was
    # not (the kill came before the plant got it; the new process answered after the
    # plant's timeout for a step that had waited since before it started).
    commanded = steps(interface.COMMAND)
    assert commanded == sorted(set(commanded)), 'a step was commanded twice'
    violating, ignored = 0, []
    for k, msg in zip(commanded, seen[interface.COMMAND]):
        u, x, w_k = conv.vector_of(msg), states[k], prices[k:k + 1]
        violating += command_violation(ocp, x, u, w_k) > 0.0
        if not np.array_equal(ocp.f(x, u, w_k), states[k + 1]):
            ignored.append(k)
    assert violating == 0
    assert set(ignored) <= {grid_steps[0], grid_steps[-1]}, (ignored, grid_steps)
    assert commanded and commanded[-1] == PROC_STEPS - 1   # the new process's last command
    report('pgmpc_process_sigkill', faults=1, survived=1, steps=PROC_STEPS, missed=missed,
           commands_seen=len(commanded), violating=violating, wall_s=round(wall_s, 1))
