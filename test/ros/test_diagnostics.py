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
/diagnostics as diagnostic_updater publishes it: hardware_id, heartbeats, levels of steps.

An aggregator marks a status STALE after 5 s without it; control steps are 1800 s apart, so
every node sends a heartbeat once a second of wall time whatever the sim clock does.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from pgmpc_ros import interface
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.diagnostics import HEARTBEAT_KEY, HEARTBEAT_PERIOD_S, is_heartbeat
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
from pgmpc_ros.nodes.policy_node import PolicyNode
import pytest
from rclpy.node import Node
from ros_helpers import deep, Probe

NAMES = ('pgmpc_node: controller', 'plant_sim_node: plant', 'policy_node: policy')


class Arrivals(Node):
    """Record each /diagnostics status with the wall time it arrived."""

    def __init__(self, **kwargs):
        super().__init__('arrivals', **kwargs)
        self.statuses = []
        self.create_subscription(DiagnosticArray, interface.DIAGNOSTICS, self._on_message,
                                 deep(qos.DIAGNOSTICS_QOS))

    def _on_message(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        self.statuses += [(now, status) for status in msg.status]

    def heartbeats(self, name: str) -> list:
        """Return ``[(arrival, status)]`` of the heartbeats of status ``name``."""
        return [(t, s) for t, s in self.statuses if s.name == name and is_heartbeat(s)]


def controller_beats(probe) -> list:
    """Return the controller's heartbeat statuses the probe received."""
    return [m.status[0] for m in probe.heartbeats if m.status[0].name == NAMES[0]]


@pytest.mark.parametrize('site_id', [None, 'site_007'])
def test_every_node_sends_a_1_hz_heartbeat_with_its_hardware_id(ros_isolated, site_id):
    """No control step happens (the plant waits for subscribers): heartbeats all the same."""
    extra = {} if site_id is None else {'site_id': site_id}
    seconds = 4.5
    with InProcessLoop(discovery='OFF') as loop:
        arrivals = loop.node(Arrivals)
        pgmpc = loop.node(PgmpcNode, parameters={'use_sim_time': True, **extra})
        loop.node(PolicyNode, parameters=extra)
        plant = loop.node(PlantSimNode, parameters={'wait_for_subscribers': 10, **extra})
        start = time.monotonic()
        loop.settle(seconds)
        assert plant.k == 0 and not plant.started and pgmpc.steps_done == 0
    for name in NAMES:
        beats = arrivals.heartbeats(name)
        assert 3 <= len(beats) <= 6, (name, len(beats))
        gaps = [b[0] - a[0] for a, b in zip(beats, beats[1:])]
        assert all(0.5 * HEARTBEAT_PERIOD_S < gap < 2.0 * HEARTBEAT_PERIOD_S
                   for gap in gaps), (name, gaps)
        assert beats[0][0] - start < 2.0 * HEARTBEAT_PERIOD_S
        for _, status in beats:
            assert status.hardware_id == (site_id or 'none')
            assert status.level == DiagnosticStatus.OK, (name, status.message)
            values = {kv.key: kv.value for kv in status.values}
            assert float(values[HEARTBEAT_KEY]) == HEARTBEAT_PERIOD_S
    last = {kv.key: kv.value for kv in arrivals.heartbeats(NAMES[0])[-1][1].values}
    # the controller's heartbeat carries its counters
    assert last['lifecycle_state'] == 'active' and last['last_step'] == ''
    assert last['count_solved'] == '0' and last['input_rejected'] == '0'
    plant_values = {kv.key: kv.value for kv in arrivals.heartbeats(NAMES[1])[-1][1].values}
    assert plant_values['missed'] == '0' and plant_values['step'] == '0'


def test_step_statuses_carry_the_hardware_id(ros_isolated):
    with InProcessLoop(discovery='OFF') as loop:
        loop.node(PgmpcNode, parameters={'use_sim_time': True, 'site_id': 'bess-3'})
        probe = loop.node(Probe)
        plant = loop.node(PlantSimNode, parameters={'steps': 3, 'command_timeout': 30.0})
        assert loop.run([plant], timeout_s=60.0).done
        loop.spin_until(lambda: len(probe.diagnostics) >= 3, timeout_s=5.0)
    assert [int(conv.diagnostic_values(m)['step']) for m in probe.diagnostics] == [0, 1, 2]
    assert {m.status[0].hardware_id for m in probe.diagnostics} == {'bess-3'}


def test_a_step_whose_policy_did_not_answer_is_not_ok(ros_isolated):
    """
    The policy node goes silent after step 2.

    Step 3 is solved with the centre it holds, but the centre update asks the policy,
    which does not answer: WARN, not OK "solved". Step 4 has no centre: the safe input, ERROR.
    The heartbeat then sums up the last step.
    """
    with InProcessLoop(discovery='OFF') as loop:
        loop.node(PgmpcNode, parameters={'use_sim_time': True, 'policy_source': 'topic',
                                         'policy_timeout': 0.3})
        policy = loop.node(PolicyNode, background=True)
        probe = loop.node(Probe)
        plant = loop.node(PlantSimNode, parameters={'steps': 5, 'command_timeout': 30.0})

        def on_step(k):
            if k == 2:
                assert loop.spinner(policy).pause()
        assert loop.run([plant], timeout_s=60.0, on_step=on_step).done
        loop.spin_until(lambda: len(probe.diagnostics) >= 5, timeout_s=5.0)
        before = len(controller_beats(probe))       # the next one comes after step 4
        loop.spin_until(lambda: len(controller_beats(probe)) > before, timeout_s=3.0)
    statuses = [(level, m, v) for level, m, v in probe.statuses()]
    assert [int(v['step']) for _, _, v in statuses] == list(range(5))
    levels = [level for level, _, _ in statuses]
    fallback = [v['fallback_level'] for _, _, v in statuses]
    assert levels[:3] == [DiagnosticStatus.OK] * 3 and fallback[:3] == ['solved'] * 3
    assert fallback[3] == 'solved' and levels[3] == DiagnosticStatus.WARN
    assert 'policy_timeout' in statuses[3][1] and statuses[3][2]['policy_timeouts'] == '1'
    assert fallback[4] == 'safe' and levels[4] == DiagnosticStatus.ERROR
    beats = controller_beats(probe)
    assert len(beats) > before and beats[-1].level == DiagnosticStatus.ERROR
    assert 'last step 4' in beats[-1].message


def test_a_heartbeat_due_after_its_node_was_destroyed_publishes_nothing(ros_isolated):
    """An executor may still run a timer event queued before the node was destroyed."""
    with InProcessLoop(discovery='OFF') as loop:
        loop.node(Arrivals)             # a subscriber: the heartbeat is published
        policy = loop.node(PolicyNode)
        assert loop.spin_until(lambda: policy.status.heartbeats > 0, 5.0)
        beats = policy.status.heartbeats
        loop.remove(policy)
        policy.status.beat()            # the queued event, run on the destroyed node
        assert policy.status.heartbeats == beats
