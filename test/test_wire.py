"""
The loop's byte codecs (``core.wire``, ``core.bag.cdr``) against foreign and hostile messages.

A foreign JointState (another frame id, another publisher) is decoded in full, but that decode
is bounded by the topic's layout before anything is walked: a name count of 2^32 - 1, a message
of megabytes, names that are not the rig's are refused on a few bytes, whatever follows.
"""

import struct

import numpy as np
import pytest

from amb_ros.core.bag import topics as T
from amb_ros.core.bag.cdr import HEADER, JointStateCodec, decode_joint_state
from amb_ros.core.wire import FRAME_MAX, BadMessage, JointWire

COILS = ('A1', 'A2')


def hostile(count, size, frame=b''):
    """Return a JointState whose name count is ``count``, padded with zeros to ``size`` bytes."""
    text = frame + b'\x00'
    head = HEADER + struct.pack('<iI', 1, 0) + struct.pack('<I', len(text)) + text
    head += b'\x00' * (-(len(head) - 4) % 4)
    head += struct.pack('<I', count)
    return head + b'\x00' * max(0, size - len(head))


class Walks:
    """Count the 4-byte counts the decoder reads (a deterministic measure of its work)."""

    def __init__(self, monkeypatch):
        import amb_ros.core.bag.cdr as cdr
        self.real, self.count = cdr._U32, 0
        monkeypatch.setattr(cdr, '_U32', self)

    def unpack_from(self, buf, offset=0):
        self.count += 1
        return self.real.unpack_from(buf, offset)

    def pack(self, value):
        return self.real.pack(value)


@pytest.mark.parametrize('count, size', [(0xFFFFFFFF, 4 << 20), (0xFFFFFFFF, 64), (2**20, 1 << 22),
                                         (3, 1 << 22), (1000, 8000)])
def test_a_foreign_joint_state_is_refused_before_its_names_are_walked(monkeypatch, count, size):
    """
    A name count of 2^32 - 1 followed by 4 MB of zeros, and variants of that class.

    Before: every name was read in Python before they were compared with the rig's coils
    (0.8 s per 4 MB, growing with the size: the watchdog tripped). Now the count and the size
    are checked against the layout first: a handful of reads, whatever the message.
    """
    wire = JointWire(T.SENSORS, COILS, 'beam')
    walks = Walks(monkeypatch)
    with pytest.raises(BadMessage):
        wire.decode(hostile(count, size))
    assert walks.count <= 2 * len(COILS) + 8


def test_the_generic_decoder_refuses_a_count_the_bytes_cannot_hold():
    """Without a layout (the bag reader), a count beyond the bytes left is refused at once."""
    with pytest.raises(ValueError, match='names'):
        decode_joint_state(hostile(0xFFFFFFFF, 4096))


def test_a_foreign_layout_of_the_right_names_is_still_accepted():
    """Another frame id (up to ``FRAME_MAX``), every field filled: decoded and checked."""
    wire = JointWire(T.SENSORS, COILS, 'beam')
    values = [np.array([5e-4, 6e-4]), np.array([0.1, -0.1]), np.array([1.0, 2.0])]
    for frame in ('', 'other', 'f' * FRAME_MAX):
        data = JointStateCodec(COILS, frame).encode(7, *values)
        stamp, out = wire.decode(data)
        assert stamp == 7 and all(np.array_equal(a, b) for a, b in zip(out, values))
    too_long = JointStateCodec(COILS, 'f' * (FRAME_MAX + 64)).encode(7, *values)
    with pytest.raises(BadMessage, match='longer than'):
        wire.decode(too_long)


@pytest.mark.parametrize('names', [('A2', 'A1'), ('A1',), ('A1', 'A2', 'A3'), ('A1', 'x' * 500)])
def test_other_names_are_refused(names):
    wire = JointWire(T.SENSORS, COILS, 'beam')
    data = JointStateCodec(names, 'other').encode(7, *[np.ones(len(names))] * 3)
    with pytest.raises(BadMessage):
        wire.decode(data)
