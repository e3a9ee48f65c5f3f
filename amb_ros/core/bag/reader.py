"""
Read a rosbag2 bag (mcap or sqlite3, ours or any other tool's) into a ``Recording``.

An mcap bag is read a chunk at a time (``mcap_chunks``): each topic's messages become one
table of offsets into the file, and a topic whose messages all share one layout byte for byte
(every topic of an ``amb`` bag) is decoded column by column, at the speed of the disk. Other
layouts are decoded message by message (JointState with the fast CDR decoder, the rest through
the Jazzy type store); compressed mcap files and sqlite3 bags are read through rosbags. Every
failure becomes a ``BagError`` with one line that names the problem; topics that cannot be
decoded are skipped and listed, the rest is still read. A split bag (several storage files in
one folder, listed in its metadata.yaml) reads as one. Only regular files inside the bag
folder are read (``files``).

A bag recorded in a namespace (``recorder`` under ``-r __ns:=/rig1`` records
``/rig1/sensors``, ``/rig1/voltage``, ...) has its loop topics found as well: when the bag has
no ``/sensors`` but one namespace holds loop topics, that namespace prefix is taken off every
topic under it (``/rig1/sensors`` is read as ``/sensors``, ``/rig1/clock`` as ``/clock``) and
named in ``custom['namespace']``; ``/diagnostics`` and ``/parameter_events`` stay as they are.
With several such namespaces (one bag of several rigs) ``namespace`` picks one.
"""

import json
from collections import Counter

import numpy as np

from . import topics as T
from .cdr import decode_joint_state, joint_state_layout
from .errors import BagError
from .files import bag_folder, read_file, read_metadata
from .messages import Messages
from ..recording import JointSeries, Recording

__all__ = ['BagError', 'bag_folder', 'loop_namespaces', 'read_bag', 'strip_namespace']


#: Loop topics that mark a namespace as a rig's (relative names).
_ANCHORS = (T.SENSORS, T.VOLTAGE, T.FLUX, T.TRUTH_ROTOR)


def loop_namespaces(topics):
    """
    Namespaces of the loop topics in a list of bag topic names.

    Returns
    -------
    list of str
        ``''`` when ``/sensors`` (or another anchor loop topic) is at the root, then each
        ``/<ns>`` that holds ``/<ns>/sensors`` (or another anchor), sorted.

    """
    found = set()
    for topic in topics:
        for name in _ANCHORS:
            if topic.endswith('/' + name):
                found.add(topic[:-len(name) - 1])
    return sorted(found)


def strip_namespace(raw, types, namespace):
    """Take ``namespace`` off the topics under it (not where the stripped name exists)."""
    prefix = namespace.rstrip('/') + '/'
    out_raw, out_types = {}, {}
    for topic, messages in raw.items():
        name = topic
        if topic.startswith(prefix):
            name = '/' + topic[len(prefix):]
            if name in raw:
                name = topic
        out_raw[name], out_types[name] = messages, types[topic]
    return out_raw, out_types


def read_bag(path, topics=None, namespace=None):
    """
    Read a bag.

    Parameters
    ----------
    path : str or Path
        Bag folder.
    topics : iterable of str, optional
        Topics to read (default: all), without the namespace of a namespaced bag.
    namespace : str, optional
        The rig's namespace to read in a bag of several (``/rig1``); by default the one
        namespace of the loop topics, if there is one and ``/sensors`` is not at the root.

    Returns
    -------
    Recording
        ``path``, ``joints``, ``wrenches``, ``strings``, ``counts``, ``custom`` (the
        ``amb_ros.*`` custom data, plus ``namespace`` when one was taken off), ``skipped``
        and ``storage``; no per-sample flags.

    Raises
    ------
    BagError
        Missing path, not a bag, unknown storage, corrupt file, a requested topic or
        namespace that is not in the bag.

    """
    meta = read_metadata(path)
    path = meta.folder
    data = Recording(path=path, custom=meta.custom, storage=meta.storage)
    wanted = None if topics is None else {T.bag_topic(t) for t in topics}
    try:
        raw, types = _read_storage(meta)
    except BagError:
        raise
    except Exception as err:  # rosbags raises several types for damaged files
        raise BagError(f'{path}: cannot read the bag ({type(err).__name__}: '
                       f'{str(err).splitlines()[0] if str(err) else "corrupt"})') from None
    spaces = loop_namespaces(raw)
    if namespace is not None:
        namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
        if namespace not in spaces:
            raise BagError(f'{path}: no loop topics in namespace {namespace or "/"} '
                           f'(found: {", ".join(s or "/" for s in spaces) or "none"})')
    elif len(spaces) == 1:
        namespace = spaces[0]
    if namespace:
        raw, types = strip_namespace(raw, types, namespace)
        data.custom['namespace'] = namespace
    if wanted is not None:
        missing = wanted - set(raw)
        if missing:
            raise BagError(f'{path}: topic(s) not in the bag: {", ".join(sorted(missing))}')
        raw = {t: m for t, m in raw.items() if t in wanted}
    listed = meta.message_count
    found = sum(len(m) for m in raw.values())
    if topics is None and listed is not None and found < listed:
        data.skipped.append(f'file truncated: {found} of the {listed} messages readable')
    store = _Store()
    for topic, messages in raw.items():
        data.counts[topic] = len(messages)
        try:
            dropped = _decode_topic(data, store, topic, types[topic], messages)
        except (ValueError, KeyError, AssertionError, IndexError) as err:
            data.skipped.append(f'{topic} ({types[topic]}): {err}')
            continue
        if dropped:
            why = ', '.join(f'{count} {reason}' for reason, count in sorted(dropped.items()))
            data.skipped.append(f'{topic}: {sum(dropped.values())} of {len(messages)} '
                                f'messages left out ({why})')
    return data


