"""
In-process delivery between the nodes of one process: what rclcpp does for composed nodes.

rclpy has no intra-process communication: a message between two nodes of one process is
serialized, handed to DDS, taken by the executor and decoded, as between two hosts. Here,
once ``enable()`` was called (the ``container`` does, before it builds its nodes), a loop
publisher (``AmbNode.create_loop_publisher``) hands each serialized message straight to the
callbacks of the subscriptions of its topic in this process (``AmbNode.subscribe_bytes``): no
DDS, no executor wake-up. It is the same callback a DDS delivery calls, with the same bytes, so
the same stamp gate and bounds judge it.

DDS. The message still goes to DDS when a reader outside the process has matched (the
publisher has more readers matched than the process holds on that topic): a recorder or a
controller in another process or on another host, a user's ``ros2 topic echo``. The graph is
unchanged: every node, publisher and subscription exists as before and is discovered.

Taken once. An in-process reader is a DDS reader as well, so when the message went to DDS it
gets that copy too. Each direct delivery that has a DDS copy on the way leaves a token (the
bytes) with the reader, and the DDS copy that equals a token is dropped with it: one token
per copy, at most ``TOKENS`` kept (a best-effort copy that never comes ages out). A message
from outside the process has no token and is taken as before.

Order. A publish only queues: the deliveries run in publish order, one after another, never
nested, in turns that the executor runs as tasks (``attach``) once the callback that published
has returned. So every message a callback publishes is queued before any of them is delivered
(the plant's sensors, clock and truth of a sample stay in order on every topic), and a
callback never runs inside another's publish. A turn runs for at most ``TURN_S`` of wall time
and schedules the next for what is left, so that timers, parameter services and signals are
served between the turns of a lockstep loop, which would otherwise never leave its turn.
"""

import time
from collections import deque

#: Longest turn of the delivery queue before the executor gets the thread back [s].
TURN_S = 0.01
#: Tokens kept per reader: direct deliveries whose DDS copy has not arrived yet.
TOKENS = 64


class Reader:
    """
    One in-process subscription: its callback and the tokens of its DDS copies on the way.

    Parameters
    ----------
    callback : callable
        ``callback(data)`` with the serialized message (``bytes``).

    """

    __slots__ = ('callback', 'tokens', 'dropped')

    def __init__(self, callback):
        self.callback = callback
        self.tokens = deque(maxlen=TOKENS)
        self.dropped = 0  # DDS copies of direct deliveries, not taken again

    def from_dds(self, data):
        """Take a DDS delivery, unless it is the copy of one this reader got directly."""
        if self.tokens:
            try:
                self.tokens.remove(data)
            except ValueError:
                pass
            else:
                self.dropped += 1
                return
        self.callback(data)


class Bus:
    """The in-process readers of every topic, and the queue of their deliveries."""

    def __init__(self):
        self.readers = {}        # resolved topic name -> list of Reader (shared, live)
        self.queue = deque()     # (callback, data) in publish order
        self.running = False     # a turn is on (it schedules the next itself)
        self.schedule = None     # schedule(fn): run fn later on the executor (``attach``)
        self.scheduled = False

    def readers_of(self, topic):
        """Return the live list of in-process readers of ``topic`` (resolved name)."""
        return self.readers.setdefault(topic, [])

    def add(self, topic, reader):
        """Register ``reader`` as an in-process reader of ``topic`` (resolved name)."""
        self.readers_of(topic).append(reader)

    def remove(self, topic, reader):
        """Unregister ``reader`` of ``topic`` (a destroyed subscription); drop its deliveries."""
        readers = self.readers_of(topic)
        if reader in readers:
            readers.remove(reader)
        kept = [item for item in self.queue if item[0] is not reader.callback]
        self.queue.clear()  # in place: a turn under way holds this deque
        self.queue.extend(kept)

    def post(self, readers, data, copied):
        """
        Deliver ``data`` to ``readers``: queue it, and schedule a turn unless one is on.

        Parameters
        ----------
        readers : list of Reader
            The in-process readers of the topic.
        data : bytes
            The serialized message.
        copied : bool
            The message went to DDS as well: each reader gets a token for its DDS copy.

        """
        for reader in readers:
            if copied:
                reader.tokens.append(data)
            self.queue.append((reader.callback, data))
        if not self.running:
            self.later()

    def turn(self):
        """Run queued deliveries for at most ``TURN_S``; schedule the rest for a later turn."""
        self.scheduled = False
        if self.running:
            return
        self.running = True
        queue = self.queue
        end = time.monotonic() + TURN_S
        try:
            while queue:
                callback, data = queue.popleft()
                callback(data)
                if time.monotonic() > end:
                    break
        finally:
            self.running = False
            if self.queue:
                self.later()

    def flush(self, limit_s=0.2):
        """
        Deliver what is queued now, in turns, for at most ``limit_s`` [s] (the run is over).

        The end of a run: the executor no longer spins, and the recorder of the process must
        still get the last samples.
        """
        end = time.monotonic() + limit_s
        while self.queue and not self.running and time.monotonic() < end:
            self.turn()

    def later(self):
        """Schedule a turn on the executor, once (before ``attach``: at ``attach``)."""
        if self.schedule is not None and not self.scheduled:
            self.scheduled = True
            self.schedule(self.turn)

    def attach(self, executor):
        """Run the turns as tasks of ``executor`` (``create_task``)."""
        self.schedule = executor.create_task
        if self.queue:
            self.later()


class LoopPublisher:
    """
    A loop publisher that delivers in process, and over DDS when a reader outside has matched.

    Parameters
    ----------
    publisher : rclpy.publisher.Publisher
        The node's publisher (discovery, DDS readers, acknowledgements go through it).
    bus : Bus
        The process's bus.

    """

    __slots__ = ('publisher', 'bus', 'readers', 'topic_name', 'qos_profile', 'matched')

    def __init__(self, publisher, bus):
        self.publisher = publisher
        self.bus = bus
        self.topic_name = publisher.topic_name
        self.qos_profile = publisher.qos_profile
        self.readers = bus.readers_of(self.topic_name)
        self.matched = None  # readers matched, kept by ``on_matched`` (None: asked per publish)

    def on_matched(self, info):
        """Keep the count of matched readers (the publisher's ``matched`` event)."""
        self.matched = int(info.current_count)

    def publish(self, data):
        """Publish the serialized message ``data``: to DDS too if a reader outside matched."""
        readers = self.readers
        if not readers:
            self.publisher.publish(data)
            return
        matched = self.matched
        if matched is None:
            matched = self.publisher.get_subscription_count()
        copied = matched > len(readers)
        if copied:
            self.publisher.publish(data)
        self.bus.post(readers, data, copied)

    def get_subscription_count(self):
        """Return the readers matched over DDS (the in-process ones among them)."""
        return self.publisher.get_subscription_count()

    def wait_for_all_acked(self, timeout):
        """Wait for the DDS readers to acknowledge what went to DDS (``Publisher``'s)."""
        return self.publisher.wait_for_all_acked(timeout)


#: The process's bus, once ``enable`` was called (None: every message goes through DDS).
BUS = None


def enable():
    """Deliver in process from now on (before the nodes are built); return the bus."""
    global BUS
    if BUS is None:
        BUS = Bus()
    return BUS
