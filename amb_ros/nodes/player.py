"""
``player`` node: plays a rosbag2 bag back onto its topics with the recorded timing.

Raw bytes are published (no decode on the hot path). Parameters: ``bag``, ``rate`` (speed
factor), ``loop``, ``topics`` (subset), ``start_offset`` [s], ``duration`` [s] (0 = to the
end), ``publish_clock``, ``paused`` (pause/resume at runtime) and ``wait_for_subscribers``.
After the last message the node exits, as ``ros2 bag play`` does (``loop`` plays again), once
its reliable subscribers have acknowledged everything (at most ``ACK_WAIT_S``, as ``ros2 bag
play --wait-for-all-acked``): a subscriber that lags behind still gets the last messages.
A topic whose message type is not installed here is skipped with a one-line note; the others
play.

Each topic is published with the QoS it was recorded with (``offered_qos_profiles`` of the
bag, as ``ros2 bag play`` adapts it): RELIABLE if every recorded publisher was, else
BEST_EFFORT; TRANSIENT_LOCAL if every one was, else VOLATILE; KEEP_LAST with the recorded
depth or, where none is recorded (publisher info reports none), the depth of the topic's
default: 1 for ``controller/active_law`` (in any namespace; a late subscriber gets the last
law), 1000 (the loop's) for the others; a finite deadline and lifespan are kept, liveliness
is AUTOMATIC. A bag without QoS (another tool's, or an older one) plays the defaults:
``controller/active_law`` latched, the rest with the loop topics' QoS.
"""

import sys
import time
from dataclasses import dataclass

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosHistory, QosReliability
from rosgraph_msgs.msg import Clock

from .base import AmbNode
from .lifecycle import run_node
from .messages import LATCHED_QOS, LOOP_QOS
from .parameters import declare_params
from .recorder import installed
from ..core.bag import topics as T
from ..core.bag.reader import BagError
from ..core.params import Params, ParameterError, param
from ..core.wire import ClockWire


@dataclass(frozen=True)
class PlayerParams(Params):
    """Playback settings of the player node (``bag`` and ``topics`` are declared apart)."""

    rate: float = param(1.0, '', 1e-3, 1e3, 'speed factor')
    loop: bool = param(False, '', description='start again at the end')
    start_offset: float = param(0.0, 's', 0.0, 1e9, 'skip this much of the bag',
                                read_only=True)
    duration: float = param(0.0, 's', 0.0, 1e9, 'play this long (0 = to the end)',
                            read_only=True)
    publish_clock: bool = param(False, '', description='publish /clock from the bag time',
                                read_only=True)
    paused: bool = param(False, '', description='pause playback')
    wait_for_subscribers: int = param(0, '', 0, 1000, 'start once every topic has this many '
                                      'subscribers (0 = at once)', read_only=True)


#: Longest wait after the last message for the subscribers' acknowledgements [s].
ACK_WAIT_S = 5.0
#: QoS durations at or past this are infinite (rmw's RMW_DURATION_INFINITE is 2**63 - 1 ns).
_INFINITE_NS = 2**62


def _duration(value):
    """Return a recorded ``QosTime`` as a Duration (None when 0, the default, or infinite)."""
    ns = int(value.sec) * 10**9 + int(value.nsec)
    return Duration(nanoseconds=ns) if 0 < ns < _INFINITE_NS else None


