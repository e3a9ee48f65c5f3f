"""
Write a ``Recording`` into a rosbag2 bag (mcap or sqlite3) with the loop's topics.

Every message carries the sample stamp; the bag time of a message is its sample time, so a bag
of ``amb sim`` replays with the loop's timing. The timeline is the rig's: the first sample is
at 0 ns, as in a lockstep ``amb run`` (whose plant stamps sample k with ``k * dt`` and whose
recorder, on sim time, takes the header stamps as bag times), so the bags of both line up
sample for sample. The run's custom data (model, scenario, rate, supply limit) goes into the
bag's custom data for ``amb analyze``. The topics with a message at every sample are encoded as
arrays and written in bulk (``bulk``); the bag is the same as written message by message.

``BagWriter`` is rosbags' Writer with the conventions of rosbag2 Jazzy: ``ros_distro: jazzy``
in metadata.yaml (and in the sqlite3 schema table), the storage files named
``<bag>/<bag>_0.mcap``, ``<bag>_1.mcap``, ... (``split`` closes one and goes on in the next,
one metadata.yaml listing every file with its start, duration and message count), the mcap
channels carrying ``offered_qos_profiles`` and ``topic_type_hash`` (the ``RIHS01_`` hash of
the type) as the rosbag2 mcap plugin writes them.
"""

import json
from bisect import bisect_right
from dataclasses import dataclass
from io import BytesIO, StringIO
from pathlib import Path

import numpy as np
from rosbags.interfaces import (ConnectionExtRosbag2, Qos, QosDurability, QosHistory,
                                QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from . import topics as T
from .cdr import JointStateCodec, WrenchStampedCodec

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
BAG_VERSION = 9  # rosbag2 metadata version of Jazzy


def typestore():
    """Return the Jazzy store of message types (``Stores.LATEST`` is a newer distribution)."""
    return get_typestore(Stores.ROS2_JAZZY)


ROS_DISTRO = 'jazzy'
#: ``Time`` of an infinite QoS duration as rosbag2 writes it (RMW_DURATION_INFINITE).
INFINITE = QosTime(sec=9223372036, nsec=854775807)


def offered_qos(depth, reliable=True, transient_local=False):
    """
    Build a QoS profile (KEEP_LAST) as rosbags writes it into ``offered_qos_profiles``.

    Parameters
    ----------
    depth : int
        History depth [messages].
    reliable : bool
        RELIABLE (else BEST_EFFORT).
    transient_local : bool
        TRANSIENT_LOCAL (latched; else VOLATILE).

    Returns
    -------
    rosbags.interfaces.Qos

    """
    return Qos(history=QosHistory.KEEP_LAST, depth=int(depth),
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=(QosDurability.TRANSIENT_LOCAL if transient_local
                           else QosDurability.VOLATILE),
               deadline=INFINITE, lifespan=INFINITE, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=INFINITE, avoid_ros_namespace_conventions=False)


#: What the nodes offer (``nodes.messages``: LOOP_QOS, LATCHED_QOS; the diagnostics' depth 10),
#: written into the ``amb sim`` bag so that ``player`` publishes each topic as the network did.
#: A transient-local writer matches volatile and transient-local readers alike.
LOOP_OFFER = offered_qos(1000, transient_local=True)
LATCHED_OFFER = offered_qos(1, transient_local=True)
DIAGNOSTICS_OFFER = offered_qos(10)


class _Stem:
    """Folder and file stem, as a storage plugin builds its file name: ``path / path.name``."""

    def __init__(self, folder, name):
        self.folder, self.name = Path(folder), name

    def __truediv__(self, other):
        return self.folder / other


class _McapStorage(McapWriter):
    """rosbags' mcap storage whose channels also carry ``topic_type_hash`` (as rosbag2's)."""

    def __init__(self, path, compression):
        super().__init__(path, compression)
        self.qos_texts = {}

    def add_connection(self, connection, offered_qos_profiles):
        """Add the channel: ``offered_qos_profiles`` and ``topic_type_hash`` metadata."""
        self.qos_texts[connection.id] = offered_qos_profiles
        metadata = BytesIO()
        for key, value in (('offered_qos_profiles', offered_qos_profiles),
                           ('topic_type_hash', connection.digest or '')):
            write_string(metadata, key)
            write_string(metadata, value)
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     connection.ext.serialization_format,
                                     metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def file_stats(self):
        """``(messages, first, last bag time [ns])`` of this file."""
        return (sum(self.channel_stats.values()), self.message_start_time,
                self.message_end_time)


class _Sqlite3Storage(Sqlite3Writer):
    """rosbags' sqlite3 storage with ``ros_distro`` jazzy in its schema table."""

    def __init__(self, path, compression):
        super().__init__(path, compression)
        self.cursor.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))
        self.qos_texts = {}

    def add_connection(self, connection, offered_qos_profiles):
        """Add the topic row (and remember its QoS text for the next file of a split)."""
        self.qos_texts[connection.id] = offered_qos_profiles
        super().add_connection(connection, offered_qos_profiles)

    def file_stats(self):
        """``(messages, first, last bag time [ns])`` of this file."""
        count, first, last = self.cursor.execute(
            'SELECT COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages').fetchone()
        return (count, 2**63 - 1, 0) if not count else (count, first, last)


