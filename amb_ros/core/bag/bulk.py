"""
Bulk bag writing: vectorized CDR encoding of fixed-layout topics and one write per chunk.

A simulated run is known as a whole, so its fixed-layout topics (JointState with fixed names
and ``frame_id``, WrenchStamped with a fixed ``frame_id``) are encoded column by column into
one ``(n, message length)`` uint8 array per topic, with the constant bytes taken from a
template message of the scalar codecs in ``cdr`` (so the bytes are theirs). The few messages
of variable length (law changes, diagnostics) are encoded one by one and slotted in.

The messages go into the storage of an open rosbags ``Writer`` without a call per message:

* mcap: the Message records of all topics are laid out in one uint8 array in the order of
  the samples and cut into chunks where rosbags' ``McapWriter`` cuts them (after the message
  that takes a chunk past 1 MiB); chunks, message indexes and chunk indexes are written as
  ``McapWriter.close_chunk`` writes them, so the file is byte-identical to the one that
  ``Writer.write`` would write message by message. Summary, statistics and metadata are left
  to rosbags' ``close``.
* sqlite3: one ``executemany`` inserts every message in the same order.

The Writer's message counts and time range are updated, so ``Writer.close`` writes the usual
metadata.yaml. The schema and channel records are the Writer's (``writer.BagWriter``: each
channel with its ``offered_qos_profiles`` and ``topic_type_hash``, the ``RIHS01_`` hash of
its type), written before the messages. This relies on the storage internals of rosbags 0.11
(checked by ``supported``: its mcap and sqlite3 storages or their subclasses); anything else
is written message by message by the caller.
"""

import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import numpy as np

from . import topics as T
from .cdr import joint_state_layout

NS = 1_000_000_000
CHUNK_SIZE = 2**20  # rosbags' McapWriter closes a chunk once its records pass 1 MiB
RECORD_HEAD = 31    # Message record: opcode u8, length u64, channel u16, sequence u32,
#                     log time u64, publish time u64, then the data
_CHUNK_HEAD = np.dtype([('op', 'u1'), ('length', '<u8'), ('start', '<u8'), ('end', '<u8'),
                        ('size', '<u8'), ('crc', '<u4'), ('compression', '<u4'),
                        ('compressed', '<u8')])
_INDEX_HEAD = np.dtype([('op', 'u1'), ('length', '<u8'), ('channel', '<u2'), ('bytes', '<u4')])
_INSERT = 'INSERT INTO messages (topic_id, timestamp, data) VALUES(?, ?, ?)'


def _stamps(out, stamp_ns):
    """Write ``header.stamp`` (sec int32, nanosec uint32 at payload bytes 4..12) of each row."""
    stamp_ns = np.asarray(stamp_ns, np.int64)
    out[:, 4:8].view('<i4')[:, 0] = stamp_ns // NS
    out[:, 8:12].view('<u4')[:, 0] = stamp_ns % NS


def _width(values):
    """Values per message of an optional ``(n, width)`` array (0 for None)."""
    return 0 if values is None else int(np.shape(values)[1])


class JointStateEncoder:
    """
    Vectorized encoder of ``sensor_msgs/msg/JointState`` messages of one fixed layout.

    Parameters
    ----------
    codec : cdr.JointStateCodec
        The scalar codec (names and ``frame_id``).
    widths : tuple of int, optional
        Values per message of position, velocity and effort (each 0 or ``len(names)``);
        all ``len(names)`` by default.

    Attributes
    ----------
    size : int
        Length of every message [bytes], encapsulation header included.

    """

    def __init__(self, codec, widths=None):
        if widths is None:
            widths = (len(codec.names),) * 3
        template = codec.encode(0, *(np.zeros(int(w)) for w in widths))
        self.template = np.frombuffer(template, np.uint8)
        self.size = len(template)
        self.fields = joint_state_layout(template)  # (byte offset, count) of the three arrays

    @classmethod
    def for_arrays(cls, codec, position=None, velocity=None, effort=None):
        """Return the encoder for the widths of three optional ``(n, width)`` arrays."""
        return cls(codec, tuple(_width(v) for v in (position, velocity, effort)))

    def fill(self, out, stamp_ns, position=None, velocity=None, effort=None, *, template=True):
        """
        Encode one message per row into ``out``.

        Parameters
        ----------
        out : ndarray of uint8, shape (n, size)
            Destination; may be a column slice of a wider array (rows need not be contiguous,
            bytes within a row must be).
        stamp_ns : ndarray of int, shape (n,)
            ``header.stamp`` [ns].
        position, velocity, effort : ndarray of float, shape (n, width), optional
            The arrays; ignored where the encoder's width is 0.
        template : bool
            Write the constant bytes too (False: ``out`` holds them already).

        Returns
        -------
        ndarray of uint8, shape (n, size)
            ``out``.

        """
        if template:
            out[:] = self.template
        _stamps(out, stamp_ns)
        for (offset, count), values in zip(self.fields, (position, velocity, effort)):
            if count:
                dest = out[:, offset:offset + 8 * count].view('<f8')
                dest[:] = np.reshape(values, (len(out), count))
        return out

    def encode(self, stamp_ns, position=None, velocity=None, effort=None):
        """
        Encode ``n`` messages.

        Returns
        -------
        ndarray of uint8, shape (n, size)
            Row k holds the bytes of ``JointStateCodec.encode`` of message k.

        """
        out = np.empty((len(stamp_ns), self.size), np.uint8)
        return self.fill(out, stamp_ns, position, velocity, effort)


