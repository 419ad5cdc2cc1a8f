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

Queries and answers published before the other side has matched are not lost (both topics
keep their last messages), a node that only publishes queries does not stall the policy
node, and an asker takes only the answers to its own queries.
"""

from diagnostic_msgs.msg import DiagnosticStatus
from fault_harness import audit, report, run_loop
from pgmpc_ros.core.pgmpc import SAFE
from pgmpc_ros.nodes.in_process import InProcessLoop

STEPS = 30
DOWN, BACK = 8, 14


def test_policy_node_that_stops_answering_does_not_stall_the_loop(ros_isolated, tmp_path):
    def kill_and_restart(loop, nodes):
        plant = nodes['plant']
        assert loop.spin_until(lambda: plant.k >= DOWN, 60.0)
        # The policy node stops answering: its thread stops spinning it.
        policy_node = nodes['policy']
        spinner = loop.spinner(policy_node)
        assert spinner.pause()
        answered = policy_node.answered
        assert loop.spin_until(lambda: plant.k >= BACK, 60.0)
        assert policy_node.answered == answered     # it really was silent
        spinner.resume()                            # and answers again

    loop = run_loop(tmp_path / 'bag', STEPS,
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
    # Each step that waited for the policy in vain says so in its status, with its fallback.
    waited = [(level, m) for level, m, v in loop.probe.statuses()
              if 'fallback_level' in v and int(v['step']) in range(DOWN + 1, BACK)]
    assert waited and all(level != DiagnosticStatus.OK and 'policy timeout' in m
                          and 'safe fallback' in m for level, m in waited), waited
    # The policy node answers again: PG-MPC re-centres and solves again, every step.
    back = next(k for k in range(BACK, STEPS) if levels[k] != 'safe')
    assert back <= BACK + 1 and set(levels[back:]) <= {'solved', 'recentred'}, levels
    assert figures['violating'] == 0
    report('policy_node_dies', queries=policy.queries, timeouts=policy.timeouts,
           failed_fast=policy.failed_fast, faults=1, survived=1,
           steps_without_policy=BACK - DOWN, **figures)


def _ask(queries, late_s):
    """
    Send ``queries`` to a policy node, subscribe to the answers ``late_s`` s after the last.

    Returns the policy node, the answers received and the wall seconds the policy node
    took to answer every query (measured from the first query).
    """
    import time
    from pgmpc_ros import interface
    from pgmpc_ros.nodes import policy_node, qos
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    answers = []
    # SingleThreadedExecutor: it picks up the subscription created while it spins
    with InProcessLoop(discovery='OFF', executor_kind='single') as loop:
        node = loop.node(policy_node.PolicyNode)
        asker = loop.node(Node, 'asker')
        query_pub = asker.create_publisher(JointState, interface.POLICY_QUERY, qos.POLICY_QOS)
        assert loop.spin_until(lambda: query_pub.get_subscription_count() > 0, 5.0)
        start = time.monotonic()
        for query in queries:
            query_pub.publish(query)
        assert loop.spin_until(lambda: node.answered == len(queries), 10.0)
        answered_s = time.monotonic() - start
        assert node._answer_pub.get_subscription_count() == 0
        time.sleep(late_s)
        asker.create_subscription(JointState, interface.POLICY_ANSWER, answers.append,
                                  qos.POLICY_QOS)
        assert loop.spin_until(lambda: len(answers) >= len(queries), 10.0), \
            f'{len(answers)} of {len(queries)} answers arrived'
    return node, answers, answered_s


def test_an_answer_reaches_a_subscription_that_matches_after_it(ros_isolated):
    """A query answered before the asker's answer subscription matched is not lost."""
    import numpy as np
    from pgmpc_ros.energy.model import EnergyParams, RulePolicy
    from pgmpc_ros.nodes import conversions as conv

    x, w = np.array([1200.0, 6720.0]), np.array([3.5])
    node, answers, _ = _ask([conv.query_msg(x, w, (1800, 0), 'a-q1')], 0.3)
    assert node.answered == 1 and [a.header.frame_id for a in answers] == ['a-q1']
    np.testing.assert_array_equal(conv.vector_of(answers[0]), RulePolicy(EnergyParams())(x, w))


