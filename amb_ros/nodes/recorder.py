"""
``recorder`` node: raw (serialized) subscriptions written straight into a rosbag2 bag.

The bytes go to the bag writer as they arrive (no decode), with the message definitions of
the Jazzy type store, so the bag opens in ``ros2 bag info/play``, Foxglove and PlotJuggler.
``topics`` empty records the loop topics plus ``/parameter_events``, ``/diagnostics`` and the
clock; ``['*']`` records every topic discovered while it runs. The loop topics and the clock
are resolved in the node's namespace (``-r __ns:=/rig1`` records ``/rig1/sensors``, ... and,
with the launcher's ``/clock:=/rig1/clock``, ``/rig1/clock``); ``/diagnostics`` and
``/parameter_events`` stay absolute. Bag topic names are the resolved names. mcap by default
(its open chunk closed and flushed every ``FLUSH_S`` of wall time, so a kill -9 loses at most
that much), sqlite3 on request (committed at close). The bag is finalized on SIGINT and
SIGTERM.

Bag time. Realtime (``use_sim_time`` false): the receive time (system clock) of each message.
On sim time (``use_sim_time:=true``, as ``amb run`` starts it in lockstep; ``ros2 bag record
--use-sim-time``): the rig's clock. A message with a header (JointState, WrenchStamped,
DiagnosticArray, ...) gets its header stamp, a ``rosgraph_msgs/Clock`` its clock, any other
(``controller/active_law``, ``/parameter_events``) the node's sim-time clock when it arrives;
a header stamp more than a day off the sim clock (a node on the system clock) gets the sim
clock too. When it records the clock, that raw subscription sets its sim time (rclpy's own
``/clock`` subscription is dropped: one delivery and one message object less per tick). A
lockstep bag is thus on the timeline of ``amb sim``'s bags: the first sample at
0 ns, its duration the rig time of the run, and ``player publish_clock:=true`` replays it.
Bag times are kept non-decreasing per topic (a message behind the topic's last by less than
0.1 s gets the last one's time; a clock that jumps back further, as a restarted lockstep
plant's or a looped replay's, is followed).

QoS. The recorder subscribes to the loop topics as the loop publishes them (reliable,
keep-last 10000, transient local: a writer it matches late still hands over its last 10000
samples; a volatile writer, such as a user's ``ros2 topic pub``, is not recorded), to
``controller/active_law`` latched, to ``/diagnostics`` volatile and to a discovered topic
as its publishers offer (reliable and transient local only if all of them are). Each topic's
bag connection is made at its first message and records as
``offered_qos_profiles`` the QoS of the publishers the recorder sees then
(``get_publishers_info_by_topic``; the QoS the recorder subscribed with if it sees none); a
topic that got no message is added at close with the subscription's QoS.

End of a lockstep run. With ``lockstep_samples`` N (``amb run`` sets it to the run's samples,
with ``rate_hz``), the recorder follows which samples of each per-sample loop topic it has
(``core.bag.completeness``). Once the run's last sample is in and every such topic it records
holds all N (the disturbance node's two N + 2), it logs so, closes the bag and exits 0: that
ends the run (the lockstep plant holds its writers until then, ``hold_at_end``). If the run is
over (its last sensor sample in, or the plant gone) and no new sample arrives for
``DRAIN_STALL_S``, it names each incomplete topic with its count in one error line, closes the
bag and exits 1: a sample that DDS could not deliver (a killed writer's) is reported, not lost
silently. A sample the lockstep plant sent again (its resend of a sample whose answer it has
not received, byte for byte the same message) is written once (``resends``).
``/diagnostics`` shows the counts meanwhile.

Losses. A message DDS could not hand over (the subscription's queue overflowed, the writer's
history no longer held it) is a ``message_lost`` event: counted per topic, shown on
``/diagnostics`` (``dropped``), and from the bag in the metrics (``recorder_dropped``). In a
container the recorder takes the loop topics of its own process in process (``intraprocess``):
every message, written as it is published.

Split. ``max_bag_size`` (message bytes per file) and ``max_bag_duration`` (bag time per file)
split the recording, as rosbag2 does, into one bag folder with several storage files
``<path>/<name>_0.mcap``, ``<name>_1.mcap``, ... and one metadata.yaml listing them all.
"""

import importlib
import struct
import time
from dataclasses import dataclass

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)

from .base import AmbNode
from .lifecycle import run_node
from .messages import LATCHED_QOS, LOOP_QOS
from .sync import StampStore
from ..core.bag import topics as T
from ..core.bag.completeness import SampleTracker, describe_missing
from ..core.bag.writer import open_writer, typestore
from ..core.params import ParameterError, Params, param

