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

"""Bags: write/read round trip, recovery after a SIGKILL, comparison, the recorder node."""

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
from pgmpc_ros import bags, interface
import pytest

DT = 1800.0
TS = bags.typestore()
_T = TS.types['builtin_interfaces/msg/Time']
_H = TS.types['std_msgs/msg/Header']


def _stamp(k):
    sec, nanosec = interface.stamp_of_step(k, DT)
    return _T(sec=sec, nanosec=nanosec)


def _joint(k, values, names=()):
    return TS.types['sensor_msgs/msg/JointState'](
        header=_H(stamp=_stamp(k), frame_id=''), name=list(names),
        position=np.asarray(values, float), velocity=np.zeros(0), effort=np.zeros(0))


def _plan(rows):
    rows = np.asarray(rows, float)
    dim = TS.types['std_msgs/msg/MultiArrayDimension']
    layout = TS.types['std_msgs/msg/MultiArrayLayout'](
        dim=[dim(label='rows', size=rows.shape[0], stride=rows.size),
             dim(label='cols', size=rows.shape[1], stride=rows.shape[1])], data_offset=0)
    return TS.types['std_msgs/msg/Float64MultiArray'](layout=layout, data=rows.ravel())


def _diag(k, level):
    status = TS.types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=level, name='pgmpc', message='ok', hardware_id='',
        values=[TS.types['diagnostic_msgs/msg/KeyValue'](key='solve_time_ms', value='3.5')])
    return TS.types['diagnostic_msgs/msg/DiagnosticArray'](
        header=_H(stamp=_stamp(k), frame_id=''), status=[status])


def state_of(k):
    """Return the synthetic state of step ``k``."""
    return [100.0 + k, 2000.0 - 3.0 * k]


#: The centre ``x_f`` of every step of :func:`write_run`, by name.
X_F = {'x1': 50.0, 'x2': 60.0}


def write_run(path, steps, storage='mcap', checkpoint=True, perturb=0.0, skip_cost=False,
              offered=None, compress=False, x_f_names=('x1', 'x2')):
    """
    Write a synthetic run of ``steps`` steps with every topic of the interface.

    ``offered``: topic -> QoS profile its publishers offer (recorded in the bag), or None.
    ``x_f_names``: the names of ``x_f``, its values (:data:`X_F`) in their order (70 for a
    name not in it).
    """
    with bags.BagWriter(path, storage=storage, dt_s=DT, label='pgmpc',
                        compress=compress) as writer:
        for topic, msgtype in interface.TOPIC_TYPES.items():
            writer.add_topic(topic, msgtype, (offered or {}).get(topic))
        for k in range(steps):
            t_ns = int(k * DT * 1e9)
            writer.write_msg(interface.CLOCK, t_ns,
                             TS.types['rosgraph_msgs/msg/Clock'](clock=_stamp(k)))
            writer.write_msg(interface.STATE, t_ns, _joint(k, state_of(k), ['x1', 'x2']))
            writer.write_msg(interface.PRICE_FORECAST, t_ns,
                             _joint(k, 0.1 + 0.01 * np.arange(k, k + 5)))
            writer.write_msg(interface.COMMAND, t_ns,
                             _joint(k, [k + perturb, 0, 1, 2, 3], interface.INPUT_NAMES))
            writer.write_msg(interface.X_F, t_ns, _joint(
                k, [X_F.get(name, 70.0) for name in x_f_names], x_f_names))
            writer.write_msg(interface.PLAN, t_ns, _plan(np.full((4, 7), float(k))))
            writer.write_msg(interface.DIAGNOSTICS, t_ns, _diag(k, k % 2))
            if not skip_cost:
                writer.write_msg(interface.PLANT_COST, t_ns,
                                 TS.types['std_msgs/msg/Float64'](data=0.5 * k))
            if checkpoint:
                writer.checkpoint()
    return Path(path)