class WrenchStampedEncoder:
    """
    Vectorized encoder of ``geometry_msgs/msg/WrenchStamped`` with a fixed ``frame_id``.

    Parameters
    ----------
    codec : cdr.WrenchStampedCodec
        The scalar codec.

    """

    def __init__(self, codec):
        template = codec.encode(0, np.zeros(3), np.zeros(3))
        self.template = np.frombuffer(template, np.uint8)
        self.size = len(template)

    def fill(self, out, stamp_ns, wrench, *, template=True):
        """
        Encode one message per row into ``out``.

        Parameters
        ----------
        out : ndarray of uint8, shape (n, size)
            Destination (see ``JointStateEncoder.fill``).
        stamp_ns : ndarray of int, shape (n,)
            ``header.stamp`` [ns].
        wrench : ndarray of float, shape (n, 6)
            Force [N] and torque [N m].
        template : bool
            Write the constant bytes too (False: ``out`` holds them already).

        Returns
        -------
        ndarray of uint8, shape (n, size)
            ``out``.

        """
        if template:
            out[:] = self.template
        _stamps(out, stamp_ns)
        out[:, self.size - 48:self.size].view('<f8')[:] = np.reshape(wrench, (len(out), 6))
        return out

    def encode(self, stamp_ns, wrench):
        """Encode ``n`` messages into an ``(n, size)`` uint8 array (see ``fill``)."""
        out = np.empty((len(stamp_ns), self.size), np.uint8)
        return self.fill(out, stamp_ns, wrench)


@dataclass
class FixedTopic:
    """
    A topic with one message per sample, all of the same length.

    Attributes
    ----------
    connection : rosbags.interfaces.Connection
        Its connection in the Writer.
    encoder : JointStateEncoder or WrenchStampedEncoder
        The vectorized encoder.
    arrays : tuple
        The arrays after ``stamp_ns`` in ``encoder.fill`` (each shape (n, ...) or None).

    """

    connection: object
    encoder: object
    arrays: tuple = ()

    @property
    def size(self):
        """Message length [bytes]."""
        return self.encoder.size

    def fill(self, out, stamp_ns, rows=slice(None), template=True):
        """Encode the samples ``rows`` into ``out`` (shape (len(rows), size))."""
        self.encoder.fill(out, stamp_ns[rows],
                          *(None if a is None else a[rows] for a in self.arrays),
                          template=template)


