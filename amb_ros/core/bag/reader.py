"""
Read a rosbag2 bag (mcap or sqlite3, ours or any other tool's) into a ``Recording``.

JointState topics are decoded with the fast CDR decoder; other types through the Jazzy type
store. Every failure becomes a ``BagError`` with one line that names the problem; topics that
cannot be decoded are skipped and listed, the rest is still read.
"""

import json
from pathlib import Path

import numpy as np
import yaml
from rosbags.rosbag2 import Reader

from . import topics as T
from .cdr import decode_joint_state, joint_state_layout
from .writer import typestore
from ..recording import JointSeries, Recording


class BagError(ValueError):
    """A bag that cannot be read, with a one-line reason."""


def _metadata(path):
    meta = path / 'metadata.yaml'
    if not meta.is_file():
        if any(path.glob('*.mcap')):
            raise BagError(f'{path}: no metadata.yaml (a killed recording?); '
                           f'"amb recover {path}" rebuilds it from the mcap file')
        raise BagError(f'{path}: not a rosbag2 bag (no metadata.yaml)')
    try:
        info = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information']
    except (yaml.YAMLError, KeyError, TypeError) as err:
        raise BagError(f'{path}: metadata.yaml is not rosbag2 metadata ({err})') from None
    storage = info.get('storage_identifier', '')
    if storage not in ('mcap', 'sqlite3'):
        raise BagError(f'{path}: unknown storage {storage!r} (mcap and sqlite3 are read)')
    custom = {}
    for key, value in (info.get('custom_data') or {}).items():
        if key.startswith('amb_ros.'):
            try:
                custom[key[8:]] = json.loads(value)
            except (TypeError, ValueError):
                custom[key[8:]] = value
    return storage, custom


