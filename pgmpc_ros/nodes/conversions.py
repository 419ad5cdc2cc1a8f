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
Messages to and from numpy arrays, and stamps of steps (layouts: :mod:`pgmpc_ros.interface`).

Values travel as float64 and come back bit for bit, which the closed loop relies on: the
ROS loop gives exactly the core's numbers. A stamp is handled as the pair
``(sec, nanosec)``; matching a command to a step compares these pairs exactly.

The builders fill the float64 sequences with an ``array('d')`` made from the numpy buffer
(the type rosidl keeps them in: a copy of the bytes, no Python float per element).

The nodes read the state, forecast and command topics raw (``raw=True``) and decode them
with :func:`stamped_vector` (``rclpy.serialization``): bytes that are not a ``JointState``
are then a rejected message, not an exception inside the executor.

The nodes read every named vector they receive (state, command, policy query and answer)
by name with :func:`~pgmpc_ros.interface.by_name` (the bag readers read these and
``x_f``, which carries the state's names, with it too): a permutation of the names is
put in the interface's order, unknown, missing or duplicate names are rejected with the
reason. Only the forecast has no names (its ``name`` must be empty); it carries the prices
in ``position`` and, with a time-varying demand, the demands in ``effort``
(:func:`stamped_forecast`).

A policy query carries an id in ``header.frame_id`` that its answer copies, so an answer
can be matched to the query that asked (several queries may share a step's stamp).
"""

from array import array
from typing import Dict, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from pgmpc_ros import interface
from pgmpc_ros.interface import by_name, DemandMismatch, NameMismatch
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension


Stamp = Tuple[int, int]


def doubles(values) -> array:
    """Return ``values`` flattened as an ``array('d')`` of float64, bit for bit."""
    return array('d', np.asarray(values, dtype=np.float64).tobytes())


def stamp_msg(stamp: Stamp) -> Time:
    """Return the ``builtin_interfaces/Time`` of a ``(sec, nanosec)`` pair."""
    return Time(sec=int(stamp[0]), nanosec=int(stamp[1]))


def stamp_of_step(k: int, dt_s: float, origin_s: int = 0) -> Stamp:
    """Return the ``(sec, nanosec)`` stamp of step ``k`` (see :mod:`pgmpc_ros.interface`)."""
    return interface.stamp_of_step(k, dt_s, origin_s)


def stamp_of(msg) -> Stamp:
    """Return the ``(sec, nanosec)`` pair of a stamped message's header."""
    return int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)


def step_of(msg, dt_s: float) -> int:
    """Return the step index of a stamped message's header."""
    sec, nanosec = stamp_of(msg)
    return interface.step_of_stamp(sec, nanosec, dt_s)


def clock_msg(stamp: Stamp) -> Clock:
    """Return the ``/clock`` message of a stamp."""
    return Clock(clock=stamp_msg(stamp))


def vector_msg(values: Sequence[float], stamp: Stamp, names: Sequence[str] = (),
               frame_id: str = '') -> JointState:
    """Return a ``JointState`` carrying ``values`` in ``position`` (state, forecast, command)."""
    return JointState(header=Header(stamp=stamp_msg(stamp), frame_id=frame_id),
                      name=list(names), position=doubles(values))


def state_msg(x: np.ndarray, stamp: Stamp) -> JointState:
    """Return the state message ``x(k)``."""
    return vector_msg(x, stamp, interface.STATE_NAMES)


def forecast_msg(prices: np.ndarray, stamp: Stamp,
                 demand: Optional[np.ndarray] = None) -> JointState:
    """Return the forecast message ``p(k..k+N)``, with the demands ``e(k..k+N)`` if given."""
    msg = vector_msg(prices, stamp)
    if demand is not None:
        msg.effort = doubles(demand)
    return msg


def command_msg(u: np.ndarray, stamp: Stamp) -> JointState:
    """Return the command message ``u(k)``."""
    return vector_msg(u, stamp, interface.INPUT_NAMES)


class ReusedVector:
    """
    The ``JointState`` a publisher sends every step, built once and refilled each call.

    rclpy converts a message when it is published, so the same object may be refilled for
    the next step: a call sets the stamp and ``position`` only, which is most of the
    building cost of :func:`vector_msg` saved on each step of the closed loop. ``effort``
    (the forecast's demands) is set only when given, so a vector without it keeps it empty.

    Parameters
    ----------
    names : sequence of str
        The ``name`` field (fixed).
    frame_id : str
        The ``header.frame_id`` (fixed).

    """

    def __init__(self, names: Sequence[str] = (), frame_id: str = ''):
        self._msg = vector_msg((), (0, 0), names, frame_id)

    def __call__(self, values: Sequence[float], stamp: Stamp,
                 effort: Optional[Sequence[float]] = None) -> JointState:
        """Return the message with ``values`` (and ``effort``) and ``stamp``."""
        time = self._msg.header.stamp
        time.sec, time.nanosec = int(stamp[0]), int(stamp[1])
        self._msg.position = doubles(values)
        if effort is not None:
            self._msg.effort = doubles(effort)
        return self._msg


class ReusedClock:
    """The ``/clock`` message of a publisher, refilled each call (see :class:`ReusedVector`)."""

    def __init__(self):
        self._msg = clock_msg((0, 0))

    def __call__(self, stamp: Stamp) -> Clock:
        """Return the message of ``stamp``, as :func:`clock_msg` builds it."""
        time = self._msg.clock
        time.sec, time.nanosec = int(stamp[0]), int(stamp[1])
        return self._msg


def vector_of(msg: JointState) -> np.ndarray:
    """Return the ``position`` of a ``JointState`` as a float64 array."""
    return np.array(msg.position, dtype=float)


def query_msg(x: np.ndarray, w: np.ndarray, stamp: Stamp, query_id: str) -> JointState:
    """
    Return a policy query ``position = [x..., w...]`` with its id in ``header.frame_id``.

    The names are :func:`~pgmpc_ros.interface.query_names` of the step data's size:
    ``p``, or ``p, e`` with a demand.
    """
    w = np.asarray(w, float).reshape(-1)
    values = np.concatenate([np.asarray(x, float).reshape(-1), w])
    return vector_msg(values, stamp, interface.query_names(w.size), frame_id=query_id)


def query_of(msg: JointState, n_x: int, n_w: int = 1) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return ``(x, w)`` of a policy query, read by name (:func:`interface.query_names`).

    Raises
    ------
    ValueError
        When the names are not a permutation of the interface's for ``n_w`` numbers of
        step data (a query with a demand ``e`` to a reader without, or the reverse).

    """
    values = by_name(msg.name, vector_of(msg), interface.query_names(n_w), 'policy query')
    return values[:n_x], values[n_x:]


def answer_msg(u: np.ndarray, query: JointState) -> JointState:
    """Return the answer ``pi(x)`` to a query, with the query's stamp and id."""
    msg = vector_msg(u, (0, 0), interface.INPUT_NAMES, frame_id=query.header.frame_id)
    msg.header.stamp = query.header.stamp
    return msg


def plan_msg(plan_x: np.ndarray, plan_u: np.ndarray) -> Float64MultiArray:
    """
    Return the plan: rows ``j = 0..N`` of ``[x(j), u(j)]``, NaN input on the last row.

    Parameters
    ----------
    plan_x : numpy.ndarray
        Predicted states, shape ``(N + 1, n_x)``.
    plan_u : numpy.ndarray
        Planned inputs, shape ``(N, n_u)``.

    Returns
    -------
    std_msgs.msg.Float64MultiArray
        Two dimensions labelled ``rows`` and ``cols``.

    """
    plan_x = np.asarray(plan_x, dtype=float)
    plan_u = np.asarray(plan_u, dtype=float)
    rows, n_x = plan_x.shape
    cols = n_x + plan_u.shape[1]
    table = np.empty((rows, cols))
    table[:, :n_x] = plan_x
    table[:-1, n_x:] = plan_u
    table[-1, n_x:] = np.nan
    msg = Float64MultiArray(data=doubles(table))
    msg.layout.dim = [MultiArrayDimension(label='rows', size=rows, stride=rows * cols),
                      MultiArrayDimension(label='cols', size=cols, stride=cols)]
    return msg


def plan_of(msg: Float64MultiArray) -> np.ndarray:
    """Return the plan table, shape ``(rows, cols)``."""
    rows, cols = msg.layout.dim[0].size, msg.layout.dim[1].size
    return np.array(msg.data, dtype=float).reshape(rows, cols)


def cost_msg(value: float) -> Float64:
    """Return the accumulated cost message."""
    return Float64(data=float(value))


def diagnostics_msg(stamp: Stamp, name: str, level: bytes, message: str,
                    values: Dict[str, object], hardware_id: str = '') -> DiagnosticArray:
    """
    Return a ``DiagnosticArray`` with one status.

    Parameters
    ----------
    stamp : tuple of int
        ``(sec, nanosec)`` of the step.
    name : str
        Status name, e.g. ``pgmpc_node: controller``.
    level : bytes
        ``DiagnosticStatus.OK``, ``WARN`` or ``ERROR``.
    message : str
        One-line summary.
    values : dict
        Key/value pairs; floats are written with ``repr`` precision.
    hardware_id : str
        Optional hardware id.

    Returns
    -------
    diagnostic_msgs.msg.DiagnosticArray
        The message.

    """
    status = DiagnosticStatus(
        level=level, name=name, message=message, hardware_id=hardware_id,
        values=[KeyValue(key=str(k), value=_text(v)) for k, v in values.items()])
    return DiagnosticArray(header=Header(stamp=stamp_msg(stamp)), status=[status])


def diagnostic_values(msg: DiagnosticArray, index: int = 0) -> Dict[str, str]:
    """Return the key/value pairs of one status as a dict."""
    return {kv.key: kv.value for kv in msg.status[index].values}


def _text(value: Optional[object]) -> str:
    if value.__class__ is str:
        return value
    if isinstance(value, float):
        return repr(value)
    return '' if value is None else str(value)


def stamped_vector(msg, names: Optional[Sequence[str]] = None,
                   what: str = 'message') -> Tuple[Stamp, np.ndarray]:
    """
    Return ``(stamp, position)`` of a ``JointState``, given as a message or serialized.

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState or bytes
        The message.
    names : sequence of str, optional
        The interface's names of the vector: ``position`` is read by name
        (:func:`~pgmpc_ros.interface.by_name`; ``[]``: the message must have no names).
        None: read as it is.
    what : str
        The vector, for the reason.

    Raises
    ------
    ValueError
        When the bytes are not a serialized ``JointState``;
        :class:`~pgmpc_ros.interface.NameMismatch` when the names do not match.

    """
    msg = joint_state(msg)
    if names is None:
        return stamp_of(msg), vector_of(msg)
    try:
        return stamp_of(msg), by_name(msg.name, vector_of(msg), names, what)
    except NameMismatch as exc:
        exc.stamp = stamp_of(msg)       # the step the message was meant for
        raise


def joint_state(msg) -> JointState:
    """
    Return a ``JointState`` given as a message or serialized.

    Raises
    ------
    ValueError
        When the bytes are not a serialized ``JointState``.

    """
    if isinstance(msg, (bytes, bytearray, memoryview)):
        try:
            return deserialize_message(bytes(msg), JointState)
        except Exception as exc:  # noqa: B902 - the binding raises plain Exceptions
            reason = str(exc).split(', at /')[0].strip() or type(exc).__name__
            raise ValueError(f'not a serialized JointState: {reason}') from None
    return msg


def stamped_forecast(msg, demand: bool) -> Tuple[Stamp, np.ndarray]:
    """
    Return ``(stamp, w)`` of a forecast: its step data row by row (see below).

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState or bytes
        The forecast: no names, the prices in ``position``, the demands (if any) in
        ``effort``.
    demand : bool
        Whether the reader plans with the demand: ``w = [p(k), e(k), p(k+1), ...]``, else
        ``w = [p(k), p(k+1), ...]`` (:func:`~pgmpc_ros.interface.forecast_data`).

    Raises
    ------
    ValueError
        When the bytes are not a serialized ``JointState``;
        :class:`~pgmpc_ros.interface.NameMismatch` when it has names;
        :class:`~pgmpc_ros.interface.DemandMismatch` when its demand is not what the
        reader expects. Both carry the message's ``stamp``.

    """
    msg = joint_state(msg)
    stamp, position = stamped_vector(msg, [], 'forecast')
    try:
        return stamp, interface.forecast_data(position, np.array(msg.effort, dtype=float),
                                              demand)
    except DemandMismatch as exc:
        exc.stamp = stamp
        raise
