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
``bag_player_node``: a recording's ``/clock``, state and forecast, played to a controller.

It takes the plant's place: any controller of the interface (``pgmpc_node`` or another
ROS controller) is driven by a field recording. The bag may be written by this package or
by rosbag2 (``ros2 bag record``, MCAP or sqlite3). Its ``/clock``, ``/plant/state`` and
``/plant/price_forecast`` messages (a site's ``/site_001/plant/state`` as well) are
published byte for byte, in the order of their header stamps (a bag logged at receive time
plays in the order the plant published: clock, state, forecast of each step), under the
names the nodes use in the player's own namespace (``-r __ns:=/site_001``). A bag without
``/clock`` gets one clock message per stamp, so controllers on ``use_sim_time`` have time.

Each topic is published with the QoS its recorded publishers offered
(:func:`played_qos`, as ``ros2 bag play`` adapts them), so a latched state stays transient
local and a controller that subscribes so receives it.

``mode``:

* ``lockstep`` (default): the messages of one stamp are published, then the player waits
  for the controller's command stamped with that step's state (on the command topic, as
  the plant reads it) before it publishes the next stamp; after ``command_timeout`` wall
  seconds without it, it moves on (``missed``). Before the first command the timeout runs
  only once a controller publishes on the command topic (``wait_for_controller``). A state
  without a forecast of its stamp in the bag (the plant's final state) is not waited for:
  the controllers of this package act on a matched pair.
* ``rate``: every message at the recorded pace of its stamp, ``rate`` seconds of
  recorded time per wall second (1.0: real time; 1800.0 plays an 1800 s step a second).

With ``wait_for_subscribers`` the first message is published only once that many
subscriptions have matched the state topic. The commands received are kept by stamp
(:attr:`BagPlayerNode.commands`). After the last message the node logs a summary and
exits with 0; in one process, :attr:`BagPlayerNode.finished` is a future done then and
:attr:`BagPlayerNode.on_step` is called with the index of each stamp played (the
interface of a plant in :class:`~pgmpc_ros.nodes.in_process.InProcessLoop`).
"""

from dataclasses import dataclass
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
from pgmpc_ros import bags, interface
from pgmpc_ros.interface import node_topic
from pgmpc_ros.nodes import conversions as conv
from pgmpc_ros.nodes import qos
from pgmpc_ros.nodes.main import run_node
from pgmpc_ros.nodes.matching import awaiting_controller
from pgmpc_ros.nodes.parameters import declare, NodeConfigError, ParamSpec
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

#: The modes of playing (see the module docstring).
MODES = ('lockstep', 'rate')
#: How often the player looks at its clock and deadline, in seconds of wall time.
WATCHDOG_PERIOD_S = 0.01
#: rosbag2's history depth for a topic without a recorded offer of its own depth.
DEFAULT_DEPTH = 10
#: The played topics of the interface, in the order the plant publishes a step.
PLAYED = (interface.CLOCK, interface.STATE, interface.PRICE_FORECAST)

SPECS = [
    ParamSpec('bag', '', 'the recording to play (a rosbag2 directory, MCAP or sqlite3)'),
    ParamSpec('mode', 'lockstep',
              "'lockstep' (the next step once the command of a step is in) or 'rate' "
              '(the recorded pace)'),
    ParamSpec('rate', 1.0, 'rate mode: seconds of recorded stamps per wall second (1.0: real '
              'time; 1800.0: an 1800 s step a second)', 1e-6, 1e12),
    ParamSpec('command_timeout', 10.0,
              'lockstep: wall seconds to wait for the command of a step, then the next',
              1e-3, 1e6),
    ParamSpec('wait_for_controller', True,
              'lockstep: before the first command, wait for a publisher on the command topic'),
    ParamSpec('wait_for_subscribers', 0,
              'publish the first message only once this many subscriptions have matched '
              'the state topic', 0, 1000),
]


@dataclass(frozen=True)
class Frame:
    """
    The played messages of one header stamp, in the plant's order.

    Attributes
    ----------
    stamp_ns : int
        The stamp, in nanoseconds.
    messages : tuple of (str, bytes)
        ``(interface topic, CDR bytes)``: clock, then state, then forecast.
    awaits_command : bool
        Whether the frame holds a state and a forecast (a controller commands it).

    """

    stamp_ns: int
    messages: Tuple[Tuple[str, bytes], ...]
    awaits_command: bool

    @property
    def stamp(self) -> Tuple[int, int]:
        """Return the stamp as ``(sec, nanosec)``."""
        return divmod(self.stamp_ns, 1_000_000_000)


def site_namespace(topics: Sequence[str]) -> str:
    """Return the namespace of the one site whose state a bag holds (``''``: the root)."""
    found = sorted(t for t in topics if t.endswith(interface.STATE))
    if not found:
        raise bags.BagError(f'the bag has no {interface.STATE} topic (topics: '
                            f'{", ".join(sorted(topics)) or "none"})')
    if len(found) > 1:
        raise bags.BagError(f'the bag holds several sites ({", ".join(found)}): '
                            'play one site per bag')
    return found[0][:-len(interface.STATE)]


def played_topics(types: Dict[str, str]) -> Dict[str, str]:
    """Return bag topic -> interface topic of what is played (``/clock`` stays global)."""
    namespace = site_namespace(types)
    out = {}
    for topic in PLAYED:
        name = topic if topic == interface.CLOCK else namespace + topic
        if name in types:
            if types[name] != interface.TOPIC_TYPES[topic]:
                raise bags.BagError(f'{name} is {types[name]}, not '
                                    f'{interface.TOPIC_TYPES[topic]}')
            out[name] = topic
    return out


def read_frames(bag) -> List[Frame]:
    """Return the played messages of a bag grouped by header stamp, in stamp order."""
    topics = played_topics(bags.bag_topics(bag))
    by_stamp: Dict[int, List[Tuple[int, int, str, bytes]]] = {}
    for i, msg in enumerate(bags.read_messages(bag)):
        topic = topics.get(msg.topic)
        if topic is None:
            continue
        try:
            stamp_ns = bags.stamp_ns_of_cdr(msg.data)
        except bags.BagError:
            continue            # too short to be of its type: the subscribers drop it too
        by_stamp.setdefault(stamp_ns, []).append((PLAYED.index(topic), i, topic, msg.data))
    frames = []
    for stamp_ns in sorted(by_stamp):
        entries = sorted(by_stamp[stamp_ns])
        kinds = {topic for _, _, topic, _ in entries}
        frames.append(Frame(stamp_ns, tuple((t, d) for _, _, t, d in entries),
                            {interface.STATE, interface.PRICE_FORECAST} <= kinds))
    if not any(topic == interface.STATE for f in frames for topic, _ in f.messages):
        raise bags.BagError(f'{bag}: no {interface.STATE} message to play')
    return frames


def _duration(value) -> Duration:
    """Return a recorded policy duration; rmw's infinite is the default (unspecified)."""
    if value is None or value == bags.INFINITE_DURATION:
        return Duration()
    return Duration(seconds=int(value.sec), nanoseconds=int(value.nsec))


def played_qos(topic: str, offers: Sequence) -> QoSProfile:
    """
    Return the QoS to publish ``topic`` with, from its recorded publishers' offers.

    As ``ros2 bag play`` adapts them: offers that agree on reliability and durability are
    taken as they are (their depth when they record one, else rosbag2's 10); offers that
    disagree give rosbag2's default (reliable, volatile, keep last 10). A topic without
    any recorded offer (an older bag) gets the profile its publishers use
    (:data:`pgmpc_ros.nodes.qos.TOPIC_QOS`).
    """
    if not offers:
        return qos.TOPIC_QOS[topic]
    if len({(o.reliability.name, o.durability.name) for o in offers}) > 1:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEFAULT_DEPTH)
    offer = offers[0]
    liveliness = offer.liveliness.name
    depth = max((int(o.depth) for o in offers if o.history.name == 'KEEP_LAST'),
                default=0) or DEFAULT_DEPTH
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy[offer.reliability.name],
                      durability=DurabilityPolicy[offer.durability.name],
                      deadline=_duration(offer.deadline), lifespan=_duration(offer.lifespan),
                      liveliness=LivelinessPolicy[liveliness if liveliness != 'UNKNOWN'
                                                  else 'SYSTEM_DEFAULT'],
                      liveliness_lease_duration=_duration(offer.liveliness_lease_duration))