def test_a_policy_node_that_starts_late_answers_the_waiting_query(ros_isolated):
    """A query published while no policy node runs is answered by the one that starts."""
    import numpy as np
    from pgmpc_ros import interface
    from pgmpc_ros.energy.model import EnergyParams, RulePolicy
    from pgmpc_ros.nodes import conversions as conv, policy_node, qos
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    answers = []
    x, w = np.array([600.0, 30000.0]), np.array([0.5])
    with InProcessLoop(discovery='OFF', executor_kind='single') as loop:
        asker = loop.node(Node, 'asker')
        query_pub = asker.create_publisher(JointState, interface.POLICY_QUERY, qos.POLICY_QOS)
        asker.create_subscription(JointState, interface.POLICY_ANSWER, answers.append,
                                  qos.POLICY_QOS)
        assert query_pub.get_subscription_count() == 0
        query_pub.publish(conv.query_msg(x, w, (3600, 0), 'c-q1'))
        loop.settle(0.2)
        node = loop.node(policy_node.PolicyNode)
        assert loop.spin_until(lambda: answers, 10.0), 'the query was lost'

    assert node.answered == 1 and [a.header.frame_id for a in answers] == ['c-q1']
    np.testing.assert_array_equal(conv.vector_of(answers[0]), RulePolicy(EnergyParams())(x, w))


def test_queries_nobody_listens_for_do_not_stall_the_policy_node(ros_isolated):
    """Queries without any answer subscription are answered at once, and kept for later."""
    import numpy as np
    from pgmpc_ros.energy.model import EnergyParams, RulePolicy
    from pgmpc_ros.nodes import conversions as conv

    policy = RulePolicy(EnergyParams())
    xs = [np.array([1200.0, 6720.0]), np.array([0.0, 100.0]), np.array([2400.0, 0.0])]
    w = np.array([3.5])
    queries = [conv.query_msg(x, w, (1800 * k, 0), f'b-q{k}') for k, x in enumerate(xs)]
    node, answers, answered_s = _ask(queries, 0.0)
    # No query waits for an answer subscription.
    assert answered_s < 1.5, f'{len(queries)} queries took {answered_s:.2f} s'
    assert [a.header.frame_id for a in answers] == [q.header.frame_id for q in queries]
    for x, answer in zip(xs, answers):
        np.testing.assert_array_equal(conv.vector_of(answer), policy(x, w))


def test_an_asker_takes_only_the_answers_to_its_own_queries():
    """Two TopicPolicy objects sharing a policy node: each one's answers are its own."""
    import threading
    import time
    import numpy as np
    from pgmpc_ros.nodes import conversions as conv
    from pgmpc_ros.nodes.topic_policy import TopicPolicy

    sent_a, sent_b, results = [], [], {}
    a, b = TopicPolicy(sent_a.append, 10.0), TopicPolicy(sent_b.append, 10.0)
    x, w = np.array([1.0, 2.0]), np.array([3.0])
    threads = [threading.Thread(target=lambda p=p, n=n: results.__setitem__(n, p(x, w)))
               for p, n in ((a, 'a'), (b, 'b'))]
    for thread in threads:
        thread.start()
    deadline = time.monotonic() + 10.0
    while not (sent_a and sent_b) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert sent_a[0].header.frame_id != sent_b[0].header.frame_id
    # Both askers see both answers (one answer topic); b's answer comes first.
    for answer in (conv.answer_msg(np.full(5, 2.0), sent_b[0]),
                   conv.answer_msg(np.full(5, 1.0), sent_a[0])):
        a.on_answer(answer)
        b.on_answer(answer)
    for thread in threads:
        thread.join(10.0)
    assert results['a'].tolist() == [1.0] * 5 and results['b'].tolist() == [2.0] * 5


