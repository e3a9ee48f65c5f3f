"""
The loop topics as the nodes see them: their QoS and the byte codecs of their inputs.

The loop topics travel as serialized CDR (``core.wire``): a node encodes what it publishes and
checks what it takes without building message objects.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.bag import topics as T
from ..core.wire import JointWire

#: Loop topics: reliable, keep-last 1000. A lockstep loop has one sample in flight; in realtime
#: the writer's history must cover the recorder's longest stall (a 200 ms pause of a Python
#: process at 500 Hz is 100 samples, and keep-last 100 lost samples then).
LOOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: Subscriptions of the loop nodes: shallow, so a node that fell behind works on the newest
#: samples instead of a backlog (deep queues made the realtime loop unstable).
INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                       reliability=ReliabilityPolicy.RELIABLE,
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
