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
The fault-injection harness of the ROS tests (``ros/test_faults_*.py``, ``ros/test_restart.py``).

* :class:`FaultyPlant`: the real ``plant_sim_node`` whose state and forecast messages of
  chosen steps are replaced by garbage (or not published) by a fault function.
* :func:`run_loop`: plant, controller, policy node, the bag recorder and a probe in an
  :class:`~pgmpc_ros.nodes.in_process.InProcessLoop`; returns the nodes, the probe and the
  bag.
* :func:`audit`: every recorded command against the core's ``input_violation``, the exact
  input bounds and the next state's bounds, and the bag against what the plant did.
* :func:`report`: prints one line of figures (run pytest with ``-s`` to see them).

``ros/test_fault_harness.py`` checks the harness itself: the audit does count a violating command.
"""

import time

import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.core.problem import input_violation, state_violation
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes.bag_recorder_node import BagRecorderNode
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.policy_node import PolicyNode
from rclpy.serialization import serialize_message
from ros_helpers import DT, Probe

#: Round-off allowed on E u = e of a published command (safe_command: 1e-12 relative).
BALANCE_TOL = 1e-9
#: Next state allowance (core.safety.STATE_TOL).
STATE_TOL = 1e-6

#: Figures of every run in this session: name -> dict.
FIGURES = {}


class FaultyPlant(PlantSimNode):
    """
    The plant, with the state/forecast messages of some steps replaced.

    ``faults`` maps a step to ``fault(state_msg, forecast_msg, k) -> (state, forecast)``;
    a None message is not published, a list is published in its order. The plant's own
    state and accounting are untouched.
    """

    def __init__(self, faults, **kwargs):
        self.faults = dict(faults)
        self.injected = []
        super().__init__(**kwargs)

    def _publish_step(self) -> None:
        fault = None if self.done else self.faults.get(self.k)
        if fault is None:
            super()._publish_step()
            return
        stamp = self._stamp(self.k)
        state = conv.state_msg(self._states[-1], stamp)
        forecast = conv.forecast_msg(self.prices[self.k:self.k + self.horizon], stamp)
        state, forecast = fault(state, forecast, self.k)
        self.injected.append(self.k)
        self._clock_pub.publish(conv.clock_msg(stamp))
        for msg in _messages(state):
            self._state_pub.publish(msg)
        for msg in _messages(forecast):
            self._forecast_pub.publish(msg)
        self._step_started = time.monotonic()


def _messages(item) -> list:
    """Return the messages a fault gave for one topic: None, one message or a list."""
    if item is None:
        return []
    return list(item) if isinstance(item, list) else [item]


# Fault functions ------------------------------------------------------------------------

def state_unreadable(state, forecast, k):
    """Publish bytes that are no ``JointState`` in place of the state (a fault)."""
    return serialize_message(state)[:30], forecast


def state_values(values):
    """Return a fault replacing the state's numbers by ``values``."""
    def fault(state, forecast, k):
        state.position = [float(v) for v in values]
        return state, forecast
    return fault


def state_nan(state, forecast, k):
    """Replace x1 by NaN."""
    state.position = [float('nan'), state.position[1]]
    return state, forecast


def state_inf(state, forecast, k):
    """Replace x2 by +inf."""
    state.position = [state.position[0], float('inf')]
    return state, forecast


def state_stamp(offset_steps):
    """Return a fault stamping the (correct) state ``offset_steps`` steps off."""
    def fault(state, forecast, k):
        state.header.stamp = conv.stamp_msg(conv.stamp_of_step(k + offset_steps, DT))
        return state, forecast
    return fault


def forecast_values(make):
    """Return a fault replacing the forecast's prices by ``make(prices)``."""
    def fault(state, forecast, k):
        forecast.position = [float(v) for v in make(np.array(forecast.position))]
        return state, forecast
    return fault


def forecast_stamp(offset_steps):
    """Return a fault stamping the (correct) forecast ``offset_steps`` steps off."""
    def fault(state, forecast, k):
        forecast.header.stamp = conv.stamp_msg(conv.stamp_of_step(k + offset_steps, DT))
        return state, forecast
    return fault


def forecast_missing(state, forecast, k):
    """Do not publish the forecast."""
    return state, None


def nothing(state, forecast, k):
    """Publish neither state nor forecast."""
    return None, None


# The loop --------------------------------------------------------------------------------

class Loop:
    """The nodes of one run and what they recorded."""

    def __init__(self, plant, pgmpc, probe, bag_dir, wall_s):
        self.plant, self.pgmpc, self.probe = plant, pgmpc, probe
        self.bag_dir, self.wall_s = bag_dir, wall_s
        self.run = plant.result()


def make_pgmpc(loop, **overrides):
    """Add a pgmpc_node on sim time with ``overrides`` to ``loop``; return it."""
    return loop.node(PgmpcNode, parameters=dict(use_sim_time=True, **overrides))


