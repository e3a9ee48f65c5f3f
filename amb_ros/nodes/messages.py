"""
The loop topics as the nodes see them: their QoS and the byte codecs of their inputs.

The loop topics travel as serialized CDR (``core.wire``): a node encodes what it publishes and
checks what it takes without building message objects.
"""

import os

import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.bag import topics as T
from ..core.wire import JointWire

#: Loop topics: reliable, keep-last ``LOOP_DEPTH``, transient local. The writer's history must
#: cover the recorder's longest stall (a 200 ms pause of a Python process at 500 Hz is 100
#: samples, and keep-last 100 lost samples then; a recorder on SCHED_FIFO beside the loop fell
#: over 1000 samples behind at the start of a lockstep run, and keep-last 1000 lost its first).
#: Transient local hands that history to a reader that matches late: the recorder subscribes
#: with this profile, so it gets the samples of a node it matched after they were sent. The
#: loop nodes' own inputs are volatile (``input_qos``): a restarted node starts from the present
#: sample.
#: ``AMB_LOOP_RELIABILITY=best_effort`` switches the loop topics to best effort, for the
#: measurement of what reliability costs (``amb bench``); reliable is the choice.
_CHOICES = {'reliable': ReliabilityPolicy.RELIABLE, 'best_effort': ReliabilityPolicy.BEST_EFFORT}
_CHOSEN = os.environ.get('AMB_LOOP_RELIABILITY', 'reliable')
if _CHOSEN not in _CHOICES:
    raise ValueError(f'AMB_LOOP_RELIABILITY={_CHOSEN!r}: use reliable or best_effort')
RELIABILITY = _CHOICES[_CHOSEN]
#: Samples a loop writer keeps for a reader that is behind: 10 s at 1 kHz, 1 s at 10 kHz; a
#: transient-local reader that joins late gets this many.
LOOP_DEPTH = 10000
LOOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOOP_DEPTH, reliability=RELIABILITY,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Subscriptions of the loop nodes in lockstep: reliable, every sample in order; shallow, so a
#: node that fell behind works on the newest samples instead of a backlog (deep queues made the
#: realtime loop unstable).
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=RELIABILITY,
                       durability=DurabilityPolicy.VOLATILE)
#: Subscriptions of the loop nodes in realtime: best effort. A realtime law wants the newest
#: sample, not the repair of a lost one. And a reliable volatile reader that joins a deep
#: transient-local writer late (a restarted node) has to walk the writer's whole history first:
#: the writer's first GAP, sent before the reader had matched it, is lost, and the reader then
#: asks for at most 256 sequence numbers per heartbeat, delivering nothing newer meanwhile. A
#: controller restarted beside a 500 Hz plant (history 10000) got its first sample 2-17 s after
#: it matched; a best-effort reader gets the next sample the writer sends.
REALTIME_INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                                reliability=ReliabilityPolicy.BEST_EFFORT,
                                durability=DurabilityPolicy.VOLATILE)

LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def input_qos(timing):
    """Return the QoS of a loop node's inputs in ``timing`` (``lockstep`` or ``realtime``)."""
    return REALTIME_INPUT_QOS if timing == 'realtime' else INPUT_QOS


#: Physical range of a measured air gap [m]: positive, and below a metre on any rig.
GAP_RANGE = (0.0, 1.0)
#: Physical range of a measured gap rate [m/s]: faster than any rotor moves within its
#: clearance (the range of the plant's ``initial_velocity``).
GAP_RATE_RANGE = (-1e4, 1e4)
#: Sensor currents are accepted up to this multiple of the rig's current capacity
#: (``Plant.current_capacity``: every coil at the flux no iron carries, across its widest gap;
#: the margin covers saturated iron, which needs more current for the same flux, and noise).
CURRENT_MARGIN = 10.0


def current_range(plant):
    """Physical range of a measured coil current of ``plant``'s rig [A]."""
    largest = CURRENT_MARGIN * float(np.max(plant.current_capacity()))
    return (-largest, largest)


def sensor_wire(plant):
    """
    Codec of the ``sensors`` topic of ``plant``'s rig: every value physically bounded.

    Gaps within ``GAP_RANGE``, gap rates within ``GAP_RATE_RANGE``, currents within
    ``current_range(plant)``: no accepted sample makes an estimated flux or force that is not
    finite (a current of 1e300 poisoned the blended estimate for seconds).

    Parameters
    ----------
    plant : Plant
        The node's model of the rig (coil names, rig name as frame).

    """
    return JointWire(T.SENSORS, plant.COILS, plant.NAME,
                     {'position': GAP_RANGE, 'velocity': GAP_RATE_RANGE,
                      'effort': current_range(plant)})