class _Plan:
    """
    Order, channel, bag time and byte offset of every message of the run.

    Per sample k: the ``before`` messages of k, one message of each fixed topic in order, the
    ``after`` messages of k. ``head`` bytes precede each message (the mcap record header)
    and ``start`` bytes the first one.
    """

    def __init__(self, stamp_ns, fixed, before, after, head=0, start=0):
        n, m = len(stamp_ns), len(fixed)
        rec = np.array([head + t.size for t in fixed], np.int64)
        self.columns = np.concatenate(([0], np.cumsum(rec)[:-1])).astype(np.int64)
        self.row = int(rec.sum())
        kb, sb = self._variable(before, n, head)
        ka, sa = self._variable(after, n, head)
        nb, na = np.bincount(kb, minlength=n), np.bincount(ka, minlength=n)
        bb = np.bincount(kb, sb.astype(np.float64), minlength=n).astype(np.int64)
        ba = np.bincount(ka, sa.astype(np.float64), minlength=n).astype(np.int64)
        count = nb + m + na
        base = np.concatenate(([0], np.cumsum(count)[:-1])).astype(np.int64)
        nbytes = bb + self.row + ba
        sample = start + np.concatenate(([0], np.cumsum(nbytes)[:-1])).astype(np.int64)
        total = int(count.sum())
        self.stamp = np.repeat(stamp_ns, count)
        self.channel = np.zeros(total, np.int64)
        self.length = np.zeros(total, np.int64)
        self.fixed_index = []
        self.row_start = sample + bb  # where the fixed records of sample k begin
        for j, topic in enumerate(fixed):
            idx = base + nb + j
            self.fixed_index.append(idx)
            self.channel[idx] = topic.connection.id
            self.length[idx] = rec[j]
        variable = []
        for msgs, ks, sizes, first in ((before, kb, sb, base), (after, ka, sa, base + nb + m)):
            if len(msgs):
                idx = (first[ks] + np.arange(len(ks)) - np.searchsorted(ks, ks, 'left')).tolist()
                for (k, conn, payload), i, size in zip(msgs, idx, sizes.tolist()):
                    self.channel[i] = conn.id
                    self.length[i] = size
                    variable.append((k, i, conn, payload))
        self.offset = start + np.cumsum(self.length) - self.length
        # (sample, message index, byte offset, connection, payload) of the variable messages,
        # sorted by sample
        variable.sort(key=lambda item: item[1])
        self.variable = [(k, i, int(self.offset[i]), conn, payload)
                         for k, i, conn, payload in variable]
        self.variable_sample = np.array([v[0] for v in self.variable], np.int64)
        self.sample_start, self.sample_end = sample, sample + nbytes
        groups = defaultdict(list)  # channel id -> its message indices, in order
        for topic, idx in zip(fixed, self.fixed_index):
            groups[topic.connection.id].append(idx)
        for _, i, _, conn, _ in self.variable:
            groups[conn.id].append(np.array([i], np.int64))
        self.by_channel = {cid: parts[0] if len(parts) == 1 else np.sort(np.concatenate(parts))
                           for cid, parts in groups.items()}
        # Runs of samples whose fixed records are contiguous (no variable message between).
        breaks = np.union1d(np.flatnonzero(nb), np.flatnonzero(na[:-1]) + 1)
        self.edges = np.union1d(breaks, [0, n]).astype(np.int64)

    @staticmethod
    def _variable(msgs, n, head):
        ks = np.array([k for k, _, _ in msgs], np.int64)
        if len(ks) and (np.any(np.diff(ks) < 0) or ks[0] < 0 or ks[-1] >= n):
            raise ValueError('variable messages must be sorted by sample and within the run')
        return ks, np.array([head + len(p) for _, _, p in msgs], np.int64)


def supported(writer):
    """
    Whether ``write_messages`` can write into this open rosbags Writer.

    Returns
    -------
    bool
        True for rosbags' uncompressed mcap and sqlite3 storages with no message written
        through the storage yet.

    """
    from rosbags.rosbag2.enums import CompressionMode
    from rosbags.rosbag2.storage_mcap import McapWriter
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
    storage = writer.storage
    if storage is None or writer.compression_mode != CompressionMode.NONE:
        return False
    if isinstance(storage, Sqlite3Writer):
        return hasattr(storage, 'cursor')
    if isinstance(storage, McapWriter):
        chunk = getattr(storage, 'chunk', None)
        return (all(hasattr(storage, a) for a in ('bio', 'chunks', 'channel_stats',
                                                  'message_start_time', 'message_end_time'))
                and getattr(storage, 'compression', None) == ''
                and chunk is not None and not getattr(chunk, 'msgs', True))
    return False


