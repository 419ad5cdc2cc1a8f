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
Fault injection on the inputs of pgmpc_node: garbage states and bad or missing forecasts.

The real plant publishes garbage instead of its state or forecast at chosen steps
(:class:`fault_harness.FaultyPlant`). Each test asserts that the loop completes, that
no recorded command breaks a constraint, that the bag holds what was published, and what
the node did with each fault (counted by kind, reported in /diagnostics).
"""

from diagnostic_msgs.msg import DiagnosticStatus
from fault_harness import (audit, forecast_missing, forecast_stamp, forecast_values,
                           nothing, report, run_loop, state_inf, state_nan, state_stamp,
                           state_unreadable, state_values)
import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.core.pgmpc import CANDIDATE, SAFE, SOLVED
from pgmpc_ros.nodes import conversions as conv

STEPS = 30


def test_gate_refuses_a_forecast_from_the_future_and_sees_the_clock_go_back():
    from pgmpc_ros.energy.model import energy_ocp
    from pgmpc_ros.nodes.input_check import InputGate

    gate = InputGate(energy_ocp(N=4), max_age_steps=2)
    prices = np.ones(5)
    assert gate.forecast(prices, 12, 10).ok
    verdict = gate.forecast(prices, 13, 10)
    assert not verdict.ok and gate.counts['forecast_future'] == 1
    assert gate.forecast(prices, 500, None).ok          # no clock yet: not checked
    assert gate.forecast(prices).ok
    # The clock going back behind the last accepted state by more than the age limit.
    x = np.array([1200.0, 6720.0])
    assert gate.state(x, 10, 10).ok and gate.last_state_step == 10
    assert not gate.clock_went_back(None) and not gate.clock_went_back(8)
    assert not gate.state(x, 0, 8).ok                   # stale: the clock is still near
    assert gate.clock_went_back(7) and gate.last_state_step is None
    assert not gate.clock_went_back(7)
    assert gate.state(x, 0, 0).ok


# Garbage states, three steps apart (a fault right after another changes which check
# fires first, e.g. "backwards" needs an accepted state just before).
STATE_FAULTS = {
    1: ('state_size', state_unreadable),       # raw bytes that are no JointState
    3: ('state_finite', state_nan),
    6: ('state_finite', state_inf),
    9: ('state_names', state_values([1200.0, 6720.0, 1.0])),     # 2 names, 3 values
    12: ('state_names', state_values([1200.0])),
    15: ('state_bounds', state_values([2400.0 + 100.0, 6720.0])),
    18: ('state_bounds', state_values([1200.0, -50.0])),
    21: ('state_stale', state_stamp(-5)),
    24: ('state_backwards', state_stamp(-2)),
    27: ('state_future', state_stamp(+100)),
}


def test_garbage_states_are_rejected_and_no_command_is_published_for_them(ros_isolated,
                                                                          tmp_path):
    faults = {k: fault for k, (_, fault) in STATE_FAULTS.items()}
    loop = run_loop(tmp_path / 'bag', STEPS, faults,
                    plant={'command_timeout': 1.5})
    figures = audit(loop, STEPS)
    node, run = loop.pgmpc, loop.run
    # Each fault was counted under its kind, and nothing else was rejected.
    expected = {}
    for kind, _ in STATE_FAULTS.values():
        expected[kind] = expected.get(kind, 0) + 1
    assert {k: n for k, n in node.gate.counts.items() if n} == expected
    # No command for a step without a valid state: the plant timed out and applied
    # grid-only there; every other step was solved.
    commanded = [c.header.stamp.sec // 1800 for c in loop.probe.commands]
    assert sorted(set(range(STEPS)) - set(commanded)) == sorted(STATE_FAULTS)
    assert run.missed == len(STATE_FAULTS) and figures['rejected_by_plant'] == 0
    for k in STATE_FAULTS:
        np.testing.assert_array_equal(run.inputs[k], loop.plant.grid_only)
    assert node.level_counts[SOLVED] == STEPS - len(STATE_FAULTS)
    # After each gap the controller starts afresh from the current state.
    assert node.controller_resets == len(STATE_FAULTS)
    # /diagnostics: an ERROR with the reason for each rejected state.
    errors = [(m, v) for level, m, v in loop.probe.statuses()
              if level == DiagnosticStatus.ERROR and m.startswith('state rejected')]
    assert len(errors) == len(STATE_FAULTS)
    assert any('stale' in m for m, _ in errors) and any('backwards' in m for m, _ in errors)
    last = loop.probe.statuses()[-1][2]
    assert last['input_rejected'] == str(len(STATE_FAULTS))
    assert last['rejected_state_bounds'] == '2'
    # The recorder kept the unreadable bytes as they came; the bag reader skips and counts
    # them.
    assert bags.unreadable_messages(loop.bag_dir) == {interface.STATE: 1}
    assert figures['violating'] == 0
    report('garbage_states', inputs=node.gate.accepted + node.gate.rejected,
           faults=len(STATE_FAULTS), survived=len(STATE_FAULTS), **figures)


FORECAST_FAULTS = {
    4: ('forecast_finite', forecast_values(lambda p: np.where(np.arange(p.size) == 7,
                                                              np.nan, p))),
    8: ('forecast_short', forecast_values(lambda p: p[:10])),
    12: ('forecast_finite', forecast_values(lambda p: np.full(p.size, np.inf))),
    16: ('', forecast_missing),     # the price feed stops for three steps
    17: ('', forecast_missing),
    18: ('', forecast_missing),
    # a forecast stamped far ahead (a wrong clock at the price feed): held as the newest it
    # would hold back every later forecast; rejected, the step waits as for a missing one
    21: ('forecast_future', forecast_stamp(+1000)),
    24: ('', nothing),              # the plant publishes nothing at all
}


def test_bad_or_missing_forecasts_give_a_checked_command_without_a_solve(ros_isolated,
                                                                         tmp_path):
    faults = {k: fault for k, (_, fault) in FORECAST_FAULTS.items()}
    loop = run_loop(tmp_path / 'bag', STEPS, faults,
                    pgmpc={'forecast_timeout': 1.0}, plant={'command_timeout': 4.0})
    figures = audit(loop, STEPS)
    node, run = loop.pgmpc, loop.run
    assert {k: n for k, n in node.gate.counts.items() if n} == {
        'forecast_finite': 2, 'forecast_short': 1, 'forecast_future': 1}
    # A command for every step but the one with no state at all.
    commanded = {c.header.stamp.sec // 1800 for c in loop.probe.commands} - {STEPS}
    assert run.missed == 1 and len(commanded) == STEPS - 1
    levels = {int(v['step']): v['fallback_level'] for level, m, v in loop.probe.statuses()
              if 'fallback_level' in v}
    # The plant's final state (after the last step) comes without a forecast, so the node
    # may act on it too after forecast_timeout; the finished plant ignores that command.
    without = {int(v['step']) for level, m, v in loop.probe.statuses()
               if 'fallback_level' in v and 'forecast' in m}
    assert without - {STEPS} == {4, 8, 12, 16, 17, 18, 21}
    # Whether the node acted on that final state (and the probe saw it) is a race with the
    # end of the run; the node's own record says whether it did.
    acted_on_final = node._last_step == STEPS
    assert node.without_forecast == 7 + acted_on_final
    # The first step without a forecast uses the candidate of the previous plan, the next
    # ones (no candidate: the controller was reset) the safe input; then solved again.
    for k in (4, 8, 12, 16, 21):
        assert levels[k] == 'candidate', (k, levels[k])
    assert levels[17] == levels[18] == 'safe'
    assert levels[19] == levels[22] == levels[25] == 'solved'
    np.testing.assert_array_equal(run.inputs[17], loop.plant.grid_only)
    within = [level for k, level in levels.items() if k < STEPS]
    assert within.count('candidate') == 5 and within.count('safe') == 2
    assert node.level_counts[CANDIDATE] + node.level_counts[SAFE] == 7 + acted_on_final
    assert figures['violating'] == 0
    report('bad_forecasts', inputs=node.gate.accepted + node.gate.rejected,
           faults=len(FORECAST_FAULTS), survived=len(FORECAST_FAULTS), **figures)


def battery1_below_empty(by_kwh):
    """Return a fault reporting battery 1 ``by_kwh`` below empty (the rest as it is)."""
    def fault(state, forecast, k):
        state.position = [-float(by_kwh), float(state.position[1])]
        return state, forecast
    return fault


def test_a_state_a_hair_outside_the_bounds_is_used_and_brought_back(ros_isolated, tmp_path):
    """Within ``state_tolerance`` (default 1 kWh) a state is used as it is; beyond, rejected."""
    steps = 12
    loop = run_loop(tmp_path / 'bag', steps,
                    {4: battery1_below_empty(0.5), 8: battery1_below_empty(5.0)},
                    plant={'command_timeout': 1.5})
    figures = audit(loop, steps)
    node, run = loop.pgmpc, loop.run
    assert node.states_outside == 1
    assert {k: n for k, n in node.gate.counts.items() if n} == {'state_bounds': 1}
    commanded = sorted({c.header.stamp.sec // 1800 for c in loop.probe.commands} - {steps})
    assert commanded == [k for k in range(steps) if k != 8] and run.missed == 1
    assert figures['rejected_by_plant'] == 0 and figures['violating'] == 0
    # The command of step 4 takes the reported x1 = -0.5 back within the bounds:
    # x1+ = -0.5 + eta1 u2 - u4 / eta1 >= 0 (planned from a clipped 0 it would not).
    u = next(conv.vector_of(c) for c in loop.probe.commands
             if c.header.stamp.sec // 1800 == 4)
    assert -0.5 + 0.99 * u[1] - u[3] / 0.99 >= -1e-6
    assert run.states[4][0] > 1.0
    last = loop.probe.statuses()[-1][2]
    assert last['states_outside'] == '1' and last['rejected_state_bounds'] == '1'
