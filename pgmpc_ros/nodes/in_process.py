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
Nodes of a closed loop in one process: :class:`InProcessLoop`.

The demo, the fleet, the bench and the tests run their nodes through it::

    with InProcessLoop(discovery='OFF') as loop:
        controller = loop.node(PgmpcNode, parameters={'use_sim_time': True})
        plant = loop.node(PlantSimNode, parameters={'steps': 48})
        timing = loop.run([plant])          # spin until the plant's last step
    # every node destroyed, the executor and the Context shut down

The loop owns an rclpy ``Context`` of its own and one executor
(:func:`~pgmpc_ros.nodes.spinning.make_executor`). A node added with ``background=True`` is
spun by a thread of its own instead (:class:`~pgmpc_ros.nodes.spinning.BackgroundSpinner`):
for a node another node's callback waits on (the policy node asked over topics). A
*plant* is any node with a ``done`` flag, a ``finished`` future set after its last step and
an ``on_step`` hook (:class:`~pgmpc_ros.nodes.plant_sim_node.PlantSimNode`).
"""

import contextlib
from dataclasses import dataclass
import os
import time
from typing import Callable, List, Optional, Sequence

from pgmpc_ros.nodes.spinning import BackgroundSpinner, make_executor, spin_until

#: The environment variable of DDS discovery a loop may set while its Context initialises.
DISCOVERY_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'


@contextlib.contextmanager
def discovery_range(range_name: Optional[str]):
    """
    Set ``ROS_AUTOMATIC_DISCOVERY_RANGE`` while a Context initialises.

    None keeps the environment's value, or ``LOCALHOST`` when it has none; ``OFF`` keeps
    every message inside the process.
    """
    old = os.environ.get(DISCOVERY_ENV)
    if range_name is None and old is None:
        range_name = 'LOCALHOST'
    if range_name is not None:
        os.environ[DISCOVERY_ENV] = range_name
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(DISCOVERY_ENV, None)
        else:
            os.environ[DISCOVERY_ENV] = old


def as_parameters(values: Optional[dict]) -> list:
    """Return rclpy ``Parameter`` objects of a dict of values (for ``parameter_overrides``)."""
    from rclpy.parameter import Parameter
    return [Parameter(name, value=value) for name, value in (values or {}).items()]


@dataclass(frozen=True)
class LoopTiming:
    """
    What one :meth:`InProcessLoop.run` took.

    Attributes
    ----------
    start : float
        ``time.perf_counter()`` when the spin started.
    wall_s : float
        Wall seconds from the start to the last plant's last step (or the timeout).
    cpu_s : float
        CPU seconds of the process (all threads) over the same time.
    done : bool
        Whether every plant finished.

    """

    start: float
    wall_s: float
    cpu_s: float
    done: bool


class InProcessLoop:
    """
    A Context, its nodes and the executor that spins them, as a context manager.

    Parameters
    ----------
    discovery : str, optional
        ``ROS_AUTOMATIC_DISCOVERY_RANGE`` of the Context (see :func:`discovery_range`).
    executor_kind : str, optional
        The executor (:data:`~pgmpc_ros.nodes.spinning.EXECUTOR_KINDS`); default
        ``$PGMPC_EXECUTOR`` or ``auto``.
    args : list of str, optional
        Arguments of ``rclpy.init`` (e.g. ``--ros-args`` for every node); default none.

    Attributes
    ----------
    context : rclpy.context.Context
        The loop's Context (from ``__enter__`` on).
    executor : pgmpc_ros.nodes.spinning.EventsOrSingleExecutor
        The executor of the nodes not spun in the background.
    nodes : list of rclpy.node.Node
        The nodes, in the order they were added (destroyed in the reverse order).
    timing : LoopTiming or None
        The last :meth:`run`.

    """

    def __init__(self, discovery: Optional[str] = None, executor_kind: Optional[str] = None,
                 args: Optional[Sequence[str]] = None):
        self._discovery = discovery
        self._kind = executor_kind
        self._args = list(args or [])
        self.context = None
        self.executor = None
        self.nodes: List = []
        self._spinners: List[tuple] = []
        self.timing: Optional[LoopTiming] = None

    def __enter__(self) -> 'InProcessLoop':
        """Initialise the Context and make the executor."""
        import rclpy
        from rclpy.context import Context
        self.context = Context()
        with discovery_range(self._discovery):
            rclpy.init(args=self._args, context=self.context)
        try:
            self.executor = make_executor(self.context, self._kind)
        except ValueError:
            rclpy.try_shutdown(context=self.context)
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        """Stop the spinners and the executor, destroy the nodes, shut the Context down."""
        self.close()

    def node(self, node_class, *args, parameters: Optional[dict] = None,
             background: bool = False, **kwargs):
        """
        Build a node of ``node_class`` in the loop's Context and add it (see :meth:`add`).

        ``args`` and ``kwargs`` go to the constructor; ``parameters`` are its
        ``parameter_overrides`` as a dict of values.
        """
        if parameters is not None:
            kwargs['parameter_overrides'] = as_parameters(parameters)
        return self.add(node_class(*args, context=self.context, **kwargs), background)

    def add(self, node, background: bool = False):
        """Add a node built in :attr:`context`; return it. ``background``: a thread spins it."""
        self.nodes.append(node)
        if background:
            self._spinners.append((node, BackgroundSpinner(self.context, [node],
                                                           name=node.get_name())))
        else:
            self.executor.add_node(node)
        return node

    def spinner(self, node) -> BackgroundSpinner:
        """Return the thread spinning a node added with ``background=True`` (to pause it)."""
        return next(spinner for added, spinner in self._spinners if added is node)

    def remove(self, node) -> None:
        """Take ``node`` out of the loop and destroy it (a node that dies mid-run)."""
        for pair in [p for p in self._spinners if p[0] is node]:
            pair[1].stop()
            self._spinners.remove(pair)
        if node in self.executor.get_nodes():
            self.executor.remove_node(node)
        self.nodes = [n for n in self.nodes if n is not node]
        node.destroy_node()

    def spin_until(self, done: Callable[[], bool], timeout_s: float,
                   period_s: float = 0.1) -> bool:
        """Spin until ``done()`` or ``timeout_s`` wall seconds; return ``done()``."""
        return spin_until(self.executor, done, timeout_s, period_s)

    def settle(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall time (let the last messages arrive)."""
        spin_until(self.executor, lambda: False, seconds, min(0.05, seconds))

    def run(self, plants: Sequence, timeout_s: Optional[float] = None,
            on_step: Optional[Callable[[int], None]] = None) -> LoopTiming:
        """
        Spin until every plant has taken its last step; return and keep the timing.

        The executor spins in ``spin_until_future_complete`` on a plant's ``finished``: one
        call runs many steps without returning to Python between callbacks (the half-second
        timeout only lets a shut-down Context or the deadline end it). Every plant advances
        whichever one is waited on.

        Parameters
        ----------
        plants : sequence of PlantSimNode
            The plants (see the module docstring), already added.
        timeout_s : float, optional
            Wall seconds after which the run stops unfinished; default no limit.
        on_step : callable, optional
            Set as every plant's ``on_step`` (called with the index of each step taken).

        """
        if on_step is not None:
            for plant in plants:
                plant.on_step = on_step
        start, cpu_start = time.perf_counter(), time.process_time()
        deadline = None if timeout_s is None else start + timeout_s
        for plant in plants:
            while (not plant.done and self.context.ok()
                   and (deadline is None or time.perf_counter() < deadline)):
                self.executor.spin_until_future_complete(plant.finished, timeout_sec=0.5)
        self.timing = LoopTiming(start=start, wall_s=time.perf_counter() - start,
                                 cpu_s=time.process_time() - cpu_start,
                                 done=all(plant.done for plant in plants))
        return self.timing

    def close(self) -> None:
        """Stop the spinners and the executor, destroy the nodes, shut the Context down."""
        import rclpy
        if self.context is None:
            return
        try:
            for _, spinner in self._spinners:
                spinner.stop()
            self._spinners = []
            if self.executor is not None:
                for node in list(self.executor.get_nodes()):
                    self.executor.remove_node(node)
                self.executor.shutdown()
            for node in reversed(self.nodes):
                node.destroy_node()
            self.nodes = []
        finally:
            rclpy.try_shutdown(context=self.context)
            self.context = None
