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
The controller's reliability rules, tested on their units and in closed loops.

Messages read by name, stamps on the step grid, no valid message displaced, no step lost
without its cause; ``use_sim_time`` read-only; ``policy_class`` checked at start.
"""

from diagnostic_msgs.msg import DiagnosticStatus
from fault_harness import audit, run_loop, state_nan
import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.core.pgmpc import SOLVED
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes.input_check import grid_offset_s, InputGate
from pgmpc_ros.nodes.matching import StepLedger, StepPairs
from pgmpc_ros.nodes.parameters import NodeConfigError
import pytest
from ros_helpers import DT

STEPS = 24


# Units -----------------------------------------------------------------------------------

def test_by_name_maps_a_permutation_and_refuses_bad_names():
    values = np.array([2000.0, 10.0])
    np.testing.assert_array_equal(conv.by_name(['x2', 'x1'], values, ['x1', 'x2'], 'state'),
                                  [10.0, 2000.0])
    assert conv.by_name(['x1', 'x2'], values, ['x1', 'x2'], 'state') is values
    for names, words in ((['foo/bar', 'x2'], "unknown ['foo/bar'], missing ['x1']"),
                         (['x1', 'x1'], "duplicate ['x1'], missing ['x2']"),
                         ([], '0 names for 2 values'),
                         (['x1', 'x2', 'x3'], '3 names for 2 values')):
        with pytest.raises(conv.NameMismatch, match='state') as info:
            conv.by_name(names, values, ['x1', 'x2'], 'state')
        assert words in str(info.value)
    # only the forecast has no names, and then it must have none
    assert conv.by_name([], values, [], 'forecast') is values
    with pytest.raises(conv.NameMismatch, match='expected none'):
        conv.by_name(['p'], values[:1], [], 'forecast')


def test_stamped_vector_reads_by_name_and_a_mismatch_carries_the_stamp():
    msg = conv.vector_msg([5.0, 1.0, 2.0, 3.0, 4.0], (1800, 0),
                          ['u5', 'u1', 'u2', 'u3', 'u4'])
    stamp, u = conv.stamped_vector(msg, interface.INPUT_NAMES, 'command')
    assert stamp == (1800, 0) and u.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    msg.name = ['u1'] * 5
    with pytest.raises(conv.NameMismatch) as info:
        conv.stamped_vector(msg, interface.INPUT_NAMES, 'command')
    assert info.value.stamp == (1800, 0)
    x, w = conv.query_of(conv.query_msg(np.array([1.0, 2.0]), np.array([3.0]), (0, 0), 'q'),
                         2)
    assert x.tolist() == [1.0, 2.0] and w.tolist() == [3.0]


def test_the_gate_refuses_a_stamp_off_the_grid_by_more_than_the_tolerance():
    from pgmpc_ros.energy.model import energy_ocp
    gate = InputGate(energy_ocp(N=4), max_age_steps=2, dt_s=DT, stamp_tol_s=1e-3)
    assert grid_offset_s((1800, 1), DT) == pytest.approx(1e-9)
    assert grid_offset_s((1799, 999_000_000), DT) == pytest.approx(1e-3)
    assert gate.on_grid('state', (1800, 999_999)).ok
    assert gate.on_grid('forecast', (1799, 999_000_000)).ok
    verdict = gate.on_grid('state', (1800, 500_000_000))
    assert not verdict.ok and 'off the step grid by 0.5 s' in verdict.reason
    assert 'nearest step 1' in verdict.reason
    assert not gate.on_grid('forecast', (3600, 2_000_000)).ok
    assert gate.counts['state_grid'] == 1 and gate.counts['forecast_grid'] == 1


def test_step_pairs_keep_every_step_and_match_by_stamp():
    pairs = StepPairs()
    x = np.zeros(2)
    pairs.add_state((0, 0), x)
    pairs.add_state((3600, 0), x + 2)      # stamped two steps ahead, before forecast 0
    pairs.add_forecast((0, 0), np.ones(3))
    stamp, x0, _ = pairs.take()
    assert stamp == (0, 0) and x0.tolist() == [0.0, 0.0]
    pairs.add_state((1800, 0), x + 1)
    pairs.add_forecast((1800, 0), np.ones(3))
    assert pairs.take()[0] == (1800, 0)
    assert pairs.pending_state() == ((3600, 0), pairs.pending_state()[1])
    # a state taken alone keeps the newest forecast before it for the step data
    assert pairs.take_state()[0] == (3600, 0)
    assert pairs.forecast_before((3600, 0))[0] == (1800, 0)


def test_the_ledger_gives_every_lost_step_its_cause():
    ledger = StepLedger()
    ledger.note(0, 'state_rejected', 'state rejected: not finite')
    ledger.note(0, 'forecast', 'a valid state, no valid forecast')   # a valid one after it
    ledger.note(1, 'state_rejected', 'state rejected: off the grid')
    assert [(k, c) for k, c, _ in ledger.commanded(3)] == [
        (0, 'forecast'), (1, 'state_rejected'), (2, 'no_state')]
    ledger.note(4, 'unsafe', 'no safe command')
    ledger.note(4, 'state_rejected', 'a lesser cause does not replace it')
    assert [(k, c) for k, c, _ in ledger.commanded(5)] == [(4, 'unsafe')]
    assert ledger.commanded(6) == [] and ledger.lost == 4
    assert ledger.counts == {'no_state': 1, 'state_rejected': 1, 'forecast': 1, 'unsafe': 1}
    # a new timeline: its first state, rejected as stale before the clock went back, counts
    ledger.note(0, 'state_rejected', 'state is stale')
    ledger.note(5, 'state_rejected', 'of the old timeline, after the new one starts')
    ledger.restart(now_step=1)
    assert [(k, c) for k, c, _ in ledger.commanded(1)] == [(0, 'state_rejected')]
    assert ledger.lost == 5


# Closed loops ----------------------------------------------------------------------------

def _names(names, order):
    """Return a fault publishing the state with ``names`` and its values in ``order``."""
    def fault(state, forecast, k):
        state.name = list(names)
        state.position = [state.position[i] for i in order]
        return state, forecast
    return fault


def _restamped(msg, stamp):
    copy = conv.vector_msg(list(msg.position), stamp, list(msg.name))
    return copy


def _forecast_ns_late(state, forecast, k):
    sec, nanosec = conv.stamp_of(forecast)
    return state, _restamped(forecast, (sec, nanosec + 1))


def _two_states_1ns_apart(state, forecast, k):
    sec, nanosec = conv.stamp_of(state)
    return [state, _restamped(state, (sec, nanosec + 1))], forecast


def _good_then_bad(bad):
    def fault(state, forecast, k):
        garbage, _ = bad(_restamped(state, conv.stamp_of(state)), None, k)
        return [state, garbage], forecast
    return fault


def _bad_then_good(bad):
    def fault(state, forecast, k):
        garbage, _ = bad(_restamped(state, conv.stamp_of(state)), None, k)
        return [garbage, state], forecast
    return fault


def _forecast_nan(forecast):
    forecast.position = [float('nan')] + list(forecast.position[1:])
    return forecast


def _forecast_misnamed(forecast):
    forecast.name = ['p'] * len(forecast.position)
    return forecast


def _forecast_good_then_bad(bad):
    def fault(state, forecast, k):
        return state, [forecast, bad(_restamped(forecast, conv.stamp_of(forecast)))]
    return fault


def _forecast_bad_then_good(bad):
    def fault(state, forecast, k):
        return state, [bad(_restamped(forecast, conv.stamp_of(forecast))), forecast]
    return fault


def _ahead_between_state_and_forecast(state, forecast, k):
    ahead = _restamped(state, conv.stamp_of_step(k + 2, DT))
    return [state, ahead], forecast


#: Faults after which every step still gets its command, the same as without them.
TOLERATED = {
    3: _names(['x2', 'x1'], [1, 0]),
    6: _forecast_ns_late,
    9: _two_states_1ns_apart,
    12: _good_then_bad(state_nan),
    14: _bad_then_good(state_nan),
    16: _good_then_bad(_names(['x1', 'foo/bar'], [0, 1])),
    18: _bad_then_good(_names(['x1', 'x1'], [0, 1])),
    20: _ahead_between_state_and_forecast,
    7: _forecast_good_then_bad(_forecast_nan),
    10: _forecast_bad_then_good(_forecast_nan),
    15: _forecast_good_then_bad(_forecast_misnamed),
    22: _forecast_bad_then_good(_forecast_misnamed),
}


def test_tolerated_faults_leave_every_command_as_without_them(ros_isolated, tmp_path):
    clean = run_loop(tmp_path / 'clean', STEPS)
    loop = run_loop(tmp_path / 'faults', STEPS, TOLERATED)
    node = loop.pgmpc
    assert loop.run.missed == 0 and clean.run.missed == 0
    assert node.level_counts == clean.pgmpc.level_counts
    assert node.level_counts[SOLVED] >= STEPS - 2
    np.testing.assert_array_equal(loop.run.inputs, clean.run.inputs)
    np.testing.assert_array_equal(loop.run.states, clean.run.states)
    assert node.ledger.lost == 0
    # the garbage was rejected by kind, nothing valid was
    assert {k: n for k, n in node.gate.counts.items() if n} == {
        'state_finite': 2, 'state_names': 2, 'forecast_finite': 2, 'forecast_names': 2}
    assert node.without_forecast == 0
    assert audit(loop, STEPS)['violating'] == 0


def _forecast_named(state, forecast, k):
    forecast.name = ['p'] * len(forecast.position)
    return state, forecast


def _state_off_grid(state, forecast, k):
    sec, nanosec = conv.stamp_of(state)
    return _restamped(state, (sec, nanosec + 500_000_000)), forecast


#: Faults that cost their step its command: step -> (kind rejected, cause of the lost step).
REJECTED = {
    5: ('state_names', 'state_rejected', _names(['x1', 'foo'], [0, 1])),
    9: ('state_names', 'state_rejected', _names(['x1', 'x1'], [0, 1])),
    13: ('state_names', 'state_rejected', _names(['x1'], [0])),
    17: ('state_grid', 'state_rejected', _state_off_grid),
}
#: A misnamed forecast: after ``forecast_timeout`` the step is acted on without a solve.
FORECAST_MISNAMED = 21


def test_every_step_without_a_command_is_counted_with_its_cause(ros_isolated, tmp_path):
    faults = {k: fault for k, (_, _, fault) in REJECTED.items()}
    faults[FORECAST_MISNAMED] = _forecast_named
    loop = run_loop(tmp_path / 'bag', STEPS, faults, pgmpc={'forecast_timeout': 0.3},
                    plant={'command_timeout': 1.5})
    node = loop.pgmpc
    kinds, causes = {}, {}
    for kind, cause, _ in REJECTED.values():
        kinds[kind] = kinds.get(kind, 0) + 1
        causes[cause] = causes.get(cause, 0) + 1
    assert {k: n for k, n in node.gate.counts.items() if n} == {**kinds, 'forecast_names': 1}
    assert node.without_forecast == 1
    commanded = {c.header.stamp.sec // 1800 for c in loop.probe.commands}
    assert sorted(set(range(STEPS)) - commanded) == sorted(REJECTED)
    assert loop.run.missed == len(REJECTED) == node.ledger.lost
    assert {c: n for c, n in node.ledger.counts.items() if n} == causes
    statuses = loop.probe.statuses()
    errors = [m for level, m, _ in statuses if level == DiagnosticStatus.ERROR]
    assert any("unknown ['foo']" in m for m in errors)
    assert any("duplicate ['x1']" in m for m in errors)
    assert any('off the step grid' in m for m in errors)
    assert any('forecast has names' in m for m in errors)
    assert any(v.get('step') == str(FORECAST_MISNAMED) and 'forecast rejected' in m
               for _, m, v in statuses)
    # the step after each lost one says so in its status (WARN at least)
    notes = [(int(v['step']), level) for level, m, v in statuses
             if 'step(s) before without a command' in m]
    assert [k for k, _ in notes] == [k + 1 for k in sorted(REJECTED)]
    assert all(level != DiagnosticStatus.OK for _, level in notes)
    last = statuses[-1][2]
    assert last['lost_steps'] == str(len(REJECTED))
    assert last['lost_state_rejected'] == '4' and last['lost_forecast'] == '0'
    assert audit(loop, STEPS)['violating'] == 0


def test_a_step_whose_only_forecast_is_rejected_waits_for_a_valid_one(ros_isolated,
                                                                      tmp_path):
    """With ``forecast_timeout: 0`` (wait) it gets no command: lost, the rejection its cause."""
    steps, bad = 8, 4
    loop = run_loop(tmp_path / 'bag', steps, {bad: _forecast_named},
                    plant={'command_timeout': 1.0})
    node = loop.pgmpc
    commanded = {c.header.stamp.sec // 1800 for c in loop.probe.commands}
    assert sorted(set(range(steps)) - commanded) == [bad]
    assert node.without_forecast == 0 and loop.run.missed == 1
    assert {c: n for c, n in node.ledger.counts.items() if n} == {'forecast': 1}
    warned = [v for _, m, v in loop.probe.statuses()
              if 'step(s) before without a command (forecast)' in m]
    assert [v['step'] for v in warned] == [str(bad + 1)]
    assert audit(loop, steps)['violating'] == 0


# Parameters ------------------------------------------------------------------------------

def test_use_sim_time_is_read_only_at_runtime(ros_context):
    from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
    from rclpy.parameter import Parameter
    node = PgmpcNode(context=ros_context,
                     parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        result = node.set_parameters([Parameter('use_sim_time', value=False)])[0]
        assert not result.successful and 'use_sim_time is read-only' in result.reason
        assert node.get_parameter('use_sim_time').value is True
        assert node.get_clock().clock_type.name == 'ROS_TIME'
    finally:
        node.destroy_node()


class WrongSizePolicy:
    """A policy class whose instances answer three numbers instead of five."""

    def __init__(self, params):
        self.params = params

    def __call__(self, x, w):
        return np.zeros(3)


class RaisingPolicy:
    """A policy class whose instances raise on every call."""

    def __init__(self, params):
        self.params = params

    def __call__(self, x, w):
        raise RuntimeError('no model loaded')


def not_a_class(x, w):
    """Return zero: a policy function, callable but not a class."""
    return np.zeros(5)


@pytest.mark.parametrize('spec, words', [
    ('os:system', "'os:system' is a builtin_function_or_method, not a class"),
    ('test_reliability:not_a_class', 'is a function, not a class'),
    ('test_reliability:WrongSizePolicy', 'gave 3 numbers, expected 5 finite ones'),
    ('test_reliability:RaisingPolicy', 'raised RuntimeError: no model loaded'),
    ('builtins:dict', "policy_class 'builtins:dict'"),
])
@pytest.mark.parametrize('node_module', ['pgmpc_node', 'policy_node'])
def test_policy_class_must_be_a_class_of_policies(ros_context, spec, words, node_module):
    import importlib
    from rclpy.parameter import Parameter
    module = importlib.import_module(f'pgmpc_ros.nodes.{node_module}')
    node_class = module.PgmpcNode if node_module == 'pgmpc_node' else module.PolicyNode
    with pytest.raises(NodeConfigError) as info:
        node_class(context=ros_context,
                   parameter_overrides=[Parameter('policy_class', value=spec)])
    assert words in str(info.value) and len(str(info.value).splitlines()) == 1


def test_a_bad_policy_class_is_one_line_and_exit_2(ros_isolated, capfd):
    from pgmpc_ros.nodes import pgmpc_node
    status = pgmpc_node.main(['pgmpc_node', '--ros-args', '-p', 'policy_class:=os:system'])
    err = capfd.readouterr().err.strip().splitlines()
    assert status == 2
    assert not any('Traceback' in line for line in err), err
    assert err[-1].startswith('pgmpc_node: error: ') and 'not a class' in err[-1], err


# The command check ------------------------------------------------------------------------

def test_a_blended_command_resets_pgmpc_and_the_next_centre_is_the_policy_rollout(
        ros_isolated, tmp_path):
    """
    PG-MPC, eta2_margin > 0, a plant less efficient than the model: some commands blended.

    A blended command was not the plan behind the centre, so the controller is reset and
    the next step's centre is ``phi_pi(N; x)`` of the state the plant really reached.
    """
    from pgmpc_ros.energy.prices import write_prices
    from pgmpc_ros.core.pgmpc import x_f0
    from pgmpc_ros.energy.price_profile import default_prices

    csv = tmp_path / 'prices.csv'
    write_prices(csv, default_prices()[144:])
    loop = run_loop(tmp_path / 'bag', 96, pgmpc={'controller': 'pgmpc', 'eta2_margin': 0.03},
                    plant={'eta2': 0.93, 'command_timeout': 5.0, 'x0': [100.0, 300.0],
                           'price_csv': str(csv)})
    node, run = loop.pgmpc, loop.run
    statuses = [v for _, _, v in loop.probe.statuses() if 'safety_action' in v]
    blended = [int(v['step']) for v in statuses if v['safety_action'] in ('blended', 'fallback')]
    assert blended and blended[-1] < 95, blended
    assert node.controller_resets == len(blended) and sum(run.rejected.values()) == 0
    resets = {int(v['step']): int(v['controller_resets']) for v in statuses}
    centres = {conv.step_of(m, DT): conv.stamped_vector(m, interface.STATE_NAMES)[1]
               for m in loop.probe.x_f}
    n = node.ocp.N
    for k in blended:
        assert resets[k] == resets.get(k - 1, 0) + 1
        expected = x_f0(node.ocp, node.controller.policy, run.states[k + 1],
                        loop.plant.prices[k + 1:k + 2 + n])
        np.testing.assert_allclose(centres[k + 1], expected, rtol=0, atol=1e-9)
    # elsewhere the centre follows the plan (x_f+ = f(x0(N), pi(x0(N)))), not a rollout
    others = [k for k in range(1, 96) if k - 1 not in blended]
    assert any(np.abs(centres[k] - x_f0(node.ocp, node.controller.policy, run.states[k],
                                        loop.plant.prices[k:k + 1 + n])).max() > 1e-3
               for k in others)


class FaultyController:
    """The node's own controller, but NaN at some steps and far out of bounds at others."""

    def __init__(self, controller, nan_steps, wild_steps):
        self._controller = controller
        self.nan_steps, self.wild_steps = set(nan_steps), set(wild_steps)
        self.calls = 0

    def __getattr__(self, name):
        return getattr(self._controller, name)

    def step(self, x, w):
        from dataclasses import replace
        decision = self._controller.step(x, w)
        k, self.calls = self.calls, self.calls + 1
        if k in self.nan_steps:
            return replace(decision, u=np.full(decision.u.shape, np.nan))
        if k in self.wild_steps:
            return replace(decision, u=decision.u + 1e6)
        return decision


def test_nan_or_out_of_bounds_commands_are_never_published(ros_isolated, tmp_path):
    nan_steps, wild_steps = (3, 9, 15), (6, 12, 18)

    def faulty(loop, nodes):
        node = nodes['pgmpc']
        node.controller = FaultyController(node.controller, nan_steps, wild_steps)

    loop = run_loop(tmp_path / 'bag', STEPS, between=faulty)
    node, run = loop.pgmpc, loop.run
    assert run.missed == 0 and sum(run.rejected.values()) == 0
    assert len(loop.probe.commands) == STEPS
    for msg in loop.probe.commands:
        u = conv.stamped_vector(msg, interface.INPUT_NAMES)[1]
        assert np.all(np.isfinite(u)) and np.all(np.abs(u) < 1e5), u
    assert node.safety_counts['fallback'] + node.safety_counts['blended'] >= 6
    for k in nan_steps + wild_steps:
        np.testing.assert_array_equal(run.inputs[k], loop.plant.grid_only)
    assert audit(loop, STEPS)['violating'] == 0
