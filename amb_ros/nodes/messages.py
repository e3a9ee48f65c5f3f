"""
The loop topics as the nodes see them: their QoS and the byte codecs of their inputs.

The loop topics travel as serialized CDR (``core.wire``): a node encodes what it publishes and
checks what it takes without building message objects.
"""

import os

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.bag import topics as T
from ..core.wire import JointWire

#: Loop topics: reliable, keep-last ``LOOP_DEPTH``, transient local. The writer's history must
#: cover the recorder's longest stall (a 200 ms pause of a Python process at 500 Hz is 100
#: samples, and keep-last 100 lost samples then; a recorder on SCHED_FIFO beside the loop fell
#: over 1000 samples behind at the start of a lockstep run, and keep-last 1000 lost its first).
#: Transient local hands that history to a reader that matches late: the recorder subscribes
#: with this profile, so it gets the samples of a node it matched after they were sent. The
#: loop nodes' own inputs are volatile (``INPUT_QOS``): a restarted node starts from the present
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
#: Subscriptions of the loop nodes: shallow, so a node that fell behind works on the newest
#: samples instead of a backlog (deep queues made the realtime loop unstable).
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=RELIABILITY,
                       durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Physical range of a measured air gap [m]: positive, and below a metre on any rig.
GAP_RANGE = (0.0, 1.0)


def sensor_wire(plant):
    """
    Codec of the ``sensors`` topic of ``plant``'s rig: gaps within ``GAP_RANGE``, all finite.

    Parameters
    ----------
    plant : Plant
        The node's model of the rig (coil names, rig name as frame).

    """
    return JointWire(T.SENSORS, plant.COILS, plant.NAME, {'position': GAP_RANGE})