class _Store:
    """The Jazzy type store, imported on first use (most topics of a bag do not need it)."""

    def __getattr__(self, name):
        from .writer import typestore
        store = self.__dict__.setdefault('store', typestore())
        return getattr(store, name)


def _read_storage(meta):
    """Messages per topic (``Messages``) and the topic types, from the bag's storage files."""
    if meta.storage != 'mcap' or meta.compression or not meta.files:
        return _read_rosbags(meta.folder)
    from .mcap_chunks import McapError, Unsupported, read_mcap
    parts, types = {}, {}
    for name in meta.files:
        try:
            table = read_mcap(read_file(meta.folder, name))
        except Unsupported:
            return _read_rosbags(meta.folder)
        except McapError as err:
            raise BagError(f'{meta.folder}: {name}: {err}') from None
        for topic, msgtype in table.channels.values():
            parts.setdefault(topic, [])
            types[topic] = msgtype
        order = np.argsort(table.channel, kind='stable')  # file order within each channel
        ids, first = np.unique(table.channel[order], return_index=True)
        for cid, rows in zip(ids.tolist(), np.split(order, first[1:])):
            if cid in table.channels:
                parts[table.channels[cid][0]].append(
                    (table.data, table.log_time[rows], table.start[rows], table.size[rows]))
    return {t: Messages(p) for t, p in parts.items()}, types


