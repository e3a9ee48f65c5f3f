"""
Fast CDR (little endian) encoding and decoding of ``sensor_msgs/msg/JointState``.

The loop's topics are JointState messages with fixed names, so everything but the stamp and the
three float arrays is precomputed; the bytes are identical to rosbags' ``serialize_cdr`` (a
test checks it) and about five times faster, which is what lets ``amb sim`` write its bag at
the loop rate. Alignment is relative to the payload after the 4-byte encapsulation header.
"""

import struct

import numpy as np

HEADER = b'\x00\x01\x00\x00'  # CDR_LE encapsulation
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')
_ZEROS = tuple(b'\x00' * k for k in range(8))


def _pad(offset, align):
    return (-offset) % align


def _string(text, offset):
    """Bytes of a CDR string starting at ``offset`` (alignment padding included)."""
    data = text.encode() + b'\x00'
    pad = b'\x00' * _pad(offset, 4)
    return pad + _U32.pack(len(data)) + data


class JointStateCodec:
    """
    Encoder/decoder of JointState messages with fixed ``frame_id`` and ``name``.

    Parameters
    ----------
    names : sequence of str
        Joint (coil or DOF) names.
    frame_id : str
        ``header.frame_id``.

    """

    def __init__(self, names, frame_id=''):
        self.names = tuple(names)
        self.frame_id = frame_id
        offset = 8
        head = _string(frame_id, offset)
        offset += len(head)
        body = b'\x00' * _pad(offset, 4) + _U32.pack(len(self.names))
        offset += len(body)
        for name in self.names:
            chunk = _string(name, offset)
            body += chunk
            offset += len(chunk)
        self.prefix = head + body  # after the stamp
        self.offset = offset       # payload offset where ``position`` starts

    def encode(self, stamp_ns, position=(), velocity=(), effort=()):
        """
        Serialize one message.

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp`` [ns].
        position, velocity, effort : array_like of float
            The three arrays (each empty or as long as ``names``).

        Returns
        -------
        bytes

        """
        parts = [HEADER, _TIME.pack(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000),
                 self.prefix]
        offset = self.offset
        for values in (position, velocity, effort):
            n = len(values)
            pad = (-offset) & 3
            parts.append(_ZEROS[pad] + _U32.pack(n))
            offset += pad + 4
            if n:
                pad = (-offset) & 7
                data = (values.tobytes() if isinstance(values, np.ndarray)
                        and values.dtype == np.float64 else np.asarray(values, '<f8').tobytes())
                parts.append(_ZEROS[pad] + data)
                offset += pad + 8 * n
        return b''.join(parts)


def decode_joint_state(data, names=None):
    """
    Decode a CDR JointState without the typestore.

    Every count is checked before what it counts is walked: a name count larger than the
    bytes left could hold is refused at once, and with ``names`` given, a count other than
    ``len(names)`` is refused before any name is read and the names are compared as they are
    read, so the work is bounded by the expected layout, not by the message.

    Parameters
    ----------
    data : bytes or memoryview
        The serialized message, encapsulation header included.
    names : sequence of str, optional
        The joint names expected (in order); any other names raise ValueError.

    Returns
    -------
    stamp_ns : int
    frame_id : str
    names : list of str
    position, velocity, effort : ndarray of float

    Raises
    ------
    ValueError
        If the bytes are truncated or not little-endian CDR, or the names are not ``names``.

    """
    try:
        return _decode(memoryview(data), names)
    except struct.error as err:
        raise ValueError(f'truncated message: {err}') from None


def _walk(payload, expected=None):
    """
    Frame id, names and array layout of a JointState payload (after the 4-byte header).

    Parameters
    ----------
    payload : memoryview
        The payload.
    expected : sequence of str, optional
        The names it must carry (checked as they are read; see ``decode_joint_state``).

    Returns
    -------
    frame_id : str
    names : list of str
    layout : list of (int, int)
        ``(offset in the payload, count)`` of position, velocity and effort.

    """
    def read_string(offset):
        offset += _pad(offset, 4)
        (n,) = _U32.unpack_from(payload, offset)
        start = offset + 4
        if start + n > len(payload):
            raise ValueError('truncated string')
        return bytes(payload[start:start + n - 1]).decode(), start + n

    frame_id, offset = read_string(8)
    offset += _pad(offset, 4)
    (count,) = _U32.unpack_from(payload, offset)
    offset += 4
    if count > (len(payload) - offset) // 4:  # each name takes at least its 4-byte length
        raise ValueError(f'truncated message: {count} names in {len(payload)} bytes')
    if expected is not None and count != len(expected):
        raise ValueError(f'{count} names, expected {len(expected)}')
    names = []
    for k in range(count):
        name, offset = read_string(offset)
        if expected is not None and name != expected[k]:
            raise ValueError(f'name {k} is {name[:64]!r}, expected {expected[k]!r}')
        names.append(name)
    layout = []
    for _ in range(3):
        offset += _pad(offset, 4)
        (n,) = _U32.unpack_from(payload, offset)
        offset += 4
        if n:
            offset += _pad(offset, 8)
            if offset + 8 * n > len(payload):
                raise ValueError('truncated array')
        layout.append((offset, n))
        offset += 8 * n
    return frame_id, names, layout


def joint_state_layout(data):
    """
    Byte offsets of the three float arrays of a serialized JointState.

    Returns
    -------
    list of (int, int)
        ``(offset, count)`` of position, velocity and effort, from the start of ``data``
        (encapsulation header included).

    """
    return [(offset + 4, n) for offset, n in _walk(memoryview(data)[4:])[2]]


def _decode(buf, expected=None):
    if len(buf) < 16 or bytes(buf[:2]) != b'\x00\x01':
        raise ValueError('not a little-endian CDR message')
    payload = buf[4:]
    sec, nsec = _TIME.unpack_from(payload, 0)
    frame_id, names, layout = _walk(payload, expected)
    arrays = [np.frombuffer(payload, '<f8', n, offset).copy() if n else np.zeros(0)
              for offset, n in layout]
    return sec * 1_000_000_000 + nsec, frame_id, names, arrays[0], arrays[1], arrays[2]


class WrenchStampedCodec:
    """Encoder of ``geometry_msgs/msg/WrenchStamped`` with a fixed ``frame_id``."""

    def __init__(self, frame_id=''):
        head = _string(frame_id, 8)
        offset = 8 + len(head)
        self.prefix = head + b'\x00' * _pad(offset, 8)

    def encode(self, stamp_ns, force, torque):
        """Serialize one message (force [N], torque [N m], each of length 3)."""
        values = np.concatenate((np.asarray(force, '<f8'), np.asarray(torque, '<f8')))
        return b''.join((HEADER, _TIME.pack(int(stamp_ns // 1_000_000_000),
                                            int(stamp_ns % 1_000_000_000)),
                         self.prefix, values.astype('<f8').tobytes()))