def read_bag(path, topics=None):
    """
    Read a bag.

    Parameters
    ----------
    path : str or Path
        Bag folder.
    topics : iterable of str, optional
        Topics to read (default: all).

    Returns
    -------
    Recording
        ``path``, ``joints``, ``wrenches``, ``strings``, ``counts``, ``custom`` (the
        ``amb_ros.*`` custom data), ``skipped`` and ``storage``; no per-sample flags.

    Raises
    ------
    BagError
        Missing path, not a bag, unknown storage, corrupt file, or a requested topic that is
        not in the bag.

    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or folder')
    if not path.is_dir():
        raise BagError(f'{path}: not a bag folder')
    storage, custom = _metadata(path)
    data = Recording(path=path, custom=custom, storage=storage)
    wanted = None if topics is None else {T.bag_topic(t) for t in topics}
    store = typestore()
    try:
        raw, types = _read_fast(path) if storage == 'mcap' else _read_rosbags(path)
    except BagError:
        raise
    except Exception as err:  # rosbags raises several types for damaged files
        raise BagError(f'{path}: cannot read the bag ({type(err).__name__}: '
                       f'{str(err).splitlines()[0] if str(err) else "corrupt"})') from None
    if wanted is not None:
        missing = wanted - set(raw)
        if missing:
            raise BagError(f'{path}: topic(s) not in the bag: {", ".join(sorted(missing))}')
        raw = {t: m for t, m in raw.items() if t in wanted}
    listed = _listed_count(path)
    found = sum(len(m) for m in raw.values())
    if topics is None and listed is not None and found < listed:
        data.skipped.append(f'file truncated: {found} of the {listed} messages readable')
    for topic, messages in raw.items():
        data.counts[topic] = len(messages)
        try:
            _decode_topic(data, store, topic, types[topic], messages)
        except (ValueError, KeyError, AssertionError, IndexError) as err:
            data.skipped.append(f'{topic} ({types[topic]}): {err}')
    return data


def _listed_count(path):
    """Message count the metadata promises (None if it says nothing)."""
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    return info.get('message_count')


def _read_rosbags(path):
    """Messages per topic ``[(bag time, bytes)]`` and types, through rosbags' Reader."""
    with Reader(path) as reader:
        raw = {c.topic: [] for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, stamp, payload in reader.messages():
            raw[conn.topic].append((stamp, bytes(payload)))
    return raw, types


def _read_fast(path):
    """
    Read the same from the mcap files directly (rosbags' uncompressed mcap layout).

    About eight times faster than rosbags' Reader, which merges the topics by time; per topic
    the file order is the time order. Falls back to rosbags for anything else.
    """
    from .recover import read_mcap_records
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    if info.get('compression_format') or not info.get('relative_file_paths'):
        return _read_rosbags(path)
    raw, types = {}, {}
    for name in info['relative_file_paths']:
        try:
            channels, messages = read_mcap_records(path / name)
        except ValueError:
            return _read_rosbags(path)
        for topic, msgtype in channels.values():
            raw.setdefault(topic, [])
            types[topic] = msgtype
        for cid, stamp, payload in messages:
            raw[channels[cid][0]].append((stamp, payload))
    return raw, types


def _decode_topic(data, store, topic, msgtype, messages):
    if msgtype == T.JOINT_STATE:
        data.joints[topic] = _joint_series(messages)
    elif msgtype == T.WRENCH:
        data.wrenches[topic] = _wrench_series(store, messages)
    elif msgtype == T.STRING:
        data.strings[topic] = [(bag_ns, store.deserialize_cdr(bytes(p), msgtype).data)
                               for bag_ns, p in messages]
    elif msgtype not in store.types:
        raise ValueError('message type not in the Jazzy type store')


def _wrench_series(store, messages):
    """Stamps [ns] and ``(n, 6)`` force/torque of a WrenchStamped topic."""
    n = len(messages)
    if n and all(len(p) == len(messages[0][1]) for _, p in messages):
        size = len(messages[0][1])  # fixed frame_id: the six doubles end every message
        raw = np.frombuffer(b''.join(p for _, p in messages), np.uint8).reshape(n, size)
        stamps = (raw[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64) * 1_000_000_000
                  + raw[:, 8:12].copy().view('<u4')[:, 0])
        return stamps, raw[:, size - 48:].copy().view('<f8').reshape(n, 6)
    stamps, values = [], []
    for _, payload in messages:
        msg = store.deserialize_cdr(bytes(payload), T.WRENCH)
        w = msg.wrench
        stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        values.append((w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z))
    return np.array(stamps, dtype=np.int64), np.array(values).reshape(-1, 6)


def _joint_series(messages):
    n = len(messages)
    if n == 0:
        return JointSeries([], np.zeros(0, np.int64), np.zeros(0, np.int64),
                           np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)))
    first = decode_joint_state(messages[0][1])
    names, width = first[2], len(first[2])
    size = len(messages[0][1])
    if all(len(payload) == size for _, payload in messages):
        # Fixed names: every message has the same layout; decode all at once.
        raw = np.frombuffer(b''.join(p for _, p in messages), np.uint8).reshape(n, size)
        stamps = (raw[:, 4:8].copy().view('<i4')[:, 0].astype(np.int64) * 1_000_000_000
                  + raw[:, 8:12].copy().view('<u4')[:, 0])
        arrays = []
        for offset, count in joint_state_layout(messages[0][1]):
            block = raw[:, offset:offset + 8 * count].copy()
            arrays.append(block.view('<f8').reshape(n, count))
        bag = np.array([b for b, _ in messages], dtype=np.int64)
        return JointSeries(names, stamps, bag, *arrays, frame_id=first[1])
    stamps = np.zeros(n, dtype=np.int64)
    bag = np.zeros(n, dtype=np.int64)
    arrays = [np.zeros((n, len(first[k]))) for k in (3, 4, 5)]
    for i, (bag_ns, payload) in enumerate(messages):
        stamp, _, _, pos, vel, eff = decode_joint_state(payload)
        stamps[i] = stamp
        bag[i] = bag_ns
        for arr, values in zip(arrays, (pos, vel, eff)):
            if arr.shape[1] and len(values) == arr.shape[1]:
                arr[i] = values
            elif arr.shape[1]:
                raise ValueError(f'message {i} has {len(values)} values, expected {width}')
    return JointSeries(names, stamps, bag, *arrays, frame_id=first[1])
