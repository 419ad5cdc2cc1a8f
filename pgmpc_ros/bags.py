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
Write, read, recover and compare the package's rosbag2 bags (rosbags, no rclpy).

Bags are rosbag2 directories written with rosbags: MCAP (default) or sqlite3. Every
message is logged at the time of its step ``t(k) = k * dt`` (see :mod:`pgmpc_ros.interface`),
so a bag is read back as per-topic arrays keyed by step.

For ROS tools (``ros2 bag play``, ``ros2 bag info``, the MCAP readers) a bag is written as
rosbag2 on Jazzy writes it: each topic with the QoS its publishers offered
(``offered_qos_profiles``, :func:`bag_qos`), which ``ros2 bag play`` republishes with (a
latched topic stays transient local), each MCAP channel with the RIHS01 hash of its type
(``topic_type_hash``), and ``ros_distro: jazzy``.

Durability: rosbags writes ``metadata.yaml`` (and the MCAP summary and footer) only on
close, and buffers MCAP chunks in memory (up to 1 MiB) and sqlite3 rows in one open
transaction. :meth:`BagWriter.checkpoint` makes everything written so far durable (it
closes the pending MCAP chunk and flushes the file, or commits the sqlite3 transaction).
The bag of a killed writer has no ``metadata.yaml``; :func:`read_messages` then recovers
every checkpointed message by scanning the storage file (complete MCAP records, committed
sqlite3 rows), and :func:`recover_bag` writes them to a new, complete bag.