def replay_qos(offers, default):
    """
    Return the QoS to publish a recorded topic with.

    Parameters
    ----------
    offers : sequence of rosbags.interfaces.Qos
        The topic's ``offered_qos_profiles`` from the bag (one per recorded publisher).
    default : rclpy.qos.QoSProfile
        For a topic without recorded QoS; its depth also where none is recorded.

    Returns
    -------
    rclpy.qos.QoSProfile

    """
    if not offers:
        return default
    latched = all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offers)
    depths = [int(q.depth) for q in offers if q.history == QosHistory.KEEP_LAST and q.depth > 0]
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(depths) if depths else default.depth,
        reliability=(ReliabilityPolicy.RELIABLE
                     if all(q.reliability == QosReliability.RELIABLE for q in offers)
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    for name in ('deadline', 'lifespan'):
        value = _duration(getattr(offers[0], name))
        if value is not None:
            setattr(profile, name, value)
    return profile


class PlayerNode(AmbNode):
    """The bag player node."""

    def __init__(self):
        super().__init__('player')
        from rosbags.rosbag2 import Reader

        def p(name, value, text, read_only=True):
            return self.declare_parameter(name, value, ParameterDescriptor(
                description=text, read_only=read_only)).value

        path = p('bag', '', 'bag folder to play')
        topics = [t for t in p('topics', [''], 'topics to play (empty: all)') if t]
        self.params = PlayerParams.from_dict(declare_params(self, PlayerParams))
        self.rate, self.loop = self.params.rate, self.params.loop
        offset, duration = self.params.start_offset, self.params.duration
        self.clock, self.paused = self.params.publish_clock, self.params.paused
        self.summary = dict(bag=path, rate=self.rate, loop=self.loop, publish_clock=self.clock)
        self.wait_subscribers = self.params.wait_for_subscribers
        self.ready_since = None
        if not path:
            raise ParameterError('parameter bag: required (the bag folder to play)')
        try:
            reader = Reader(path)
            reader.open()
        except Exception as err:
            raise BagError(f'{path}: cannot open the bag ({err})') from None
        conns = [c for c in reader.connections if not topics or c.topic in topics]
        missing = set(topics) - {c.topic for c in conns}
        if missing:
            raise ParameterError(f'topic(s) not in the bag: {", ".join(sorted(missing))}')
        classes = {c.topic: installed(c.msgtype) for c in conns}
        for c in conns:
            if classes[c.topic] is None:
                print(f'player: skipped {c.topic}: its type {c.msgtype} is not installed '
                      f'({c.msgcount} messages)', file=sys.stderr, flush=True)
        conns = [c for c in conns if classes[c.topic] is not None]
        start = reader.start_time + int(offset * 1e9)
        stop = start + int(duration * 1e9) if duration > 0 else None
        self.messages = [(stamp, conn.topic, bytes(data))
                         for conn, stamp, data in reader.messages(connections=conns)
                         if stamp >= start and (stop is None or stamp < stop)]
        reader.close()
        self.pubs = {}
        for c in conns:
            law = c.topic == T.bag_topic(T.ACTIVE_LAW) or c.topic.endswith('/' + T.ACTIVE_LAW)
            default = LATCHED_QOS if law else LOOP_QOS
            offers = getattr(c.ext, 'offered_qos_profiles', None) or []
            if c.topic not in self.pubs:
                self.pubs[c.topic] = self.create_loop_publisher(
                    classes[c.topic], c.topic, replay_qos(offers, default))
        self.pub_clock = self.create_loop_publisher(Clock, '/clock') if self.clock else None
        self.index = 0
        self.origin = None
        self.finished = not self.messages
        self.add_on_set_parameters_callback(self.on_set)
        self.create_timer(0.0005, self.tick)

    def on_set(self, params):
        changes = {p.name: p.value for p in params if p.name in PlayerParams.__dataclass_fields__}
        try:
            self.params = self.params.replace(**changes)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        for name in ('rate', 'paused', 'loop'):
            if name in changes:
                setattr(self, name, getattr(self.params, name))
                self.origin = None  # re-anchor the timing at the next message
        return SetParametersResult(successful=True)

    def ready(self):
        """Whether every topic has its subscribers (then 0.5 s for the pairs to match)."""
        if not self.wait_subscribers:
            return True
        if all(p.get_subscription_count() >= self.wait_subscribers for p in self.pubs.values()):
            self.ready_since = self.ready_since or time.monotonic()
            return time.monotonic() - self.ready_since > 0.5
        self.ready_since = None
        return False

    def tick(self):
        if self.paused or self.finished or not self.ready():
            return
        while self.index < len(self.messages):
            stamp, topic, data = self.messages[self.index]
            if self.origin is None:
                self.origin = (time.monotonic_ns(), stamp)
            due = self.origin[0] + (stamp - self.origin[1]) / self.rate
            if time.monotonic_ns() < due:
                return
            if self.pub_clock is not None:
                self.pub_clock.publish(ClockWire.encode(stamp))
            self.pubs[topic].publish(data)
            self.index += 1
        if self.loop:
            self.index, self.origin = 0, None
        else:
            self.wait_for_acks()
            self.finished = True

    def wait_for_acks(self):
        """Wait (at most ``ACK_WAIT_S`` in all) until every subscriber acknowledged all."""
        deadline = time.monotonic() + ACK_WAIT_S
        for pub in [*self.pubs.values(), self.pub_clock]:
            if pub is None:
                continue
            left = deadline - time.monotonic()
            if left <= 0 or not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                return False
        return True


def main(args=None):
    """Run the player node."""
    return run_node(PlayerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