EXTRA = {'/parameter_events': T.PARAMETER_EVENT, '/clock': T.CLOCK}
HEADER = 'std_msgs/msg/Header'
#: A header stamp this far off the sim clock is not on the rig's timeline [ns] (one day).
STAMP_TRUST_NS = 86_400 * 10**9
#: A bag time this far behind the topic's last is a restarted clock, not disorder [ns] (0.1 s).
RESTART_NS = 10**8
_STAMP = {0: struct.Struct('>iI'), 1: struct.Struct('<iI')}  # by the CDR endianness byte
#: Wall time between two flushes of the mcap file [s]: what a kill -9 can lose at most.
FLUSH_S = 0.25
#: Longest drain of the queued messages once stopped [s] (``drain``; a node exits within 1 s).
DRAIN_S = 0.3
#: Lockstep: the latest messages per topic a resend is looked up among (the disturbance
#: node's go out two samples ahead).
RESEND_WINDOW = 8
#: Lockstep: a run that is over, with no new sample for this long, is recorded as it is [s].
DRAIN_STALL_S = 5.0


@dataclass(frozen=True)
class RecorderParams(Params):
    """Ranges of the recorder's parameters (all read-only; ``topics`` is checked apart)."""

    path: str = param('bag', '', description='bag folder to create')
    storage: str = param('mcap', '', description='storage plugin', choices=('mcap', 'sqlite3'))
    max_bag_size: int = param(0, 'B', 0, 2**62, 'split after this many bytes (0 = never)')
    max_bag_duration: float = param(0.0, 's', 0.0, 1e9, 'split after this long (0 = never)')
    lockstep_samples: int = param(0, '', 0, 2**62, 'lockstep: samples of the run; the '
                                  'recorder ends it once it has every one (0 = off)')
    rate_hz: float = param(0.0, 'Hz', 0.0, 1e6, 'sample rate of the loop (for lockstep_samples)')

    def check(self):
        """Check that ``lockstep_samples`` comes with the rate that places the samples."""
        if self.lockstep_samples and not self.rate_hz:
            raise ParameterError('lockstep_samples: needs rate_hz, the loop\'s sample rate')


def header_ns(data):
    """Stamp at bytes 4..12 of a serialized message with a header, or a Clock [ns] (or None)."""
    if len(data) >= 12 and data[1] in _STAMP:
        sec, nsec = _STAMP[data[1]].unpack_from(data, 4)
        return sec * 10**9 + nsec
    return None


