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
A guiding policy ``pi(x, w)`` answered by ``policy_node`` over topics.

:class:`TopicPolicy` is a plain callable, so the core's :class:`PolicyGuidedMPC` uses it
like any other policy. Each call publishes a query (``[x..., w...]``, stamped with the step
that asks, an id in ``header.frame_id``) and blocks until the answer with that id arrives
or the timeout passes (:class:`PolicyUnavailable`). The ids are ``<token>-q<n>``, with a
random token per :class:`TopicPolicy`: several controllers may ask one policy node, and the
answer topic keeps the last answers for late subscriptions
(:data:`~pgmpc_ros.nodes.qos.POLICY_QOS`), so every asker sees the answers to the others
and must take only its own. The query topic keeps the last queries the same way, so a query
is published at once, matched or not: a policy node that matches later still gets it.

Blocking needs the answer to be delivered by another thread: pgmpc_node publishes the
queries and subscribes to the answers on a helper node spun by a thread of its own
(:class:`~pgmpc_ros.nodes.spinning.BackgroundSpinner`); :meth:`TopicPolicy.on_answer` is
that subscription's callback.

A policy node that stops answering must not stall the controller for many timeouts in one
step (a PG-MPC step asks up to N + 2 times): after a timeout, every further query of the
same step fails at once, so one step waits at most one ``timeout_s``. The caller marks the
start of each step with :meth:`TopicPolicy.begin_step`; the next step tries again.
"""

import secrets
import threading
from typing import Callable, Optional, Tuple

import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.nodes import conversions as conv
from sensor_msgs.msg import JointState


class PolicyUnavailable(RuntimeError):
    """No answer from the policy node within the timeout."""


class TopicPolicy:
    """
    ``pi(x, w)`` evaluated by a remote policy node.

    Parameters
    ----------
    publish : callable
        Publishes a query message (the publisher's ``publish``).
    timeout_s : float
        Seconds of wall time to wait for each answer.

    Attributes
    ----------
    token : str
        The random prefix of this policy's query ids (8 hex digits).
    stamp : tuple of int
        ``(sec, nanosec)`` put on the queries; the caller sets it to the step that asks.
    queries : int
        Queries sent.
    timeouts : int
        Queries that were not answered within the timeout.
    failed_fast : int
        Queries refused at once because the policy already timed out in this step.
    bad_answers : int
        Answers whose names are not :data:`~pgmpc_ros.interface.INPUT_NAMES` (the call
        that waited for one raises :class:`PolicyUnavailable` with the reason).

    """

    def __init__(self, publish: Callable[[JointState], None], timeout_s: float):
        self._publish = publish
        self.timeout_s = float(timeout_s)
        self.token = secrets.token_hex(4)
        self.stamp: Tuple[int, int] = (0, 0)
        self.queries = 0
        self.timeouts = 0
        self.failed_fast = 0
        self.bad_answers = 0
        self._down_this_step = False
        self._lock = threading.Lock()
        self._waiting: Optional[str] = None
        self._answer = None         # the array, or the reason a bad answer was refused
        self._event = threading.Event()

    def begin_step(self, stamp: Tuple[int, int]) -> None:
        """Start the queries of the step of ``stamp``: stamp them, wait again on a timeout."""
        with self._lock:
            self.stamp = stamp
            self._down_this_step = False

    def __call__(self, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Return ``pi(x)`` for the step data ``w`` as the policy node answers it."""
        with self._lock:
            if self._down_this_step:
                self.failed_fast += 1
                raise PolicyUnavailable('the policy node did not answer in this step')
            self.queries += 1
            query_id = f'{self.token}-q{self.queries}'
            self._waiting, self._answer = query_id, None
            self._event.clear()
        self._publish(conv.query_msg(x, w, self.stamp, query_id))
        if not self._event.wait(self.timeout_s):
            with self._lock:
                self._waiting = None
                self.timeouts += 1
                self._down_this_step = True
            raise PolicyUnavailable(
                f'no answer from the policy node within {self.timeout_s:g} s (query {query_id})')
        with self._lock:
            answer, self._waiting = self._answer, None
        if isinstance(answer, str):
            raise PolicyUnavailable(f'the policy node answered {answer}')
        return answer

    def on_answer(self, msg: JointState) -> None:
        """Take an answer; one for a query no longer waited for is dropped."""
        with self._lock:
            if self._waiting is None or msg.header.frame_id != self._waiting:
                return
            try:
                self._answer = conv.by_name(msg.name, conv.vector_of(msg),
                                            interface.INPUT_NAMES, 'policy answer')
            except ValueError as exc:
                self.bad_answers += 1
                self._answer = str(exc)     # the call raises it: no answer this query
            self._event.set()
