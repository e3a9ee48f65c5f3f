"""
``amb bench --only sweep``: ``amb sweep`` on Dask against the same runs in one plain loop.

The work is a 20 x 20 grid over ``controller.pid.omega`` and ``controller.pid.zeta`` of
``beam_pid``, 0.5 s per point, no bags (10 x 10 with ``--quick``). The baseline is the limit
of the same work: the same point function (``sweep.point.run_point``: the core's simulator and
metrics) called for every point one after another in this process, with no Dask. Beside it
the sweep runs on a ``LocalCluster`` of one worker and of two, each with a 2-point sweep timed
right after it, whose time is the cluster's start-up and the first points' imports; the
per-point ratio and the scaling are given with that start-up removed and as the whole run.
Last, the whole ``amb sweep`` command as a user times it.
"""

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..core.scenario import Scenario
from .sweep import axes as ax
from .sweep.command import run
from .sweep.point import Job, run_point

SCENARIO = 'beam_pid'
DURATION = 0.5


def grid_axes(side):
    """Return the bench's two axes, ``side`` values each."""
    return [ax.parse_range(f'controller.pid.omega=80:400:{side}'),
            ax.parse_range(f'controller.pid.zeta=0.4:1.5:{side}')]


def _spec(scenario, plan):
    return {'scenario': scenario.name, 'data': scenario.data, 'plan': plan,
            'duration': DURATION, 'saturation_limit': 0.2, 'sensitivity': '', 'bags': False}


def baseline_s(scenario, plan):
    """Seconds for every point of ``plan`` through ``run_point`` in this process."""
    job = Job(scenario.name, scenario.data, DURATION)
    start = time.perf_counter()
    for index, point in enumerate(plan.points()):
        run_point(job, index, ax.overrides(plan, point))
    return time.perf_counter() - start


def sweep_s(scenario, plan, workers):
    """Seconds of the sweep (``sweep.command.run``, a new LocalCluster) in a new folder."""
    from .sweep.store import write_spec
    args = argparse.Namespace(workers=workers, scheduler=None, json=False, plot=False)
    spec = _spec(scenario, plan)
    with tempfile.TemporaryDirectory() as folder:
        write_spec(Path(folder), spec)
        start = time.perf_counter()
        run(spec, Path(folder), args, quiet=True)
        return time.perf_counter() - start


def command_s(side, workers):
    """Wall seconds of the whole ``amb sweep`` command of the bench grid."""
    with tempfile.TemporaryDirectory() as folder:
        argv = [sys.executable, '-m', 'amb_ros.tools.cli', 'sweep', SCENARIO,
                '--duration', str(DURATION), '--workers', str(workers),
                '--out', str(Path(folder) / 'sweep')]
        argv += ['--range', f'controller.pid.omega=80:400:{side}',
                 '--range', f'controller.pid.zeta=0.4:1.5:{side}']
        start = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - start


def bench_sweep(quick):
    """Print the sweep's cost against the plain loop, and its scaling to two workers."""
    side = 10 if quick else 20
    scenario = Scenario.load(SCENARIO)
    plan = ax.Plan(grid_axes(side))
    small = ax.Plan([ax.parse_grid('controller.pid.omega=150.0,160.0')])
    points = len(plan.points())
    print(f'\n## sweep: {points}-point grid of {SCENARIO}, {DURATION} s per point, no bags')
    run_point(Job(scenario.name, scenario.data, DURATION), 0, [])  # kernels loaded
    base = baseline_s(scenario, plan)
    print(f'plain loop in one process (baseline): {base:7.2f} s  '
          f'({base / points * 1e3:.1f} ms per point)')
    print(f'{"workers":>8s} {"sweep s":>8s} {"2-point s":>10s} {"net s":>7s} '
          f'{"/ base":>7s} {"net / base":>11s} {"scaling":>8s}')
    net = {}
    for workers in (1, 2):
        whole = sweep_s(scenario, plan, workers)
        startup = sweep_s(scenario, small, workers)
        net[workers] = whole - startup
        scaling = f'{net[2] / net[1]:8.3f}' if workers == 2 else f'{"-":>8s}'
        print(f'{workers:8d} {whole:8.2f} {startup:10.2f} {net[workers]:7.2f} '
              f'{whole / base:7.3f} {net[workers] / base:11.3f} {scaling}')
    print('net: the sweep minus the 2-point sweep timed beside it (cluster start-up, '
          'imports); scaling: net of 2 workers over net of 1')
    for workers in (1, 2):
        print(f'whole command, amb sweep --workers {workers}: {command_s(side, workers):.2f} s')