def test_an_answer_with_bad_names_fails_the_query_at_once_with_the_reason():
    import threading
    import numpy as np
    from pgmpc_ros.nodes import conversions as conv
    from pgmpc_ros.nodes.topic_policy import PolicyUnavailable, TopicPolicy

    sent, errors = [], []
    policy = TopicPolicy(sent.append, 30.0)

    def ask():
        try:
            policy(np.array([1.0, 2.0]), np.array([3.0]))
        except PolicyUnavailable as exc:
            errors.append(str(exc))
    thread = threading.Thread(target=ask)
    thread.start()
    while not sent:
        thread.join(0.01)
    answer = conv.answer_msg(np.arange(5.0), sent[0])
    answer.name = ['u2', 'u1', 'u3', 'u4', 'u4']
    policy.on_answer(answer)
    thread.join(10.0)
    assert not thread.is_alive() and policy.bad_answers == 1 and policy.timeouts == 0
    assert len(errors) == 1 and "duplicate ['u4'], missing ['u5']" in errors[0]


def test_bad_queries_get_no_answer_and_the_policy_node_answers_the_next(ros_isolated):
    """A query of the wrong size or with NaN, or a policy that raises, does not end the node."""
    import numpy as np
    from pgmpc_ros.energy.model import EnergyParams, RulePolicy
    from pgmpc_ros.nodes import conversions as conv

    good_x, w = np.array([1200.0, 6720.0]), np.array([3.5])
    queries = [conv.vector_msg(np.array([5.0]), (1800, 0), frame_id='d-short'),
               conv.query_msg(np.array([np.nan, 1.0]), w, (1800, 0), 'd-nan'),
               conv.query_msg(good_x, np.array([]), (1800, 0), 'd-no-w'),
               conv.query_msg(good_x, w, (1800, 0), 'd-good')]
    node, answers = _ask_some(queries, answered=1)
    assert node.ignored == 3 and node.answered == 1
    assert [a.header.frame_id for a in answers] == ['d-good']
    np.testing.assert_array_equal(conv.vector_of(answers[0]),
                                  RulePolicy(EnergyParams())(good_x, w))


def _ask_some(queries, answered, policy_class=None):
    """Send ``queries`` to a policy node; return it and its answers once ``answered`` came."""
    from pgmpc_ros import interface
    from pgmpc_ros.nodes import policy_node, qos
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    overrides = {} if policy_class is None else {'policy_class': policy_class}
    answers = []
    with InProcessLoop(discovery='OFF') as loop:
        node = loop.node(policy_node.PolicyNode, parameters=overrides)
        asker = loop.node(Node, 'asker')
        query_pub = asker.create_publisher(JointState, interface.POLICY_QUERY, qos.POLICY_QOS)
        asker.create_subscription(JointState, interface.POLICY_ANSWER, answers.append,
                                  qos.POLICY_QOS)
        assert loop.spin_until(lambda: query_pub.get_subscription_count() > 0, 5.0)
        for query in queries:
            query_pub.publish(query)
        assert loop.spin_until(lambda: node.ignored + node.answered == len(queries),
                               10.0), 'the policy node did not take every query'
        assert loop.spin_until(lambda: len(answers) >= answered, 5.0)
        loop.settle(0.2)
    return node, answers


class RaisingPolicy:
    """A policy that raises on an empty battery 1 and answers the rule policy otherwise."""

    def __init__(self, params):
        from pgmpc_ros.energy.model import RulePolicy
        self.rule = RulePolicy(params)

    def __call__(self, x, w):
        if x[0] == 0.0:
            raise ZeroDivisionError('battery 1 is empty')
        return self.rule(x, w)


def test_a_policy_that_raises_costs_one_answer_not_the_node(ros_isolated):
    import numpy as np
    from pgmpc_ros.nodes import conversions as conv

    w = np.array([3.5])
    queries = [conv.query_msg(np.array([0.0, 100.0]), w, (0, 0), 'e-raise'),
               conv.query_msg(np.array([1200.0, 6720.0]), w, (0, 0), 'e-good')]
    node, answers = _ask_some(queries, answered=1,
                              policy_class='test_faults_policy:RaisingPolicy')
    assert node.ignored == 1 and [a.header.frame_id for a in answers] == ['e-good']


