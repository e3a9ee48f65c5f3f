"""
``container``: several amb_ros nodes in one process, on one executor (composition).

``container flux_estimator controller --ros-args --params-file <scenario>.yaml`` runs the named
nodes (any of the rig's five and the ``player``; the rig's five when none is named) as a ROS 2
component container would: each keeps its name, namespace, parameters (the
params file's section for its name) and topics; they share one process, one DDS participant
and one executor, and their loop messages to each other are delivered in process
(``intraprocess``): the publisher calls the subscriber's callback with the serialized bytes,
no DDS in between, and DDS carries a message only to a reader outside the process (a
recorder or a controller elsewhere, a user's ``ros2 topic echo``). The trade is isolation:
one GIL (the nodes take turns on one core), and a crash ends them all. ``amb run --compose``
runs the whole rig in one; separate processes stay the default and ``ros2 run amb_ros
<node>`` keeps working for each. ``AMB_INTRAPROCESS=off`` sends every message through DDS
(for the measurement of what in-process delivery saves, ``amb bench``).
"""

import os
import sys

from . import intraprocess
from .controller import ControllerNode
from .disturbance import DisturbanceNode
from .flux_estimator import FluxEstimatorNode
from .lifecycle import run_node
from .plant import PlantNode
from .player import PlayerNode
from .recorder import RecorderNode

#: The nodes a container can hold, in the order they are built (the plant and a player last:
#: their peers are then in the graph) and closed in reverse (the recorder last). Named none,
#: it holds the rig (every node but the player).
NODES = {'recorder': RecorderNode, 'flux_estimator': FluxEstimatorNode,
         'controller': ControllerNode, 'disturbance': DisturbanceNode, 'plant': PlantNode,
         'player': PlayerNode}


def main(args=None):
    """Run the nodes named before ``--ros-args`` (all of them when none is named)."""
    argv = list(sys.argv[1:] if args is None else args)
    cut = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    names = argv[:cut]
    unknown = [n for n in names if n not in NODES]
    if unknown:
        print(f'container: error: unknown node(s) {", ".join(unknown)}; valid: '
              f'{", ".join(NODES)}', file=sys.stderr)
        return 2
    chosen = [cls for name, cls in NODES.items()
              if name in names or (not names and name != 'player')]
    if os.environ.get('AMB_INTRAPROCESS', 'on') != 'off':
        intraprocess.enable()
    return run_node(chosen, argv, kernels=True)


if __name__ == '__main__':
    raise SystemExit(main())
