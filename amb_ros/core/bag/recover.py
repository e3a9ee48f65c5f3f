"""
Recover an mcap bag whose recorder was killed (``kill -9``): no footer, no metadata.yaml.

rosbags' mcap writer collects messages in chunks of 1 MiB and writes each chunk whole, with
the schemas and channels in the chunk open when they were added. After a kill the file holds
the header and every chunk completed so far; this module reads those records in order until
the file ends (a torn chunk is dropped) and writes them into a complete bag. So a killed mcap
recording loses at most its last 1 MiB. A split recording (``<bag>_0.mcap``,
``<bag>_1.mcap``, ...: the files before the last one complete) is recovered file after file
into one bag; each topic keeps its recorded ``offered_qos_profiles``. (rosbags' sqlite3
writer commits only at close: a killed sqlite3 recording loses everything; use mcap for long
runs.)
"""

import struct
from pathlib import Path

from .writer import open_writer, typestore

MAGIC = b'\x89MCAP0\r\n'
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')


class _Buffer:
    def __init__(self, data):
        self.data, self.pos = memoryview(data), 0

    def take(self, n):
        if self.pos + n > len(self.data):
            raise EOFError
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def u16(self):
        return _U16.unpack(self.take(2))[0]

    def u32(self):
        return _U32.unpack(self.take(4))[0]

    def u64(self):
        return _U64.unpack(self.take(8))[0]

    def string(self):
        return bytes(self.take(self.u32())).decode()

    def done(self):
        return self.pos >= len(self.data)


_HEAD = struct.Struct('<BQ')
_MSG = struct.Struct('<HIQ')


def _records(data, start, end):
    """Yield ``(opcode, start, end)`` of each complete record in ``data[start:end]``."""
    pos = start
    while pos + 9 <= end:
        opcode, length = _HEAD.unpack_from(data, pos)
        body = pos + 9
        if body + length > end:  # a torn record: the file ends here
            return
        yield opcode, body, body + length
        pos = body + length


def read_mcap_records(path, channel_metadata=None):
    """
    Read the schemas, channels and messages of a (possibly truncated) rosbags mcap file.

    Parameters
    ----------
    path : str or Path
        The mcap file.
    channel_metadata : dict, optional
        Filled with channel id -> the channel's metadata (``offered_qos_profiles``,
        ``topic_type_hash``: str to str).

    Returns
    -------
    channels : dict of int to (str, str)
        Channel id -> (topic, message type).
    messages : list of (int, int, bytes)
        ``(channel id, log time [ns], serialized message)`` in file order.

    """
    data = Path(path).read_bytes()
    if not data.startswith(MAGIC):
        raise ValueError(f'{path}: not an mcap file')
    view = memoryview(data)
    schemas, channels, messages = {}, {}, []

    def visit(start, end):
        for opcode, lo, hi in _records(view, start, end):
            if opcode == 0x05:    # message: channel u16, sequence u32, log time u64, ...
                cid, _, log_time = _MSG.unpack_from(view, lo)
                messages.append((cid, log_time, view[lo + 22:hi]))
            elif opcode == 0x06:  # chunk: times, size, crc, compression, records
                body = _Buffer(view[lo:hi])
                body.u64(), body.u64(), body.u64(), body.u32()
                if body.string():
                    raise ValueError('compressed chunks are not recovered')
                size = body.u64()
                if lo + body.pos + size <= hi:
                    visit(lo + body.pos, lo + body.pos + size)
            elif opcode == 0x03:  # schema
                body = _Buffer(view[lo:hi])
                sid = body.u16()
                schemas[sid] = body.string()
            elif opcode == 0x04:  # channel
                body = _Buffer(view[lo:hi])
                cid, sid = body.u16(), body.u16()
                channels[cid] = (body.string(), schemas.get(sid, ''))
                if channel_metadata is not None:
                    body.string()  # message encoding
                    entries = _Buffer(body.take(body.u32()))
                    channel_metadata[cid] = {}
                    while not entries.done():
                        key = entries.string()
                        channel_metadata[cid][key] = entries.string()

    visit(len(MAGIC), len(data))
    return channels, messages


def _index(path):
    """Order of a storage file in its bag: the ``_<n>`` of ``<bag>_<n>.mcap`` (else -1)."""
    tail = path.stem.rpartition('_')[2]
    return (int(tail) if tail.isdigit() else -1, path.name)


def recover(bag, out=None):
    """
    Rebuild a complete bag from the mcap file(s) of a killed recording.

    Parameters
    ----------
    bag : str or Path
        The bag folder (with its ``.mcap`` files and no metadata).
    out : str or Path, optional
        New bag folder (default ``<bag>_recovered``).

    Returns
    -------
    Path
        The recovered bag.
    int
        Messages recovered.

    """
    from rosbags.rosbag2.metadata import parse_qos
    bag = Path(bag)
    files = sorted(bag.glob('*.mcap'), key=_index)
    if not files:
        raise ValueError(f'{bag}: no mcap file to recover')
    out = Path(out) if out else bag.parent / f'{bag.name}_recovered'
    store = typestore()
    writer = open_writer(out)
    count = 0
    try:
        conns = {}  # (topic, type) -> connection of the new bag
        for path in files:
            meta = {}
            channels, messages = read_mcap_records(path, meta)
            ours = {}
            for cid, (topic, msgtype) in channels.items():
                if msgtype not in store.types:
                    continue
                if (topic, msgtype) not in conns:
                    try:
                        qos = parse_qos(meta.get(cid, {}).get('offered_qos_profiles', ''))
                    except Exception:  # noqa: B902 - a damaged QoS text: record none
                        qos = []
                    conns[topic, msgtype] = writer.add_connection(
                        topic, msgtype, typestore=store, offered_qos_profiles=qos)
                ours[cid] = conns[topic, msgtype]
            for cid, stamp, payload in messages:
                if cid in ours:
                    writer.write(ours[cid], stamp, payload)
                    count += 1
    finally:
        writer.close()
    return out, count
