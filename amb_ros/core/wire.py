"""
The loop's messages as bytes: encode and check serialized CDR without message objects.

The nodes publish ready CDR (``Publisher.publish(bytes)``) and take raw subscriptions; a
message object per sample cost more than the whole physics. Every loop topic is a JointState
whose joint names and filled fields are fixed by ``bag.topics.JOINT_LAYOUT`` (the one table of
which quantity travels in which field, shared with the bag writer and reader), a WrenchStamped
or a Clock. A message laid out exactly as this side would write it (same names, frame and
field lengths: what every amb_ros node sends) is checked in place; any other layout (another
frame_id, a foreign publisher) goes through the full decoder, and is accepted when its names
and field lengths are right. That decode is bounded by the topic's layout before anything is
walked: a message longer than any of the layout (``JointWire.limit``: every field filled, a
frame id of ``FRAME_MAX`` bytes) is refused on its length, a name count other than the
layout's before a name is read. ROS-free.
"""

import struct

import numpy as np

from .bag import topics as T
from .bag.cdr import (HEADER, JointStateCodec, WrenchStampedCodec, decode_joint_state,
                      joint_state_layout)

_TIME = struct.Struct('<iI')
FLOAT_MAX = float(np.finfo(float).max)
#: Largest magnitude of a value with no physical bound of its own (finite: no inf, no NaN).
UNBOUNDED = (-FLOAT_MAX, FLOAT_MAX)
#: Longest ``header.frame_id`` of a foreign JointState accepted [bytes].
FRAME_MAX = 256


class BadMessage(ValueError):
    """A message that is rejected (wrong names or length, non-finite, out of range)."""


def stamp_of(data):
    """``header.stamp`` of a serialized stamped message (JointState, WrenchStamped) [ns]."""
    if len(data) < 12:
        raise BadMessage(f'{len(data)} bytes: too short for a stamped message')
    sec, nsec = _TIME.unpack_from(data, 4)
    return sec * 1_000_000_000 + nsec


def _check(values, field, low, high):
    for x in values:
        if not low <= x <= high:  # NaN fails both comparisons
            if x != x or abs(x) > FLOAT_MAX:
                raise BadMessage(f'{field} is not finite')
            raise BadMessage(f'{field} outside [{low:g}, {high:g}]')


class JointWire:
    """
    One loop topic's JointState as bytes: fixed joint names and frame, fields from the table.

    Parameters
    ----------
    topic : str
        Loop topic (a key of ``bag.topics.JOINT_LAYOUT``): which fields carry values.
    names : sequence of str
        Joint names (the coils, the DOFs or the law's state entries), in order.
    frame_id : str
        ``header.frame_id`` written (the rig's name).
    bounds : dict of str to (float, float), optional
        Physical bounds of the values of a field (``position``, ``velocity``, ``effort``);
        every value must be finite in any case. Mutable (``wire.bounds['effort'] = ...``).

    """

    def __init__(self, topic, names, frame_id='', bounds=None):
        _, quantities = T.JOINT_LAYOUT[topic]
        self.topic = topic
        self.names = list(names)
        self.filled = tuple(k for k, q in enumerate(quantities) if q)
        self.bounds = {T.FIELDS[k]: UNBOUNDED for k in self.filled}
        self.bounds.update(bounds or {})
        self.codec = JointStateCodec(self.names, frame_id)
        n = len(self.names)
        blank = [np.zeros(n) if k in self.filled else () for k in range(3)]
        template = self.codec.encode(0, *blank)
        layout = joint_state_layout(template)
        self.size = len(template)
        self.arrays = [(T.FIELDS[k], layout[k][0]) for k in self.filled]
        self.unpack = struct.Struct(f'<{n}d')
        # every byte but the stamp and the values: names, frame, lengths, padding
        cuts = sorted([(0, 4), (4, 12)] + [(off, off + 8 * n) for _, off in self.arrays])
        self.skeleton, end = [], 0
        for start, stop in cuts:
            if start > end:
                self.skeleton.append((end, start, template[end:start]))
            end = stop
        if end < self.size:
            self.skeleton.append((end, self.size, template[end:]))
        full = [np.zeros(n)] * 3
        # the longest message of this layout: every field filled, the longest frame id, the
        # alignment of the arrays at its worst
        self.limit = len(JointStateCodec(self.names, 'x' * FRAME_MAX).encode(0, *full)) + 16

    def encode(self, stamp_ns, *values):
        """
        Serialize one message.

        Parameters
        ----------
        stamp_ns : int
            Sample stamp [ns].
        *values : ndarray of float, shape (len(names),)
            One array per filled field, in field order (position, velocity, effort).

        Returns
        -------
        bytes

        """
        fields = [()] * 3
        for k, array in zip(self.filled, values):
            fields[k] = array
        return self.codec.encode(int(stamp_ns), *fields)

    def decode(self, data):
        """
        Check a serialized message and return its stamp and values.

        Parameters
        ----------
        data : bytes
            The serialized message (encapsulation header included).

        Returns
        -------
        stamp_ns : int
            Its stamp [ns].
        values : list of ndarray, shape (len(names),)
            One array per filled field, in field order.

        Raises
        ------
        BadMessage
            Wrong names or field lengths, a value not finite or outside its bounds.

        """
        if len(data) == self.size and all(data[a:b] == part for a, b, part in self.skeleton):
            out = []
            for field, offset in self.arrays:
                low, high = self.bounds[field]
                values = self.unpack.unpack_from(data, offset)
                _check(values, field, low, high)
                out.append(np.array(values))
            return stamp_of(data), out
        return self._decode_foreign(data)

    def _decode_foreign(self, data):
        """Full decode of a message laid out otherwise (another frame or publisher)."""
        if len(data) > self.limit:
            raise BadMessage(f'{len(data)} bytes: longer than any {self.topic} message of '
                             f'this rig ({self.limit})')
        try:
            stamp, _frame, _names, *arrays = decode_joint_state(data, self.names)
        except ValueError as err:
            raise BadMessage(str(err)) from None
        out = []
        for k in self.filled:
            field, values = T.FIELDS[k], arrays[k]
            if values.size != len(self.names):
                raise BadMessage(f'{field} has {values.size} values, expected '
                                 f'{len(self.names)}')
            low, high = self.bounds[field]
            _check(values.tolist(), field, low, high)
            out.append(values)
        return stamp, out


