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

"""make_executor: EventsExecutor, SingleThreadedExecutor where it must; BackgroundSpinner."""

from pgmpc_ros.nodes import spinning
from pgmpc_ros.nodes.spinning import (BackgroundSpinner, make_executor, spin_until,
                                      stop_executor)
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64

EVENTS = 'events' if spinning.events_executor_available() else 'single'


def ping_pong(context, executor, nodes, with_info=False):
    """Add a publisher and a subscriber to ``executor``; return what it received."""
    a, b = Node('a', context=context), Node('b', context=context)
    nodes += [a, b]
    got = []
    if with_info:
        b.create_subscription(Float64, '/x', lambda msg, info: got.append(msg.data), 10)
    else:
        b.create_subscription(Float64, '/x', lambda msg: got.append(msg.data), 10)
    pub = a.create_publisher(Float64, '/x', 10)
    for node in (a, b):
        executor.add_node(node)
    for k in range(3):
        pub.publish(Float64(data=float(k)))
    assert spin_until(executor, lambda: len(got) == 3, timeout_s=5.0, period_s=0.05)
    return got


def test_single_threaded_is_the_events_executor(ros_context, monkeypatch):
    monkeypatch.delenv(spinning.EXECUTOR_ENV, raising=False)
    executor, nodes = make_executor(ros_context), []
    try:
        assert executor.kind == EVENTS and executor.context is ros_context
        assert ping_pong(ros_context, executor, nodes) == [0.0, 1.0, 2.0]
        assert executor.kind == EVENTS
    finally:
        stop_executor(executor, nodes)
        for node in nodes:
            node.destroy_node()


def test_a_node_needing_message_info_moves_all_to_single(ros_context, monkeypatch):
    monkeypatch.delenv(spinning.EXECUTOR_ENV, raising=False)
    executor, nodes = make_executor(ros_context), []
    try:
        first = Node('first', context=ros_context)
        nodes.append(first)
        executor.add_node(first)
        assert ping_pong(ros_context, executor, nodes, with_info=True) == [0.0, 1.0, 2.0]
        assert executor.kind == 'single'
        assert isinstance(executor._inner, SingleThreadedExecutor)
        assert set(executor.get_nodes()) == set(nodes)     # the first node came along
    finally:
        stop_executor(executor, nodes)
        for node in nodes:
            node.destroy_node()


def test_environment_and_argument_choose(ros_context, monkeypatch):
    monkeypatch.setenv(spinning.EXECUTOR_ENV, 'single')
    executor = make_executor(ros_context)
    assert executor.kind == 'single'
    executor.shutdown()
    monkeypatch.setenv(spinning.EXECUTOR_ENV, 'bogus')
    with pytest.raises(ValueError, match=spinning.EXECUTOR_ENV):
        make_executor(ros_context)
    if EVENTS == 'events':
        executor, nodes = make_executor(ros_context, kind='events'), []
        node = Node('info', context=ros_context)
        nodes.append(node)
        node.create_subscription(Float64, '/y', lambda msg, info: None, 10)
        try:
            with pytest.raises(ValueError, match='MessageInfo'):
                executor.add_node(node)
        finally:
            stop_executor(executor, [])
            node.destroy_node()


def test_a_callback_may_wait_for_a_node_spun_in_the_background(ros_context):
    """The pattern of the topic policy: a callback blocks until another node answers."""
    import threading
    import time
    asker, answerer = Node('asker', context=ros_context), Node('answerer', context=ros_context)
    answers, got = [], threading.Event()
    reply = answerer.create_publisher(Float64, '/answer', 10)
    answerer.create_subscription(Float64, '/question',
                                 lambda msg: reply.publish(Float64(data=2.0 * msg.data)), 10)
    client = Node('client', context=ros_context)
    ask = client.create_publisher(Float64, '/question', 10)
    client.create_subscription(Float64, '/answer',
                               lambda msg: (answers.append(msg.data), got.set()), 10)
    waited = []

    def blocking_callback(msg):
        got.clear()
        start = time.monotonic()
        ask.publish(Float64(data=msg.data))
        waited.append(got.wait(1.0) and time.monotonic() - start)

    trigger = asker.create_publisher(Float64, '/trigger', 10)
    asker.create_subscription(Float64, '/trigger', blocking_callback, 10)
    background = BackgroundSpinner(ros_context, [answerer, client])
    executor = make_executor(ros_context)
    executor.add_node(asker)
    try:
        for k in range(5):
            trigger.publish(Float64(data=float(k)))
        assert spin_until(executor, lambda: len(waited) == 5, timeout_s=10.0)
        assert answers == [0.0, 2.0, 4.0, 6.0, 8.0]
        assert all(w is not False for w in waited), waited
        # paused, the background nodes do not answer; resumed, they do again
        assert background.pause()
        trigger.publish(Float64(data=5.0))
        assert spin_until(executor, lambda: len(waited) == 6, timeout_s=10.0)
        assert waited[-1] is False and len(answers) == 5
        background.resume()
        trigger.publish(Float64(data=6.0))
        assert spin_until(executor, lambda: len(waited) == 7, timeout_s=10.0)
        assert spin_until(executor, lambda: 12.0 in answers, timeout_s=5.0)
    finally:
        background.stop()
        stop_executor(executor, [asker])
        for node in (asker, answerer, client):
            node.destroy_node()


def test_a_background_spinner_ends_quietly_when_its_context_shuts_down(ros_isolated, monkeypatch):
    """Shutting the context down under a spinning thread ends the thread, no exception."""
    import threading
    import time
    import rclpy
    from rclpy.context import Context
    raised = []
    monkeypatch.setattr(threading, 'excepthook', raised.append)
    for _ in range(5):
        context = Context()
        rclpy.init(args=[], context=context)
        node = Node('idle', context=context)
        background = BackgroundSpinner(context, [node], period_s=0.5)
        time.sleep(0.05)  # the thread now waits inside spin_once
        rclpy.try_shutdown(context=context)
        background.stop()
        assert not background._thread.is_alive()
        node.destroy_node()
    assert raised == []


def test_until_shutdown_ends_quietly_on_a_shutdown_and_raises_otherwise():
    from pgmpc_ros.nodes.spinning import until_shutdown
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation

    RCLError = rclpy_implementation.RCLError
    context = Context()
    rclpy.init(context=context)
    try:
        for quiet in (KeyboardInterrupt(), ExternalShutdownException()):
            with until_shutdown(context):
                raise quiet
        with pytest.raises(RCLError):                   # the context is still valid
            with until_shutdown(context):
                raise RCLError('failed to publish')
    finally:
        rclpy.try_shutdown(context=context)
    # SIGTERM while the executor builds its wait set: the error of a shut-down context
    with until_shutdown(context):
        raise RCLError('failed to initialize wait set: the given context is not valid')
