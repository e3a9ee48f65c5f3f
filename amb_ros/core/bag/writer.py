"""
Write a ``Recording`` into a rosbag2 bag (mcap or sqlite3) with the loop's topics.

Every message carries the sample stamp; the bag time of a message is its sample time, so a bag
of ``amb sim`` replays with the loop's timing. The run's custom data (model, scenario, rate,
supply limit) goes into the bag's custom data for ``amb analyze``. The topics with a message
at every sample are encoded as arrays and written in bulk (``bulk``); the bag is the same as
written message by message.
"""

import json
from bisect import bisect_right
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from . import topics as T
from .cdr import JointStateCodec, WrenchStampedCodec

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
BAG_VERSION = 9  # rosbag2 metadata version of Jazzy


def typestore():
    """Return the Jazzy store of message types (``Stores.LATEST`` is a newer distribution)."""
    return get_typestore(Stores.ROS2_JAZZY)


def open_writer(path, storage='mcap'):
    """
    Open a rosbags Writer on a new bag folder.

    Raises
    ------
    ValueError
        On an unknown storage or an existing path.

    """
    if storage not in STORAGES:
        raise ValueError(f'unknown storage {storage!r}; valid: {", ".join(STORAGES)}')
    path = Path(path)
    if path.exists():
        raise ValueError(f'bag {path} already exists')
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = Writer(path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
    writer.open()
    return writer


def string_message(store, text):
    """CDR bytes of a ``std_msgs/String``."""
    cls = store.types[T.STRING]
    return store.serialize_cdr(cls(data=text), T.STRING)


def wrench_message(store, stamp_ns, frame_id, force, torque):
    """CDR bytes of a ``geometry_msgs/WrenchStamped``."""
    ty = store.types
    msg = ty[T.WRENCH](
        header=ty['std_msgs/msg/Header'](
            stamp=ty['builtin_interfaces/msg/Time'](sec=int(stamp_ns // 10**9),
                                                    nanosec=int(stamp_ns % 10**9)),
            frame_id=frame_id),
        wrench=ty['geometry_msgs/msg/Wrench'](
            force=ty['geometry_msgs/msg/Vector3'](x=float(force[0]), y=float(force[1]),
                                                  z=float(force[2])),
            torque=ty['geometry_msgs/msg/Vector3'](x=float(torque[0]), y=float(torque[1]),
                                                   z=float(torque[2]))))
    return store.serialize_cdr(msg, T.WRENCH)


def diagnostics_message(store, stamp_ns, statuses):
    """
    CDR bytes of a ``diagnostic_msgs/DiagnosticArray``.

    Parameters
    ----------
    store : Typestore
        The Jazzy type store.
    stamp_ns : int
        Header stamp [ns].
    statuses : list of (str, int, str, dict)
        ``(name, level, message, values)`` per node.

    """
    ty = store.types
    status = [ty['diagnostic_msgs/msg/DiagnosticStatus'](
        level=int(level), name=name, message=message, hardware_id='amb_ros',
        values=[ty['diagnostic_msgs/msg/KeyValue'](key=k, value=str(v))
                for k, v in values.items()]) for name, level, message, values in statuses]
    msg = ty[T.DIAGNOSTICS](
        header=ty['std_msgs/msg/Header'](
            stamp=ty['builtin_interfaces/msg/Time'](sec=int(stamp_ns // 10**9),
                                                    nanosec=int(stamp_ns % 10**9)),
            frame_id=''), status=status)
    return store.serialize_cdr(msg, T.DIAGNOSTICS)


def joint_order(rec):
    """
    Return the JointState topics of a recording in bag order.

    The topics of ``JOINT_LAYOUT`` (in its order) that the recording has, then its other
    JointState topics (the ``controller/shadow/<law>`` topics) in the order of ``rec.joints``.

    Returns
    -------
    list of (str, JointSeries)
        Absolute topic name and series.

    """
    layout = [T.bag_topic(topic) for topic in T.JOINT_LAYOUT]
    names = [t for t in layout if t in rec.joints]
    names += [t for t in rec.joints if t not in layout]
    return [(t, rec.joints[t]) for t in names]


@dataclass
class _Topic:
    """A topic to write: its messages as arrays, and whether it has one per sample."""

    name: str
    msgtype: str
    codec: object
    stamp_ns: np.ndarray    # header stamps (n_topic,)
    bag_ns: np.ndarray      # bag times (n_topic,)
    arrays: tuple           # JointState: position, velocity, effort; wrench: (n_topic, 6)
    aligned: bool = False   # one message per sample, at the sample time (header and bag)
    sample: np.ndarray = None  # sample index of each message

    def encoder(self):
        """Return the vectorized encoder of the topic (``bulk``)."""
        from . import bulk as B
        if self.msgtype == T.WRENCH:
            return B.WrenchStampedEncoder(self.codec)
        return B.JointStateEncoder.for_arrays(self.codec, *self.arrays)

    def encode(self, i):
        """CDR bytes of message ``i`` through the scalar codec."""
        stamp = int(self.stamp_ns[i])
        if self.msgtype == T.WRENCH:
            values = self.arrays[0][i]
            return self.codec.encode(stamp, values[:3], values[3:])
        return self.codec.encode(stamp, *(a[i] for a in self.arrays))


class _Plan:
    """
    What ``write_recording`` writes of a recording, and at which sample.

    The samples are the bag times of the JointState and wrench topics (all of them; in a run
    of ``amb sim`` every topic has a message at every sample). A topic with a message at every
    sample whose header stamp is the sample time is *aligned*; the others (a shadow law that
    ran on part of the run) are written message by message at the sample of their bag time.
    """

    def __init__(self, rec):
        self.model = rec.custom.get('model') or next(
            (s.frame_id for s in rec.joints.values() if s.frame_id), '')
        topics = []
        for name, s in joint_order(rec):
            fields = (s.position, s.velocity, s.effort)
            arrays = tuple(_rows(a, len(s.stamp_ns)) for a in fields)
            topics.append(_Topic(name, T.JOINT_STATE, JointStateCodec(s.names, s.frame_id),
                                 np.asarray(s.stamp_ns, np.int64),
                                 np.asarray(s.bag_ns, np.int64), arrays))
        for name, (stamps, values) in rec.wrenches.items():
            stamps = np.asarray(stamps, np.int64)
            values = np.asarray(values, np.float64).reshape(len(stamps), 6)
            topics.append(_Topic(T.bag_topic(name), T.WRENCH, WrenchStampedCodec(self.model),
                                 stamps, stamps, (values,)))
        self.topics = topics
        self.samples = _samples([t.bag_ns for t in topics])
        n = len(self.samples)
        for t in topics:
            t.aligned = (len(t.bag_ns) == n and _same(t.bag_ns, self.samples)
                         and _same(t.stamp_ns, self.samples))
            t.sample = (np.arange(n) if t.aligned
                        else np.searchsorted(self.samples, t.bag_ns, 'left'))
        self.aligned = [t for t in topics if t.aligned]
        self.others = [t for t in topics if not t.aligned]
        self.changes = self._law_changes(rec)
        rate = rec.custom.get('rate_hz')
        if rate is None and n > 1:
            rate = 1e9 / float(np.median(np.diff(self.samples)))
        self.per_second = max(1, int(round(float(rate or 1.0))))
        self.diagnostic_samples = range(0, n, self.per_second)
        flags = {key: np.asarray(rec.samples[key], bool) for key in ('touchdown', 'fallback')
                 if len(rec.samples.get(key, ())) == n}
        self.touchdown = flags.get('touchdown', np.zeros(n, bool))
        self.fallbacks = np.cumsum(flags.get('fallback', np.zeros(n, bool)), dtype=np.int64)

    def _law_changes(self, rec):
        """``(sample, law)`` of each ``controller/active_law`` change, at its first sample."""
        changes = sorted(rec.strings.get(T.bag_topic(T.ACTIVE_LAW), []), key=lambda c: c[0])
        ks = np.searchsorted(self.samples, [int(stamp) for stamp, _ in changes], 'left')
        return [(int(k), str(law)) for k, (_, law) in zip(ks.tolist(), changes)
                if k < len(self.samples)]

    def law_at(self, k):
        """Name of the law driving sample ``k`` ('' before the first change)."""
        j = bisect_right([c[0] for c in self.changes], k) - 1
        return self.changes[j][1] if j >= 0 else ''

    def diagnostics(self, store, k):
        """CDR bytes of the ``/diagnostics`` message of sample ``k``."""
        return diagnostics_message(store, int(self.samples[k]), [('amb sim', 0, 'ok', {
            'active_law': self.law_at(k), 'touchdown': bool(self.touchdown[k]),
            'fallbacks': int(self.fallbacks[k])})])


def _rows(values, n):
    """Return a field as an ``(n, width)`` float array."""
    values = np.asarray(values, np.float64)
    if values.ndim == 2:
        return values
    return values.reshape(n, -1) if n else np.zeros((0, 0))


def _same(a, b):
    return a is b or np.array_equal(a, b)


def _samples(bag_times):
    """Sorted distinct bag times of all topics (one array if they all share it)."""
    if not bag_times:
        return np.zeros(0, np.int64)
    first = bag_times[0]
    if all(_same(b, first) for b in bag_times[1:]) and np.all(np.diff(first) > 0):
        return first
    return np.unique(np.concatenate(bag_times))


def _json(value):
    """JSON of numpy scalars and arrays too."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f'{type(value).__name__} is not JSON serializable')


def write_recording(rec, path, storage='mcap', metadata=None, bulk=True):
    """
    Write a ``Recording`` (``amb sim``'s, or one read back) into a bag.

    Per sample k (bag time = header stamp = the sample time): ``controller/active_law`` if
    the law changes at k, each aligned topic in order (the JointState topics of
    ``joint_order``, then the wrench topics of ``rec.wrenches``), the messages at k of the
    topics that are not on every sample (a shadow law of part of the run), and
    ``/diagnostics`` every ``rate_hz`` samples (once per second: the law driving k, the
    touchdown flag of k and the fallbacks up to k, from ``rec.samples``). The JointState
    ``frame_id`` is the series'; the wrench's the model. The custom data is ``rec.custom``
    and ``metadata``.

    Parameters
    ----------
    rec : Recording
        The recording.
    path : str or Path
        New bag folder.
    storage : str
        ``mcap`` (default) or ``sqlite3``.
    metadata : dict, optional
        Extra custom data (JSON-serializable values).
    bulk : bool
        Encode the aligned topics as arrays and write them without a call per message
        (``bulk.write_messages``; the same bag, byte for byte in mcap, and many times
        faster). False writes message by message through rosbags' ``Writer.write``.

    Returns
    -------
    Path

    """
    from . import bulk as B
    store = typestore()
    plan = _Plan(rec)
    writer = open_writer(path, storage)
    try:
        conns = {t.name: writer.add_connection(t.name, t.msgtype, typestore=store)
                 for t in plan.topics}
        for topic, msgtype in ((T.ACTIVE_LAW, T.STRING), ('/diagnostics', T.DIAGNOSTICS)):
            conns[topic] = writer.add_connection(T.bag_topic(topic), msgtype, typestore=store)
        if bulk and B.supported(writer):
            _write_bulk(writer, store, plan, conns)
        else:
            _write_each(writer, store, plan, conns)
        custom = dict(rec.custom)
        custom.update(metadata or {})
        for key, value in custom.items():
            writer.set_custom_data(f'amb_ros.{key}', json.dumps(value, default=_json))
    finally:
        writer.close()
    return Path(path)


def _write_bulk(writer, store, plan, conns):
    """Write the aligned topics in bulk, the law changes, others and diagnostics slotted in."""
    from . import bulk as B
    fixed = [B.FixedTopic(conns[t.name], t.encoder(), t.arrays) for t in plan.aligned]
    before = [(k, conns[T.ACTIVE_LAW], string_message(store, law)) for k, law in plan.changes]
    after = []
    for t in plan.others:
        if not len(t.bag_ns):
            continue
        payloads = t.encoder().encode(t.stamp_ns, *t.arrays)
        after += zip(t.sample.tolist(), [conns[t.name]] * len(payloads),
                     payloads.view(f'V{payloads.shape[1]}')[:, 0].tolist())
    after += [(k, conns['/diagnostics'], plan.diagnostics(store, k))
              for k in plan.diagnostic_samples]
    after.sort(key=lambda m: m[0])  # stable: per sample the topics in order, then diagnostics
    B.write_messages(writer, plan.samples, fixed, before, after)


def _write_each(writer, store, plan, conns):
    """Write message by message through ``Writer.write`` (the reference of the bulk path)."""
    others = [[] for _ in plan.samples]   # per sample: (topic, message index) of other topics
    for t in plan.others:
        for i, k in enumerate(t.sample.tolist()):
            others[k].append((t, i))
    changes = {}
    for k, law in plan.changes:
        changes.setdefault(k, []).append(law)
    for k, stamp in enumerate(plan.samples.tolist()):
        for law in changes.get(k, ()):
            writer.write(conns[T.ACTIVE_LAW], stamp, string_message(store, law))
        for t in plan.aligned:
            writer.write(conns[t.name], stamp, t.encode(k))
        for t, i in others[k]:
            writer.write(conns[t.name], int(t.bag_ns[i]), t.encode(i))
        if k % plan.per_second == 0:
            writer.write(conns['/diagnostics'], stamp, plan.diagnostics(store, k))
