"""
``recorder`` node: raw (serialized) subscriptions written straight into a rosbag2 bag.

The bytes go to rosbags' Writer as they arrive (no decode), with the message definitions of
the Jazzy type store, so the bag opens in ``ros2 bag info/play``, Foxglove and PlotJuggler.
``topics`` empty records the loop topics plus ``/parameter_events``, ``/diagnostics`` and
``/clock``; ``['*']`` records every topic discovered while it runs. mcap by default (flushed
as it goes), sqlite3 on request (committed at close). The bag is finalized on SIGINT and
SIGTERM. Bag time is the receive time (system clock) of each message. ``max_bag_size`` and
``max_bag_duration`` split the recording into complete bags ``<path>``, ``<path>_1``, ...
"""

import importlib
import time
from dataclasses import dataclass

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from .base import AmbNode
from .lifecycle import run_node
from .messages import LATCHED_QOS, LOOP_QOS
from ..core.bag import topics as T
from ..core.bag.writer import open_writer, typestore
from ..core.params import Params, param

EXTRA = {'/parameter_events': T.PARAMETER_EVENT, '/clock': T.CLOCK}


@dataclass(frozen=True)
class RecorderParams(Params):
    """Ranges of the recorder's parameters (all read-only; ``topics`` is checked apart)."""

    path: str = param('bag', '', description='bag folder to create')
    storage: str = param('mcap', '', description='storage plugin', choices=('mcap', 'sqlite3'))
    max_bag_size: int = param(0, 'B', 0, 2**62, 'split after this many bytes (0 = never)')
    max_bag_duration: float = param(0.0, 's', 0.0, 1e9, 'split after this long (0 = never)')


def message_class(msgtype):
    """Import the rclpy class of ``pkg/msg/Name``."""
    package, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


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
            description='split: start the next bag after this many bytes [B] (0 = never)',
            read_only=True)).value
        self.max_seconds = self.declare_parameter('max_bag_duration', 0.0, ParameterDescriptor(
            description='split: start the next bag after this long [s] (0 = never)',
            read_only=True)).value
        RecorderParams(path=self.path, storage=storage, max_bag_size=self.max_bytes,
                       max_bag_duration=self.max_seconds)  # ParameterError: one line, exit 2
        self.storage = storage
        self.store = typestore()
        self.part = 0
        self.bags = [self.path]
        self.writer = open_writer(self.path, storage)
        self.opened = time.monotonic()
        self.written = 0
        self.types = {}
        self.connections = {}
        self.counts = {}
        self.every = topics == ['*']
        wanted = {}
        if not topics or self.every:
            wanted = {T.bag_topic(t): ty for t, ty in T.LOOP_TOPICS.items()}
            wanted.update(EXTRA)
        else:
            known = dict({T.bag_topic(t): ty for t, ty in T.LOOP_TOPICS.items()}, **EXTRA)
            for topic in topics:
                name = self.resolve_topic_name(topic)
                wanted[name] = known.get(name)
        for topic, msgtype in wanted.items():
            if msgtype:
                self.subscribe(topic, msgtype)
        self.pending = {t for t, ty in wanted.items() if not ty}
        if self.every or self.pending:
            self.create_timer(0.5, self.discover)
        self.create_timer(1.0, self.flush)
        self.start_diagnostics()

    def subscribe(self, topic, msgtype):
        """Open a raw subscription and its bag connection."""
        if topic in self.connections:
            return
        self.types[topic] = msgtype
        self.connections[topic] = self.writer.add_connection(topic, msgtype,
                                                             typestore=self.store)
        self.counts[topic] = 0
        if topic == '/parameter_events':
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        elif topic == T.bag_topic(T.ACTIVE_LAW):
            qos = LATCHED_QOS
        elif topic == '/clock':
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
        else:
            qos = LOOP_QOS

        def write(data, topic=topic):
            if self.writer is None:
                return
            self.writer.write(self.connections[topic], time.time_ns(), data)
            self.counts[topic] += 1
            self.written += len(data)
            if ((self.max_bytes and self.written >= self.max_bytes)
                    or (self.max_seconds and time.monotonic() - self.opened >= self.max_seconds)):
                self.split()

        self.create_subscription(message_class(msgtype), topic, write, qos, raw=True)

    def split(self):
        """Close this bag and go on in ``<path>_<n>`` (each part a complete bag)."""
        self.writer.close()
        self.part += 1
        path = f'{self.path}_{self.part}'
        self.bags.append(path)
        self.writer = open_writer(path, self.storage)
        self.connections = {t: self.writer.add_connection(t, ty, typestore=self.store)
                            for t, ty in self.types.items()}
        self.opened, self.written = time.monotonic(), 0

    def flush(self):
        """Push completed mcap chunks to disk, so a kill -9 loses at most the open chunk."""
        bio = getattr(getattr(self.writer, 'storage', None), 'bio', None)
        if bio is not None:
            bio.flush()

    def discover(self):
        """Subscribe to topics that appeared (``'*'``) or whose type is now known."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.connections or not types:
                continue
            if self.every or topic in self.pending:
                if types[0] in self.store.types:
                    self.subscribe(topic, types[0])
                    self.pending.discard(topic)

    def status(self):
        total = sum(self.counts.values())
        return 0, 'recording', {'path': self.path, 'messages': total,
                                'topics': len(self.connections)}

    def close(self):
        """Finalize the bag (metadata written); called on shutdown."""
        if self.writer is not None:
            self.writer.close()
            self.writer = None
            print(f'recorder: bag {", ".join(self.bags)} closed '
                  f'({sum(self.counts.values())} messages)', flush=True)


def main(args=None):
    """Run the recorder node."""
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
