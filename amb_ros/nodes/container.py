"""
``container``: several amb_ros nodes in one process, on one executor (composition).

``container flux_estimator controller --ros-args --params-file <scenario>.yaml`` runs the named
nodes as a ROS 2 component container would: each keeps its name, namespace, parameters (the
params file's section for its name) and topics; they share one process, one DDS participant
and one executor, so their messages to each other skip the process boundary. The trade is
isolation: one GIL (the nodes take turns on one core), and a crash ends them all. ``amb run
--compose`` starts one for the estimator, controller and disturbance; separate processes stay
the default and ``ros2 run amb_ros <node>`` keeps working for each.
"""

import sys

from .controller import ControllerNode
from .disturbance import DisturbanceNode
from .flux_estimator import FluxEstimatorNode
from .lifecycle import run_node
from .plant import PlantNode
from .recorder import RecorderNode

#: The nodes a container can hold, in the order they are built (the plant last: its peers are
#: then in the graph) and closed in reverse (the plant first, the recorder last).
NODES = {'recorder': RecorderNode, 'flux_estimator': FluxEstimatorNode,
         'controller': ControllerNode, 'disturbance': DisturbanceNode, 'plant': PlantNode}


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
    chosen = [cls for name, cls in NODES.items() if name in names or not names]
    return run_node(chosen, argv, kernels=True)


if __name__ == '__main__':
    raise SystemExit(main())