def _read_rosbags(path):
    """Messages per topic (``Messages``) and types, through rosbags' Reader."""
    from rosbags.rosbag2 import Reader
    with Reader(path) as reader:
        raw = {c.topic: [] for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, stamp, payload in reader.messages():
            raw[conn.topic].append((stamp, bytes(payload)))
    return {t: Messages.from_list(m) for t, m in raw.items()}, types


def _decode_topic(data, store, topic, msgtype, messages):
    """
    Decode one topic into ``data``; return the messages left out per reason.

    JointState, WrenchStamped and String topics become arrays and strings; ``/diagnostics``
    and ``/parameter_events`` become JSON texts in ``data.strings`` (``diagnostic_events``,
    ``parameter_event``), the other types of the type store are counted only.
    """
    if msgtype == T.JOINT_STATE:
        data.joints[topic], dropped = _joint_series(messages)
        return dropped
    if msgtype == T.WRENCH:
        data.wrenches[topic] = _wrench_series(store, messages)
        return {}
    convert = {T.STRING: lambda m: m.data, T.DIAGNOSTICS: diagnostic_events,
               T.PARAMETER_EVENT: parameter_event}.get(msgtype)
    if convert is not None:
        texts, dropped = [], {}
        for bag_ns, payload in messages:
            try:
                texts.append((bag_ns, convert(store.deserialize_cdr(bytes(payload), msgtype))))
            except Exception as err:  # noqa: B902 - rosbags raises several types
                reason = type(err).__name__
                dropped[reason] = dropped.get(reason, 0) + 1
        data.strings[topic] = texts
        return dropped
    if msgtype not in store.types:
        raise ValueError('message type not in the Jazzy type store')
    return {}


PARAMETER_VALUES = {1: 'bool_value', 2: 'integer_value', 3: 'double_value', 4: 'string_value',
                    5: 'byte_array_value', 6: 'bool_array_value', 7: 'integer_array_value',
                    8: 'double_array_value', 9: 'string_array_value'}


def parameter_event(msg):
    """
    JSON text of a ``rcl_interfaces/ParameterEvent``: the node, its new and changed values.

    Returns
    -------
    str
        ``{"node": ..., "new": {name: value}, "changed": {name: value}}``.

    """
    def values(params):
        out = {}
        for param in params:
            field = PARAMETER_VALUES.get(int(param.value.type))
            value = getattr(param.value, field) if field else None
            out[param.name] = value.tolist() if hasattr(value, 'tolist') else value
        return out

    return json.dumps({'node': msg.node, 'new': values(msg.new_parameters),
                       'changed': values(msg.changed_parameters)})


def diagnostic_events(msg):
    """
    JSON text of a ``diagnostic_msgs/DiagnosticArray``: per status name, level, message, values.

    Returns
    -------
    str
        ``[{"name", "level", "message", "values": {key: value}}]``.

    """
    return json.dumps([{'name': s.name, 'level': int(s.level), 'message': s.message,
                        'values': {kv.key: kv.value for kv in s.values}} for s in msg.status])


def _stamps(raw):
    """``header.stamp`` [ns] of the rows of an ``(n, length)`` block of messages."""
    return (raw[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64) * 1_000_000_000
            + raw[:, 8:12].copy().view('<u4')[:, 0])


def _wrench_series(store, messages):
    """Stamps [ns] and ``(n, 6)`` force/torque of a WrenchStamped topic."""
    raw = messages.block()
    if raw is not None and raw.shape[1] >= 68 and bytes(raw[0, :2]) == b'\x00\x01':
        # one length: one frame_id length, so the six doubles end every message
        return _stamps(raw), raw[:, -48:].copy().view('<f8').reshape(len(raw), 6)
    stamps, values = [], []
    for _, payload in messages:
        msg = store.deserialize_cdr(bytes(payload), T.WRENCH)
        w = msg.wrench
        stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        values.append((w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z))
    return np.array(stamps, dtype=np.int64), np.array(values).reshape(-1, 6)


def _joint_series(messages):
    """
    Decode a JointState topic into a ``JointSeries``, keeping its valid messages.

    The topic's layout is that of most of its messages (names and array lengths; a message
    of another tool on the same topic, or a damaged one, does not decide it). Messages that
    cannot be decoded or have another layout are left out.

    Parameters
    ----------
    messages : Messages
        Bag times and CDR bytes of the topic's messages.

    Returns
    -------
    series : JointSeries
        The kept messages, in file order.
    dropped : dict of str to int
        Messages left out per reason (empty when all were kept).

    """
    n = len(messages)
    if n == 0:
        return _empty_series(), {}
    fast = _fixed_layout(messages)
    if fast is not None:
        return fast, {}
    decoded, dropped = [], {}
    for bag_ns, payload in messages:
        try:
            stamp, frame, names, pos, vel, eff = decode_joint_state(payload)
        except (ValueError, UnicodeDecodeError) as err:
            reason = str(err).split(':')[0]
            dropped[reason] = dropped.get(reason, 0) + 1
            decoded.append(None)
            continue
        width = len(names)
        if any(len(a) not in (0, width) for a in (pos, vel, eff)):
            dropped['arrays of another length than the names'] = dropped.get(
                'arrays of another length than the names', 0) + 1
            decoded.append(None)
            continue
        key = (tuple(names), len(pos) > 0, len(vel) > 0, len(eff) > 0)
        decoded.append((key, bag_ns, stamp, frame, pos, vel, eff))
    keys = Counter(d[0] for d in decoded if d is not None)
    if not keys:
        raise ValueError(f'none of the {n} messages decodes ({", ".join(sorted(dropped))})')
    key = keys.most_common(1)[0][0]
    kept = [d for d in decoded if d is not None and d[0] == key]
    others = sum(1 for d in decoded if d is not None and d[0] != key)
    if others:
        dropped['other joint names or fields'] = others
    names = list(key[0])
    frames = Counter(d[3] for d in kept)
    arrays = [np.array([d[4 + f] for d in kept]).reshape(len(kept), -1 if key[1 + f] else 0)
              for f in range(3)]
    return JointSeries(names, np.array([d[2] for d in kept], dtype=np.int64),
                       np.array([d[1] for d in kept], dtype=np.int64), *arrays,
                       frame_id=frames.most_common(1)[0][0]), dropped


def _empty_series():
    return JointSeries([], np.zeros(0, np.int64), np.zeros(0, np.int64),
                       np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)))


def _fixed_layout(messages):
    """
    Decode all messages at once when they share one layout byte for byte (None otherwise).

    Every byte outside the stamp and the three float arrays (frame id, names, counts) must be
    the first message's, so no message of another layout is read with the wrong offsets.
    """
    raw = messages.block()
    if raw is None:
        return None
    first_bytes = raw[0].tobytes()
    try:
        first = decode_joint_state(first_bytes)
        layout = joint_state_layout(first_bytes)
    except (ValueError, UnicodeDecodeError):
        return None
    n, size = raw.shape
    fixed = np.ones(size, bool)
    fixed[4:12] = False  # the stamp
    for offset, count in layout:
        fixed[offset:offset + 8 * count] = False
    for lo, hi in _runs(fixed):
        if not np.array_equal(raw[:, lo:hi], np.broadcast_to(raw[0, lo:hi], (n, hi - lo))):
            return None
    arrays = [raw[:, offset:offset + 8 * count].copy().view('<f8').reshape(n, count)
              for offset, count in layout]
    return JointSeries(first[2], _stamps(raw), messages.bag_ns, *arrays, frame_id=first[1])


def _runs(mask):
    """``(start, stop)`` of each run of True in a boolean array."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))