def test_policy_node_in_control_mode_commands_only_valid_states(ros_isolated):
    """Control mode: a state of the wrong size, NaN or out of bounds gets no command."""
    import numpy as np
    from pgmpc_ros.energy.model import EnergyParams, grid_only_input, RulePolicy
    from pgmpc_ros.nodes import conversions as conv

    good = np.array([1200.0, 6720.0])
    steps = [(0, [5.0]), (1, [np.nan, 1.0]), (2, [1200.0, 4e4]), (3, good)]
    node, commands = _control(steps, price=0.5)
    assert node.ignored == 3 and node.commands == 1
    assert [conv.step_of(c, 1800.0) for c in commands] == [3]
    expected = RulePolicy(EnergyParams())(good, np.array([0.5]))
    np.testing.assert_array_equal(conv.vector_of(commands[0]), expected)
    assert not np.array_equal(expected, grid_only_input(EnergyParams()))


def test_the_policy_client_keeps_its_name_and_takes_the_controllers_remaps(ros_isolated):
    """
    ``-r __node:=controller`` renames the controller, not its helper.

    The helper's topics are the controller's as remapped by the command line and by the
    node's own arguments.
    """
    from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    context = Context()
    rclpy.init(args=['--ros-args', '-r', '__node:=controller',
                     '-r', '/site_a/policy/answer:=/shared/answer'], context=context)
    nodes = []
    try:
        node = PgmpcNode(context=context, namespace='/site_a',
                         cli_args=['--ros-args', '-r', 'policy/query:=/shared/query'],
                         parameter_overrides=[Parameter('policy_source', value='topic')])
        nodes.append(node)
        client = node._policy_client
        assert node.get_name() == 'controller'
        assert client.get_name() == 'controller_policy_client'
        assert client.get_namespace() == '/site_a'
        assert [p.topic_name for p in client.publishers
                if 'query' in p.topic_name] == ['/shared/query']
        assert [s.topic_name for s in client.subscriptions] == ['/shared/answer']
        names = [name for name, _ in node.get_node_names_and_namespaces()]
        assert names.count('controller') == 1
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=context)


