"""
``amb bench --only sweep``: ``amb sweep`` on Dask against the same runs in one plain loop.

The work is a 20 x 20 grid over ``controller.pid.omega`` and ``controller.pid.zeta`` of
``beam_pid``, 0.5 s per point, no bags (10 x 10 with ``--quick``). The baseline is the limit
of the same work: the same point function (``sweep.point.run_point``: the core's simulator and
metrics) called for every point one after another in a new Python process that imports no
Dask (``python -m amb_ros.tools.bench_sweep SIDE``; timed inside, after its first point). Beside it
the sweep runs on a ``LocalCluster`` of one worker and of two, each after a 2-point sweep on
a new cluster of as many workers, whose time is the cluster's start-up and the first points'
kernel loading (one untimed 2-point sweep first: this process's imports of Dask); the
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
REPEATS = 2  # every time is the best of this many runs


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
    run_point(job, 0, [])  # the kernels loaded
    start = time.perf_counter()
    for index, point in enumerate(plan.points()):
        run_point(job, index, ax.overrides(plan, point))
    return time.perf_counter() - start


def plain_loop_s(side):
    """
    Time the bench grid in a new Python process that imports no Dask (the limit).

    Returns
    -------
    (float, float)
        Seconds of the loop (timed inside, kernels loaded) and of the whole process.

    """
    start = time.perf_counter()
    out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.bench_sweep', str(side)],
                         check=True, capture_output=True, text=True)
    return float(out.stdout.split()[-1]), time.perf_counter() - start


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
        argv += [word for axis in grid_axes(side) for word in ('--range', axis.text)]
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
    sweep_s(scenario, small, 1)  # this process's first cluster imports distributed: untimed
    times = {}  # the rounds interleave the baseline and the sweeps: a drift hits all alike
    for _ in range(REPEATS):
        for key, plan_of, workers in (('base', plan, 0), ('small1', small, 1),
                                      ('whole1', plan, 1), ('small2', small, 2),
                                      ('whole2', plan, 2)):
            if not workers:
                took, process = plain_loop_s(side)
                times['process'] = min(times.get('process', process), process)
            else:
                took = sweep_s(scenario, plan_of, workers)
            times[key] = min(times.get(key, took), took)
    base = times['base']
    print(f'best of {REPEATS} interleaved rounds each')
    print(f'plain loop in a new process, no Dask (baseline): {base:7.2f} s  '
          f'({base / points * 1e3:.1f} ms per point)')
    print(f'{"workers":>8s} {"sweep s":>8s} {"2-point s":>10s} {"net s":>7s} '
          f'{"/ base":>7s} {"net / base":>11s} {"scaling":>8s}')
    net = {}
    for workers in (1, 2):
        whole, startup = times[f'whole{workers}'], times[f'small{workers}']
        net[workers] = whole - startup
        scaling = f'{net[2] / net[1]:8.3f}' if workers == 2 else f'{"-":>8s}'
        print(f'{workers:8d} {whole:8.2f} {startup:10.2f} {net[workers]:7.2f} '
              f'{whole / base:7.3f} {net[workers] / base:11.3f} {scaling}')
    print('net: the sweep minus the 2-point sweep timed beside it (cluster start-up, '
          'imports); scaling: net of 2 workers over net of 1')
    process = times['process']
    print(f'whole process, the plain loop (python -m amb_ros.tools.bench_sweep): '
          f'{process:.2f} s')
    for workers in (1, 2):
        best = min(command_s(side, workers) for _ in range(REPEATS))
        print(f'whole command, amb sweep --workers {workers}: {best:.2f} s '
              f'({best / process:.3f} of the plain loop\'s process)')


if __name__ == '__main__':  # the baseline's process: python -m amb_ros.tools.bench_sweep SIDE
    print(baseline_s(Scenario.load(SCENARIO), ax.Plan(grid_axes(int(sys.argv[1])))))
