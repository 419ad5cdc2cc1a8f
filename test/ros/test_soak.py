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
A soak test: 20,000 steps of PG-MPC with faults injected at random.

One controller (PG-MPC, N = 4 so that a step is quick, the policy asked over topics) runs
through :data:`SEGMENTS` plants in turn, each of :data:`SEGMENT_STEPS` steps (a plant
restart: a new plant from step 0, the clock going back). At random steps a plant publishes
garbage states and forecasts (NaN, misnamed, off the step grid, negative prices), some
replacing the valid message (the step is lost, or acted on without a solve after
:data:`FORECAST_TIMEOUT_S`), most next to it, before or after it (nothing may be lost, no
step acted on without a solve); in each segment the policy node is killed and a new one
started a few dozen steps later. No recorder: the plant's own accounts are the record.

It asserts no unsafe command (the plants rejected none, every state within the bounds),
every lost step accounted for (the plants' missed steps are the controller's lost steps,
by cause) and a bounded growth of the process's memory; it prints its counts (``-s``).
"""

import time

from fault_harness import FaultyPlant, state_nan
import numpy as np
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes.in_process import InProcessLoop
from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
from pgmpc_ros.nodes.policy_node import PolicyNode
import pytest

SEGMENTS = 20
SEGMENT_STEPS = 1000
N = 4
#: Chance per step of a fault beside the valid messages, and of one replacing them.
P_BESIDE, P_REPLACE = 0.02, 0.004
#: No fault in the first and last steps of a segment: every lost step has a commanded
#: step after it in the same timeline, which is when the controller accounts for it.
QUIET = 3
#: The controller's forecast_timeout (wall s; the plant's command_timeout is 1 s).
FORECAST_TIMEOUT_S = 0.3
#: Wall seconds the whole soak may take.
BUDGET_S = 1500.0
#: Growth of the resident memory allowed from the end of the first segment to the end.
MEMORY_BOUND_MB = 40.0


def _rss_mb() -> float:
    with open('/proc/self/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


def _copy(msg, stamp=None, names=None, values=None):
    return conv.vector_msg(list(msg.position) if values is None else values,
                           conv.stamp_of(msg) if stamp is None else stamp,
                           list(msg.name) if names is None else names)


def _garbage_state(state, rng):
    kind = rng.integers(4)
    if kind == 0:
        return state_nan(_copy(state), None, 0)[0]
    if kind == 1:
        return _copy(state, names=['x1', 'foo'])
    if kind == 2:
        sec, nanosec = conv.stamp_of(state)
        return _copy(state, stamp=(sec, nanosec + 250_000_000))
    return _copy(state, values=[float(v) + 1e5 for v in state.position])


def _garbage_forecast(forecast, rng):
    if rng.integers(2) == 0:
        return _copy(forecast, values=[-float(v) for v in forecast.position])
    return _copy(forecast, names=['p'] * len(forecast.position))


def _faults(rng, counts):
    """Return the faults of one segment (step -> fault function), counted in ``counts``."""
    faults = {}
    for k in range(QUIET, SEGMENT_STEPS - QUIET):
        draw = rng.random()
        if draw < P_REPLACE:
            if rng.integers(2) == 0:
                counts['state_replaced'] += 1
                faults[k] = lambda s, f, k, g=rng: (_garbage_state(s, g), f)
            else:
                counts['forecast_replaced'] += 1
                faults[k] = lambda s, f, k, g=rng: (s, _garbage_forecast(f, g))
        elif draw < P_REPLACE + P_BESIDE:
            counts['beside'] += 1
            first = rng.integers(2) == 0

            def beside(s, f, k, g=rng, first=first):
                bad_s, bad_f = _garbage_state(s, g), _garbage_forecast(f, g)
                if first:
                    return [bad_s, s], [bad_f, f]
                return [s, bad_s], [f, bad_f]
            faults[k] = beside
    return faults


def _segment(loop, policy, rng, counts, plants):
    """Run one plant of the soak, killing and restarting the policy node once; return it."""
    faults = _faults(rng, counts)
    plant = loop.node(FaultyPlant, faults, parameters={
        'steps': SEGMENT_STEPS, 'horizon': N + 1, 'command_timeout': 1.0})
    down = int(rng.integers(100, SEGMENT_STEPS - 200))
    assert loop.spin_until(lambda: plant.k >= down, BUDGET_S), 'the plant stalled'
    loop.remove(policy)                                         # killed
    counts['policy_kills'] += 1
    back = down + int(rng.integers(5, 30))
    assert loop.spin_until(lambda: plant.k >= back, BUDGET_S), 'the plant stalled'
    policy = loop.node(PolicyNode, parameters={'use_sim_time': True}, background=True)
    assert loop.run([plant], BUDGET_S).done, f'the plant stalled at step {plant.k}'
    plants.append(plant)
    return plant, policy


@pytest.mark.slow
def test_soak_20000_steps_with_random_faults(ros_isolated):
    rng = np.random.default_rng(20261221)
    counts = dict.fromkeys(('state_replaced', 'forecast_replaced', 'beside',
                            'policy_kills'), 0)
    plants, rss = [], []
    start = time.monotonic()
    with InProcessLoop(discovery='OFF') as loop:
        node = loop.node(PgmpcNode, parameters={
            'use_sim_time': True, 'horizon': N, 'policy_source': 'topic',
            'policy_timeout': 0.05, 'forecast_timeout': FORECAST_TIMEOUT_S})
        policy = loop.node(PolicyNode, parameters={'use_sim_time': True}, background=True)
        for _ in range(SEGMENTS):
            plant, policy = _segment(loop, policy, rng, counts, plants)
            loop.remove(plant)                                  # the next one restarts it
            rss.append(_rss_mb())
        wall_s = time.monotonic() - start
    runs = [plant.result() for plant in plants]
    ocp = node.ocp
    steps = sum(run.inputs.shape[0] for run in runs)
    missed = sum(run.missed for run in runs)
    rejected = sum(sum(run.rejected.values()) for run in runs)
    outside = sum(int(np.sum((run.states < ocp.x_lb - 1e-6) | (run.states > ocp.x_ub + 1e-6)))
                  for run in runs)
    figures = {
        'steps': steps, 'commands': node.steps_done, 'plant_restarts': SEGMENTS - 1,
        **counts, 'inputs_rejected': node.gate.rejected, 'lost_steps': node.ledger.lost,
        'late_commands': node.steps_done - (steps - missed),
        **{f'lost_{c}': n for c, n in node.ledger.counts.items()},
        'plant_missed': missed, 'without_forecast': node.without_forecast,
        'policy_timeouts': node.topic_policy.timeouts,
        'levels': dict(zip(('solved', 'recentred', 'candidate', 'policy', 'safe'),
                           node.level_counts)),
        'safety': dict(node.safety_counts), 'clock_resets': node.clock_resets,
        'unsafe_commands': rejected + outside,
        'rss_growth_mb': round(rss[-1] - rss[0], 1), 'wall_s': round(wall_s, 1)}
    print('\nsoak:', figures)
    assert steps == SEGMENTS * SEGMENT_STEPS >= 20_000
    assert rejected == 0 and outside == 0 and node.safety_counts['unsafe'] == 0
    # every step is either commanded or lost with its cause at the controller; a step the
    # plant took without a command is one of those lost, or one whose command came after
    # the plant's timeout, which the plant then ignored as stale (and logged)
    late = node.steps_done - (steps - missed)
    assert node.steps_done + node.ledger.lost == steps
    assert missed == node.ledger.lost + late
    assert 0 <= late <= sum(run.stale for run in runs) and late <= SEGMENTS
    # a replaced state costs its step, nothing else does (a restarted plant's first step
    # is commanded); only a replaced forecast makes a step go without a solve (a garbage
    # forecast beside the valid one, before or after it, does not)
    assert node.ledger.counts['state_rejected'] == counts['state_replaced']
    assert node.ledger.counts['forecast'] == 0
    assert node.without_forecast <= counts['forecast_replaced']
    assert node.ledger.counts['unsafe'] == 0
    assert node.clock_resets == SEGMENTS - 1
    assert node.topic_policy.timeouts >= SEGMENTS
    assert rss[-1] - rss[0] < MEMORY_BOUND_MB, rss
    assert wall_s < BUDGET_S
