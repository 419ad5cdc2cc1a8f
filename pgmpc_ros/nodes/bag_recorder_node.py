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
Record the package's topics to a rosbag2 bag (rosbags; MCAP by default, or sqlite3).

Constructor (stable, used by ``pgmpc_demo --bag DIR``)::

    BagRecorderNode(bag_dir=None, topics=None, storage='mcap', *, dt_s=1800.0,
                    compress=False, label='', flush_period=1.0, **kwargs)

The arguments are the defaults of the ROS parameters of the same name (``dt_s`` is
parameter ``dt``); ``--ros-args -p`` overrides win. ``**kwargs`` go to ``Node.__init__``
(e.g. ``context=``, ``parameter_overrides=``). Call :meth:`BagRecorderNode.close` (or
``destroy_node``) to finish the bag; both are idempotent.

From a shell: ``bag_recorder_node --ros-args -p bag_dir:=out/bag [-p storage:=sqlite3]``;
Ctrl-C (SIGINT) or SIGTERM closes the bag cleanly.

Each topic is subscribed raw (CDR bytes written unchanged) with its publishers' reliability
and durability (:mod:`pgmpc_ros.nodes.qos`) and a deep history, by the relative name the
other nodes use (:func:`subscribed_name`): with ``-r __ns:=/site_b`` it records that site,
under the interface's names. Each message is logged at
the time of its step: its own stamp for stamped types (:data:`pgmpc_ros.bags.STAMPED_TYPES`),
else the sim time of the step during which it was published: the largest stamp of the
plant's /clock, state and forecast messages published before it (by the DDS source
timestamps, :class:`pgmpc_ros.bags.ClockMarks`; robust to callback order and lost ticks).
The bag is checkpointed (made durable, see :meth:`pgmpc_ros.bags.BagWriter.checkpoint`)
whenever the step advances and every ``flush_period`` s of wall time, so a killed
recorder's bag is readable with :func:`pgmpc_ros.bags.read_topics` up to the kill.
"""

import importlib
import sys

from pgmpc_ros import bags, interface
from pgmpc_ros.nodes import qos as topic_qos
from pgmpc_ros.nodes.main import run_node
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: History depth of the recorder's subscriptions (deep: nothing is dropped while writing).
RECORD_DEPTH = 1000

#: QoS for a topic the package does not know: best effort matches any publisher.
UNKNOWN_TOPIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                               reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)


def record_qos(topic: str) -> QoSProfile:
    """Return the QoS to record ``topic`` with: its publishers' policies, deep history."""
    published = topic_qos.TOPIC_QOS.get(topic)
    if published is None:
        return UNKNOWN_TOPIC_QOS
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                      reliability=published.reliability, durability=published.durability)


def parse_topics(entries) -> dict:
    """
    Return topic -> message type for the ``topics`` parameter.

    Each entry is a topic of :data:`pgmpc_ros.interface.TOPIC_TYPES` or
    ``topic:pkg/msg/Type``; an empty list means every topic of the interface.
    """
    if not entries:
        return dict(interface.TOPIC_TYPES)
    out = {}
    for entry in entries:
        topic, _, msgtype = str(entry).partition(':')
        msgtype = msgtype or interface.TOPIC_TYPES.get(topic, '')
        if not topic.startswith('/') or not msgtype:
            raise bags.BagError(
                f"topic {entry!r}: give a topic of the interface or 'topic:pkg/msg/Type'")
        out[topic] = msgtype
    return out


def subscribed_name(topic: str) -> str:
    """
    Return the name the recorder subscribes to ``topic`` with.

    A topic of the interface (also when given with its type) is subscribed as the other
    nodes create it (relative, :func:`pgmpc_ros.interface.node_topic`), so a recorder in a
    site's namespace records that site; the bag keeps the interface's names, so the bag
    readers read a site's bag as any other. Any other topic is subscribed as given.
    """
    return interface.node_topic(topic) if topic in interface.TOPIC_TYPES else topic