def write_messages(writer, stamp_ns, fixed, before=(), after=()):
    """
    Write all messages of a run into an open rosbags Writer in one go.

    Per sample k (bag time ``stamp_ns[k]``): the ``before`` messages of k, one message of
    each fixed topic in the order of ``fixed``, the ``after`` messages of k.

    Parameters
    ----------
    writer : rosbags.rosbag2.Writer
        Open, with its connections added (``supported(writer)`` must hold).
    stamp_ns : ndarray of int64, shape (n,)
        Bag time of each sample [ns].
    fixed : list of FixedTopic
        Topics with one message per sample.
    before, after : sequence of (int, Connection, bytes)
        Variable messages ``(sample, connection, CDR bytes)``, sorted by sample.

    Returns
    -------
    int
        Messages written.

    Raises
    ------
    ValueError
        If the Writer's storage is not supported, a connection is not the Writer's or the
        variable messages are not sorted.

    """
    if not supported(writer):
        raise ValueError('bulk writing needs an uncompressed rosbags mcap or sqlite3 storage')
    known = {id(c) for c in writer.connections}
    conns = [t.connection for t in fixed] + [c for _, c, _ in (*before, *after)]
    if any(id(c) not in known for c in conns):
        raise ValueError('a connection of the bulk messages is not in the Writer')
    stamp_ns = np.asarray(stamp_ns, np.int64)
    if not len(stamp_ns):
        return 0
    from rosbags.rosbag2.storage_mcap import McapWriter
    if isinstance(writer.storage, McapWriter):
        plan = _write_mcap(writer.storage, stamp_ns, fixed, before, after)
    else:
        plan = _write_sqlite3(writer.storage, stamp_ns, fixed, before, after)
    if len(plan.stamp):
        counts = np.bincount(plan.channel)
        for conn in writer.connections:
            if conn.id < len(counts):
                writer.counts[conn.id] += int(counts[conn.id])
        writer.min_timestamp = min(writer.min_timestamp, int(plan.stamp.min()))
        writer.max_timestamp = max(writer.max_timestamp, int(plan.stamp.max()))
    return len(plan.stamp)


def _write_sqlite3(storage, stamp_ns, fixed, before, after):
    """Insert every message in order with one ``executemany`` (row ids follow the order)."""
    plan = _Plan(stamp_ns, fixed, before, after)
    data = np.empty(len(plan.stamp), object)
    for topic, idx in zip(fixed, plan.fixed_index):
        payload = np.empty((len(stamp_ns), topic.size), np.uint8)
        topic.fill(payload, stamp_ns)
        data[idx] = payload.view(f'V{topic.size}')[:, 0].tolist()  # bytes objects
    for _, i, _, _, payload in plan.variable:
        data[i] = bytes(payload)
    storage.cursor.executemany(_INSERT, zip(plan.channel.tolist(), plan.stamp.tolist(),
                                            data.tolist()))
    return plan


def _write_mcap(storage, stamp_ns, fixed, before, after):
    """
    Write the Message records chunk by chunk where rosbags cuts its chunks.

    Each chunk is laid out in a scratch buffer that holds the samples it overlaps (so the
    records stay in cache and memory is bounded by the chunk size).
    """
    prefix = storage.chunk.bio.getvalue()  # the schema and channel records of the first chunk
    plan = _Plan(stamp_ns, fixed, before, after, RECORD_HEAD, len(prefix))
    if not len(plan.stamp):
        return plan  # rosbags writes the pending chunk with the schemas at close
    end = plan.offset + plan.length
    row = np.concatenate([np.concatenate((_record_head(t.connection.id, RECORD_HEAD - 9 + t.size),
                                          t.encoder.template)) for t in fixed]) if fixed else None
    scratch = np.empty(0, np.uint8)
    first, lo, total = 0, 0, len(end)
    while first < total:
        last = min(int(np.searchsorted(end, lo + CHUNK_SIZE, 'right')), total - 1)
        hi = int(end[last])
        ka = int(np.searchsorted(plan.sample_end, lo, 'right'))   # first sample ending after lo
        kb = int(np.searchsorted(plan.sample_start, hi, 'left'))  # samples starting before hi
        base = 0 if lo < len(prefix) else int(plan.sample_start[ka])
        need = int(plan.sample_end[kb - 1]) - base
        if len(scratch) < need:
            scratch = np.empty(max(need, 2 * CHUNK_SIZE), np.uint8)
        if base == 0:
            scratch[:len(prefix)] = np.frombuffer(prefix, np.uint8)
        _lay_out(scratch, base, plan, fixed, row, stamp_ns, ka, kb)
        _write_chunk(storage, scratch[lo - base:hi - base], plan, first, last + 1, lo)
        first, lo = last + 1, hi
    for cid, indices in plan.by_channel.items():
        storage.channel_stats[cid] += len(indices)
    storage.message_start_time = min(storage.message_start_time, int(plan.stamp.min()))
    storage.message_end_time = max(storage.message_end_time, int(plan.stamp.max()))
    chunk = storage.chunk
    storage.chunk = type(chunk)(2**63 - 1, 0, BytesIO(), defaultdict(list))
    return plan


