"""
The message table of an mcap file, a chunk at a time: arrays, not a record at a time.

An mcap file is a sequence of records (opcode u8, length u64, body). The messages sit in
chunks, each followed by one Message Index record per channel: the log time and the offset
of every message of that channel in the chunk. So the messages of a chunk are found from the
indexes with a few array operations; the bytes between the indexed messages (the schema and
channel records, in the first chunk) are walked record by record, and they must tile the
chunk exactly, so a message the indexes leave out or an index that points elsewhere than at a
message record is noticed. A chunk without indexes, or whose indexes do not agree with its
records, is walked record by record instead: the result is the same, only slower.

Every length is checked against the bytes that hold it before anything is read at it, and no
record is visited twice: a record that runs past its chunk, a message or channel record too
short for its fields, or a chunk inside a chunk (the format has none) is an ``McapError``
with one line. At the top level a record that runs past the end of the file is a torn tail
(a killed recorder): the file ends there (``McapTable.torn``). Compressed chunks are an
``Unsupported`` (the caller reads such a file with rosbags).
"""

import struct
from dataclasses import dataclass, field

import numpy as np

MAGIC = b'\x89MCAP0\r\n'
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX = 1, 2, 3, 4, 5, 6, 7
MESSAGE_HEAD = 22  # channel u16, sequence u32, log time u64, publish time u64
_HEAD = struct.Struct('<BQ')
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_MSG = struct.Struct('<HIQ')
_CHUNK = struct.Struct('<QQQI')  # start time, end time, uncompressed size, crc


class McapError(ValueError):
    """A damaged mcap file, with a one-line reason."""


class Unsupported(McapError):
    """An mcap file this module does not decode (compressed chunks)."""


class _Fields:
    """Bounded reads of a record's fields: running past the record is an ``McapError``."""

    def __init__(self, view, start, end, what):
        self.view, self.pos, self.end, self.what = view, start, end, what

    def take(self, n):
        if n < 0 or self.pos + n > self.end:
            raise McapError(f'{self.what} record at byte {self.pos} is truncated')
        out = self.view[self.pos:self.pos + n]
        self.pos += n
        return out

    def u16(self):
        return _U16.unpack(self.take(2))[0]

    def u32(self):
        return _U32.unpack(self.take(4))[0]

    def u64(self):
        return _U64.unpack(self.take(8))[0]

    def string(self):
        try:
            return bytes(self.take(self.u32())).decode()
        except UnicodeDecodeError:
            raise McapError(f'{self.what} record: a name is not UTF-8') from None


@dataclass
class McapTable:
    """
    The schemas, channels and messages of one mcap file.

    Attributes
    ----------
    data : ndarray of uint8, shape (file size,)
        The file.
    channels : dict of int to (str, str)
        Channel id -> (topic, message type: the name of its schema).
    metadata : dict of int to dict
        Channel id -> the channel's metadata (``offered_qos_profiles``, ...).
    channel, log_time, start, size : ndarray of int64, shape (m,)
        Per message in file order: channel id, log time [ns], offset of its serialized data
        in ``data`` and its length [bytes].
    torn : bool
        The file ends in the middle of a record (a killed recorder).

    """

    data: np.ndarray
    channels: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    channel: np.ndarray = None
    log_time: np.ndarray = None
    start: np.ndarray = None
    size: np.ndarray = None
    torn: bool = False


class _Collector:
    """Schemas, channels and message arrays as the records are met."""

    def __init__(self, table, view):
        self.table, self.view = table, view
        self.schemas = {}
        self.parts = []   # (channel, log time, start, size) arrays per chunk
        self.single = []  # (channel, log time, start, size) of messages met one by one

    def record(self, opcode, lo, hi, in_chunk):
        """Handle one record of ``view[lo:hi]`` (its body); return False for a message."""
        if opcode == MESSAGE:
            if hi - lo < MESSAGE_HEAD:
                raise McapError(f'message record at byte {lo} is truncated')
            cid, _, log_time = _MSG.unpack_from(self.view, lo)
            self.single.append((cid, log_time, lo + MESSAGE_HEAD, hi - lo - MESSAGE_HEAD))
            return False
        if opcode == SCHEMA:
            body = _Fields(self.view, lo, hi, 'schema')
            sid = body.u16()
            self.schemas[sid] = body.string()
        elif opcode == CHANNEL:
            body = _Fields(self.view, lo, hi, 'channel')
            cid, sid = body.u16(), body.u16()
            topic = body.string()
            body.string()  # message encoding
            entries = _Fields(self.view, 0, 0, 'channel')
            size = body.u32()
            entries.pos, entries.end = body.pos, body.pos + size
            body.take(size)
            meta = {}
            while entries.pos < entries.end:
                key = entries.string()
                meta[key] = entries.string()
            self.table.channels[cid] = (topic, self.schemas.get(sid, ''))
            self.table.metadata[cid] = meta
        elif opcode == CHUNK and in_chunk:
            raise McapError(f'chunk inside a chunk at byte {lo}')
        return True

    def walk(self, lo, hi, what):
        """Handle every record of ``view[lo:hi]``, which they must fill exactly."""
        pos = lo
        while pos < hi:
            if pos + 9 > hi:
                raise McapError(f'{what}: a record header at byte {pos} is truncated')
            opcode, length = _HEAD.unpack_from(self.view, pos)
            if length > hi - pos - 9:
                raise McapError(f'{what}: the record at byte {pos} runs past its end')
            self.record(opcode, pos + 9, pos + 9 + length, True)
            pos += 9 + length

    def finish(self):
        """Set the message arrays of the table, in file order."""
        parts = list(self.parts)
        if self.single:
            parts.append(tuple(np.array(c, np.int64) for c in zip(*self.single)))
        if not parts:
            parts = [tuple(np.zeros(0, np.int64) for _ in range(4))]
        channel, log_time, start, size = (np.concatenate([p[k] for p in parts])
                                          for k in range(4))
        order = np.argsort(start, kind='stable')
        t = self.table
        t.channel, t.log_time, t.start, t.size = (channel[order], log_time[order],
                                                  start[order], size[order])


