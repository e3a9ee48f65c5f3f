"""
``AmbNode``: what every amb_ros node has — counts, diagnostics, a finished flag, byte inputs.

The loop nodes only move bytes: a raw subscription hands the serialized message to a
``core.wire`` codec, which checks it (names, lengths, finite, in range); a refused message is
counted under ``rejected`` and logged (throttled, the reason shortened) and the node goes on.
In a process that delivers in process (``intraprocess.enable``, the ``container``) the loop
publishers (``create_loop_publisher``) hand their bytes straight to the same callbacks.
``lifecycle.run_node`` spins a node until ``finished`` and exits with ``exit_code``.
"""

import time

from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, UnsupportedEventTypeError
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

from . import intraprocess
from .diagnostics import Diagnostics, RateMeter
from .messages import LOOP_QOS
from .parameters import shorten
from .scheduling import declare_priority
from .startup_checks import coerce_overrides, int_for_double
from .sync import clock_is_timebase
from ..core.wire import BadMessage, ClockWire

ACK_WAIT_S = 0.5  # longest wait at close for the readers to acknowledge the samples sent [s]


class AmbNode(Node):
    """
    Base of the amb_ros nodes.

    Parameters
    ----------
    name : str
        Node name.
    counts : sequence of str
        Counters reported on ``/diagnostics`` besides ``rejected``.

    """

    def __init__(self, name, counts=()):
        super().__init__(name)
        self.add_pre_set_parameters_callback(int_for_double(self))  # an int for a double
        self.counts = dict.fromkeys(('rejected', *counts), 0)
        self.finished = False   # run_node stops spinning
        self.exit_code = 0      # ... and exits with this
        self.rate = RateMeter()
        self.diagnostics = None
        self.trust_clock = False  # the node's clock is the stamps' timebase (follow_clock)
        self.summary = {}         # what the start-up line says (rig, rate, timing, law, ...)
        self.realtime_priority = declare_priority(self)
        self.scheduler = 'normal'  # what run_node could set up (scheduling.apply_priority)
        self.clock_subscription = None
        self.in_process = {}       # subscription -> its intraprocess.Reader (a container)
        self.clock_source = False  # publishes /clock itself (stay_on_wall_time)
        if self.get_parameter('use_sim_time').value:
            self.follow_sim_clock()

    def follow_sim_clock(self):
        """
        On sim time, take ``/clock`` through a raw subscription that refuses a bad time.

        rclpy's own time source builds a ``Time`` of every clock message, and a negative one
        raises inside the executor: the node died. Here a clock that is not a time (negative,
        short) is refused and counted (``rejected``), the node goes on; same topic and QoS
        (best effort, depth 1) as rclpy's.
        """
        self._time_source.detach_node()
        self.clock_subscription = self.subscribe_bytes(
            Clock, '/clock', lambda data: self.accept_clock(self.take(ClockWire, data, '/clock')),
            QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def stay_on_wall_time(self):
        """
        Keep a clock source on wall time although ``use_sim_time`` is true.

        The lockstep plant publishes ``/clock``: on its own sim time its timers (the resend of a
        lost sample, the watchdog, the diagnostics) would wait for the samples they drive. A
        launch file that sets ``use_sim_time:=true`` on every node is the common idiom, so the
        plant takes it, drops the clock subscription, and its clock stays on wall time.
        """
        if self.clock_subscription is not None:
            self.destroy_subscription(self.clock_subscription)
            self.clock_subscription = None
        self._time_source.ros_time_is_active = False
        self.clock_source = True

    def accept_clock(self, ns):
        """
        Set the node's sim time to ``ns`` [ns]; return whether it was a time (not negative).

        ``None`` (a clock ``take`` refused) is ignored.
        """
        if ns is None:
            return False
        if ns < 0:
            self.reject('/clock', f'negative time {ns} ns')
            return False
        self.get_clock().set_ros_time_override(Time(nanoseconds=ns))
        return True

    def declare_parameters(self, namespace, parameters, ignore_override=False):
        """Declare as rclpy does; an integer override of a double parameter is that double."""
        if not ignore_override:
            coerce_overrides(self, namespace, parameters)
        return super().declare_parameters(namespace, parameters, ignore_override)

    def follow_clock(self, timing):
        """Judge stamps against the node's clock when it is their timebase in ``timing``."""
        self.trust_clock = clock_is_timebase(timing, self.get_parameter('use_sim_time').value)

    def clock_ns(self):
        """
        Return the node's clock [ns] when it is the stamps' timebase, else None.

        A sim-time clock that has not received ``/clock`` yet reads 0: no timebase yet (a node
        started into a running lockstep loop would otherwise refuse its present as far ahead).
        """
        if not self.trust_clock:
            return None
        now = self.get_clock().now().nanoseconds
        return now if now > 0 else None

    def start_diagnostics(self):
        """Publish ``status()`` on ``/diagnostics`` from now on."""
        self.diagnostics = Diagnostics(self, self.status)

    def status(self):
        """Return ``(level, message, values)`` for ``/diagnostics`` (0 ok, 1 warn, 2 error)."""
        return 0, 'ok', dict(self.counts)

    def subscribe_bytes(self, msg_type, topic, callback, qos, **options):
        """
        Subscribe to ``topic`` taking the serialized message (``bytes``), no object built.

        In a process that delivers in process, ``callback`` is also the topic's in-process
        reader: the loop publishers of the process call it directly, and their DDS copies
        (sent when a reader outside the process matched) are dropped (``intraprocess``).
        ``options`` go to ``create_subscription`` (``event_callbacks``).
        """
        bus = intraprocess.BUS
        if bus is None:
            return self.create_subscription(msg_type, topic, callback, qos, raw=True, **options)
        reader = intraprocess.Reader(callback)
        subscription = self.create_subscription(msg_type, topic, reader.from_dds, qos, raw=True,
                                                **options)
        bus.add(subscription.topic_name, reader)
        self.in_process[subscription] = reader
        return subscription

    def destroy_subscription(self, subscription):
        """Destroy ``subscription`` (and its in-process reader)."""
        reader = self.in_process.pop(subscription, None)
        if reader is not None:
            intraprocess.BUS.remove(subscription.topic_name, reader)
        return super().destroy_subscription(subscription)

    def create_loop_publisher(self, msg_type, topic, qos=LOOP_QOS):
        """
        Create a publisher of serialized loop messages (``publish(bytes)``).

        In a process that delivers in process it is an ``intraprocess.LoopPublisher``: the
        readers of the process get each message directly, DDS only when a reader outside the
        process has matched.
        """
        bus = intraprocess.BUS
        if bus is None:
            return self.create_publisher(msg_type, topic, qos)
        loop = None  # the matched event keeps its count (asking per publish costs microseconds)
        events = PublisherEventCallbacks(matched=lambda info: loop.on_matched(info))
        counted = True
        try:
            publisher = self.create_publisher(msg_type, topic, qos, event_callbacks=events)
        except UnsupportedEventTypeError:  # no such event here: asked per publish
            publisher = self.create_publisher(msg_type, topic, qos)
            counted = False
        loop = intraprocess.LoopPublisher(publisher, bus)
        if counted:
            loop.matched = publisher.get_subscription_count()
        return loop

    def take(self, wire, data, topic):
        """
        Check a serialized input with its ``core.wire`` codec.

        Returns
        -------
        tuple or None
            What ``wire.decode`` returns, or None when the message was refused (counted under
            ``rejected`` and logged).

        """
        try:
            return wire.decode(data)
        except BadMessage as err:
            self.reject(topic, err)
            return None

    def reject(self, topic, reason):
        """Count and log (throttled) a refused ``topic`` message."""
        self.counts['rejected'] += 1
        self.get_logger().warn(f'{topic} rejected: {shorten(reason)}',
                               throttle_duration_sec=1.0)

    def drain(self, spin):
        """After a stop request, before ``close``: take what is still queued (the recorder)."""

    def close(self, run_over=False):
        """
        Before the node is destroyed: let the readers acknowledge the loop samples.

        ``run_over``: another node of the process ended the run (a container whose recorder
        has every sample): this one waits for its readers too, as if it had ended it.

        A reliable writer that goes away takes its unacknowledged samples with it, so a
        recorder still behind the loop would lose the tail of a run. Each loop publisher
        (``LOOP_QOS``) is waited for in turn, ``ACK_WAIT_S`` at most in all (a reader that is
        gone but not yet unmatched never acknowledges), when the node ended its run itself
        (a plant after ``run_steps``). A node stopped by a signal exits at once, in lockstep
        too: a lockstep run with a bag ends once the recorder holds every sample, so nothing
        is left to acknowledge, and a node whose peer was killed would otherwise wait the
        whole ``ACK_WAIT_S`` for a reader that is gone. The low-rate topics are skipped: their
        acknowledgements wait for the writer's periodic heartbeat.
        """
        if not (self.finished or run_over):
            return
        deadline = time.monotonic() + ACK_WAIT_S
        for pub in self.publishers:
            left = deadline - time.monotonic()
            if left <= 0.0:
                break
            if pub.qos_profile == LOOP_QOS:
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
