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
Helpers to spin a set of nodes in one process and to stop them cleanly.

:func:`make_executor` picks the executor, an :class:`EventsOrSingleExecutor`: rclpy's
``EventsExecutor`` (``rclpy.experimental``), which hands each ready message, timer
or guard condition to its callback from C++ in the order the events came, instead of
rebuilding and scanning a wait set of every entity in Python for each callback as
``SingleThreadedExecutor`` does (the largest part of the ROS loop's overhead). It
runs the same callbacks with the same messages one at a time, so the lockstep closed loop
is unchanged. The ``EventsExecutor`` of rclpy 7 cannot call a subscription callback that
takes a ``MessageInfo`` (the bag recorder's): when such a node is added, the executor moves
every node to a ``SingleThreadedExecutor``. The environment variable ``PGMPC_EXECUTOR``
(``auto``, the default, ``events`` or ``single``) overrides the choice.
"""

import contextlib
import inspect
import os
import sys
import threading
import time
from typing import Callable, Optional, Sequence

#: Environment variable naming the single-threaded executor (see :data:`EXECUTOR_KINDS`).
EXECUTOR_ENV = 'PGMPC_EXECUTOR'
#: ``auto``: events unless a node needs message info; ``events``; ``single``.
EXECUTOR_KINDS = ('auto', 'events', 'single')


def make_executor(context, kind: Optional[str] = None) -> 'EventsOrSingleExecutor':
    """
    Return the :class:`EventsOrSingleExecutor` of ``context`` (``kind``: see there).

    No node of this package needs a multi-threaded executor: a callback that waits for
    another node's answer has that node spun by a :class:`BackgroundSpinner`.
    """
    return EventsOrSingleExecutor(context, kind)


@contextlib.contextmanager
def until_shutdown(context):
    """
    Run the body (a node's spin) and end it quietly on Ctrl-C, SIGTERM or a shutdown.

    rclpy's signal handlers shut the context down; the spin then raises
    ``ExternalShutdownException``, or, when the shutdown comes while the executor builds
    its wait set, an ``RCLError`` ("the given context is not valid"); a node being built
    then fails with an ``RCLError`` or ``NotInitializedException``. Those errors while the
    context is still valid are raised.
    """
    from rclpy.exceptions import NotInitializedException
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation
    try:
        yield
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (rclpy_implementation.RCLError, NotInitializedException):
        if context.ok():
            raise


def events_executor_available() -> bool:
    """Return whether this rclpy has ``rclpy.experimental.EventsExecutor``."""
    try:
        from rclpy.experimental import EventsExecutor  # noqa: F401
    except ImportError:
        return False
    return True


def _events_executor(context):
    """Return an ``EventsExecutor`` of ``context``, None where this rclpy cannot make one."""
    if not events_executor_available():
        return None
    from rclpy.experimental import EventsExecutor
    # It calls faulthandler.enable(), which needs a real file: under a captured stderr
    # (pytest's capsys, a StringIO) give it the process's own.
    stream = sys.stderr
    try:
        stream.fileno()
    except (AttributeError, OSError, ValueError):
        stream = sys.__stderr__
    try:
        with contextlib.redirect_stderr(stream):
            return EventsExecutor(context=context)
    except (AttributeError, OSError, RuntimeError, ValueError):
        return None


def needs_message_info(node) -> bool:
    """Return whether a subscription of ``node`` has a callback taking ``MessageInfo``."""
    from rclpy.subscription import Subscription
    with_info = Subscription.CallbackType.WithMessageInfo
    for sub in node.subscriptions:
        callback_type = getattr(sub, '_callback_type', None)
        if callback_type is None:
            try:
                params = inspect.signature(sub.callback).parameters
            except (TypeError, ValueError):
                continue
            if len(params) >= 2:
                return True
        elif callback_type is with_info:
            return True
    return False


#: Methods of the inner executor a :class:`EventsOrSingleExecutor` binds as its own.
_DELEGATED = ('spin', 'spin_once', 'spin_until_future_complete',
              'spin_once_until_future_complete', 'remove_node', 'get_nodes', 'create_task',
              'wake', 'shutdown')


class EventsOrSingleExecutor:
    """
    A single-threaded executor: ``EventsExecutor`` while every node allows it.

    It behaves as the rclpy executor it wraps (every other attribute is the inner
    executor's); :attr:`kind` tells which one runs the callbacks.

    Parameters
    ----------
    context : rclpy.context.Context
        The context the executor spins.
    kind : str, optional
        One of :data:`EXECUTOR_KINDS`; default ``$PGMPC_EXECUTOR`` or ``auto``.

    """

    def __init__(self, context, kind: Optional[str] = None):
        kind = (kind or os.environ.get(EXECUTOR_ENV, '') or 'auto').strip().lower()
        if kind not in EXECUTOR_KINDS:
            raise ValueError(f'{EXECUTOR_ENV} must be one of {", ".join(EXECUTOR_KINDS)}, '
                             f'got {kind!r}')
        self._context = context
        self._auto = kind == 'auto'
        self._inner = None
        if kind != 'single':
            self._inner = _events_executor(context)
        if self._inner is not None:
            self.kind = 'events'
            self._bind()
        else:
            self._use_single()

    def _bind(self) -> None:
        # The inner executor's methods as attributes: a spin_once per callback must not
        # pay for a __getattr__ fallback.
        for name in _DELEGATED:
            if hasattr(self._inner, name):
                setattr(self, name, getattr(self._inner, name))

    def _use_single(self) -> None:
        """Move to a ``SingleThreadedExecutor``, taking along the nodes already added."""
        from rclpy.executors import SingleThreadedExecutor
        old = self._inner
        self._inner = SingleThreadedExecutor(context=self._context)
        self.kind = 'single'
        self._bind()
        if old is not None:
            nodes = list(old.get_nodes())
            for node in nodes:
                old.remove_node(node)
            old.shutdown()
            for node in nodes:
                self._inner.add_node(node)

    @property
    def context(self):
        """Return the context the executor spins."""
        return self._context

    def add_node(self, node) -> bool:
        """Add ``node``; in ``auto``, a node needing message info moves all to single."""
        if self.kind == 'events' and needs_message_info(node):
            if not self._auto:
                raise ValueError(f'node {node.get_name()!r} has a subscription callback '
                                 'taking MessageInfo, which the EventsExecutor cannot call')
            self._use_single()
        return self._inner.add_node(node)

    def __getattr__(self, name):
        """Return the inner executor's attribute (``spin_once``, ``shutdown``, ...)."""
        if name.startswith('__') or name == '_inner':
            raise AttributeError(name)
        return getattr(self._inner, name)


class BackgroundSpinner:
    """
    Spin some nodes in a thread of their own, with their own single-threaded executor.

    For a callback that blocks on another node's answer (pgmpc_node asking the policy
    over topics): the node that receives the answer must be spun by another thread than
    the one blocked. rclpy 7's ``MultiThreadedExecutor`` does that badly: a callback
    handed to its pool but not yet started is handed over again on every turn of the
    spin loop (ros2/rclpy#1452, fixed after 7.1.6), which kept the GIL from the pool and
    made a policy round trip take 40-90 ms at the median and over a second at worst in
    one process. Two single-threaded executors, one per thread, do not have that problem.

    Parameters
    ----------
    context : rclpy.context.Context
        The nodes' context.
    nodes : sequence of rclpy.node.Node
        The nodes; none of them may be in another executor.
    name : str
        Name of the thread.
    period_s : float
        Longest wait of one ``spin_once`` (how soon :meth:`pause` and :meth:`stop` act).

    """

    def __init__(self, context, nodes: Sequence, name: str = 'pgmpc_spinner',
                 period_s: float = 0.05):
        self._executor = make_executor(context)
        self._nodes = list(nodes)
        for node in self._nodes:
            self._executor.add_node(node)
        self._period_s = float(period_s)
        self._run = threading.Event()
        self._run.set()
        self._idle = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        from rclpy.executors import ExternalShutdownException
        context = self._executor.context
        while not self._stop.is_set() and context.ok():
            if not self._run.is_set():
                self._idle.set()
                self._run.wait(self._period_s)
                continue
            self._idle.clear()
            try:
                self._executor.spin_once(timeout_sec=self._period_s)
            except ExternalShutdownException:
                # the context was shut down while this thread waited: that ends the thread
                return

    def pause(self, timeout_s: float = 2.0) -> bool:
        """Stop spinning (callbacks are not called) until :meth:`resume`; True once idle."""
        self._run.clear()
        return self._idle.wait(timeout_s)

    def resume(self) -> None:
        """Spin again after :meth:`pause`."""
        self._idle.clear()
        self._run.set()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the thread and the executor (the nodes stay; destroy them afterwards)."""
        self._stop.set()
        self._run.set()
        self._thread.join(timeout_s)
        stop_executor(self._executor, self._nodes)


def spin_until(executor, done: Callable[[], bool], timeout_s: float,
               period_s: float = 0.1) -> bool:
    """Spin ``executor`` until ``done()`` or ``timeout_s`` wall seconds; return ``done()``."""
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline and executor.context.ok():
        executor.spin_once(timeout_sec=period_s)
    return done()


def stop_executor(executor, nodes: Sequence) -> None:
    """Take ``nodes`` out of ``executor`` and shut it down."""
    for node in nodes:
        executor.remove_node(node)
    executor.shutdown()