@pytest.mark.parametrize('storage', bags.STORAGES)
def test_round_trip_per_topic_arrays(tmp_path, storage):
    bag = write_run(tmp_path / 'bag', 6, storage=storage)
    assert bags.is_complete(bag)
    data = bags.read_topics(bag)
    assert set(data) == set(interface.TOPIC_TYPES)
    steps, x = data[interface.STATE]           # a series unpacks as (steps, values)
    assert steps.tolist() == list(range(6))
    np.testing.assert_array_equal(x, [state_of(k) for k in range(6)])
    assert data[interface.PLAN].values.shape == (6, 4, 7)
    assert data[interface.PRICE_FORECAST].values.shape == (6, 5)
    np.testing.assert_array_equal(data[interface.DIAGNOSTICS].values[:, 0], [0, 1] * 3)
    np.testing.assert_allclose(data[interface.CLOCK].values[:, 0], np.arange(6) * DT)
    assert data[interface.POLICY_QUERY].steps.size == 0
    diag = bags.read_diagnostics(bag)
    assert diag[3]['step'] == 3 and diag[3]['values'] == {'solve_time_ms': '3.5'}
    assert bags.unreadable_messages(bag) == {}


def test_read_run_gives_trajectories(tmp_path):
    write_run(tmp_path / 'runs' / 'a', 5)
    run = bags.read_run(tmp_path / 'runs' / 'a')
    assert run.x.shape == (5, 2) and run.u.shape == (5, 5) and run.x_f.shape == (5, 2)
    np.testing.assert_allclose(run.prices, 0.1 + 0.01 * np.arange(5))
    assert run.total_cost == pytest.approx(2.0)
    assert run.label == 'pgmpc' and run.dt_s == DT
    np.testing.assert_array_equal(run.states, run.x)
    runs = bags.read_runs(tmp_path / 'runs')
    assert list(runs) == ['pgmpc']


def test_x_f_is_read_by_name_a_permutation_mapped(tmp_path):
    plain = write_run(tmp_path / 'plain', 4)
    permuted = write_run(tmp_path / 'permuted', 4, x_f_names=('x2', 'x1'))
    for bag in (plain, permuted):
        np.testing.assert_array_equal(bags.read_run(bag).x_f, [[50.0, 60.0]] * 4)
        np.testing.assert_array_equal(bags.read_topics(bag)[interface.X_F].values,
                                      [[50.0, 60.0]] * 4)
    assert bags.compare_bags(plain, permuted, rtol=0.0, atol=0.0).ok
    assert bags.read_topics(permuted, raw=True)[interface.X_F].values.tolist() == [
        [60.0, 50.0]] * 4                                   # as recorded


@pytest.mark.parametrize('names, words', [
    (('x1', 'foo'), "unknown ['foo'], missing ['x2']"),
    (('x1', 'x1'), "duplicate ['x1'], missing ['x2']"),
    (('x1',), "names ['x1']: missing ['x2']"),
    (('x2', 'x1', 'x3'), "unknown ['x3']"),
])
def test_x_f_with_a_wrong_name_is_a_bag_error(tmp_path, names, words):
    bag = write_run(tmp_path / 'bad', 3, x_f_names=names)
    for read in (bags.read_run, bags.read_topics,
                 lambda b: bags.compare_bags(b, write_run(tmp_path / 'ok', 3))):
        with pytest.raises(bags.BagError) as info:
            read(bag)
        message = str(info.value)
        assert f'{interface.X_F} message of step 0' in message and words in message
        assert str(bag) in message and '\n' not in message
    # as recorded, for a record of what a faulty publisher sent
    assert bags.read_topics(bag, [interface.X_F], raw=True)[interface.X_F].steps.size == 3


