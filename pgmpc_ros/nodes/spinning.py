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

"""Helpers to spin a set of nodes in one process and to stop them cleanly."""

import time
from typing import Callable, Sequence


def make_executor(context, threaded: bool, num_threads: int = 3):
    """Return a single- or multi-threaded executor of ``context``."""
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    if threaded:
        return MultiThreadedExecutor(num_threads=num_threads, context=context)
    return SingleThreadedExecutor(context=context)


def spin_until(executor, done: Callable[[], bool], timeout_s: float,
               period_s: float = 0.1) -> bool:
    """Spin ``executor`` until ``done()`` or ``timeout_s`` wall seconds; return ``done()``."""
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline and executor.context.ok():
        executor.spin_once(timeout_sec=period_s)
    return done()


def stop_executor(executor, nodes: Sequence, timeout_s: float = 2.0) -> None:
    """Stop ``executor`` and let callbacks already handed to its threads finish."""
    for node in nodes:
        executor.remove_node(node)
    # MultiThreadedExecutor keeps the callbacks it handed to its threads in ``_futures``;
    # one still running when the executor's guard condition or its node is destroyed
    # fails, so wait for them first.
    deadline = time.monotonic() + timeout_s
    for task in list(getattr(executor, '_futures', [])):
        while not task.done() and time.monotonic() < deadline:
            time.sleep(0.001)
    executor.shutdown()
