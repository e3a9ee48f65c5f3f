"""
Read a rosbag2 bag (mcap or sqlite3, ours or any other tool's) into numpy arrays per topic.

JointState topics are decoded with the fast CDR decoder; other types through the Jazzy type
store. Every failure becomes a ``BagError`` with one line that names the problem; topics that
cannot be decoded are skipped and listed, the rest is still read.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from rosbags.rosbag2 import Reader

from . import topics as T
from .cdr import decode_joint_state
from .writer import typestore


class BagError(ValueError):
    """A bag that cannot be read, with a one-line reason."""


@dataclass
class JointSeries:
    """
    A JointState topic as arrays.

    Attributes
    ----------
    names : list of str
        Joint names of the first message.
    stamp_ns, bag_ns : ndarray of int64, shape (n,)
        Header stamps and bag (receive) times [ns].
    position, velocity, effort : ndarray, shape (n, len(names)) or (n, 0)

    """

    names: list
    stamp_ns: np.ndarray
    bag_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    frame_id: str = ''

    def __len__(self):
        return len(self.stamp_ns)


@dataclass
class BagData:
    """Everything read from one bag."""

    path: Path
    joints: dict = field(default_factory=dict)
    wrenches: dict = field(default_factory=dict)
    strings: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    custom: dict = field(default_factory=dict)
    skipped: list = field(default_factory=list)
    storage: str = ''

    def joint(self, topic):
        """Return the JointSeries of ``topic`` (relative or absolute name) or None."""
        return self.joints.get(T.bag_topic(topic))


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
    BagData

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
    data = BagData(path=path, custom=custom, storage=storage)
    wanted = None if topics is None else {T.bag_topic(t) for t in topics}
    store = typestore()
    try:
        with Reader(path) as reader:
            available = {c.topic for c in reader.connections}
            if wanted is not None and wanted - available:
                missing = ', '.join(sorted(wanted - available))
                raise BagError(f'{path}: topic(s) not in the bag: {missing}')
            conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
            raw = {c.topic: [] for c in conns}
            types = {c.topic: c.msgtype for c in conns}
            for conn, stamp, payload in reader.messages(connections=conns):
                raw[conn.topic].append((stamp, bytes(payload)))
    except BagError:
        raise
    except Exception as err:  # rosbags raises several types for damaged files
        raise BagError(f'{path}: cannot read the bag ({type(err).__name__}: '
                       f'{str(err).splitlines()[0] if str(err) else "corrupt"})') from None
    for topic, messages in raw.items():
        data.counts[topic] = len(messages)
        try:
            _decode_topic(data, store, topic, types[topic], messages)
        except (ValueError, KeyError, AssertionError, IndexError) as err:
            data.skipped.append(f'{topic} ({types[topic]}): {err}')
    return data


def _decode_topic(data, store, topic, msgtype, messages):
    if msgtype == T.JOINT_STATE:
        data.joints[topic] = _joint_series(messages)
    elif msgtype == T.WRENCH:
        stamps, values = [], []
        for bag_ns, payload in messages:
            msg = store.deserialize_cdr(payload, msgtype)
            w = msg.wrench
            stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
            values.append((w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z))
        data.wrenches[topic] = (np.array(stamps, dtype=np.int64),
                                np.array(values).reshape(-1, 6))
    elif msgtype == T.STRING:
        data.strings[topic] = [(bag_ns, store.deserialize_cdr(p, msgtype).data)
                               for bag_ns, p in messages]
    elif msgtype not in store.types:
        raise ValueError('message type not in the Jazzy type store')


def _joint_series(messages):
    n = len(messages)
    if n == 0:
        return JointSeries([], np.zeros(0, np.int64), np.zeros(0, np.int64),
                           np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)))
    first = decode_joint_state(messages[0][1])
    names, width = first[2], len(first[2])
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