def test_shutdown_while_a_step_waits_for_the_policy_ends_the_spin_cleanly(ros_isolated):
    """Ctrl-C (a context shutdown) during a step that waits for an answer: no traceback."""
    import threading
    import time
    import numpy as np
    from pgmpc_ros import interface
    from pgmpc_ros.nodes import conversions as conv, qos
    from pgmpc_ros.nodes.pgmpc_node import PgmpcNode
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    context = Context()
    rclpy.init(context=context)
    node = PgmpcNode(context=context, parameter_overrides=[
        Parameter('policy_source', value='topic'), Parameter('policy_timeout', value=2.0)])
    feed = Node('feed', context=context)
    state_pub = feed.create_publisher(JointState, interface.STATE, qos.STATE_QOS)
    forecast_pub = feed.create_publisher(JointState, interface.PRICE_FORECAST,
                                         qos.FORECAST_QOS)
    executor = SingleThreadedExecutor(context=context)
    for n in (node, feed):
        executor.add_node(n)
    errors = []

    def spin():
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        except Exception as exc:  # noqa: B902 - what the test looks for
            errors.append(exc)
    try:
        stamp = conv.stamp_of_step(int(time.time() // 1800.0), 1800.0)   # wall time
        state_pub.publish(conv.state_msg(np.array([1200.0, 6720.0]), stamp))
        forecast_pub.publish(conv.forecast_msg(np.full(49, 0.5), stamp))
        thread = threading.Thread(target=spin)
        thread.start()
        deadline = time.monotonic() + 10.0
        while node.topic_policy.queries == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert node.topic_policy.queries > 0, 'the step never asked the policy'
        rclpy.try_shutdown(context=context)       # what rclpy's SIGINT handler does
        thread.join(10.0)
        assert not thread.is_alive()
    finally:
        executor.shutdown()
        for n in (node, feed):
            n.destroy_node()
        rclpy.try_shutdown(context=context)
    assert errors == [] and node.steps_done == 0


class GreedyPolicy:
    """Take the whole demand from battery 1, however little it holds (breaks X)."""

    def __init__(self, params):
        self.params = params

    def __call__(self, x, w):
        import numpy as np
        return np.array([0.0, 0.0, 0.0, self.params.e_ref, 0.0])


def _control(steps, policy_class=None, sim_time=False, price=3.0):
    """Run policy_node in mode control on ``steps`` = [(step, x), ...]; return it, commands."""
    import numpy as np
    from pgmpc_ros import interface
    from pgmpc_ros.nodes import conversions as conv, policy_node, qos
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    overrides = {'mode': 'control', 'use_sim_time': sim_time}
    if policy_class is not None:
        overrides['policy_class'] = policy_class
    commands = []
    with InProcessLoop(discovery='OFF') as loop:
        node = loop.node(policy_node.PolicyNode, parameters=overrides)
        feed = loop.node(Node, 'feed')
        clock_pub = feed.create_publisher(Clock, interface.CLOCK, qos.CLOCK_QOS)
        state_pub = feed.create_publisher(JointState, interface.STATE, qos.STATE_QOS)
        forecast_pub = feed.create_publisher(JointState, interface.PRICE_FORECAST,
                                             qos.FORECAST_QOS)
        feed.create_subscription(JointState, interface.COMMAND, commands.append,
                                 qos.COMMAND_QOS)
        assert loop.spin_until(lambda: state_pub.get_subscription_count() > 0
                               and forecast_pub.get_subscription_count() > 0
                               and (not sim_time or clock_pub.get_subscription_count() > 0),
                               5.0)
        for k, x in steps:
            stamp = conv.stamp_of_step(k, 1800.0)
            clock_pub.publish(conv.clock_msg(stamp))
            loop.settle(0.05)
            state_pub.publish(conv.state_msg(np.asarray(x, float), stamp))
            forecast_pub.publish(conv.forecast_msg(np.full(49, price), stamp))
            loop.settle(0.1)
        loop.settle(0.2)
    return node, commands


def test_control_mode_commands_pass_safe_command(ros_isolated):
    """A policy that would empty battery 1 below zero: the command sent is moved back."""
    from pgmpc_ros.nodes import conversions as conv
    node, commands = _control([(0, [10.0, 6720.0])],
                              policy_class='test_faults_policy:GreedyPolicy')
    assert node.commands == 1 and len(commands) == 1
    u = conv.vector_of(commands[0])
    assert 10.0 + 0.99 * u[1] - u[3] / 0.99 >= -1e-6          # x1+ >= 0
    assert abs(u[0] + u[3] + u[4] - 40.0) <= 1e-9            # the demand is still met


def test_control_mode_uses_a_state_a_hair_outside_and_follows_a_restart(ros_isolated):
    from pgmpc_ros.nodes import conversions as conv
    # step 2 reads battery 1 at -0.5 kWh (within state_tolerance); then the plant restarts:
    # its clock and steps back at 0
    steps = [(0, [1200.0, 6720.0]), (1, [1200.0, 6720.0]), (2, [-0.5, 6720.0]),
             (0, [1200.0, 6720.0]), (1, [1200.0, 6720.0])]
    node, commands = _control(steps, sim_time=True)
    assert [conv.step_of(c, 1800.0) for c in commands] == [0, 1, 2, 0, 1]
    assert node.ignored == 0 and node.clock_resets == 1
    u = conv.vector_of(commands[2])
    assert -0.5 + 0.99 * u[1] - u[3] / 0.99 >= -0.5 - 1e-9    # not pushed further out
