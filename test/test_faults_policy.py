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
Fault injection: the policy_node that pgmpc_node asks (``policy_source: topic``) goes silent.

The policy node stops answering mid-run (its thread stops spinning it) and answers again six steps
later. pgmpc_node
must not hang: each policy query times out after ``policy_timeout`` and, once one has timed
out, the other queries of the same step fail at once; the core's chain falls back.
"""

from pgmpc_ros.core.pgmpc import SAFE
from pgmpc_ros.nodes.spinning import spin_until
from test_faults_common import audit, report, run_loop

STEPS = 30
DOWN, BACK = 8, 14


def test_policy_node_that_stops_answering_does_not_stall_the_loop(ros_context, tmp_path):
    def kill_and_restart(executor, nodes):
        plant = nodes['plant']
        assert spin_until(executor, lambda: plant.k >= DOWN, 60.0)
        # The policy node stops answering: its thread stops spinning it.
        policy_node, spinner = nodes['policy'], nodes['policy_spinner']
        assert spinner.pause()
        answered = policy_node.answered
        assert spin_until(executor, lambda: plant.k >= BACK, 60.0)
        assert policy_node.answered == answered     # it really was silent
        spinner.resume()                            # and answers again

    loop = run_loop(ros_context, tmp_path / 'bag', STEPS,
                    pgmpc={'policy_source': 'topic', 'policy_timeout': 1.0},
                    plant={'command_timeout': 30.0}, policy={}, between=kill_and_restart,
                    timeout_s=300.0)
    figures = audit(loop, STEPS)
    node, policy = loop.pgmpc, loop.pgmpc.topic_policy
    # Every step got its command although the policy was gone for six steps.
    assert loop.run.missed == 0 and figures['commands'] == STEPS
    statuses = [v for _, m, v in loop.probe.statuses() if 'fallback_level' in v]
    assert [int(v['step']) for v in statuses] == list(range(STEPS))
    levels = [v['fallback_level'] for v in statuses]
    # Before it went silent every query was answered in time (a round trip takes about a
    # millisecond: the policy node runs in a thread of its own).
    assert set(levels[:DOWN]) <= {'solved', 'recentred'}, levels
    timeouts = [0] + [int(v['policy_timeouts']) for v in statuses]
    # At most one wait of policy_timeout per step; the other queries failed at once.
    assert max(b - a for a, b in zip(timeouts, timeouts[1:])) == 1
    assert policy.failed_fast >= 1 and timeouts[-1] == policy.timeouts
    # While it was gone there was no centre: the safe input, checked, every step.
    assert levels[DOWN + 1:BACK] == ['safe'] * (BACK - DOWN - 1), levels
    assert all(timeouts[k + 1] - timeouts[k] == 1 for k in range(DOWN + 1, BACK))
    assert node.level_counts[SAFE] == levels.count('safe')
    # The policy node answers again: PG-MPC re-centres and solves again, every step.
    back = next(k for k in range(BACK, STEPS) if levels[k] != 'safe')
    assert back <= BACK + 1 and set(levels[back:]) <= {'solved', 'recentred'}, levels
    assert figures['violating'] == 0
    report('policy_node_dies', queries=policy.queries, timeouts=policy.timeouts,
           failed_fast=policy.failed_fast, faults=1, survived=1,
           steps_without_policy=BACK - DOWN, **figures)