class BagPlayerNode(Node):
    """Play a recording to a controller (see the module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('bag_player_node', **kwargs)
        values = declare(self, SPECS)
        if not values['bag']:
            raise NodeConfigError('give the recording to play: -p bag:=DIR')
        if values['mode'] not in MODES:
            raise NodeConfigError(f'mode must be one of {", ".join(MODES)}, '
                                  f'got {values["mode"]!r}')
        self.bag = values['bag']
        self.lockstep = values['mode'] == 'lockstep'
        self.rate = float(values['rate'])
        self.timeout_s = float(values['command_timeout'])
        self.wait_for_controller = bool(values['wait_for_controller'])
        self.wait_for_subscribers = int(values['wait_for_subscribers'])
        self.frames = read_frames(self.bag)
        offered = bags.bag_offered_qos(self.bag)
        self._pubs = {}
        for bag_topic, topic in played_topics(bags.bag_topics(self.bag)).items():
            msg_type = ClockMsg if topic == interface.CLOCK else JointState
            self._pubs[topic] = self.create_publisher(
                msg_type, node_topic(topic), played_qos(topic, offered.get(bag_topic, [])))
        self._synthesized_clock = interface.CLOCK not in self._pubs
        if self._synthesized_clock:
            self._pubs[interface.CLOCK] = self.create_publisher(ClockMsg, interface.CLOCK,
                                                                qos.CLOCK_QOS)
        self._clock_msg = conv.ReusedClock()
        if self.lockstep:
            self.create_subscription(JointState, node_topic(interface.COMMAND),
                                     self._on_command, qos.COMMAND_READ_QOS, raw=True)
        #: Commands received, by stamp ``(sec, nanosec)`` (the first of each stamp).
        self.commands: Dict[Tuple[int, int], np.ndarray] = {}
        self.missed = 0
        self.stale = 0
        self.k = 0
        self.done = False
        self.started = False
        self._waiting = False
        self._got_command = False
        self._start_wall = self._sent_wall = time.monotonic()
        #: Done, with the number of stamps played, once the last one is played.
        self.finished = Future()
        #: Called with the index of each stamp once it is played (and, lockstep, answered).
        self.on_step: Optional[Callable[[int], None]] = None
        self._watchdog = self.create_timer(WATCHDOG_PERIOD_S, self._on_watchdog,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'playing {self.bag}: {len(self.frames)} stamps, '
            f'{sum(len(f.messages) for f in self.frames)} messages, '
            + (f'lockstep (command_timeout={self.timeout_s:g} s)' if self.lockstep
               else f'rate {self.rate:g}'))
        self._on_watchdog()

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait until subscribers acknowledged what was published (e.g. before exiting)."""
        timeout = Duration(nanoseconds=int(timeout_s * 1e9))
        return all(pub.wait_for_all_acked(timeout) for pub in self._pubs.values())

    def _publish(self, frame: Frame) -> None:
        """Publish the messages of one stamp (a clock of it first, if the bag has none)."""
        if self._synthesized_clock:
            self._pubs[interface.CLOCK].publish(self._clock_msg(frame.stamp))
        for topic, data in frame.messages:
            self._pubs[topic].publish(data)
        self._sent_wall = time.monotonic()

    def _start(self) -> bool:
        if (not self.started and self._pubs[interface.STATE].get_subscription_count()
                >= self.wait_for_subscribers):
            self.started = True
            self._start_wall = time.monotonic()
        return self.started

    def _on_watchdog(self) -> None:
        if self.done:
            return
        if not self._start():
            self.get_logger().info(
                f'waiting for {self.wait_for_subscribers} subscriptions on '
                f'{self._pubs[interface.STATE].topic_name}', throttle_duration_sec=10.0)
            return
        if not self.lockstep:
            elapsed_ns = (time.monotonic() - self._start_wall) * 1e9 * self.rate
            first = self.frames[0].stamp_ns
            while not self.done and self.frames[self.k].stamp_ns - first <= elapsed_ns:
                self._publish(self.frames[self.k])
                self._next()
            return
        if not self._waiting:
            self._play_one()
            return
        now = time.monotonic()
        if awaiting_controller(self, self.wait_for_controller, self._got_command):
            self._sent_wall = now
            return
        if now - self._sent_wall >= self.timeout_s:
            self.missed += 1
            self.get_logger().warning(
                f'stamp {self.k}: no command within {self.timeout_s:g} s; playing the next '
                f'({self.missed} missed so far)', throttle_duration_sec=5.0)
            self._waiting = False
            self._next()
            if not self.done:
                self._play_one()

    def _play_one(self) -> None:
        """Lockstep: publish the current stamp; wait for its command or play on."""
        while not self.done:
            frame = self.frames[self.k]
            self._publish(frame)
            if frame.awaits_command and frame.stamp not in self.commands:
                self._waiting = True
                return
            self._next()

    def _on_command(self, msg) -> None:
        try:
            stamp, u = conv.stamped_vector(msg)
        except ValueError as exc:
            self.stale += 1
            self.get_logger().warning(f'ignoring a command: {exc}', throttle_duration_sec=5.0)
            return
        stamp = tuple(stamp)
        self._got_command = True
        if stamp in self.commands:
            return
        self.commands[stamp] = u
        if self.done or not self._waiting or stamp != self.frames[self.k].stamp:
            self.stale += 1
            return
        self._waiting = False
        self._next()
        self._play_one()

    def _next(self) -> None:
        """Count the current stamp as played; finish after the last."""
        self.k += 1
        if self.on_step is not None:
            self.on_step(self.k - 1)
        if self.k >= len(self.frames):
            self.done = True
            self.get_logger().info(
                f'done: {self.k} stamps played, {len(self.commands)} commands received, '
                f'missed={self.missed} stale={self.stale}')
            self.finished.set_result(self.k)


def main(args=None) -> int:
    """Play a bag until its end; return the exit status (see :func:`run_node`)."""
    return run_node(BagPlayerNode, 'bag_player_node', args)


if __name__ == '__main__':
    sys.exit(main())
