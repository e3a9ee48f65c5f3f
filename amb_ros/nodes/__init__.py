"""The ROS 2 nodes: thin adapters over ``amb_ros.core`` (one module per executable)."""

import os
import signal
import sys

#: The one list of the package's node executables (``setup.py`` installs them, ``amb run`` and the
#: tests start them): one per rig node (``core.scenario.NODES``), the player and the container.
EXECUTABLES = ('plant', 'controller', 'flux_estimator', 'disturbance', 'recorder', 'player',
               'container')
#: SIGINT/SIGTERM that arrived while a node executable was still importing (``run_node`` then
#: ends it cleanly); a signal during the imports was otherwise a traceback, or lost when a
#: library swallowed the KeyboardInterrupt.
early_signals = []


def _remember(signum, frame):
    early_signals.append(signum)


if os.path.splitext(os.path.basename(sys.argv[0] if sys.argv else ''))[0] in EXECUTABLES:
    for _sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_sig, _remember)