def _lay_out(buf, base, plan, fixed, row, stamp_ns, ka, kb):
    """Write the records of samples ``ka`` to ``kb - 1`` into ``buf`` (stream offset ``base``)."""
    edges = plan.edges
    lo_seg = max(int(np.searchsorted(edges, ka, 'right')) - 1, 0)
    hi_seg = int(np.searchsorted(edges, kb, 'left'))
    for a, b in zip(edges[lo_seg:hi_seg].tolist(), edges[lo_seg + 1:hi_seg + 1].tolist()):
        a, b = max(a, ka), min(b, kb)
        if b <= a or row is None:
            continue
        start = int(plan.row_start[a]) - base
        rows = buf[start:start + (b - a) * plan.row].reshape(b - a, plan.row)
        rows[:] = row
        for topic, col in zip(fixed, plan.columns.tolist()):
            rows[:, col + 15:col + RECORD_HEAD].view('<u8')[:] = stamp_ns[a:b, None]
            topic.fill(rows[:, col + RECORD_HEAD:col + RECORD_HEAD + topic.size], stamp_ns,
                       slice(a, b), template=False)
    ks = plan.variable_sample
    for _, i, off, conn, payload in plan.variable[int(np.searchsorted(ks, ka, 'left')):
                                                  int(np.searchsorted(ks, kb, 'left'))]:
        head = _record_head(conn.id, RECORD_HEAD - 9 + len(payload))
        head[15:31].view('<u8')[:] = plan.stamp[i]
        off -= base
        buf[off:off + RECORD_HEAD] = head
        body = np.frombuffer(payload, np.uint8)
        buf[off + RECORD_HEAD:off + RECORD_HEAD + len(body)] = body


def _record_head(channel, length):
    """Return the 31 header bytes of a Message record (times 0, sequence 0 as rosbags)."""
    head = np.zeros(RECORD_HEAD, np.uint8)
    head[0] = 0x05
    head[1:9].view('<u8')[0] = length
    head[9:11].view('<u2')[0] = channel
    return head


def _write_chunk(storage, records, plan, first, last, lo):
    """
    Write one Chunk with its Message Index records and remember its Chunk Index.

    The layout is that of rosbags' ``McapWriter.close_chunk`` (uncompressed, CRC 0, message
    indexes per channel in order of first appearance in the chunk).
    """
    bio = storage.bio
    stamps = plan.stamp[first:last]
    t0, t1 = int(stamps.min()), int(stamps.max())
    size = len(records)
    head = np.zeros(1, _CHUNK_HEAD)
    head[0] = (0x06, 40 + size, t0, t1, size, 0, 0, size)
    chunk_start = bio.tell()
    bio.write(head.tobytes())
    bio.write(memoryview(records))
    chunk_end = bio.tell()
    present = []  # (first message, channel id, message indices) of each channel in the chunk
    for cid, indices in plan.by_channel.items():
        a, b = np.searchsorted(indices, (first, last))
        if b > a:
            present.append((int(indices[a]), cid, indices[a:b]))
    offsets = []
    for _, cid, sel in sorted(present, key=lambda item: item[0]):
        entries = np.empty((len(sel), 2), '<u8')
        entries[:, 0] = plan.stamp[sel]
        entries[:, 1] = plan.offset[sel] - lo
        idx = np.zeros(1, _INDEX_HEAD)
        idx[0] = (0x07, 6 + entries.nbytes, cid, entries.nbytes)
        offsets.append((cid, bio.tell()))
        bio.write(idx.tobytes())
        bio.write(entries.tobytes())
    rec = BytesIO()
    rec.write(np.array([t0, t1, chunk_start, chunk_end - chunk_start], '<u8').tobytes())
    rec.write(np.array([len(offsets) * 10], '<u4').tobytes())
    for cid, offset in offsets:
        rec.write(np.array([cid], '<u2').tobytes() + np.array([offset], '<u8').tobytes())
    rec.write(np.array([bio.tell() - chunk_end], '<u8').tobytes())
    rec.write(np.array([0], '<u4').tobytes())  # compression ''
    rec.write(np.array([size, size], '<u8').tobytes())
    storage.chunks.append(rec)