def test_compare_identical_and_within_tolerance(tmp_path):
    a = write_run(tmp_path / 'a', 8)
    b = write_run(tmp_path / 'b', 8, storage='sqlite3', perturb=1e-7)
    report = bags.compare_bags(a, b, rtol=0.0, atol=1e-6)
    assert report.ok, str(report)
    assert len(report.lines) == len(interface.TOPIC_TYPES)


def test_compare_reports_value_count_and_missing_topic(tmp_path):
    a = write_run(tmp_path / 'a', 8)
    b = write_run(tmp_path / 'b', 8, perturb=1e-3)
    report = bags.compare_bags(a, b, rtol=0.0, atol=1e-6)
    assert not report.ok
    fails = [line for line in report.lines if line.startswith('FAIL')]
    assert len(fails) == 1 and interface.COMMAND in fails[0] and 'step 0' in fails[0]
    assert bags.compare_bags(a, b, atol={interface.COMMAND: 1e-2}).ok
    c = write_run(tmp_path / 'c', 7)
    assert 'FAIL /plant/state: 8 messages vs 7' in str(bags.compare_bags(a, c))
    d = write_run(tmp_path / 'd', 8, skip_cost=True)
    assert 'FAIL /plant/cost: 8 messages vs 0' in str(bags.compare_bags(a, d))
    assert bags.compare_bags(a, d, ignore=[interface.PLANT_COST]).ok


def test_writer_rejects_bad_input(tmp_path):
    with pytest.raises(bags.BagError, match='storage must be one of'):
        bags.BagWriter(tmp_path / 'x', storage='rosbag1')
    write_run(tmp_path / 'y', 1)
    with pytest.raises(bags.BagError, match='exists already'):
        bags.BagWriter(tmp_path / 'y')
    with pytest.raises(bags.BagError, match='not a bag directory'):
        bags.read_topics(tmp_path / 'nothing')


_KILLED_WRITER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {test_dir!r})
    import test_bags
    from pgmpc_ros import bags, interface
    from pgmpc_ros.nodes import qos
    orig = bags.BagWriter.checkpoint
    count = [0]
    def checkpoint(self):
        orig(self)
        count[0] += 1
        if count[0] == {kill_at}:
            for _ in range({pending}):    # an open transaction larger than the page cache
                self.write_msg(interface.PLAN, 0, test_bags._plan(test_bags.np.ones((49, 7))))
            print('checkpointed', flush=True)
            time.sleep(60)
    bags.BagWriter.checkpoint = checkpoint
    test_bags.write_run({path!r}, 100, storage={storage!r}, offered=qos.TOPIC_QOS)