class WrenchWire:
    """
    ``geometry_msgs/WrenchStamped`` as bytes (force [N], torque [N m]), fixed frame.

    Parameters
    ----------
    frame_id : str
        ``header.frame_id`` written.
    bound : float
        Largest magnitude of a component accepted [N or N m].

    """

    _VALUES = struct.Struct('<6d')

    def __init__(self, frame_id='', bound=FLOAT_MAX):
        self.bound = float(bound)
        self.prefix = WrenchStampedCodec(frame_id).prefix  # frame, padding to the doubles

    def encode(self, stamp_ns, values):
        """Serialize one message; ``values`` = ``[fx, fy, fz, tx, ty, tz]``."""
        stamp_ns = int(stamp_ns)
        return b''.join((HEADER, _TIME.pack(stamp_ns // 1_000_000_000,
                                            stamp_ns % 1_000_000_000),
                         self.prefix, self._VALUES.pack(*values)))

    def decode(self, data):
        """
        Check a serialized WrenchStamped and return its stamp and values.

        Returns
        -------
        stamp_ns : int
        values : ndarray, shape (6,)
            ``[fx, fy, fz, tx, ty, tz]`` [N, N m].

        Raises
        ------
        BadMessage
            Truncated, not finite, or a component beyond ``bound``.

        """
        if len(data) < 16 or data[:2] != HEADER[:2]:
            raise BadMessage('not a little-endian CDR message')
        (length,) = struct.unpack_from('<I', data, 12)
        offset = 16 + length
        offset += (-(offset - 4)) % 8
        if len(data) < offset + 48:
            raise BadMessage(f'{len(data)} bytes: truncated wrench')
        values = self._VALUES.unpack_from(data, offset)
        _check(values, 'wrench', -self.bound, self.bound)
        return stamp_of(data), np.array(values)


class ClockWire:
    """``rosgraph_msgs/Clock`` as bytes (the lockstep plant's sample time)."""

    SIZE = 12

    @staticmethod
    def encode(ns):
        """Serialize a clock of ``ns`` [ns]."""
        ns = int(ns)
        return HEADER + _TIME.pack(ns // 1_000_000_000, ns % 1_000_000_000)

    @staticmethod
    def decode(data):
        """Return the time of a serialized Clock [ns] (raises BadMessage)."""
        if len(data) < ClockWire.SIZE:
            raise BadMessage(f'{len(data)} bytes: too short for a clock')
        return stamp_of(data)