def message_class(msgtype):
    """Import the rclpy class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def installed(msgtype):
    """Return the rclpy class of ``pkg/msg/Name``, or None when it is not installed here."""
    try:
        return message_class(msgtype)
    except (ImportError, AttributeError, ValueError):
        return None


def _time(duration):
    """Convert a ``rclpy.duration.Duration`` to a rosbags ``QosTime``."""
    ns = int(duration.nanoseconds)
    return QosTime(sec=ns // 10**9, nsec=ns % 10**9)


def bag_qos(profile):
    """
    Convert a ``rclpy.qos.QoSProfile`` to the rosbags ``Qos`` of ``offered_qos_profiles``.

    The policy values are the same rmw enumerations on both sides (publisher info reports
    history UNKNOWN and depth 0, as rosbag2 records them too).
    """
    return Qos(history=QosHistory(int(profile.history)), depth=int(profile.depth),
               reliability=QosReliability(int(profile.reliability)),
               durability=QosDurability(int(profile.durability)),
               deadline=_time(profile.deadline), lifespan=_time(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=_time(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def adapted_qos(infos):
    """
    Subscription QoS for the publishers of a discovered topic.

    RELIABLE if every publisher is (else BEST_EFFORT), TRANSIENT_LOCAL if every one is (else
    VOLATILE), keep-last 1000: compatible with all of them.
    """
    profiles = [i.qos_profile for i in infos]
    reliable = bool(profiles) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in profiles)
    latched = bool(profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles)
    return QoSProfile(depth=1000, reliability=(ReliabilityPolicy.RELIABLE if reliable
                                               else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


def stamped(store, msgtype):
    """Whether the message starts with a stamp: a ``std_msgs/Header``, or a ``Clock``."""
    if msgtype == T.CLOCK:
        return True
    fields = store.fielddefs.get(msgtype, ((), ()))[1]
    return bool(fields) and fields[0][1][1] == HEADER


class RecorderNode(AmbNode):
    """The bag recorder node."""

    def __init__(self):
        super().__init__('recorder')
        self.path = self.declare_parameter('path', f'runs/bag_{time.strftime("%Y%m%d-%H%M%S")}',
                                           ParameterDescriptor(description='bag folder to '
                                                               'create', read_only=True)).value
        storage = self.declare_parameter('storage', 'mcap', ParameterDescriptor(
            description='storage plugin (mcap or sqlite3)', read_only=True)).value
        topics = self.declare_parameter('topics', [''], ParameterDescriptor(
            description="topics to record (empty: loop topics; '*': all)",
            read_only=True)).value
        topics = [t for t in topics if t]
        self.max_bytes = self.declare_parameter('max_bag_size', 0, ParameterDescriptor(
            description='split: start the next file after this many message bytes [B] '
                        '(0 = never)', read_only=True)).value
        self.max_seconds = self.declare_parameter('max_bag_duration', 0.0, ParameterDescriptor(
            description='split: start the next file after this much bag time [s] (0 = never)',
            read_only=True)).value
        samples = self.declare_parameter('lockstep_samples', 0, ParameterDescriptor(
            description='lockstep: samples of the run; the recorder ends it once it has every '
                        'one of every loop topic (0 = off)', read_only=True)).value
        rate = self.declare_parameter('rate_hz', 0.0, ParameterDescriptor(
            description='sample rate of the loop [Hz] (places the samples of lockstep_samples)',
            read_only=True)).value
        RecorderParams(path=self.path, storage=storage, max_bag_size=self.max_bytes,
                       max_bag_duration=self.max_seconds, lockstep_samples=samples,
                       rate_hz=rate)  # ParameterError: one line, exit 2
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.storage = storage
        self.store = typestore()
        self.writer = open_writer(self.path, storage)
        self.file_start = None   # bag time of the first message of the present file [ns]
        self.written = 0         # message bytes in the present file
        self.types, self.qos, self.stamped, self.last = {}, {}, {}, {}
        self.connections = {}
        self.messages = {}       # per topic: messages written
        self.dropped = {}        # per topic: messages DDS lost before they were taken
        self.recent = {}         # lockstep: per per-sample topic, the latest messages by stamp
        self.resends = 0         # lockstep: the plant's resends of a sample, not written again
        self.subscriptions_by_topic = {}
        self.skipped = set()     # topics whose type is not installed here
        self.law_topic = self.resolve_topic_name(T.ACTIVE_LAW)
        self.clock_topic = self.resolve_topic_name('/clock')
        self.every = topics == ['*']
        known = {self.resolve_topic_name(t): ty for t, ty in T.LOOP_TOPICS.items()}
        self.loop_topics = set(known)
        known.update({self.resolve_topic_name(t): ty for t, ty in EXTRA.items()})
        if not topics or self.every:
            wanted = dict(known)
        else:
            wanted = {}
            for topic in topics:
                name = self.resolve_topic_name(topic)
                wanted[name] = known.get(name)
        for topic, msgtype in wanted.items():
            if msgtype:
                self.subscribe(topic, msgtype)
        self.pending = {t for t, ty in wanted.items() if not ty}
        # the clock it records drives its sim time: rclpy's own /clock subscription (a second
        # delivery and a message object per tick) is dropped
        self.drives_clock = self.sim_time and self.clock_topic in self.types
        self.recorded_clock_ns = 0  # the latest recorded clock [ns] (when drives_clock)
        if self.drives_clock:  # one /clock delivery: the recorded one
            self.destroy_subscription(self.clock_subscription)
        wall = Clock(clock_type=ClockType.STEADY_TIME)  # not sim time: it may stand still
        if self.every or self.pending:
            self.create_timer(0.5, self.discover, clock=wall)
        self.create_timer(FLUSH_S, self.flush, clock=wall)
        # the per-sample loop topics it records: resolved name -> relative name
        self.per_sample = {self.resolve_topic_name(t): t for t in T.PER_SAMPLE_TOPICS
                           if self.resolve_topic_name(t) in self.types}
        self.tracker = None  # lockstep_samples: which samples of each loop topic are in
        if samples:
            self.tracker = SampleTracker(samples, round(1e9 / rate), self.per_sample)
            self.sensors_topic = self.resolve_topic_name(T.SENSORS)
            self.progress = time.monotonic()
            self.plant_seen = False
            self.create_timer(0.05, self.check_run, clock=wall)
        self.start_diagnostics()
        self.unmatched = None  # the recorded loop topics without a matched writer, last said
        self.create_timer(0.1, self.say_unmatched, clock=wall)
        self.summary = dict(path=self.path, storage=storage, topics=topics or None,
                            lockstep_samples=samples or None)

    def subscribe(self, topic, msgtype):
        """
        Open a raw subscription; its bag connection follows at the first message.

        A type whose rclpy class is not installed here (``tf2_msgs/msg/TFMessage`` without
        tf2_msgs) is skipped with a one-line note, once; the other topics are recorded.
        """
        if topic in self.types or topic in self.skipped:
            return
        cls = installed(msgtype)
        if cls is None:
            self.skipped.add(topic)
            self.get_logger().warn(f'{topic} not recorded: its type {msgtype} is not installed '
                                   'here')
            return
        self.types[topic] = msgtype
        self.stamped[topic] = stamped(self.store, msgtype)
        self.messages[topic] = 0
        if topic == '/parameter_events':
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        elif topic == self.law_topic:
            qos = LATCHED_QOS
        elif topic == self.clock_topic:
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
        elif topic == '/diagnostics':
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
        elif topic in self.loop_topics:  # transient local: a writer matched late (a node
            qos = LOOP_QOS                 # restarted into the loop) still hands its samples
        else:  # discovered: as its publishers offer (rosbag2 adapts the same way)
            qos = adapted_qos(self.get_publishers_info_by_topic(topic))
        self.qos[topic] = qos

        def write(data, topic=topic):
            if self.writer is None:
                return
            header = header_ns(data) if self.stamped[topic] else None
            if topic == self.clock_topic and self.drives_clock and self.accept_clock(header):
                self.recorded_clock_ns = header
            if self.tracker is not None and topic in self.per_sample:
                recent = self.recent.setdefault(topic, StampStore(RESEND_WINDOW))
                if recent.get(header) == data:  # a lockstep resend: once in the bag
                    self.resends += 1
                    return
                recent.put(header, data)
                if self.tracker.note(topic, header):
                    self.progress = time.monotonic()
            stamp = self.bag_time(topic, header)
            conn = self.connections.get(topic) or self.connect(topic)
            if self.file_start is None:
                self.file_start = stamp
            elif ((self.max_bytes and self.written >= self.max_bytes)
                  or (self.max_seconds and stamp - self.file_start >= self.max_seconds * 1e9)):
                self.writer.split()
                self.file_start, self.written = stamp, 0
            self.writer.write(conn, stamp, data)
            self.messages[topic] += 1
            self.written += len(data)

        # the message_lost count (subscribe_counting_losses) is off: with its event handlers
        # a recorder once took 3 s to exit on SIGINT; cause open
        self.subscriptions_by_topic[topic] = self.subscribe_bytes(cls, topic, write, qos)

    def subscribe_counting_losses(self, cls, topic, write, qos):
        """
        Subscribe to ``topic``; count what DDS lost before the recorder took it (``dropped``).

        A sample the subscription's queue or the writer could no longer hand over is a
        ``message_lost`` event of the middleware; its count goes to ``/diagnostics``
        (``dropped``) and from the bag into the metrics (``recorder_dropped``). Where the
        middleware has no such event, the topic is recorded without the count.
        """
        def lost(info):
            self.dropped[topic] = int(info.total_count)

        self.dropped[topic] = 0
        events = SubscriptionEventCallbacks(message_lost=lost)
        try:
            return self.subscribe_bytes(cls, topic, write, qos, event_callbacks=events)
        except UnsupportedEventTypeError:
            self.dropped.pop(topic)
            return self.subscribe_bytes(cls, topic, write, qos)

    def connect(self, topic):
        """Add the bag connection of ``topic`` with the QoS its publishers offer."""
        offers = [bag_qos(info.qos_profile) for info in self.get_publishers_info_by_topic(topic)]
        self.connections[topic] = self.writer.add_connection(
            topic, self.types[topic], typestore=self.store,
            offered_qos_profiles=offers or [bag_qos(self.qos[topic])])
        return self.connections[topic]

    def bag_time(self, topic, header):
        """
        Bag time of a message [ns] (see the module docstring), non-decreasing per topic.

        ``header`` is its header stamp (or a Clock's time) [ns], None when it has none; a
        negative one (refused as a clock) is no bag time, the message gets the sim clock's.
        """
        if not self.sim_time:
            stamp = time.time_ns()
        else:
            stamp = (self.recorded_clock_ns if self.drives_clock
                     else self.get_clock().now().nanoseconds)
            if header is not None and header >= 0 and abs(header - stamp) <= STAMP_TRUST_NS:
                stamp = header
        last = self.last.get(topic, 0)
        if last - RESTART_NS < stamp < last:  # a message out of order: keep the time order
            stamp = last
        self.last[topic] = stamp  # a jump back by more is a new timeline (a looped replay)
        return stamp

    def flush(self):
        """
        Close the open mcap chunk and push the file to disk, every ``FLUSH_S`` of wall time.

        A kill -9 then loses at most that much of the recording (plus what the recorder had
        not received yet); ``amb recover`` restores everything before it.
        """
        storage = getattr(self.writer, 'storage', None)
        chunk = getattr(storage, 'chunk', None)
        if chunk is not None and chunk.msgs:
            storage.close_chunk()
        bio = getattr(storage, 'bio', None)
        if bio is not None:
            bio.flush()

    def discover(self):
        """Subscribe to topics that appeared (``'*'``) or whose type is now known."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.types or not types:
                continue
            if self.every or topic in self.pending:
                if types[0] in self.store.types:
                    self.subscribe(topic, types[0])
                    self.pending.discard(topic)

    def check_run(self):
        """
        Lockstep: end the run once every sample is in, or once it is over and stalled.

        Every per-sample topic it records is waited for: a writer it matches late (transient
        local) still hands over its history, which the plant keeps alive until the end.
        """
        if self.finished:
            return
        tracker = self.tracker
        sensors = self.subscriptions_by_topic[self.sensors_topic].get_publisher_count()
        self.plant_seen = self.plant_seen or sensors > 0
        last_in = tracker.last_sample_seen(self.sensors_topic)
        if last_in and not tracker.missing():
            self.get_logger().info(f'lockstep: all {tracker.samples} samples of every loop topic '
                                   'recorded; the run is over')
            self.finished = True
            return
        plant_gone = self.plant_seen and not sensors
        if (last_in or plant_gone) and time.monotonic() - self.progress > DRAIN_STALL_S:
            self.get_logger().error(f'lockstep run over, no new sample for {DRAIN_STALL_S:g} s; '
                                    'the bag lacks samples: '
                                    f'{describe_missing(tracker.counts())}')
            self.exit_code = 1
            self.finished = True

    def writers_unmatched(self):
        """Return the per-sample loop topics it records (relative names) with no writer yet."""
        return [loop for name, loop in self.per_sample.items()
                if not self.subscriptions_by_topic[name].get_publisher_count()]

    def say_unmatched(self):
        """
        Publish the status at once when the set of loop topics without a writer changes.

        The plant, when it expects a recorder, starts only once this recorder has matched the
        writer of every loop topic (``writers_unmatched`` on ``/diagnostics``): a writer it
        discovers late cannot hand over what it sent if it stops first (a realtime run, a
        killed node).
        """
        unmatched = self.writers_unmatched()
        if unmatched != self.unmatched:
            self.unmatched = unmatched
            self.diagnostics.publish()

    def status(self):
        total = sum(self.messages.values())
        values = {'path': self.path, 'messages': total, 'topics': len(self.types),
                  'resends': self.resends,
                  'writers_unmatched': ','.join(self.writers_unmatched()) or 'none'}
        level, message = 0, 'recording'
        if self.tracker is not None:
            values['samples_missing'] = describe_missing(self.tracker.counts()) or 'none'
            if self.exit_code:
                level, message = 2, 'samples missing from the bag'
        return level, message, values

    def drain(self, spin):
        """
        Take what the subscriptions still hold once stopped, before the bag is closed.

        Spins while messages keep coming (each 50 ms window brings one), ``DRAIN_S`` at most,
        once the loop's writers are gone (``amb run`` stops the recorder last, so what is
        queued then is the tail of the run); not while one still publishes.
        """
        loop = (self.resolve_topic_name(t) for t in T.PER_SAMPLE_TOPICS)
        if any(self.subscriptions_by_topic[t].get_publisher_count() for t in loop
               if t in self.subscriptions_by_topic):
            return  # a loop writer still runs: what comes now is no tail, the stop cuts it
        deadline = time.monotonic() + DRAIN_S
        before = None
        while time.monotonic() < deadline and before != sum(self.messages.values()):
            before = sum(self.messages.values())
            window = time.monotonic() + 0.05
            while time.monotonic() < window:
                spin(0.01)

    def close(self, run_over=False):
        """Finalize the bag (metadata written); called on shutdown."""
        if self.writer is not None:
            for topic in self.types:
                if topic not in self.connections:
                    self.connect(topic)
            files = len(self.writer.files) + 1
            self.writer.close()
            self.writer = None
            print(f'recorder: bag {self.path} closed ({sum(self.messages.values())} messages'
                  f'{f", {files} files" if files > 1 else ""})', flush=True)


def main(args=None):
    """Run the recorder node."""
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