""")


@pytest.mark.parametrize('storage, pending', [(storage, 0) for storage in bags.STORAGES]
                         + [('sqlite3', 3000)])
def test_sigkilled_bag_is_readable_up_to_last_checkpoint(tmp_path, storage, pending):
    """
    SIGKILL the writer after its 37th checkpoint: the bag holds those 37 steps.

    With ``pending`` messages written after the checkpoint, a sqlite3 bag is killed inside
    a transaction that outgrew the page cache: a hot journal is left next to it, which a
    read-only open cannot roll back ("attempt to write a readonly database").
    """
    bag = tmp_path / 'killed'
    code = _KILLED_WRITER.format(test_dir=str(Path(__file__).parent), kill_at=37,
                                 path=str(bag), storage=storage, pending=pending)
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'checkpointed'
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert not bags.is_complete(bag)
    if pending:
        assert any(f.name.endswith('-journal') for f in bag.iterdir())
    data = bags.read_topics(bag)
    for topic in interface.TOPIC_TYPES:
        if topic != interface.POLICY_QUERY and topic != interface.POLICY_ANSWER:
            assert data[topic].steps.tolist() == list(range(37)), topic
    fixed = bags.recover_bag(bag, tmp_path / 'recovered')
    assert bags.is_complete(fixed)
    reference = write_run(tmp_path / 'reference', 37)
    assert bags.compare_bags(reference, fixed).ok
    # the offers are recovered too (MCAP channels, sqlite3 topics table): still replayable
    from pgmpc_ros.nodes import qos
    offered = {t: [bags.bag_qos(qos.TOPIC_QOS[t])] for t in interface.TOPIC_TYPES}
    assert bags.bag_offered_qos(bag) == offered
    assert bags.bag_offered_qos(fixed) == offered


def test_cut_mcap_file_yields_a_prefix(tmp_path):
    bag = write_run(tmp_path / 'full', 12)
    data = (bag / 'full.mcap').read_bytes()
    seen = []
    for cut in np.linspace(20, len(data), 25).astype(int):
        part = tmp_path / f'cut{cut}'
        part.mkdir()
        shutil.copy(bag / bags.SIDECAR, part)
        (part / 'cut.mcap').write_bytes(data[:cut])
        steps = bags.read_topics(part).get(interface.STATE, bags.TopicSeries([], []))[0]
        assert list(steps) == list(range(len(steps)))
        seen.append(len(steps))
    assert seen == sorted(seen) and seen[-1] == 12


def test_compacted_golden_style_copy_is_smaller(tmp_path):
    bag = write_run(tmp_path / 'full', 40)
    small = bags.recover_bag(bag, tmp_path / 'small', compress=True)
    assert bags.compare_bags(bag, small).ok
    size = sum(f.stat().st_size for f in small.iterdir())
    assert size < sum(f.stat().st_size for f in bag.iterdir()) / 2


def test_clock_marks_place_unstamped_messages_by_publication_time():
    marks = bags.ClockMarks()
    assert marks.add(5, 'before any clock') == []
    assert marks.add_mark(10, 0) == [(0, 'before any clock')]
    assert marks.add(15, 'plan 0') == []          # held: the next tick may still arrive
    # the tick of step 1 (published at 20) is delivered after a message published at 25
    assert marks.add(25, 'plan 1') == []
    assert marks.add_mark(20, 1800) == [(0, 'plan 0')]
    assert marks.add_mark(30, 3600) == [(1800, 'plan 1')]
    assert marks.add(29, 'late plan 1') == [(1800, 'late plan 1')]
    assert marks.add(31, 'plan 2') == [] and marks.held == 1
    assert marks.release() == [(3600, 'plan 2')]
    assert bags.ClockMarks().add(1, 'x') == [] and bags.ClockMarks().release() == []
    # sim time never goes back: a mark with an older stamp published later does not count
    marks = bags.ClockMarks()
    marks.add_mark(10, 3600)
    marks.add_mark(20, 1800)
    assert marks.add(25, 'cost') == [] and marks.release() == [(3600, 'cost')]
    # a mark inserted out of order updates the marks published after it
    marks.add_mark(5, 7200)
    assert marks.sim_ns_at(12) == 7200 and marks.sim_ns_at(6) == 7200


# --- the recorder node ------------------------------------------------------------------

def _spin_until(executor, predicate, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not predicate():
        executor.spin_once(timeout_sec=0.05)
    return predicate()


def _publish_steps(node, executor, pubs, steps, clock_msg, joint_msg, float_msg):
    for k in steps:
        sec, nanosec = interface.stamp_of_step(k, DT)
        clock = clock_msg()
        clock.clock.sec, clock.clock.nanosec = sec, nanosec
        pubs['clock'].publish(clock)
        executor.spin_once(timeout_sec=0.01)
        state = joint_msg(name=['x1', 'x2'], position=state_of(k))
        state.header.stamp.sec, state.header.stamp.nanosec = sec, nanosec
        pubs['state'].publish(state)
        pubs['cost'].publish(float_msg(data=0.5 * k))
        executor.spin_once(timeout_sec=0.01)


def test_recorder_node_in_process(ros_context, tmp_path):
    from pgmpc_ros.nodes import qos
    from pgmpc_ros.nodes.bag_recorder_node import BagRecorderNode
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    recorder = BagRecorderNode(tmp_path / 'rec', topics=[interface.CLOCK, interface.STATE,
                                                         interface.PLANT_COST],
                               context=ros_context)
    source = Node('source', context=ros_context)
    pubs = {'clock': source.create_publisher(Clock, interface.CLOCK, qos.CLOCK_QOS),
            'state': source.create_publisher(JointState, interface.STATE, qos.STATE_QOS),
            'cost': source.create_publisher(Float64, interface.PLANT_COST, qos.COST_QOS)}
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(recorder)
    executor.add_node(source)
    try:
        assert _spin_until(executor, lambda: all(
            p.get_subscription_count() for p in pubs.values()))
        _publish_steps(source, executor, pubs, range(10), Clock, JointState, Float64)
        assert _spin_until(executor, lambda: recorder.counts[interface.PLANT_COST] == 10)
    finally:
        graph = {topic: [bags.bag_qos(info.qos_profile)
                         for info in source.get_publishers_info_by_topic(topic)]
                 for topic in (interface.CLOCK, interface.STATE, interface.PLANT_COST)}
        executor.shutdown()
        recorder.destroy_node()
        source.destroy_node()
    data = bags.read_topics(tmp_path / 'rec')
    assert data[interface.STATE].steps.tolist() == list(range(10))
    np.testing.assert_array_equal(data[interface.STATE].values,
                                  [state_of(k) for k in range(10)])
    # the unstamped cost is logged at the step of the latest /clock
    assert data[interface.PLANT_COST].steps.tolist() == list(range(10))
    assert bags.is_complete(tmp_path / 'rec')
    # each topic with the QoS its publishers offer: the policies as the graph reports them
    # (what `ros2 bag record` takes, and `ros2 bag play` republishes with: the state
    # latched); the graph does not report the history (unknown, depth 0), the bag keeps
    # the publisher's
    offered = bags.bag_offered_qos(tmp_path / 'rec')
    for topic, profiles in graph.items():
        assert [p._replace(history=None, depth=None) for p in offered[topic]] == [
            p._replace(history=None, depth=None) for p in profiles], topic
        assert offered[topic] == [bags.bag_qos(qos.TOPIC_QOS[topic])], topic
    assert offered[interface.STATE][0].durability.name == 'TRANSIENT_LOCAL'


def test_recorder_in_a_site_namespace_records_that_site(ros_context, tmp_path):
    """With a namespace the recorder records the site's topics, under the interface names."""
    from pgmpc_ros.nodes.bag_recorder_node import BagRecorderNode
    from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
    from pgmpc_ros.nodes.plant_sim_node import PlantSimNode
    from pgmpc_ros.nodes.spinning import make_executor, spin_until, stop_executor
    from rclpy.parameter import Parameter

    site = '/site_b'
    recorder = BagRecorderNode(tmp_path / 'site', context=ros_context, namespace=site)
    controller = PgmpcNode(context=ros_context, namespace=site, parameter_overrides=[
        Parameter('use_sim_time', value=True)])
    plant = PlantSimNode(context=ros_context, namespace=site, parameter_overrides=[
        Parameter('steps', value=6), Parameter('wait_for_subscribers', value=2)])
    nodes = [recorder, controller, plant]
    executor = make_executor(ros_context)
    for node in nodes:
        executor.add_node(node)
    try:
        assert spin_until(executor, lambda: plant.done, 60.0)
        assert spin_until(executor, lambda: recorder.counts[interface.COMMAND] >= 6
                          and recorder.counts[interface.PLANT_COST] >= 6
                          and recorder.counts[interface.STATE] >= 7, 10.0)
        subscribed = {sub.topic_name for sub in recorder.subscriptions}
    finally:
        stop_executor(executor, nodes)
        for node in nodes:
            node.destroy_node()
    assert subscribed >= {f'{site}{interface.STATE}', f'{site}{interface.COMMAND}',
                          interface.CLOCK}
    run = bags.read_run(tmp_path / 'site')
    result = plant.result()
    np.testing.assert_array_equal(run.x, result.states)
    assert run.total_cost == result.total_cost