def _gather(data, at, width, dtype):
    """Read the ``width``-byte little-endian values of ``data`` at the offsets ``at``."""
    idx = at[:, None] + np.arange(width)
    return data[idx].view(dtype)[:, 0].astype(np.int64)


def _indexed(col, data, lo, hi, indexes):
    """
    Collect the messages of the chunk records ``data[lo:hi]`` from its Message Indexes.

    Returns False (nothing collected) when the indexes do not describe the records exactly:
    the caller walks the chunk instead.
    """
    view = col.view
    entries = []
    for ilo, ihi in indexes:
        body = _Fields(view, ilo, ihi, 'message index')
        body.u16()
        count = body.u32()
        body.take(count)
        if count % 16:
            return False
        entries.append(np.frombuffer(view, '<u8', count // 8, ilo + 6).reshape(-1, 2))
    if not entries:
        return False
    offsets = np.concatenate(entries)[:, 1]
    size = hi - lo
    if not len(offsets) or size < 9 + MESSAGE_HEAD or offsets.max() > size - 9 - MESSAGE_HEAD:
        return False
    off = np.sort(offsets.astype(np.int64)) + lo
    if np.any(data[off] != MESSAGE):
        return False
    length = _gather(data, off + 1, 8, '<u8')
    if np.any(length < MESSAGE_HEAD) or np.any(length > hi - off - 9):
        return False
    end = off + 9 + length
    if np.any(off[1:] < end[:-1]):
        return False  # overlapping or repeated entries
    # The bytes between the messages: whole records, none of them a message.
    starts = np.concatenate(([lo], end))
    stops = np.concatenate((off, [hi]))
    singles = len(col.single)
    try:
        for a, b in zip(starts[starts < stops].tolist(), stops[starts < stops].tolist()):
            col.walk(a, b, 'chunk')
    except McapError:
        del col.single[singles:]
        return False  # the walk of the whole chunk says what is wrong
    if len(col.single) != singles:
        del col.single[singles:]
        return False  # a message the indexes leave out
    col.parts.append((_gather(data, off + 9, 2, '<u2'), _gather(data, off + 15, 8, '<u8'),
                      off + 9 + MESSAGE_HEAD, length - MESSAGE_HEAD))
    return True


def read_mcap(data):
    """
    Build the message table of an mcap file.

    Parameters
    ----------
    data : bytes
        The whole file.

    Returns
    -------
    McapTable

    Raises
    ------
    McapError
        Not an mcap file, or a damaged record (one line, with its byte offset).
    Unsupported
        Compressed chunks.

    """
    if not data.startswith(MAGIC):
        raise McapError('not an mcap file')
    view = memoryview(data)
    arr = np.frombuffer(data, np.uint8)
    table = McapTable(arr)
    col = _Collector(table, view)
    chunks = []  # (records start, records end, [(index body start, end)])
    pos, n = len(MAGIC), len(data)
    while pos < n:
        if pos + 9 > n:
            table.torn = True
            break
        opcode, length = _HEAD.unpack_from(view, pos)
        lo, hi = pos + 9, pos + 9 + length
        if length > n - lo:
            table.torn = True  # a torn record: the file ends here
            break
        if opcode == CHUNK:
            body = _Fields(view, lo, hi, 'chunk')
            _CHUNK.unpack(body.take(_CHUNK.size))
            if body.string():
                raise Unsupported('compressed chunks')
            size = body.u64()
            body.take(size)
            chunks.append((body.pos - size, body.pos, []))
        elif opcode == MESSAGE_INDEX and chunks:
            chunks[-1][2].append((lo, hi))
        elif opcode == FOOTER:
            break
        else:
            col.record(opcode, lo, hi, False)
        pos = hi
    for lo, hi, indexes in chunks:
        if not _indexed(col, arr, lo, hi, indexes):
            col.walk(lo, hi, 'chunk')
    col.finish()
    return table