def message_class(msgtype: str):
    """Return the rclpy message class of ``pkg/msg/Type``."""
    pkg, _, name = msgtype.partition('/msg/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError, ValueError):
        raise bags.BagError(f'message type {msgtype!r} is not installed') from None


class BagRecorderNode(Node):
    """Record topics to a bag, each message at the time of its step."""

    def __init__(self, bag_dir=None, topics=None, storage='mcap', *, dt_s=bags.DEFAULT_DT_S,
                 compress=False, label='', flush_period=1.0, **kwargs):
        super().__init__('bag_recorder', **kwargs)
        read_only = {'read_only': True}
        self.declare_parameters('', [
            ('bag_dir', str(bag_dir or 'pgmpc_bag'), ParameterDescriptor(
                description='bag directory to create (must not exist)', **read_only)),
            ('topics', [str(t) for t in topics] if topics else [''], ParameterDescriptor(
                description="topics to record ('' or empty: all; 'topic:pkg/msg/Type')",
                **read_only)),
            ('storage', str(storage), ParameterDescriptor(
                description="'mcap' or 'sqlite3'", **read_only)),
            ('dt', float(dt_s), ParameterDescriptor(
                description='step length (s) of the recorded run', **read_only,
                floating_point_range=[FloatingPointRange(
                    from_value=1e-6, to_value=1e7, step=0.0)])),
            ('compress', bool(compress), ParameterDescriptor(
                description='zstd chunk compression (mcap only)', **read_only)),
            ('label', str(label), ParameterDescriptor(
                description='what the run is (e.g. its controller), kept in the bag',
                **read_only)),
            ('flush_period', float(flush_period), ParameterDescriptor(
                description='wall-clock seconds between checkpoints (0: per step only)',
                floating_point_range=[FloatingPointRange(
                    from_value=0.0, to_value=3600.0, step=0.0)])),
        ])
        self.add_on_set_parameters_callback(self._on_set_parameters)
        param = self.get_parameter
        self._types = parse_topics([t for t in param('topics').value if t])
        for msgtype in self._types.values():
            message_class(msgtype)
        self.writer = bags.BagWriter(
            param('bag_dir').value, storage=param('storage').value,
            compress=param('compress').value, dt_s=param('dt').value,
            label=param('label').value)
        self._stamped = {t for t, m in self._types.items() if m in bags.STAMPED_TYPES}
        self._marks = bags.ClockMarks()
        self._last_step = -1
        for topic, msgtype in self._types.items():
            self.writer.add_topic(topic, msgtype)
            self.create_subscription(
                message_class(msgtype), subscribed_name(topic),
                lambda data, info, topic=topic: self._on_message(topic, data, info),
                record_qos(topic), raw=True)
        for topic in bags.TIME_MARK_TOPICS:
            if topic not in self._types:  # watched for the time of unstamped messages
                self.create_subscription(
                    message_class(interface.TOPIC_TYPES[topic]), subscribed_name(topic),
                    lambda data, info, topic=topic: self._on_message(topic, data, info),
                    record_qos(topic), raw=True)
        self._stamped.update(bags.TIME_MARK_TOPICS)
        self.writer.checkpoint()
        self._flush_timer = None
        self._set_flush_period(param('flush_period').value)
        self.get_logger().info(
            f'recording {len(self._types)} topics to {self.writer.path} '
            f'({self.writer.storage})')

    @property
    def bag_dir(self):
        """Return the path of the bag being written."""
        return self.writer.path

    @property
    def counts(self) -> dict:
        """Return topic -> number of messages recorded so far."""
        return dict(self.writer.counts)

    def _on_set_parameters(self, params):
        for p in params:
            if p.name == 'flush_period':
                if p.type_ != p.Type.DOUBLE:
                    return SetParametersResult(successful=False,
                                               reason='flush_period must be a double')
                self._set_flush_period(p.value)
        return SetParametersResult(successful=True)

    def _set_flush_period(self, period: float) -> None:
        if self._flush_timer is not None:
            self.destroy_timer(self._flush_timer)
            self._flush_timer = None
        if period > 0:
            self._flush_timer = self.create_timer(
                period, self._on_flush_timer, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_flush_timer(self) -> None:
        if self.writer.closed:
            return
        self._write_placed(self._marks.release())
        if self.writer.pending:
            self.writer.checkpoint()

    def _on_message(self, topic: str, data: bytes, info) -> None:
        if self.writer.closed:
            return
        source_ns = info.get('source_timestamp') or info.get('received_timestamp') or 0
        if topic not in self._stamped:
            now_ns = self.get_clock().now().nanoseconds
            self._write_placed(self._marks.add(source_ns, (topic, data, now_ns)))
            return
        try:
            t_ns = bags.stamp_ns_of_cdr(data)
        except bags.BagError as err:
            self.get_logger().warning(f'{topic}: {err}; not recorded',
                                      throttle_duration_sec=5.0)
            return
        if topic in bags.TIME_MARK_TOPICS:
            self._write_placed(self._marks.add_mark(source_ns, t_ns))
        self._write(topic, t_ns, data)

    def _write_placed(self, placed) -> None:
        for t_ns, (topic, data, now_ns) in placed:
            self._write(topic, now_ns if t_ns is None else t_ns, data)

    def _write(self, topic: str, t_ns: int, data: bytes) -> None:
        if topic not in self._types:
            return
        step = bags.step_of_ns(t_ns, self.writer.dt_s)
        if step > self._last_step:
            if self._last_step >= 0:
                self.writer.checkpoint()
            self._last_step = step
        self.writer.write_raw(topic, t_ns, data)

    def close(self) -> None:
        """Finish the bag (summary, ``metadata.yaml``); idempotent."""
        if not self.writer.closed:
            self._write_placed(self._marks.release())
            self.writer.close()
            if self.context.ok():
                self.get_logger().info(
                    f'closed {self.writer.path}: {sum(self.writer.counts.values())} messages')

    def destroy_node(self):
        """Close the bag, then destroy the node."""
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Run the recorder until Ctrl-C or SIGTERM; return the exit status (see :func:`run_node`)."""
    return run_node(BagRecorderNode, 'bag_recorder_node', args)


if __name__ == '__main__':
    sys.exit(main())