def test_a_recorder_that_matches_the_controller_late_gets_every_command(ros_context,
                                                                        tmp_path):
    """The command history (COMMAND_DEPTH) reaches a recorder created after 50 commands."""
    from pgmpc_ros.nodes import conversions as conv, qos
    from pgmpc_ros.nodes.bag_recorder_node import BagRecorderNode
    from pgmpc_ros.nodes.spinning import make_executor, spin_until, stop_executor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    controller = Node('controller', context=ros_context)
    pub = controller.create_publisher(JointState, interface.COMMAND, qos.COMMAND_QOS)
    for k in range(50):
        pub.publish(conv.command_msg(np.full(5, float(k)), conv.stamp_of_step(k, DT)))
    recorder = BagRecorderNode(tmp_path / 'late', topics=[interface.COMMAND],
                               context=ros_context)
    executor = make_executor(ros_context)
    for node in (controller, recorder):
        executor.add_node(node)
    try:
        assert spin_until(executor, lambda: recorder.counts[interface.COMMAND] >= 50, 10.0)
    finally:
        stop_executor(executor, [controller, recorder])
        recorder.destroy_node()
        controller.destroy_node()
    steps, values = bags.read_topics(tmp_path / 'late')[interface.COMMAND]
    assert steps.tolist() == list(range(50)) and values[:, 0].tolist() == list(range(50))