Main entry points: :class:`BagWriter`, :func:`read_topics` (topic -> ``(steps, values)``),
:func:`read_run` (state, command, x_f and price trajectories of one run),
:func:`compare_bags` (topic by topic, with tolerances), :func:`recover_bag` and
:func:`copy_bag`.
"""

import bisect
from dataclasses import dataclass
from io import BytesIO
import json
import math
from pathlib import Path
import re
import sqlite3
import struct
from typing import Mapping, NamedTuple, Optional, Sequence, Union

import numpy as np
from pgmpc_ros import interface
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.serde import SerdeError
from rosbags.typesys import get_typestore, Stores

#: Storage formats a bag can be written in, the first is the default.
STORAGES = ('mcap', 'sqlite3')

#: Step length (s) assumed when a bag does not record its own.
DEFAULT_DT_S = 1800.0

#: Sidecar file written next to the storage file when a bag is opened (survives a kill).
SIDECAR = 'pgmpc_recording.json'

#: Message types whose CDR starts with a ``builtin_interfaces/Time`` stamp (a Header or Clock).
STAMPED_TYPES = frozenset({
    'sensor_msgs/msg/JointState',
    'diagnostic_msgs/msg/DiagnosticArray',
    'rosgraph_msgs/msg/Clock',
    'std_msgs/msg/Header',
})

#: The ROS distribution the bags are written for (metadata ``ros_distro``).
ROS_DISTRO = 'jazzy'

#: ``RMW_DURATION_INFINITE``: what rmw reports for a policy duration left unspecified.
INFINITE_DURATION = QosTime(9223372036, 854775807)

_PLUGINS = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_MCAP_MAGIC = b'\x89MCAP0\r\n'
_TYPESTORE = None


class BagError(Exception):
    """A bag cannot be written or read; the message is one line fit for a user."""


def typestore():
    """Get the ROS 2 Jazzy typestore of rosbags (created once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def stamp_ns_of_cdr(data) -> int:
    """
    Return the stamp (ns) at the start of a serialized stamped message.

    Parameters
    ----------
    data : bytes
        CDR bytes of a message of a type in :data:`STAMPED_TYPES`: a 4-byte encapsulation
        header, then ``int32 sec`` and ``uint32 nanosec``.

    Returns
    -------
    int
        ``sec * 1e9 + nanosec``.

    """
    if len(data) < 12:
        raise BagError(f'message of {len(data)} bytes is too short to hold a stamp')
    order = '<' if data[1] & 1 else '>'
    sec, nanosec = struct.unpack_from(order + 'iI', data, 4)
    return sec * 1_000_000_000 + nanosec


def step_of_ns(t_ns: int, dt_s: float, origin_s: int = 0) -> int:
    """Return the step index of a time in ns (nearest step), step 0 at ``origin_s`` seconds."""
    return int(round((int(t_ns) - int(origin_s) * 1_000_000_000) * 1e-9 / dt_s))


def _duration(value) -> QosTime:
    """Return a policy duration (rclpy ``Duration``, ns or ``QosTime``) as rosbag2 writes it."""
    if isinstance(value, QosTime):
        return value
    ns = int(getattr(value, 'nanoseconds', value))
    if ns <= 0:
        return INFINITE_DURATION
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def bag_qos(profile) -> Qos:
    """
    Return a QoS profile in the form a rosbag2 bag records a publisher's offer.

    Parameters
    ----------
    profile : rclpy.qos.QoSProfile or rosbags Qos
        The publisher's profile (read by attribute and policy name, so this module needs no
        rclpy).

    Returns
    -------
    rosbags.interfaces.Qos
        History, depth, reliability and durability as given. A duration left unspecified
        (0) and a ``SYSTEM_DEFAULT`` liveliness are written as rmw reports them for a live
        publisher (``ros2 bag record`` takes the offer from the graph): infinite and
        ``automatic``.

    """
    if isinstance(profile, Qos):
        return profile
    liveliness = profile.liveliness.name
    return Qos(
        history=QosHistory[profile.history.name],
        depth=int(profile.depth),
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=_duration(profile.deadline),
        lifespan=_duration(profile.lifespan),
        liveliness=QosLiveliness['AUTOMATIC' if liveliness == 'SYSTEM_DEFAULT' else liveliness],
        liveliness_lease_duration=_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def _as_jazzy(metadata: str) -> str:
    """Return rosbags' metadata text with ``ros_distro`` set to :data:`ROS_DISTRO`."""
    return re.sub(r'(?m)^(\s*ros_distro:) rosbags$', rf'\1 {ROS_DISTRO}', metadata)


class _McapStorage(McapWriter):
    """rosbags' MCAP storage with the channel metadata of rosbag2's MCAP plugin."""

    def add_connection(self, connection, offered_qos_profiles: str) -> None:
        """Add a channel with ``offered_qos_profiles`` and ``topic_type_hash`` (RIHS01)."""
        metadata = BytesIO()
        for key, value in (('offered_qos_profiles', offered_qos_profiles),
                           ('topic_type_hash', connection.digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        channel = Channel(connection.id, connection.msgtype, connection.topic,
                          connection.ext.serialization_format, metadata.getvalue())
        self.channels.append(channel)
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, channel, self.schemas)

    def close(self, version: int, metadata: str) -> None:
        """Write the summary, with the metadata copy naming :data:`ROS_DISTRO`."""
        super().close(version, _as_jazzy(metadata))


class _Sqlite3Storage(Sqlite3Writer):
    """rosbags' sqlite3 storage whose metadata copy names :data:`ROS_DISTRO`."""

    def close(self, version: int, metadata: str) -> None:
        """Write the metadata row and close."""
        super().close(version, _as_jazzy(metadata))


class _Rosbag2Writer(Writer):
    """rosbags' writer with the storages above (as rosbag2 on Jazzy writes a bag)."""

    STORAGE_PLUGINS = {StoragePlugin.SQLITE3: _Sqlite3Storage, StoragePlugin.MCAP: _McapStorage}

    def close(self) -> None:
        """Close the storage and write ``metadata.yaml`` naming :data:`ROS_DISTRO`."""
        super().close()
        text = self.metapath.read_text(encoding='utf-8')
        tmp = self.metapath.with_suffix('.yaml.tmp')
        tmp.write_text(_as_jazzy(text), encoding='utf-8')
        tmp.replace(self.metapath)


class BagWriter:
    """
    Write one rosbag2 bag with rosbags, with checkpoints that survive a kill.

    Parameters
    ----------
    bag_dir : str or Path
        Directory of the bag; must not exist.
    storage : str
        ``'mcap'`` (default) or ``'sqlite3'``.
    compress : bool
        zstd chunk compression (MCAP only).
    dt_s : float
        Step length (s), recorded in the bag's custom data and sidecar.
    label : str
        What the run is (e.g. the controller: ``'pgmpc'``), recorded likewise.
    origin_s : int
        Time of step 0 in whole seconds (0; a run on a market price file: the UNIX time of
        its first step), recorded likewise: steps are counted from it.

    """

    def __init__(self, bag_dir, storage: str = 'mcap', compress: bool = False,
                 dt_s: float = DEFAULT_DT_S, label: str = '', origin_s: int = 0):
        if storage not in _PLUGINS:
            raise BagError(f"storage must be one of {', '.join(STORAGES)}, got {storage!r}")
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise BagError(f'dt must be a positive number of seconds, got {dt_s!r}')
        if compress and storage != 'mcap':
            raise BagError('compression is only available with mcap storage')
        self.path = Path(bag_dir)
        if self.path.exists():
            raise BagError(f'{self.path} exists already, not overwriting')
        self.storage = storage
        self.dt_s = float(dt_s)
        self._writer = _Rosbag2Writer(self.path, version=Writer.VERSION_LATEST,
                                      storage_plugin=_PLUGINS[storage])
        if compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.label = str(label)
        self.origin_s = int(origin_s)
        self._writer.set_custom_data('pgmpc_ros.dt_s', repr(self.dt_s))
        self._writer.set_custom_data('pgmpc_ros.origin_s', str(self.origin_s))
        self._writer.set_custom_data('pgmpc_ros.label', self.label)
        try:
            self._writer.open()
        except OSError as err:
            raise BagError(f'cannot create bag {self.path}: {err.strerror}') from None
        if storage == 'sqlite3':
            # A checkpoint (commit) then hands the pages to the OS without an fsync: 0.08 ms
            # instead of 1.5 ms. A recorder that commits every step at full lockstep rate
            # fell behind its deep history and lost messages. A commit still survives a
            # killed process, not a power cut (rosbag2's default sqlite3 preset is the same).
            self._writer.storage.conn.execute('PRAGMA synchronous=OFF')
        info = {'dt_s': self.dt_s, 'storage': storage, 'label': self.label,
                'origin_s': self.origin_s}
        (self.path / SIDECAR).write_text(json.dumps(info) + '\n', encoding='utf-8')
        self._connections = {}
        self._pending = 0
        self.counts = {}
        self.closed = False

    def add_topic(self, topic: str, msgtype: str, qos=None):
        """
        Register ``topic`` with its message type (``pkg/msg/Type``), once.

        ``qos`` is the profile its publishers offer (see :func:`bag_qos`), or a sequence of
        them (one per publisher, as rosbag2 records them); None: not known, none recorded.
        """
        if topic in self._connections:
            return
        if msgtype not in typestore().types:
            raise BagError(f'unknown message type {msgtype!r} for topic {topic}')
        if qos is None:
            offered = []
        elif isinstance(qos, (list, tuple)) and not isinstance(qos, Qos):
            offered = [bag_qos(p) for p in qos]
        else:
            offered = [bag_qos(qos)]
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), offered_qos_profiles=offered)
        self.counts[topic] = 0

    def write_raw(self, topic: str, t_ns: int, data) -> None:
        """Write the CDR bytes of one message of a registered topic at time ``t_ns``."""
        if self.closed:
            raise BagError(f'bag {self.path} is closed')
        if topic not in self._connections:
            raise BagError(f'topic {topic} was not added to bag {self.path}')
        self._writer.write(self._connections[topic], int(t_ns), bytes(data))
        self.counts[topic] += 1
        self._pending += 1

    def write_msg(self, topic: str, t_ns: int, msg) -> None:
        """Serialize a rosbags message object and write it (for tools and tests)."""
        msgtype = self._connections[topic].msgtype
        self.write_raw(topic, t_ns, typestore().serialize_cdr(msg, msgtype))

    @property
    def pending(self) -> int:
        """Return the number of messages written since the last checkpoint."""
        return self._pending

    def checkpoint(self) -> None:
        """Make every message written so far durable: it survives a SIGKILL of the writer."""
        if self.closed:
            return
        storage = self._writer.storage
        if self.storage == 'mcap':
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        else:
            storage.conn.commit()
        self._pending = 0

    def close(self) -> None:
        """Write the summary and ``metadata.yaml`` and close the bag (idempotent)."""
        if not self.closed:
            self.closed = True
            self._writer.close()

    def __enter__(self):
        """Return the writer itself."""
        return self

    def __exit__(self, *exc):
        """Close the bag."""
        self.close()


#: Topics whose stamps mark the plant's sim time for :class:`ClockMarks` (the plant owns time).
TIME_MARK_TOPICS = (interface.CLOCK, interface.STATE, interface.PRICE_FORECAST)


class ClockMarks:
    """
    Give an unstamped message the sim time of the step during which it was published.

    A recorder's callbacks for different topics run in any order, so "the latest /clock
    received" can already be the next step (or the first tick may be lost: /clock is best
    effort). Instead each message of :data:`TIME_MARK_TOPICS` is kept as a mark
    ``(source_ns, sim_ns)``: its publication wall time (from the DDS message info) and its
    stamp. An unstamped message published at ``source_ns`` gets the largest stamp of the
    marks published at or before it (sim time never goes back). It is held until a later
    mark exists (or :meth:`release` is called), so a mark delivered late still counts.
    """

    def __init__(self):
        self._sources = []
        self._sims = []
        self._prefix_max = []
        self._held = []

    def add_mark(self, source_ns: int, sim_ns: int) -> list:
        """Add a mark; return the held items it places, as ``(sim_ns, item)``."""
        i = bisect.bisect_right(self._sources, source_ns)
        self._sources.insert(i, source_ns)
        self._sims.insert(i, sim_ns)
        self._prefix_max.insert(i, sim_ns)
        for j in range(i, len(self._sims)):
            self._prefix_max[j] = max(self._sims[j], self._prefix_max[j - 1] if j else sim_ns)
        return self._place(lambda src: src < self._sources[-1])

    def add(self, source_ns: int, item) -> list:
        """Hold an unstamped item; return the held items now placed, as ``(sim_ns, item)``."""
        self._held.append((source_ns, item))
        if not self._sources:
            return []
        return self._place(lambda src: src < self._sources[-1])

    def release(self) -> list:
        """Place every held item with the marks known now (``None`` when there is no mark)."""
        return self._place(lambda src: True)

    @property
    def held(self) -> int:
        """Return the number of items waiting for a later mark."""
        return len(self._held)

    def sim_ns_at(self, source_ns: int) -> Optional[int]:
        """
        Return the largest stamp of the marks published at or before ``source_ns``.

        Before the first mark: the first mark's stamp; without any mark: ``None``.
        """
        i = bisect.bisect_right(self._sources, source_ns)
        return self._prefix_max[i - 1] if i else (self._sims[0] if self._sims else None)

    def _place(self, ready) -> list:
        out, keep = [], []
        for source_ns, item in self._held:
            if ready(source_ns):
                out.append((self.sim_ns_at(source_ns), item))
            else:
                keep.append((source_ns, item))
        self._held = keep
        return out


class RawMessage(NamedTuple):
    """One serialized message of a bag."""

    topic: str
    msgtype: str
    t_ns: int
    data: bytes


def is_complete(bag_dir) -> bool:
    """Return True when the bag was closed (its ``metadata.yaml`` exists)."""
    return (Path(bag_dir) / 'metadata.yaml').is_file()


def _sidecar(bag_dir) -> dict:
    try:
        info = json.loads((Path(bag_dir) / SIDECAR).read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


def bag_dt_s(bag_dir) -> float:
    """Return the step length (s) a bag was recorded with (its sidecar), else the default."""
    try:
        return float(_sidecar(bag_dir)['dt_s'])
    except (KeyError, TypeError, ValueError):
        return DEFAULT_DT_S


def bag_origin_s(bag_dir) -> int:
    """Return the time of step 0 (s) a bag was recorded with (its sidecar), else 0."""
    try:
        return int(_sidecar(bag_dir).get('origin_s', 0))
    except (TypeError, ValueError):
        return 0


def bag_label(bag_dir) -> str:
    """Return the label a bag was recorded with (e.g. its controller), else ``''``."""
    return str(_sidecar(bag_dir).get('label', ''))


def read_messages(bag_dir) -> list:
    """
    Return every message of a bag as :class:`RawMessage`, ordered by time (stable).

    A complete bag is read with rosbags' ``AnyReader``; the bag of a killed writer (no
    ``metadata.yaml``) is recovered up to its last checkpoint.
    """
    path = _bag_path(bag_dir)
    if is_complete(path):
        try:
            with AnyReader([path], default_typestore=typestore()) as reader:
                msgs = [RawMessage(c.topic, c.msgtype, t, bytes(d))
                        for c, t, d in reader.messages()]
        except Exception as err:  # rosbags raises several types for a corrupt bag
            raise BagError(f'cannot read bag {path}: {err}') from None
    else:
        msgs = _recover_messages(path)
    order = sorted(range(len(msgs)), key=lambda i: (msgs[i].t_ns, i))
    return [msgs[i] for i in order]


def bag_topics(bag_dir) -> dict:
    """Return topic -> message type of a bag (topics without messages included)."""
    path = _bag_path(bag_dir)
    if is_complete(path):
        try:
            with AnyReader([path], default_typestore=typestore()) as reader:
                return {c.topic: c.msgtype for c in reader.connections}
        except Exception as err:  # rosbags raises several types for a corrupt bag
            raise BagError(f'cannot read bag {path}: {err}') from None
    return dict(_recover_types(path))


def bag_offered_qos(bag_dir) -> dict:
    """
    Return topic -> the QoS profiles its publishers offered, as the bag records them.

    The bag of a killed writer (no ``metadata.yaml``) gives those of its storage file (the
    MCAP channels, the sqlite3 topics table).
    """
    path = _bag_path(bag_dir)
    if not is_complete(path):
        try:
            return {topic: parse_qos(text) for topic, text in _recover(path)[2].items()}
        except Exception as err:  # noqa: B902 - rosbags' YAML and field errors alike
            raise BagError(f'cannot read the QoS offers of {path}: {err}') from None
    try:
        with AnyReader([path], default_typestore=typestore()) as reader:
            return {c.topic: list(getattr(c.ext, 'offered_qos_profiles', []))
                    for c in reader.connections}
    except Exception as err:  # rosbags raises several types for a corrupt bag
        raise BagError(f'cannot read bag {path}: {err}') from None


def _bag_path(bag_dir) -> Path:
    path = Path(bag_dir)
    if not path.is_dir():
        raise BagError(f'{path} is not a bag directory')
    return path


def _recover(path: Path):
    """Return (topic types, messages, topic -> offered QoS text) of a killed writer's bag."""
    mcaps = sorted(path.glob('*.mcap'))
    dbs = sorted(path.glob('*.db3'))
    if mcaps:
        return _scan_mcap(mcaps[0])
    if dbs:
        return _scan_sqlite3(dbs[0])
    raise BagError(f'{path} holds no .mcap or .db3 storage file')


def _recover_messages(path: Path) -> list:
    return _recover(path)[1]


def _recover_types(path: Path) -> dict:
    return _recover(path)[0]


def _read_str(buf, pos):
    (n,) = struct.unpack_from('<I', buf, pos)
    return buf[pos + 4:pos + 4 + n].decode('utf-8'), pos + 4 + n


def _channel_metadata(body, pos) -> dict:
    """Return the metadata map of an MCAP channel record after its topic (at ``pos``)."""
    _, pos = _read_str(body, pos)               # the message encoding
    (size,) = struct.unpack_from('<I', body, pos)
    pos, end, out = pos + 4, pos + 4 + size, {}
    while pos < end:
        key, pos = _read_str(body, pos)
        out[key], pos = _read_str(body, pos)
    return out


def _scan_records(buf, channels, schemas, msgs):
    """Parse the complete MCAP records of ``buf``; return the end of the last one."""
    pos = 0
    while pos + 9 <= len(buf):
        op = buf[pos]
        (length,) = struct.unpack_from('<Q', buf, pos + 1)
        body_start, end = pos + 9, pos + 9 + length
        if end > len(buf):
            break
        body = buf[body_start:end]
        if op == 0x03:
            (sid,) = struct.unpack_from('<H', body, 0)
            schemas[sid] = _read_str(body, 2)[0]
        elif op == 0x04:
            cid, sid = struct.unpack_from('<HH', body, 0)
            topic, at = _read_str(body, 4)
            channels[cid] = (topic, schemas.get(sid, ''), _channel_metadata(body, at))
        elif op == 0x05:
            cid, _, log_time, _ = struct.unpack_from('<HIQQ', body, 0)
            if cid in channels:
                topic, msgtype, _ = channels[cid]
                msgs.append(RawMessage(topic, msgtype, log_time, bytes(body[22:])))
        elif op == 0x06:
            _scan_chunk(body, channels, schemas, msgs)
        pos = end
    return pos


def _scan_chunk(body, channels, schemas, msgs):
    compression, pos = _read_str(body, 28)
    (size,) = struct.unpack_from('<Q', body, pos)
    records = body[pos + 8:pos + 8 + size]
    if compression == 'zstd':
        try:
            from compression import zstd
        except ImportError:
            from backports import zstd
        records = zstd.decompress(records)
    elif compression == 'lz4':
        from lz4.frame import decompress
        records = decompress(records)
    elif compression:
        raise BagError(f'unknown MCAP chunk compression {compression!r}')
    _scan_records(memoryview(records).tobytes(), channels, schemas, msgs)


def _scan_mcap(path: Path):
    """Return (types, messages, offered QoS texts) of the complete records of an MCAP file."""
    buf = path.read_bytes()
    if not buf.startswith(_MCAP_MAGIC):
        raise BagError(f'{path} is not an MCAP file (or is empty)')
    channels, schemas, msgs = {}, {}, []
    try:
        _scan_records(buf[len(_MCAP_MAGIC):], channels, schemas, msgs)
    except (struct.error, UnicodeDecodeError) as err:
        raise BagError(f'cannot recover {path}: {err}') from None
    return ({topic: msgtype for topic, msgtype, _ in channels.values()}, msgs,
            {topic: meta.get('offered_qos_profiles', '') for topic, _, meta in channels.values()})


def _scan_sqlite3(path: Path):
    """
    Return (types, messages, offered QoS texts) of the committed rows of a sqlite3 bag file.

    A writer killed inside a transaction that outgrew SQLite's page cache leaves a hot
    journal (``<file>-journal``) next to the file, and the file's pages half written:
    SQLite rolls the journal back on the next read-write open, and refuses a read-only one.
    The file and its journal are then copied and the copy is opened (the bag itself is
    left as the kill left it).
    """
    journals = [Path(f'{path}{suffix}') for suffix in ('-journal', '-wal', '-shm')]
    if not any(journal.exists() for journal in journals):
        return _read_sqlite3(path, f'file:{path}?mode=ro')
    import shutil
    import tempfile
    with tempfile.TemporaryDirectory(prefix='pgmpc_bag_') as tmp:
        copy = Path(tmp) / path.name
        shutil.copyfile(path, copy)
        for journal in journals:
            if journal.exists():
                shutil.copyfile(journal, Path(tmp) / journal.name)
        return _read_sqlite3(path, f'file:{copy}')


def _read_sqlite3(path: Path, uri: str):
    """Return (types, messages, QoS texts) of the sqlite3 database ``uri`` (``path``: errors)."""
    try:
        con = sqlite3.connect(uri, uri=True)
        try:
            topics = {tid: (name, typ, offered) for tid, name, typ, offered in con.execute(
                'SELECT id, name, type, offered_qos_profiles FROM topics')}
            rows = con.execute(
                'SELECT topic_id, timestamp, data FROM messages ORDER BY id').fetchall()
        finally:
            con.close()
    except sqlite3.Error as err:
        raise BagError(f'cannot recover {path}: {err}') from None
    msgs = [RawMessage(*topics[tid][:2], t, bytes(d)) for tid, t, d in rows if tid in topics]
    return ({name: typ for name, typ, _ in topics.values()}, msgs,
            {name: offered for name, _, offered in topics.values()})


def copy_bag(bag_dir, out_dir, topics: Optional[Sequence[str]] = None,
             storage: Optional[str] = None, compress: bool = False) -> Path:
    """
    Copy a bag (complete, or cut by a kill) to a new, complete bag.

    The messages are copied byte for byte, with each topic's recorded QoS offers.

    The copy is written without checkpoints (one chunk per MiB), so with ``compress`` it is
    also compact: this is how the golden bags under ``test/golden/`` are made.

    Parameters
    ----------
    bag_dir : str or Path
        The bag to copy.
    out_dir : str or Path
        The new bag; must not exist.
    topics : sequence of str, optional
        Topics to keep (default: all).
    storage : str, optional
        Storage of the new bag; by default the same as ``bag_dir``'s.
    compress : bool
        zstd chunk compression (MCAP only).

    Returns
    -------
    Path
        ``out_dir``.

    """
    src = _bag_path(bag_dir)
    if storage is None:
        storage = 'sqlite3' if list(src.glob('*.db3')) else 'mcap'
    types = bag_topics(src)
    offered = bag_offered_qos(src)
    keep = set(types) if topics is None else set(topics)
    with BagWriter(out_dir, storage=storage, compress=compress, dt_s=bag_dt_s(src),
                   label=bag_label(src), origin_s=bag_origin_s(src)) as writer:
        for topic, msgtype in types.items():
            if topic in keep:
                writer.add_topic(topic, msgtype, offered.get(topic) or None)
        for msg in read_messages(src):
            if msg.topic in keep:
                writer.write_raw(msg.topic, msg.t_ns, msg.data)
    return Path(out_dir)


def recover_bag(bag_dir, out_dir, storage: Optional[str] = None,
                compress: bool = False) -> Path:
    """
    Write the recoverable messages of a killed recorder's bag to a new, complete bag.

    Every message up to the last checkpoint is kept (see :func:`read_messages`); the new
    bag opens with any rosbag2 tool. Same as :func:`copy_bag` with all topics.
    """
    return copy_bag(bag_dir, out_dir, storage=storage, compress=compress)


def message_values(msgtype: str, msg, names: Optional[Sequence[str]] = None,
                   what: str = 'message') -> np.ndarray:
    """
    Return the numbers a message carries, as a float array (its layout per type).

    JointState: ``position``, read by name when ``names`` (the interface's, in its order)
    are given (:func:`pgmpc_ros.interface.by_name`: a permutation is mapped, other names
    raise :class:`~pgmpc_ros.interface.NameMismatch` naming ``what``), else as it is;
    Float64MultiArray: ``data`` reshaped by its layout dims; Float64: ``[data]``; Clock:
    ``[t in s]``; DiagnosticArray: the level of each status.
    """
    if msgtype == 'sensor_msgs/msg/JointState':
        position = np.asarray(msg.position, dtype=float)
        if names is None:
            return position
        return interface.by_name(msg.name, position, names, what)
    if msgtype == 'std_msgs/msg/Float64MultiArray':
        data = np.asarray(msg.data, dtype=float)[msg.layout.data_offset:]
        shape = tuple(int(d.size) for d in msg.layout.dim)
        if shape and math.prod(shape) == data.size:
            return data.reshape(shape)
        return data
    if msgtype == 'std_msgs/msg/Float64':
        return np.array([msg.data], dtype=float)
    if msgtype == 'rosgraph_msgs/msg/Clock':
        return np.array([msg.clock.sec + msg.clock.nanosec * 1e-9])
    if msgtype == 'diagnostic_msgs/msg/DiagnosticArray':
        return np.array([float(s.level[0] if isinstance(s.level, bytes) else s.level)
                         for s in msg.status])
    raise BagError(f'no numeric layout for message type {msgtype}')


def _stack(arrays: list) -> np.ndarray:
    """Stack arrays of possibly different shapes, padding with NaN."""
    if not arrays:
        return np.zeros((0,))
    ndim = max(a.ndim for a in arrays)
    arrays = [a.reshape(a.shape + (1,) * (ndim - a.ndim)) for a in arrays]
    shape = tuple(max(a.shape[i] for a in arrays) for i in range(ndim))
    out = np.full((len(arrays),) + shape, np.nan)
    for i, a in enumerate(arrays):
        out[(i,) + tuple(slice(0, n) for n in a.shape)] = a
    return out


class _Series(NamedTuple):
    steps: np.ndarray
    values: np.ndarray


class TopicSeries(_Series):
    """
    The messages of one topic: ``steps[i]`` is the step of message ``values[i]``.

    It unpacks as ``steps, values = series``; :attr:`stamps_ns` (None when not known)
    holds each message's time in the bag in nanoseconds (the header stamp of a stamped
    message), of which ``steps[i]`` is the rounded step. A message whose bytes do not
    deserialize as its type (recorded as they came, e.g. from a faulty publisher) is not
    in the arrays; :func:`unreadable_messages` counts them.
    """

    def __new__(cls, steps, values, stamps_ns: Optional[np.ndarray] = None):
        """Return the series; ``stamps_ns`` is kept beside the two fields."""
        series = super().__new__(cls, steps, values)
        series.stamps_ns = stamps_ns
        return series


def read_topics(bag_dir, topics: Optional[Sequence[str]] = None,
                dt_s: Optional[float] = None, raw: bool = False) -> dict:
    """
    Read a bag into per-topic numpy arrays keyed by step.

    The named vectors of the interface (the ``JointState`` topics of
    :data:`~pgmpc_ros.interface.VECTOR_NAMES`: state, forecast, command, ``x_f``, policy
    query and answer) are read by name, as the nodes read them: a permutation of the names
    is put in the interface's order; unknown, missing or duplicate names are a
    :class:`BagError` naming the topic, the step and the names.

    Parameters
    ----------
    bag_dir : str or Path
        The bag (complete, or cut by a kill: recovered up to its last checkpoint).
    topics : sequence of str, optional
        Topics to read (default: all topics of the bag).
    dt_s : float, optional
        Step length; default: the one the bag was recorded with.
    raw : bool
        Read every ``JointState`` as it was recorded, ``position`` in its order whatever
        its names (a record of what a faulty publisher sent, garbage included).

    Returns
    -------
    dict
        topic -> :class:`TopicSeries` ``(steps, values)``: ``steps`` int array ``(n,)``,
        ``values`` float array ``(n, ...)`` from :func:`message_values` (NaN-padded when
        message sizes differ), and ``stamps_ns``. Topics of the bag without messages map
        to empty arrays.

    Raises
    ------
    BagError
        A named vector whose names are not the interface's (unless ``raw``).

    """
    dt_s = bag_dt_s(bag_dir) if dt_s is None else dt_s
    origin_s = bag_origin_s(bag_dir)
    types = bag_topics(bag_dir)
    wanted = set(types) if topics is None else set(topics)
    stamps, values = {t: [] for t in wanted}, {t: [] for t in wanted}
    for msg in read_messages(bag_dir):
        if msg.topic in wanted:
            decoded = _deserialize(msg)
            if decoded is not None:
                stamps[msg.topic].append(int(msg.t_ns))
                values[msg.topic].append(_values(bag_dir, msg, decoded, raw, dt_s,
                                                 origin_s))
    return {t: TopicSeries(np.asarray([step_of_ns(ns, dt_s, origin_s) for ns in stamps[t]],
                                      dtype=int),
                           _stack(values[t]), np.asarray(stamps[t], dtype=np.int64))
            for t in sorted(wanted)}


def _values(bag_dir, msg, decoded, raw: bool, dt_s: float, origin_s: int) -> np.ndarray:
    """Return the numbers of a bag entry (see :func:`read_topics`); BagError on bad names."""
    names = None if raw else interface.VECTOR_NAMES.get(msg.topic)
    try:
        return message_values(msg.msgtype, decoded, names, msg.topic)
    except interface.NameMismatch as exc:
        step = step_of_ns(msg.t_ns, dt_s, origin_s)
        raise BagError(f'{bag_dir}: {msg.topic} message of step {step}: {exc}') from None


def unreadable_messages(bag_dir) -> dict:
    """Return, per topic with any, how many messages of a bag do not deserialize."""
    counts: dict = {}
    for msg in read_messages(bag_dir):
        if _deserialize(msg) is None:
            counts[msg.topic] = counts.get(msg.topic, 0) + 1
    return counts


def _deserialize(msg):
    """Return the message of a bag entry, None when its bytes are not of its type."""
    try:
        return typestore().deserialize_cdr(msg.data, msg.msgtype)
    except (SerdeError, struct.error, ValueError, IndexError, UnicodeDecodeError):
        return None


def read_diagnostics(bag_dir, dt_s: Optional[float] = None) -> list:
    """
    Return the /diagnostics statuses as dicts (step, name, level, message, values).

    A message whose bytes do not deserialize is skipped (see :class:`TopicSeries`).
    """
    dt_s = bag_dt_s(bag_dir) if dt_s is None else dt_s
    origin_s = bag_origin_s(bag_dir)
    out = []
    for msg in read_messages(bag_dir):
        if msg.topic != interface.DIAGNOSTICS:
            continue
        arr = _deserialize(msg)
        if arr is None:
            continue
        for status in arr.status:
            level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
            out.append({'step': step_of_ns(msg.t_ns, dt_s, origin_s), 'name': status.name,
                        'level': level, 'message': status.message,
                        'values': {kv.key: kv.value for kv in status.values}})
    return out


@dataclass(frozen=True)
class RunTrajectories:
    """
    The trajectories of one closed-loop run read from its bag.

    Attributes
    ----------
    state_steps, x : steps ``(n,)`` and states ``(n, 2)`` from /plant/state.
    command_steps, u : steps and commands ``(m, 5)`` from /pgmpc/command.
    x_f_steps, x_f : steps and centres ``(q, 2)`` from /pgmpc/x_f.
    price_steps, prices : steps and the current price ``p(k)`` (first forecast entry).
    cost_steps, cost : steps and values of /plant/cost (the accumulated cost).
    dt_s : step length (s).
    label : what the run is, as recorded (e.g. the controller name), or ``''``.

    """

    state_steps: np.ndarray
    x: np.ndarray
    command_steps: np.ndarray
    u: np.ndarray
    x_f_steps: np.ndarray
    x_f: np.ndarray
    price_steps: np.ndarray
    prices: np.ndarray
    cost_steps: np.ndarray
    cost: np.ndarray
    dt_s: float
    label: str = ''

    @property
    def states(self) -> np.ndarray:
        """Return the states ``(n, 2)`` (as ``ClosedLoopResult.states``)."""
        return self.x

    @property
    def total_cost(self) -> float:
        """Return the last /plant/cost value, the run's total (NaN when none recorded)."""
        return float(self.cost[-1]) if self.cost.size else math.nan


def _columns(series: Optional[TopicSeries], ncols: int):
    if series is None or not series.steps.size:
        return np.zeros(0, dtype=int), np.zeros((0, ncols))
    return series.steps, series.values.reshape(len(series.steps), -1)[:, :ncols]


def read_run(bag_dir) -> RunTrajectories:
    """
    Return the state, command, x_f, price and cost trajectories of a run's bag.

    The states, commands and centres are read by name (:func:`read_topics`): a BagError
    names a message whose names are not the interface's.
    """
    dt_s = bag_dt_s(bag_dir)
    data = read_topics(bag_dir, [interface.STATE, interface.COMMAND, interface.X_F,
                                 interface.PRICE_FORECAST, interface.PLANT_COST], dt_s)
    nx, nu = len(interface.STATE_NAMES), len(interface.INPUT_NAMES)
    xs, x = _columns(data.get(interface.STATE), nx)
    us, u = _columns(data.get(interface.COMMAND), nu)
    fs, xf = _columns(data.get(interface.X_F), nx)
    ps, p = _columns(data.get(interface.PRICE_FORECAST), 1)
    cs, c = _columns(data.get(interface.PLANT_COST), 1)
    return RunTrajectories(xs, x, us, u, fs, xf, ps, p[:, 0], cs, c[:, 0], dt_s,
                           bag_label(bag_dir))


def find_bags(path) -> list:
    """Return the bag directories at ``path``: itself if it is a bag, else its sub-bags."""
    path = Path(path)
    if not path.is_dir():
        raise BagError(f'{path} is not a directory')
    if list(path.glob('*.mcap')) or list(path.glob('*.db3')):
        return [path]
    found = sorted(p for p in path.iterdir() if p.is_dir() and (
        list(p.glob('*.mcap')) or list(p.glob('*.db3'))))
    if not found:
        raise BagError(f'{path} holds no bag (no .mcap or .db3 file)')
    return found


def read_runs(paths) -> dict:
    """
    Read the runs of one or more bags as ``{name: RunTrajectories}``.

    Parameters
    ----------
    paths : path or sequence of paths
        Bag directories, or directories holding bag directories (one run per bag).

    Returns
    -------
    dict
        Keyed by each bag's recorded label (e.g. ``'pgmpc'``), else by its directory name.

    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    runs = {}
    for path in paths:
        for bag in find_bags(path):
            run = read_run(bag)
            name = run.label or bag.name
            if name in runs:
                name = f'{name}:{bag}'
            runs[name] = run
    return runs


@dataclass(frozen=True)
class BagComparison:
    """The result of :func:`compare_bags`: ``ok`` and one line per topic (``lines``)."""

    ok: bool
    lines: tuple

    def __str__(self) -> str:
        """Return the report text."""
        return '\n'.join(self.lines)


Tolerance = Union[float, Mapping[str, float]]


def _tol(tol: Tolerance, topic: str, default: float) -> float:
    if isinstance(tol, Mapping):
        return float(tol.get(topic, default))
    return float(tol)


def compare_series(topic: str, a: TopicSeries, b: TopicSeries, rtol: float, atol: float,
                   compare_steps: bool = True) -> tuple:
    """Compare two series of one topic; return ``(ok, line)``."""
    na, nb = len(a.steps), len(b.steps)
    if na != nb:
        return False, f'FAIL {topic}: {na} messages vs {nb}'
    if compare_steps and not np.array_equal(a.steps, b.steps):
        i = int(np.flatnonzero(a.steps != b.steps)[0])
        return False, (f'FAIL {topic}: steps differ first at message {i}: '
                       f'{a.steps[i]} vs {b.steps[i]}')
    if (compare_steps and a.stamps_ns is not None and b.stamps_ns is not None
            and not np.array_equal(a.stamps_ns, b.stamps_ns)):
        i = int(np.flatnonzero(a.stamps_ns != b.stamps_ns)[0])
        return False, (f'FAIL {topic}: stamps differ first at message {i} (step {a.steps[i]}): '
                       f'{a.stamps_ns[i]} ns vs {b.stamps_ns[i]} ns')
    if a.values.shape != b.values.shape:
        return False, f'FAIL {topic}: value shapes {a.values.shape} vs {b.values.shape}'
    if not na:
        return True, f'ok   {topic}: 0 messages'
    close = np.isclose(a.values, b.values, rtol=rtol, atol=atol, equal_nan=True)
    diff = np.abs(a.values - b.values)
    diff = np.where(np.isnan(a.values) & np.isnan(b.values), 0.0, diff)
    worst = float(np.nanmax(np.where(np.isnan(diff), np.inf, diff))) if diff.size else 0.0
    if close.all():
        return True, f'ok   {topic}: {na} messages, max |diff| {worst:.3g}'
    bad = np.argwhere(~close)
    i = tuple(int(v) for v in bad[0])
    return False, (f'FAIL {topic}: {len(bad)} values outside rtol={rtol:g} atol={atol:g}; '
                   f'first at message {i[0]} (step {a.steps[i[0]]}) index {i[1:]}: '
                   f'{a.values[i]!r} vs {b.values[i]!r}; max |diff| {worst:.3g}')


def compare_bags(bag_a, bag_b, rtol: Tolerance = 1e-9, atol: Tolerance = 1e-9,
                 topics: Optional[Sequence[str]] = None,
                 ignore: Sequence[str] = (),
                 compare_steps: bool = True) -> BagComparison:
    """
    Compare two bags topic by topic: presence, message counts, steps and values.

    Parameters
    ----------
    bag_a, bag_b : str or Path
        The bags (``bag_a`` is the reference in the report, e.g. the golden bag).
    rtol, atol : float or mapping topic -> float
        Tolerances of ``numpy.isclose`` (a mapping gives per-topic values, 1e-9 otherwise).
    topics : sequence of str, optional
        Topics to compare (default: the union of both bags' topics).
    ignore : sequence of str
        Topics to leave out.
    compare_steps : bool
        Also require the same step and the same time in the bag (exactly, in ns) for each
        message.

    Returns
    -------
    BagComparison
        ``ok`` and one line per topic, e.g. ``FAIL /pgmpc/command: 96 messages vs 95``.

    """
    ta, tb = bag_topics(bag_a), bag_topics(bag_b)
    names = sorted(set(ta) | set(tb)) if topics is None else list(topics)
    names = [t for t in names if t not in set(ignore)]
    da = read_topics(bag_a, [t for t in names if t in ta])
    db = read_topics(bag_b, [t for t in names if t in tb])
    ok, lines = True, []
    for topic in names:
        if topic not in da or topic not in db:
            where = 'first' if topic not in da else 'second'
            ok = False
            lines.append(f'FAIL {topic}: missing in the {where} bag')
            continue
        if ta[topic] != tb[topic]:
            ok = False
            lines.append(f'FAIL {topic}: type {ta[topic]} vs {tb[topic]}')
            continue
        good, line = compare_series(topic, da[topic], db[topic], _tol(rtol, topic, 1e-9),
                                    _tol(atol, topic, 1e-9), compare_steps)
        ok = ok and good
        lines.append(line)
    return BagComparison(ok, tuple(lines))