def synthetic_recording(duration_s=2.0, rate_hz=10000.0, shadows=('pid',), seed=0):
    """
    Make a ``Recording`` of the beam with random arrays (no simulator).

    Every topic of ``JOINT_LAYOUT`` (the fields it carries random, the others of width 0;
    ``controller/state`` with the beam's state names), one ``controller/shadow/<name>`` per
    shadow law, ``disturbance`` and one ``controller/active_law`` message: with the
    diagnostics, 10 messages per sample with one shadow law.

    Parameters
    ----------
    duration_s : float
        Run length [s].
    rate_hz : float
        Sample rate [Hz].
    shadows : sequence of str
        Shadow law names (one ``controller/shadow/<name>`` topic each).
    seed : int
        Random seed.

    Returns
    -------
    Recording

    """
    from ..recording import JointSeries, Recording
    from ..simulation import state_names
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz))
    stamps = np.arange(n, dtype=np.int64) * int(round(1e9 / rate_hz))
    names = {'coils': ['A1', 'A2'], 'dofs': ['theta'], 'state': state_names('beam')}
    joints = {}
    for topic, (kind, fields) in T.JOINT_LAYOUT.items():
        width = len(names[kind])
        arrays = [rng.standard_normal((n, width if f else 0)) for f in fields]
        joints[T.bag_topic(topic)] = JointSeries(list(names[kind]), stamps, stamps, *arrays,
                                                 frame_id='beam')
    for law in shadows:
        joints[T.bag_topic(T.SHADOW_PREFIX + law)] = JointSeries(
            list(names['coils']), stamps, stamps, np.zeros((n, 0)), np.zeros((n, 0)),
            rng.standard_normal((n, 2)), frame_id='beam')
    custom = {'model': 'beam', 'scenario': 'synthetic', 'rate_hz': float(rate_hz),
              'law_output': 'voltage', 'source': 'synthetic', 'rig': {}}
    wrench = rng.standard_normal((n, 6))
    flags = {flag: np.zeros(n, dtype=bool) for flag in ('fallback', 'touchdown', 'saturated')}
    return Recording(joints=joints, wrenches={T.bag_topic(T.DISTURBANCE): (stamps, wrench)},
                     strings={T.bag_topic(T.ACTIVE_LAW): [(0, 'pid')]}, custom=custom,
                     samples=flags)


def bench_bag_write(duration_s=2.0, rate_hz=10000.0, storages=('mcap', 'sqlite3')):
    """
    Messages per second of ``write_recording`` (bulk) against rosbags' ``Writer.write`` loop.

    The run is the beam (``synthetic_recording``: 10 messages per sample). The baseline is
    rosbags' Writer fed the same ready bytes (read back from the bulk bag) one ``write`` per
    message, open to close; the bulk time is ``write_recording`` open to close, encoding
    included.

    Parameters
    ----------
    duration_s : float
        Run length [s].
    rate_hz : float
        Sample rate [Hz].
    storages : sequence of str
        Storages to measure.

    Returns
    -------
    dict
        ``messages``, ``samples`` and per storage ``<storage>_bulk_msg_s``,
        ``<storage>_rosbags_msg_s`` [messages/s], ``<storage>_ratio`` (bulk / rosbags) and
        ``<storage>_bulk_s`` [s].

    """
    from rosbags.rosbag2 import Reader
    from .writer import open_writer, write_recording
    rec = synthetic_recording(duration_s, rate_hz)
    out = {'samples': len(rec['stamp_ns'])}
    with tempfile.TemporaryDirectory() as tmp:
        write_recording(synthetic_recording(0.01, rate_hz), Path(tmp) / 'warm_up')  # imports
        for storage in storages:
            bag = Path(tmp) / f'bulk_{storage}'
            t0 = time.perf_counter()
            write_recording(rec, bag, storage)
            t_bulk = time.perf_counter() - t0
            with Reader(bag) as reader:
                conns = list(reader.connections)
                messages = [(conn.id, stamp, bytes(data))
                            for conn, stamp, data in reader.messages()]
            t0 = time.perf_counter()
            writer = open_writer(Path(tmp) / f'rosbags_{storage}', storage)
            ours = {c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data,
                                                rihs01=c.digest) for c in conns}
            for cid, stamp, data in messages:
                writer.write(ours[cid], stamp, data)
            writer.close()
            t_ref = time.perf_counter() - t0
            count = len(messages)
            out['messages'] = count
            out[f'{storage}_bulk_s'] = t_bulk
            out[f'{storage}_bulk_msg_s'] = count / t_bulk
            out[f'{storage}_rosbags_msg_s'] = count / t_ref
            out[f'{storage}_ratio'] = t_ref / t_bulk
    return out
