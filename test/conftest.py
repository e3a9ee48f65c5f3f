"""
Shared fixtures: scenario runs are cached per session (they are the slow part).

The ``network`` marker is enforced: a test without it that starts a ROS node (in this process
or as a child), ``amb run`` or a Dask cluster fails and says to mark it, so that
``pytest -m "not network"`` really leaves every such test out.
"""

import functools
import multiprocessing.process
import subprocess

import pytest

from amb_ros.core.scenario import Scenario
from amb_ros.nodes import EXECUTABLES
from amb_ros.core.simulation import simulate


#: The network test modules of the second worker (``-n 2 --dist loadgroup``), the rest on the
#: first: two halves of about equal time (the per-module times of the stress runs' reports).
#: A module stays whole on one worker, in order: its module-scoped networks, its domains.
SECOND_HALF = ('test_shutdown', 'test_hardening_params', 'test_network_realtime',
               'test_param_client', 'test_startup_conventions', 'test_sweep_cluster',
               'test_bag_conventions', 'test_sensitivity_network', 'test_transport_floor',
               'test_hardening_nodes')


def pytest_collection_modifyitems(items):
    """Put the network tests in two groups, each on its own worker, each module whole."""
    for item in items:
        if item.get_closest_marker('network') is not None:
            half = 'b' if item.module.__name__.rsplit('.', 1)[-1] in SECOND_HALF else 'a'
            item.add_marker(pytest.mark.xdist_group(f'network_{half}'))


@pytest.fixture(scope='session', autouse=True)
def compiled_kernels():
    """Compile (or load) the core's kernels once, before any test starts a node."""
    from amb_ros.core.warmup import compile_kernels
    compile_kernels()


@functools.lru_cache(maxsize=None)
def _run(name, duration, overrides):
    scenario = Scenario.load(name).override(list(overrides))
    return simulate(scenario, duration)


@pytest.fixture(scope='session')
def run_scenario():
    """Run a scenario (name, duration=None, *overrides), cached per session."""
    def run(name, duration=None, *overrides):
        return _run(name, duration, tuple(overrides))
    return run


#: Executables and modules that start ROS nodes.
NODE_PROGRAMS = EXECUTABLES + ('colcon', 'dask', 'dask-scheduler', 'dask-worker')
NODE_MODULES = ('amb_ros.nodes.', 'amb_ros.tools.echo_chain', 'amb_ros.tools.transport_floor')
#: ``amb`` subcommands that start ROS nodes (or a Dask cluster: ``sweep``).
NETWORK_COMMANDS = ('run', 'param', 'bench', 'sweep')


def _starts_nodes(argv):
    """Tell whether a child command line starts ROS nodes (or a Dask cluster, or netns)."""
    words = [str(a) for a in (argv if isinstance(argv, (list, tuple)) else str(argv).split())]
    if not words:
        return False
    if '--ros-args' in words or words[:2] == ['ip', 'netns']:
        return True
    if words[0].rsplit('/', 1)[-1] in NODE_PROGRAMS:
        return True
    if any(w.startswith(NODE_MODULES) for w in words):
        return True
    amb = [k for k, w in enumerate(words) if w.endswith('/amb') or w == 'amb'
           or w == 'amb_ros.tools.cli']
    return any(k + 1 < len(words) and words[k + 1] in NETWORK_COMMANDS for k in amb)


@pytest.fixture(autouse=True)
def network_guard(request, monkeypatch):
    """Fail a test not marked ``network`` that starts ROS nodes."""
    if request.node.get_closest_marker('network') is not None:
        return
    import rclpy
    original = subprocess.Popen

    class GuardedPopen(original):
        def __init__(self, args, *more, **options):
            if _starts_nodes(args):
                raise AssertionError(f'{request.node.nodeid} starts ROS nodes ({args!r}): '
                                     'mark it @pytest.mark.network')
            super().__init__(args, *more, **options)

    def refuse(*args, **kwargs):
        raise AssertionError(f'{request.node.nodeid} joins a ROS graph (rclpy.init): mark it '
                             '@pytest.mark.network')

    def refuse_process(self):
        raise AssertionError(f'{request.node.nodeid} starts a process (multiprocessing, e.g. '
                             'a Dask LocalCluster): mark it @pytest.mark.network')

    monkeypatch.setattr(subprocess, 'Popen', GuardedPopen)
    monkeypatch.setattr(rclpy, 'init', refuse)
    monkeypatch.setattr(multiprocessing.process.BaseProcess, 'start', refuse_process)