def run_loop(bag_dir, steps, faults=(), pgmpc=None, plant=None, policy=None, between=None,
             timeout_s=120.0):
    """
    Run the loop of ``steps`` steps; return a :class:`Loop`.

    Parameters
    ----------
    bag_dir : pathlib.Path
        The (new) bag directory of the recorder.
    steps : int
        Steps of the plant.
    faults : dict
        Step -> fault function of :class:`FaultyPlant`.
    pgmpc, plant, policy : dict
        Parameter overrides of the nodes (policy: None = no policy node; it is spun by a
        thread of its own, ``loop.spinner(nodes['policy'])`` pauses it).
    between : callable, optional
        ``between(loop, nodes) -> None``, called once after the start to change the graph
        mid-run (kill and restart nodes, :meth:`InProcessLoop.remove`); it spins the loop
        itself.
    timeout_s : float
        Wall seconds the loop may take.

    """
    with InProcessLoop(discovery='OFF') as loop:
        nodes = {'pgmpc': make_pgmpc(loop, **(pgmpc or {}))}
        if policy is not None:
            # pgmpc_node blocks in its callback while it asks the policy (topic)
            nodes['policy'] = loop.node(PolicyNode, parameters=dict(use_sim_time=True,
                                                                    **policy),
                                        background=True)
        nodes['probe'] = probe = loop.node(Probe, 'fault_probe')
        nodes['recorder'] = recorder = loop.add(BagRecorderNode(
            str(bag_dir), dt_s=DT, label='faults', context=loop.context))
        plant_values = {'steps': steps, 'command_timeout': 5.0}
        plant_values.update(plant or {})
        nodes['plant'] = plant_node = loop.node(FaultyPlant, dict(faults),
                                                parameters=plant_values)
        start = time.monotonic()
        if between is not None:
            between(loop, nodes)
        assert loop.run([plant_node], timeout_s).done, \
            f'the loop did not finish: step {plant_node.k} of {steps}'

        # The last messages reach the probe and the bag: wait until the bag holds every
        # command the probe saw and every state the plant surely published (the recorder
        # checkpoints each step and may lag on a loaded machine), then a little more.
        def drained():
            counts = recorder.counts
            return (counts.get(interface.COMMAND, 0) >= len(probe.commands)
                    >= plant_node.k - plant_node.missed
                    and counts.get(interface.STATE, 0)
                    >= plant_node.k + 1 - len(plant_node.injected))
        loop.spin_until(drained, 10.0)
        loop.settle(0.2)
        wall_s = time.monotonic() - start
    return Loop(plant_node, nodes['pgmpc'], probe, bag_dir, wall_s)


def command_violation(ocp, x, u, w_k) -> float:
    """Return how far ``u`` breaks a constraint at state ``x`` (0 when it keeps them all)."""
    u = np.asarray(u, dtype=float)
    if u.shape != (ocp.n_u,) or not np.all(np.isfinite(u)):
        return float('inf')
    bounds = max(0.0, float(np.max(ocp.u_lb - u)), float(np.max(u - ocp.u_ub)))
    balance = max(0.0, input_violation(ocp, u, w_k) - BALANCE_TOL)
    beyond = max(0.0, state_violation(ocp, ocp.f(x, u, w_k)) - STATE_TOL)
    return max(bounds, balance, beyond)


def audit(loop, steps):
    """
    Check every command recorded in the bag and the bag against the plant; return figures.

    Asserts that the loop completed, that the bag holds exactly the probe's commands (one
    per commanded step, in order), that the plant applied each of them, that its states
    are in the bag, and counts the commands that break a constraint.
    """
    run, plant, ocp = loop.run, loop.plant, loop.plant.ocp
    assert plant.done and run.inputs.shape == (steps, ocp.n_u)
    assert np.all(np.isfinite(run.states))
    # raw: the garbage states a fault published are in the bag as they were sent
    data = bags.read_topics(loop.bag_dir, [interface.COMMAND, interface.STATE], raw=True)
    cmd = data[interface.COMMAND]
    probe_steps = [conv.step_of(m, DT) for m in loop.probe.commands]
    assert cmd.steps.tolist() == probe_steps, 'the bag lost or added commands'
    np.testing.assert_array_equal(
        cmd.values, np.array([conv.vector_of(m) for m in loop.probe.commands]))
    assert probe_steps == sorted(set(probe_steps)), 'a step was commanded twice'
    violating = 0
    for k, u in zip(cmd.steps, cmd.values):
        w_k = plant.prices[k:k + 1]
        violating += command_violation(ocp, run.states[k], u, w_k) > 0.0
        if k < steps:   # a command on the final state (the run is over) is not applied
            np.testing.assert_array_equal(run.inputs[k], u)   # the plant applied it
    # Every true state the plant published is in the bag (a replaced one was not sent).
    state = data[interface.STATE]
    n_x = ocp.n_x   # the bag pads shorter rows with NaN when a garbage state was longer
    good = {int(k) for k, x in zip(state.steps, state.values)
            if 0 <= k <= steps and np.array_equal(x[:n_x], run.states[k])
            and np.all(np.isnan(x[n_x:]))}
    published = set(range(steps + 1)) - set(plant.injected)
    assert published <= good, f'states missing from the bag: {sorted(published - good)}'
    return {'commands': len(probe_steps), 'violating': int(violating),
            'missed': run.missed, 'rejected_by_plant': sum(run.rejected.values())}


def report(name, **figures):
    """Store and print one line of figures."""
    FIGURES[name] = figures
    print(f'\nFIGURES {name}: ' + ' '.join(f'{k}={v}' for k, v in figures.items()))