def _start_recorder(env, bag, *extra):
    return subprocess.Popen(
        [sys.executable, '-m', 'pgmpc_ros.nodes.bag_recorder_node', '--ros-args',
         '-p', f'bag_dir:={bag}', '-p', 'flush_period:=0.2', *extra],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _matched_source(context):
    """Return ``(node, publishers, executor)`` of clock, state and cost, matched by a recorder."""
    from pgmpc_ros.nodes import qos
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    node = Node('source', context=context)
    pubs = {'clock': node.create_publisher(Clock, interface.CLOCK, qos.CLOCK_QOS),
            'state': node.create_publisher(JointState, interface.STATE, qos.STATE_QOS),
            'cost': node.create_publisher(Float64, interface.PLANT_COST, qos.COST_QOS)}
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    assert _spin_until(executor, lambda: all(
        p.get_subscription_count() for p in pubs.values()), timeout=30.0), \
        'the recorder process did not subscribe'
    _spin_until(executor, lambda: False, timeout=1.0)  # let the recorder match us too
    return node, pubs, executor


@pytest.mark.parametrize('storage, sig', [('mcap', signal.SIGKILL),
                                          ('sqlite3', signal.SIGKILL),
                                          ('mcap', signal.SIGINT),
                                          ('sqlite3', signal.SIGTERM)])
def test_recorder_process_killed_or_stopped(ros_domain, tmp_path, storage, sig):
    import rclpy
    from rclpy.context import Context
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    bag = tmp_path / 'bag'
    proc = _start_recorder(ros_domain, bag, '-p', f'storage:={storage}')
    context = Context()
    rclpy.init(context=context)
    try:
        node, pubs, executor = _matched_source(context)
        _publish_steps(node, executor, pubs, range(20), Clock, JointState, Float64)
        _spin_until(executor, lambda: False, timeout=1.0)  # > flush_period
        proc.send_signal(sig)
        assert proc.wait(timeout=20) == (-signal.SIGKILL if sig == signal.SIGKILL else 0)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
        rclpy.try_shutdown(context=context)
    assert bags.is_complete(bag) == (sig != signal.SIGKILL)
    data = bags.read_topics(bag)
    assert data[interface.STATE].steps.tolist() == list(range(20))
    assert data[interface.PLANT_COST].steps.tolist() == list(range(20))
    np.testing.assert_allclose(data[interface.PLANT_COST].values[:, 0], 0.5 * np.arange(20))


def test_recorder_bad_parameter_is_one_line_exit_2(tmp_path):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF')
    for extra in (['-p', 'storage:=rosbag1'], ['-p', 'dt:=1']):
        proc = _start_recorder(env, tmp_path / 'b', *extra)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 2, out
        assert out.strip().startswith('bag_recorder_node: ') and 'Traceback' not in out
    assert not (tmp_path / 'b').exists()


def _expected_offer(profile) -> dict:
    """Return rosbag2 Jazzy's YAML of a publisher's offer (metadata version 9)."""
    infinite = {'sec': 9223372036, 'nsec': 854775807}
    return {'history': profile.history.name.lower(), 'depth': profile.depth,
            'reliability': profile.reliability.name.lower(),
            'durability': profile.durability.name.lower(),
            'deadline': infinite, 'lifespan': infinite, 'liveliness': 'automatic',
            'liveliness_lease_duration': infinite, 'avoid_ros_namespace_conventions': False}


def _official_type_hashes(ros_context) -> dict:
    """Return message type -> RIHS01 hash as rclpy's type support reports it."""
    import importlib
    from rclpy.node import Node

    node = Node('type_hashes', context=ros_context)
    try:
        hashes = {}
        for i, msgtype in enumerate(sorted(set(interface.TOPIC_TYPES.values()))):
            pkg, _, name = msgtype.split('/')
            cls = getattr(importlib.import_module(f'{pkg}.msg'), name)
            node.create_publisher(cls, f'type_hash_{i}', 1)
            (info,) = node.get_publishers_info_by_topic(f'/type_hash_{i}')
            hashes[msgtype] = str(info.topic_type_hash)
        return hashes
    finally:
        node.destroy_node()


@pytest.mark.parametrize('storage', bags.STORAGES)
def test_metadata_is_rosbag2_jazzy_with_offered_qos(ros_context, tmp_path, storage):
    import yaml
    from pgmpc_ros.nodes import qos

    bag = write_run(tmp_path / 'bag', 3, storage=storage, offered=qos.TOPIC_QOS)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['ros_distro'] == 'jazzy'
    assert info['storage_identifier'] == storage
    topics = {t['topic_metadata']['name']: t['topic_metadata']
              for t in info['topics_with_message_count']}
    assert set(topics) == set(interface.TOPIC_TYPES)
    hashes = _official_type_hashes(ros_context)
    for topic, meta in topics.items():
        assert meta['offered_qos_profiles'] == [_expected_offer(qos.TOPIC_QOS[topic])], topic
        assert meta['type_description_hash'] == hashes[meta['type']], topic
    state = topics[interface.STATE]['offered_qos_profiles'][0]
    assert (state['reliability'], state['durability'], state['depth']) == (
        'reliable', 'transient_local', 1)
    clock = topics[interface.CLOCK]['offered_qos_profiles'][0]
    assert (clock['reliability'], clock['durability']) == ('best_effort', 'volatile')
    assert bags.read_run(bag).x.tolist() == [state_of(k) for k in range(3)]


@pytest.mark.parametrize('compress', [False, True])
def test_official_mcap_readers_decode_the_bag(ros_context, tmp_path, compress):
    """The mcap + mcap-ros2-support readers (what Foxglove and rosbag2 tools build on)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from pgmpc_ros.nodes import qos
    import yaml

    bag = write_run(tmp_path / 'bag', 4, offered=qos.TOPIC_QOS, compress=compress)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    meta = {t['topic_metadata']['name']: t['topic_metadata']
            for t in info['topics_with_message_count']}
    (mcap_file,) = bag.glob('*.mcap')
    decoded = {}
    with mcap_file.open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert summary.schemas[channel.schema_id].encoding == 'ros2msg'
            assert channel.metadata['topic_type_hash'] == (
                meta[channel.topic]['type_description_hash'])
            assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == (
                meta[channel.topic]['offered_qos_profiles'])
        for _, channel, message, msg in reader.iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append((message.log_time, msg))
    written = set(interface.TOPIC_TYPES) - {interface.POLICY_QUERY, interface.POLICY_ANSWER}
    assert {t: len(m) for t, m in decoded.items()} == dict.fromkeys(written, 4)
    states = [list(msg.position) for _, msg in decoded[interface.STATE]]
    assert states == [state_of(k) for k in range(4)]
    commands = decoded[interface.COMMAND]
    assert [list(msg.name) for _, msg in commands] == [interface.INPUT_NAMES] * 4
    assert [t for t, _ in commands] == [int(k * DT * 1e9) for k in range(4)]
    assert [msg.status[0].level for _, msg in decoded[interface.DIAGNOSTICS]] == [0, 1, 0, 1]


def test_copy_keeps_the_offered_qos(tmp_path):
    from pgmpc_ros.nodes import qos

    src = write_run(tmp_path / 'src', 2, offered=qos.TOPIC_QOS)
    out = bags.copy_bag(src, tmp_path / 'out', storage='sqlite3')
    assert bags.bag_offered_qos(out) == bags.bag_offered_qos(src)
    assert bags.bag_offered_qos(out)[interface.COMMAND] == [bags.bag_qos(qos.COMMAND_QOS)]
    assert bags.compare_bags(src, out, rtol=0.0, atol=0.0).ok


@pytest.mark.parametrize('storage', bags.STORAGES)
def test_150_messages_on_one_topic_read_back_every_one(tmp_path, storage):
    """More messages than any batch on one topic: every one comes back, as counted."""
    msgtype = interface.TOPIC_TYPES[interface.STATE]
    bag = tmp_path / 'bag'
    with bags.BagWriter(bag, storage=storage, dt_s=DT, label='pgmpc') as writer:
        writer.add_topic(interface.STATE, msgtype)
        for k in range(150):
            data = TS.serialize_cdr(_joint(k, state_of(k), ['x1', 'x2']), msgtype)
            writer.write_raw(interface.STATE, int(k * DT * 1e9), data)
        counts = dict(writer.counts)
    assert counts[interface.STATE] == 150
    steps, x = bags.read_topics(bag)[interface.STATE]
    assert steps.tolist() == list(range(150))
    np.testing.assert_array_equal(x, [state_of(k) for k in range(150)])
    assert sum(m.topic == interface.STATE for m in bags.read_messages(bag)) == counts[
        interface.STATE]


@pytest.mark.parametrize('storage', bags.STORAGES)
def test_a_recorder_without_periodic_flush_checkpoints_each_step(ros_domain, tmp_path,
                                                                 storage):
    """flush_period 0: killed right after step k + 1 came, the bag still holds 0..k."""
    import rclpy
    from rclpy.context import Context
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    last = 10
    bag = tmp_path / 'bag'
    proc = _start_recorder(ros_domain, bag, '-p', f'storage:={storage}',
                           '-p', 'flush_period:=0.0')
    context = Context()
    rclpy.init(context=context)
    try:
        node, pubs, executor = _matched_source(context)
        _publish_steps(node, executor, pubs, range(last + 1), Clock, JointState, Float64)
        assert pubs['state'].wait_for_all_acked(rclpy.duration.Duration(seconds=10))
        assert pubs['cost'].wait_for_all_acked(rclpy.duration.Duration(seconds=10))
        _spin_until(executor, lambda: False, timeout=0.5)  # its callbacks take them
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=20) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=10)
        rclpy.try_shutdown(context=context)
    data = bags.read_topics(bag)
    for topic in (interface.STATE, interface.PLANT_COST):
        steps = data[topic].steps.tolist()
        assert steps[:last] == list(range(last)) and len(steps) in (last, last + 1), steps
