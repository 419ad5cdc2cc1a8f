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

The builders run every step of the closed loop, so they fill the float64 sequences with an
``array('d')`` made from the numpy buffer (the type rosidl keeps them in, a copy of the
bytes, no per-element Python floats) and build each message with one constructor call.

The nodes publish the closed loop's messages already serialized: each ``*_cdr`` function
returns the CDR bytes (little endian, XCDR1, as every ROS 2 middleware exchanges them) of
the message its ``*_msg`` twin builds, for ``Publisher.publish(bytes)``. A subscriber
receives the identical message, while the publisher skips building Python message objects
and rclpy's field-by-field conversion (for ``/diagnostics``, 40 ``KeyValue`` objects a
step). ``rclpy.serialization.deserialize_message`` of the bytes equals the ``*_msg``
message (``test/test_conversions.py``).

A policy query carries an id in ``header.frame_id`` that its answer copies, so an answer
can be matched to the query that asked (several queries may share a step's stamp).
"""

from array import array
import struct
from typing import Dict, Optional, Sequence, Tuple

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from pgmpc_ros import interface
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


def forecast_msg(prices: np.ndarray, stamp: Stamp) -> JointState:
    """Return the price forecast message ``p(k..k+N)``."""
    return vector_msg(prices, stamp)


def command_msg(u: np.ndarray, stamp: Stamp) -> JointState:
    """Return the command message ``u(k)``."""
    return vector_msg(u, stamp, interface.INPUT_NAMES)


def vector_of(msg: JointState) -> np.ndarray:
    """Return the ``position`` of a ``JointState`` as a float64 array."""
    return np.array(msg.position, dtype=float)


def query_msg(x: np.ndarray, w: np.ndarray, stamp: Stamp, query_id: str) -> JointState:
    """Return a policy query ``position = [x..., w...]`` with its id in ``header.frame_id``."""
    values = np.concatenate([np.asarray(x, float).reshape(-1), np.asarray(w, float).reshape(-1)])
    return vector_msg(values, stamp, frame_id=query_id)


def query_of(msg: JointState, n_x: int) -> Tuple[np.ndarray, np.ndarray]:
    """Return ``(x, w)`` of a policy query."""
    values = vector_of(msg)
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


# Serialized messages (CDR). Offsets below are counted from the end of the 4-byte
# encapsulation header, as CDR aligns: a uint32 or a string's length on 4 bytes, a double
# on 8 (not before an empty sequence). A string is its uint32 length with the NUL, its
# UTF-8 bytes and the NUL.

#: Encapsulation header: plain CDR, little endian.
_CDR_LE = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_F64 = struct.Struct('<d')
_ZEROS = tuple(b'\0' * n for n in range(8))
#: ``header.frame_id = ''`` (length 1, the NUL, 3 padding bytes).
_EMPTY_FRAME = b'\x01\x00\x00\x00\x00\x00\x00\x00'
#: Most layouts (frame id and names; plan shapes) cached; the cache stops growing here.
_CACHE_SIZE = 64
_vector_layouts: Dict[tuple, bytes] = {}
_plan_layouts: Dict[tuple, bytes] = {}


def _cdr_string(text: str) -> bytes:
    """Return a string that starts 4-aligned, padded so that what follows is 4-aligned too."""
    data = text.encode('utf-8')
    size = len(data) + 1
    return _U32.pack(size) + data + _ZEROS[1 + (-size % 4)]


def _vector_layout(names: Sequence[str], frame_id: str) -> bytes:
    """Return the bytes of ``frame_id`` and ``name`` (from offset 8; a multiple of 4 long)."""
    key = (frame_id, tuple(names))
    layout = _vector_layouts.get(key)
    if layout is None:
        parts = [_cdr_string(frame_id), _U32.pack(len(names))]
        parts += [_cdr_string(str(name)) for name in names]
        layout = b''.join(parts)
        if len(_vector_layouts) < _CACHE_SIZE:
            _vector_layouts[key] = layout
    return layout


def vector_cdr(values: Sequence[float], stamp: Stamp, names: Sequence[str] = (),
               frame_id: str = '') -> bytes:
    """Return the serialized :func:`vector_msg` (``sensor_msgs/JointState``)."""
    data = np.asarray(values, dtype='<f8').tobytes()
    layout = _EMPTY_FRAME + _U32.pack(0) if not names and not frame_id \
        else _vector_layout(names, frame_id)
    count = len(data) // 8
    # position's length at offset 8 + len(layout), its doubles 8-aligned after it
    pad = _ZEROS[4] if count and (12 + len(layout)) % 8 else b''
    return b''.join((_CDR_LE, _STAMP.pack(int(stamp[0]), int(stamp[1])), layout,
                     _U32.pack(count), pad, data, _ZEROS[4], _ZEROS[4]))


def state_cdr(x: np.ndarray, stamp: Stamp) -> bytes:
    """Return the serialized :func:`state_msg`."""
    return vector_cdr(x, stamp, interface.STATE_NAMES)


def forecast_cdr(prices: np.ndarray, stamp: Stamp) -> bytes:
    """Return the serialized :func:`forecast_msg`."""
    return vector_cdr(prices, stamp)


def command_cdr(u: np.ndarray, stamp: Stamp) -> bytes:
    """Return the serialized :func:`command_msg`."""
    return vector_cdr(u, stamp, interface.INPUT_NAMES)


def clock_cdr(stamp: Stamp) -> bytes:
    """Return the serialized :func:`clock_msg`."""
    return _CDR_LE + _STAMP.pack(int(stamp[0]), int(stamp[1]))


def clock_stamp(data) -> Stamp:
    """
    Return the ``(sec, nanosec)`` of a ``rosgraph_msgs/Clock`` given as CDR bytes.

    :func:`clock_cdr`'s inverse. Little-endian plain CDR is read directly; other encodings
    go through ``deserialize_message``.

    Raises
    ------
    ValueError
        When the bytes are not a serialized ``Clock``.

    """
    data = bytes(data)
    if len(data) >= 4 + _STAMP.size and data[:4] == _CDR_LE:
        return _STAMP.unpack_from(data, 4)
    from rclpy.serialization import deserialize_message
    try:
        decoded = deserialize_message(data, Clock)
    except Exception as exc:  # noqa: B902 - the binding raises plain Exceptions
        raise ValueError(f'not a serialized Clock: {exc}') from None
    return int(decoded.clock.sec), int(decoded.clock.nanosec)


def cost_cdr(value: float) -> bytes:
    """Return the serialized :func:`cost_msg`."""
    return _CDR_LE + _F64.pack(float(value))


def _plan_layout(rows: int, cols: int) -> bytes:
    """Return ``layout`` and the length of ``data`` of a plan (offset 0 to 56)."""
    key = (rows, cols)
    layout = _plan_layouts.get(key)
    if layout is None:
        layout = b''.join((
            _U32.pack(2),
            _cdr_string('rows'), _U32.pack(rows), _U32.pack(rows * cols),
            _cdr_string('cols'), _U32.pack(cols), _U32.pack(cols),
            _U32.pack(0), _U32.pack(rows * cols), _ZEROS[4]))
        if len(_plan_layouts) < _CACHE_SIZE:
            _plan_layouts[key] = layout
    return layout


def plan_cdr(plan_x: np.ndarray, plan_u: np.ndarray) -> bytes:
    """Return the serialized :func:`plan_msg`."""
    plan_x = np.asarray(plan_x, dtype=float)
    plan_u = np.asarray(plan_u, dtype=float)
    rows, n_x = plan_x.shape
    cols = n_x + plan_u.shape[1]
    table = np.empty((rows, cols), dtype='<f8')
    table[:, :n_x] = plan_x
    table[:-1, n_x:] = plan_u
    table[-1, n_x:] = np.nan
    layout = _plan_layout(rows, cols)
    if rows * cols == 0:
        layout = layout[:-4]         # no padding before an empty sequence
    return _CDR_LE + layout + table.tobytes()


class DiagnosticEncoder:
    """
    Serialize the ``DiagnosticArray`` of one status step after step (CDR bytes).

    A node reports the same keys every step, and most values (counters, names) are as
    they were the step before: the encoder keeps the bytes of each key/value pair and
    re-encodes only the pairs whose value changed (a float always: ``-0.0 == 0.0``), so
    a step allocates a few small strings instead of ~80.

    Parameters
    ----------
    name : str
        Status name, e.g. ``pgmpc_node: controller``.
    hardware_id : str
        Optional hardware id.

    """

    def __init__(self, name: str, hardware_id: str = ''):
        self._fixed = (_cdr_string(name), _cdr_string(hardware_id))
        self._keys: tuple = ()
        self._key_chunks: list = []
        self._last: list = []
        self._chunks: list = []

    def encode(self, stamp: Stamp, level, message: str, keys: tuple,
               values: Sequence) -> bytes:
        """
        Return the serialized ``DiagnosticArray`` (see :func:`diagnostics_cdr`).

        ``keys`` and ``values`` are the key/value pairs in order; pass the same ``keys``
        tuple every step (a new layout re-encodes every pair). Raises ValueError when
        ``values`` has not one value per key (a pair left out would be malformed CDR).
        """
        if len(values) != len(keys):
            raise ValueError(f'{len(values)} values for {len(keys)} keys')
        if keys != self._keys:
            self._keys = tuple(keys)
            self._key_chunks = [_cdr_string(str(key)) for key in self._keys]
            self._last = [_UNSET] * len(self._keys)
            self._chunks = [b''] * len(self._keys)
        last, chunks, key_chunks = self._last, self._chunks, self._key_chunks
        for i, value in enumerate(values):
            old = last[i]
            if value.__class__ is float or old.__class__ is not value.__class__ or old != value:
                chunks[i] = key_chunks[i] + _cdr_string(_text(value))
                last[i] = value
        level = bytes([level]) if isinstance(level, int) else bytes(level)
        name, hardware_id = self._fixed
        # header (stamp, frame_id '') to offset 16, one status: its level at 20, padded to 24
        return b''.join((_CDR_LE, _STAMP.pack(int(stamp[0]), int(stamp[1])), _EMPTY_FRAME,
                         _U32.pack(1), level, _ZEROS[3], name, _cdr_string(message),
                         hardware_id, _U32.pack(len(chunks)), *chunks))


#: Marks a pair not yet encoded (equal to no value).
_UNSET = object()


def _skip_string(data: bytes, offset: int) -> int:
    """Return the offset after the CDR string at ``offset``, 4-aligned (from the body)."""
    (size,) = _U32.unpack_from(data, offset)
    end = offset + 4 + size
    if size == 0 or end > len(data):
        raise ValueError('malformed CDR string')
    return end + (-(end - 4) % 4)


def stamped_vector(msg) -> Tuple[Stamp, np.ndarray]:
    """
    Return ``(stamp, position)`` of a ``JointState``, given as a message or as its CDR bytes.

    The state, forecast and command subscriptions are raw (``raw=True``): their bytes
    are read here without building a ``JointState`` and its ``Header``, ``Time`` and four
    sequences, which rclpy's conversion otherwise does for each message. Bytes in another
    encoding than little-endian plain CDR go through ``deserialize_message``.

    Raises
    ------
    ValueError
        When the bytes are not a serialized ``JointState``.

    """
    if not isinstance(msg, (bytes, bytearray, memoryview)):
        return stamp_of(msg), vector_of(msg)
    data = bytes(msg)
    if data[:4] != _CDR_LE:
        from rclpy.serialization import deserialize_message
        try:
            decoded = deserialize_message(data, JointState)
        except Exception as exc:  # noqa: B902 - the binding raises plain Exceptions
            raise ValueError(f'not a serialized JointState: {exc}') from None
        return stamp_of(decoded), vector_of(decoded)
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        offset = _skip_string(data, 12)                 # header.frame_id
        (names,) = _U32.unpack_from(data, offset)
        offset += 4
        for _ in range(names):
            offset = _skip_string(data, offset)
        (count,) = _U32.unpack_from(data, offset)
        offset += 4
        if count:
            offset += -(offset - 4) % 8
        values = np.frombuffer(data, dtype='<f8', count=count, offset=offset).astype(float)
    except (struct.error, ValueError):
        raise ValueError('not a serialized JointState (truncated or malformed)') from None
    return (sec, nanosec), values


def diagnostics_cdr(stamp: Stamp, name: str, level: bytes, message: str,
                    values: Dict[str, object], hardware_id: str = '') -> bytes:
    """
    Return the serialized :func:`diagnostics_msg` (same parameters).

    Parameters
    ----------
    stamp : tuple of int
        ``(sec, nanosec)`` of the step.
    name : str
        Status name.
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
    bytes
        The CDR bytes of the ``DiagnosticArray``.

    """
    return DiagnosticEncoder(name, hardware_id).encode(stamp, level, message, tuple(values),
                                                       list(values.values()))
