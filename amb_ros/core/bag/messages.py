"""
The messages of one topic as arrays: bag times and where each message's bytes are.

``Messages`` is what the bag reader hands to the topic decoders. A topic read from mcap chunks
points into the file's bytes (no copy per message); one read through rosbags holds the bytes
it was given. ``block`` gives all messages of one length as one ``(n, length)`` uint8 array,
which the decoders read column by column.
"""

import numpy as np


class Messages:
    """
    The messages of one topic, in file order.

    Parameters
    ----------
    parts : list of (ndarray, ndarray, ndarray, ndarray)
        Per storage file: its bytes (uint8, shape (file size,)), and per message of the topic
        the bag time [ns], the offset of its serialized data and its length [bytes] (int64,
        shape (m,) each).

    """

    def __init__(self, parts):
        self.parts = [p for p in parts if len(p[1])]

    @classmethod
    def from_list(cls, items):
        """Build from ``[(bag time [ns], bytes)]``."""
        payloads = [bytes(p) for _, p in items]
        sizes = np.array([len(p) for p in payloads], np.int64)
        start = np.concatenate(([0], np.cumsum(sizes)[:-1])).astype(np.int64)
        data = np.frombuffer(b''.join(payloads), np.uint8)
        return cls([(data, np.array([b for b, _ in items], np.int64), start, sizes)])

    def __len__(self):
        return sum(len(p[1]) for p in self.parts)

    @property
    def bag_ns(self):
        """Bag time of every message [ns], shape (n,)."""
        return _concat([p[1] for p in self.parts])

    @property
    def sizes(self):
        """Length of every message [bytes], shape (n,)."""
        return _concat([p[3] for p in self.parts])

    def __iter__(self):
        """Yield ``(bag time [ns], memoryview of the bytes)`` per message."""
        for data, bag, start, size in self.parts:
            view = memoryview(data)
            for b, s, n in zip(bag.tolist(), start.tolist(), size.tolist()):
                yield b, view[s:s + n]

    def block(self):
        """
        All messages as rows of one array, when they have one length.

        Returns
        -------
        ndarray of uint8, shape (n, length), or None
            A copy; None when the lengths differ (or there are no messages).

        """
        sizes = self.sizes
        if not len(sizes) or np.any(sizes != sizes[0]):
            return None
        width = int(sizes[0])
        return np.concatenate([_rows(data, start, width) for data, _, start, _ in self.parts])


def _concat(arrays):
    return np.concatenate(arrays) if arrays else np.zeros(0, np.int64)


def _rows(data, start, width):
    """
    Copy ``data[start[k]:start[k] + width]`` for every k into an ``(m, width)`` array.

    Messages of one topic follow each other at a constant stride over long runs (one record
    of each topic per sample), broken at chunk boundaries and by the odd message of another
    topic; each run is copied as one strided view, the rest gathered by index.
    """
    m = len(start)
    out = np.empty((m, width), np.uint8)
    if m == 0 or width == 0:
        return out
    step = np.diff(start)
    breaks = np.flatnonzero(step[1:] != step[:-1]) + 1 if m > 2 else np.zeros(0, np.int64)
    if len(breaks) > m // 16:
        out[:] = data[start[:, None] + np.arange(width)]
        return out
    edges = np.concatenate(([0], breaks, [m]))
    for a, b in zip(edges[:-1].tolist(), edges[1:].tolist()):
        stride = int(step[a]) if b - a > 1 else width
        first = int(start[a])
        view = np.lib.stride_tricks.as_strided(data[first:], (b - a, width), (stride, 1),
                                               writeable=False)
        out[a:b] = view
    return out
