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
Golden-bag regression: a 96-step ROS closed loop compared topic by topic with a stored bag.

The run is ``pgmpc_demo``'s closed loop (plant, policy and pgmpc nodes and the recorder in
one process, default scenario, first 96 steps). Regenerate the golden bag, only when a
change of behaviour is intended, with::

    python -m pytest test/ros/test_golden_bag.py --regen-golden
    # or: PGMPC_REGEN_GOLDEN=1 python -m pytest test/ros/test_golden_bag.py
"""

from pathlib import Path
import shutil

import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.nodes.diagnostics import HEARTBEAT_KEY
import pytest

GOLDEN = Path(__file__).resolve().parents[1] / 'golden' / 'demo_pgmpc_96'
STEPS = 96
REGEN = 'python -m pytest test/ros/test_golden_bag.py --regen-golden'

#: Topics kept in the golden bag (the plan, 49 x 7 numbers a step, would make it ~200 KB).
GOLDEN_TOPICS = (
    interface.CLOCK, interface.STATE, interface.PRICE_FORECAST, interface.COMMAND,
    interface.X_F, interface.DIAGNOSTICS, interface.PLANT_COST,
)

#: Topics compared message by message; /diagnostics is compared by its step statuses only
#: (:func:`_step_statuses`): the nodes' heartbeats come once a second of wall time.
COMPARED_TOPICS = tuple(t for t in GOLDEN_TOPICS if t != interface.DIAGNOSTICS)

#: Tolerances per topic: the solver's optimum is reproducible to ~1e-8 (kWh, kW, EUR).
RTOL = 1e-6
ATOL = {interface.CLOCK: 0.0, interface.DIAGNOSTICS: 0.0, interface.PRICE_FORECAST: 1e-12,
        interface.STATE: 1e-5, interface.COMMAND: 1e-5, interface.X_F: 1e-5,
        interface.PLANT_COST: 1e-6}


@pytest.fixture(scope='module')
def demo_bag(tmp_path_factory):
    """Run the demo's closed loop for 96 steps with the recorder; return (result, bag)."""
    from pgmpc_ros.cli.demo import run_demo
    from pgmpc_ros.energy.price_profile import default_prices, DEFAULT_X0
    from pgmpc_ros.energy.scenario import Scenario

    bag = tmp_path_factory.mktemp('golden') / 'run'
    scenario = Scenario(prices=default_prices(), x0=DEFAULT_X0, steps=STEPS)
    result = run_demo(scenario, bag_dir=bag, discovery='OFF')
    return result, bag, scenario


def _step_statuses(bag):
    """Return ``[(step, name, level, fallback level)]`` of the step statuses, no heartbeat."""
    return [(d['step'], d['name'], d['level'], d['values'].get('fallback_level'))
            for d in bags.read_diagnostics(bag) if HEARTBEAT_KEY not in d['values']]


def test_run_bag_holds_every_step(demo_bag):
    from pgmpc_ros.energy.runs import run as core_run

    result, bag, scenario = demo_bag
    assert bags.is_complete(bag)
    data = bags.read_topics(bag)
    for topic in (interface.COMMAND, interface.X_F, interface.PLAN, interface.PLANT_COST,
                  interface.PRICE_FORECAST):
        assert data[topic].steps.tolist() == list(range(STEPS)), topic
    assert [status[0] for status in _step_statuses(bag)] == list(range(STEPS))
    assert data[interface.STATE].steps.tolist() == list(range(STEPS + 1))
    run = bags.read_run(bag)
    np.testing.assert_allclose(run.x, result['states'], rtol=0, atol=1e-9)
    np.testing.assert_allclose(run.u, result['inputs'], rtol=0, atol=1e-9)
    assert run.total_cost == pytest.approx(result['cost'], rel=1e-12)
    assert run.label == 'pgmpc'
    assert run.total_cost == pytest.approx(core_run('pgmpc', scenario).total_cost, rel=1e-6)


def test_matches_golden_bag(demo_bag, regen_golden, tmp_path):
    _, bag, _ = demo_bag
    if regen_golden:
        if GOLDEN.exists():
            shutil.rmtree(GOLDEN)
        GOLDEN.parent.mkdir(parents=True, exist_ok=True)
        bags.copy_bag(bag, GOLDEN, topics=GOLDEN_TOPICS, compress=True)
        size = sum(f.stat().st_size for f in GOLDEN.iterdir())
        pytest.skip(f'regenerated {GOLDEN} ({size} bytes); review and commit it')
    assert bags.is_complete(GOLDEN), f'no golden bag at {GOLDEN}: run {REGEN}'
    report = bags.compare_bags(GOLDEN, bag, rtol=RTOL, atol=ATOL, topics=COMPARED_TOPICS)
    assert report.ok, (f'the run differs from the golden bag (golden first):\n{report}\n'
                       f'if the change is intended: {REGEN}')
    assert _step_statuses(bag) == _step_statuses(GOLDEN)
    assert bags.read_run(bag).total_cost == pytest.approx(
        bags.read_run(GOLDEN).total_cost, rel=1e-6)


def _golden_with_one_change(out, topic, change):
    """Copy the golden bag to ``out`` with ``change(msg) -> (t_ns, data)`` on one message."""
    with bags.BagWriter(out, dt_s=bags.bag_dt_s(GOLDEN)) as writer:
        for name, msgtype in bags.bag_topics(GOLDEN).items():
            writer.add_topic(name, msgtype)
        done = False
        for msg in bags.read_messages(GOLDEN):
            t_ns, data = msg.t_ns, msg.data
            if msg.topic == topic and not done and msg.t_ns > 0:
                (t_ns, data), done = change(msg), True
            writer.write_raw(msg.topic, t_ns, data)
    return out


def test_golden_bag_is_small_and_detects_a_change(tmp_path):
    assert bags.is_complete(GOLDEN), f'no golden bag at {GOLDEN}: run {REGEN}'
    assert sum(f.stat().st_size for f in GOLDEN.iterdir()) < 100_000
    # a copy with one command perturbed by 1e-3 kW must fail the comparison
    ts = bags.typestore()

    def perturbed(msg):
        cmd = ts.deserialize_cdr(msg.data, msg.msgtype)
        cmd.position = cmd.position + np.eye(1, cmd.position.size)[0] * 1e-3
        return msg.t_ns, ts.serialize_cdr(cmd, msg.msgtype)
    changed = _golden_with_one_change(tmp_path / 'changed', interface.COMMAND, perturbed)
    report = bags.compare_bags(GOLDEN, changed, rtol=RTOL, atol=ATOL)
    assert not report.ok
    assert [line.split(':')[0] for line in report.lines if line.startswith('FAIL')] == [
        f'FAIL {interface.COMMAND}']


def test_a_stamp_moved_within_its_step_is_detected(tmp_path):
    """Stamps are compared exactly, not only the steps they round to."""
    shifted = _golden_with_one_change(                       # +100 s, dt = 1800 s
        tmp_path / 'shifted', interface.STATE, lambda msg: (msg.t_ns + 100 * 10**9, msg.data))
    report = bags.compare_bags(GOLDEN, shifted, rtol=0.0, atol=0.0)
    assert not report.ok
    fails = [line for line in report.lines if line.startswith('FAIL')]
    assert len(fails) == 1 and fails[0].startswith(f'FAIL {interface.STATE}: stamps differ')
    assert bags.compare_bags(GOLDEN, shifted, rtol=0.0, atol=0.0, compare_steps=False).ok