def _yaml_text(data):
    yaml = YAML(typ='safe')
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(data, stream)
    return stream.getvalue()


class BagWriter(Writer):
    """
    rosbags' Writer (metadata version 9) with rosbag2 Jazzy's file layout and metadata.

    The storage files are ``<bag>/<bag>_<n>.<mcap|db3>``; ``split`` closes the present one
    (complete, with its summary) and opens the next with every connection. ``close`` writes
    one metadata.yaml: ``relative_file_paths`` and ``files`` (path, starting time, duration,
    message count per file), the per-topic counts of the whole bag, ``ros_distro: jazzy``.
    No compression (``set_compression`` is refused at open).

    Parameters
    ----------
    path : str or Path
        New bag folder.
    storage : str
        ``mcap`` or ``sqlite3``.

    """

    STORAGE_PLUGINS = {StoragePlugin.MCAP: _McapStorage, StoragePlugin.SQLITE3: _Sqlite3Storage}

    def __init__(self, path, storage='mcap'):
        super().__init__(path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        self.files = []          # metadata entries of the closed files
        self.file_counts = {}    # per connection: messages in the files closed so far

    def open(self):
        """Create the bag folder and its first storage file ``<bag>_0``."""
        if self.compression_mode != CompressionMode.NONE:
            raise WriterError('BagWriter writes uncompressed bags only')
        try:
            self.path.mkdir(mode=0o755, parents=True)
        except FileExistsError:
            raise WriterError(f'{self.path} exists already, not overwriting.') from None
        self._open_file()

    def _open_file(self):
        stem = _Stem(self.path, f'{self.path.name}_{len(self.files)}')
        self.storage = self.STORAGE_PLUGINS[self.storage_plugin](stem, self.compression_mode)

    @property
    def file_path(self):
        """Return the storage file being written (Path)."""
        return self.storage.path

    def split(self):
        """Close the present storage file and go on in the next one, same connections."""
        texts = self.storage.qos_texts
        self._close_file()
        self._open_file()
        types = set()
        for conn in self.connections:
            if conn.msgtype not in types:
                self.storage.add_msgtype(conn)
                types.add(conn.msgtype)
            self.storage.add_connection(conn, texts[conn.id])

    def _close_file(self):
        count, first, last = self.storage.file_stats()
        self.files.append({'path': self.storage.path.name,
                           'starting_time': {'nanoseconds_since_epoch': first},
                           'duration': {'nanoseconds': max(0, last - first)},
                           'message_count': count})
        info = self.metadata()['rosbag2_bagfile_information']
        self.storage.close(self.version, _yaml_text(info).strip())
        self.storage = None

    def metadata(self):
        """Return the metadata.yaml content of the files closed so far (dict)."""
        start = self.min_timestamp
        return {'rosbag2_bagfile_information': {
            'version': self.version,
            'storage_identifier': self.storage_plugin.name.lower(),
            'relative_file_paths': [f['path'] for f in self.files],
            'duration': {'nanoseconds': max(0, self.max_timestamp - start)},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': sum(self.counts.values()),
            'topics_with_message_count': [
                {'topic_metadata': {
                    'name': c.topic, 'type': c.msgtype,
                    'serialization_format': c.ext.serialization_format,
                    'offered_qos_profiles': dump_qos_v9(c.ext.offered_qos_profiles),
                    'type_description_hash': c.digest},
                 'message_count': self.counts[c.id]}
                for c in self.connections if isinstance(c.ext, ConnectionExtRosbag2)],
            'compression_format': '',
            'compression_mode': '',
            'files': list(self.files),
            'custom_data': self.custom_data or None,
            'ros_distro': ROS_DISTRO}}

    def close(self):
        """Close the last storage file and write metadata.yaml."""
        assert self.storage
        self._close_file()
        tmp = self.metapath.with_suffix('.yaml.tmp')
        tmp.write_text(_yaml_text(self.metadata()), 'utf8')
        tmp.replace(self.metapath)


def open_writer(path, storage='mcap'):
    """
    Open a ``BagWriter`` on a new bag folder.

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
    writer = BagWriter(path, storage)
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


def diagnostics_message(store, stamp_ns, statuses, hardware_id=''):
    """
    CDR bytes of a ``diagnostic_msgs/DiagnosticArray``.

    Parameters
    ----------
    store : Typestore
        The Jazzy type store.
    stamp_ns : int
        Header stamp [ns].
    statuses : list of (str, int, str, dict)
        ``(name, level, message, values)`` per node; the name as diagnostic_updater gives it
        (``<node>: <task>``).
    hardware_id : str
        The rig (model name).

    """
    ty = store.types
    status = [ty['diagnostic_msgs/msg/DiagnosticStatus'](
        level=int(level), name=name, message=message, hardware_id=hardware_id,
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

    def statuses(self, k):
        """Return the statuses of the ``/diagnostics`` message of sample ``k``."""
        return [('amb sim: loop', 0, 'ok', {
            'node': 'amb sim', 'active_law': self.law_at(k),
            'touchdown': bool(self.touchdown[k]), 'fallbacks': int(self.fallbacks[k])})]

    def diagnostics(self, store, k):
        """CDR bytes of the ``/diagnostics`` message of sample ``k``."""
        return diagnostics_message(store, int(self.samples[k]), self.statuses(k), self.model)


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
    _write(rec, path, storage, metadata, bulk)
    return Path(path)


def write_run(rec, path, storage='mcap', metadata=None):
    """
    Write a ``Recording`` into a bag (``write_recording``) and return it as the bag reads.

    The recording as ``read_bag`` would return it from the new bag, without reading it: the
    same arrays, plus what the bag adds (the bag folder, the messages per topic, the custom
    data through JSON, the ``/diagnostics`` texts, the law changes at their bag times). A
    topic without messages reads as an empty series. The per-sample flags stay.

    Parameters
    ----------
    rec : Recording
        The recording of a run.
    path : str or Path
        New bag folder.
    storage : str
        ``mcap`` (default) or ``sqlite3``.
    metadata : dict, optional
        Extra custom data (JSON-serializable values).

    Returns
    -------
    Recording

    """
    from dataclasses import replace
    from ..recording import JointSeries
    plan, counts, custom = _write(rec, path, storage, metadata, True)
    empty = JointSeries([], np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 0)),
                        np.zeros((0, 0)), np.zeros((0, 0)))
    joints = {T.bag_topic(t): (s if len(s) else empty) for t, s in joint_order(rec)}
    strings = {T.bag_topic(T.ACTIVE_LAW): [(int(plan.samples[k]), law)
                                           for k, law in plan.changes],
               '/diagnostics': [(int(plan.samples[k]), _diagnostic_text(plan.statuses(k)))
                                for k in plan.diagnostic_samples]}
    wrenches = {T.bag_topic(t): (np.asarray(stamps, np.int64),
                                 np.asarray(values, np.float64).reshape(len(stamps), 6))
                for t, (stamps, values) in rec.wrenches.items()}
    return replace(rec, path=Path(path), joints=joints, wrenches=wrenches, strings=strings,
                   counts=counts, custom=json.loads(json.dumps(custom, default=_json)),
                   skipped=[], storage=storage)


def _diagnostic_text(statuses):
    """Return the JSON text ``reader.diagnostic_events`` makes of these statuses."""
    return json.dumps([{'name': name, 'level': int(level), 'message': message,
                        'values': {k: str(v) for k, v in values.items()}}
                       for name, level, message, values in statuses])


def _write(rec, path, storage, metadata, bulk):
    """Write the bag; return the plan, the messages per topic and the custom data."""
    from . import bulk as B
    store = typestore()
    plan = _Plan(rec)
    writer = open_writer(path, storage)
    try:
        conns = {t.name: writer.add_connection(t.name, t.msgtype, typestore=store,
                                               offered_qos_profiles=[LOOP_OFFER])
                 for t in plan.topics}
        for topic, msgtype, offer in ((T.ACTIVE_LAW, T.STRING, LATCHED_OFFER),
                                      ('/diagnostics', T.DIAGNOSTICS, DIAGNOSTICS_OFFER)):
            conns[topic] = writer.add_connection(T.bag_topic(topic), msgtype, typestore=store,
                                                 offered_qos_profiles=[offer])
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
    counts = {c.topic: writer.counts[c.id] for c in writer.connections}
    return plan, counts, custom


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
