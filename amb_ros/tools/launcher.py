"""
``amb run``: every node of a scenario as its own process, recorded, stopped in order.

Each process is exactly the executable ``ros2 run amb_ros <name>`` starts, with the scenario
as its params file, on an isolated ROS domain (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``).
Stop order: plant, disturbance, controller, flux estimator, recorder (the recorder last, so it
keeps every message), each with SIGINT and a bounded wait.
"""

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from ..core.scenario import Scenario

START_ORDER = ('recorder', 'controller', 'flux_estimator', 'disturbance', 'plant')
STOP_ORDER = ('plant', 'disturbance', 'controller', 'flux_estimator', 'recorder')


def executable(name):
    """Command that starts node ``name`` as ``ros2 run amb_ros <name>`` would."""
    here = Path(sys.executable).parent
    for candidate in (here / name, shutil.which(name)):
        if candidate and Path(candidate).is_file():
            return [str(candidate)]
    return [sys.executable, '-m', f'amb_ros.nodes.{name}']


def isolated_env(domain=None):
    """Environment of the child processes: own ROS domain, discovery on localhost only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain if domain is not None else random.randint(100, 200))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def params_file(scenario, timing, duration, bag, storage):
    """
    Write the scenario (overrides applied) as a ROS params file for this run.

    Returns
    -------
    Path
        A temporary YAML file.

    """
    data = {k: {'ros__parameters': dict(v.get('ros__parameters', {}))}
            for k, v in scenario.data.items()}
    shared = data.setdefault('/**', {'ros__parameters': {}})['ros__parameters']
    shared['timing'] = timing
    shared.pop('run_duration', None)
    rate = scenario.rate_hz()
    plant = data.setdefault('plant', {'ros__parameters': {}})['ros__parameters']
    plant['expected_subscribers'] = 3
    plant['wait_for_disturbance'] = True
    if timing == 'lockstep':
        plant['run_steps'] = int(round(duration * rate))
        for node in ('flux_estimator', 'controller', 'disturbance', 'recorder'):
            data.setdefault(node, {'ros__parameters': {}})['ros__parameters'][
                'use_sim_time'] = True
    recorder = data.setdefault('recorder', {'ros__parameters': {}})['ros__parameters']
    recorder.update(path=str(bag), storage=storage)
    handle = tempfile.NamedTemporaryFile('w', suffix='.yaml', prefix='amb_run_', delete=False)
    yaml.safe_dump(data, handle, default_flow_style=None)
    handle.close()
    return Path(handle.name)


def stop(process, timeout=5.0):
    """SIGINT, a bounded wait, then SIGKILL; return the exit code."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


def annotate_bag(bag, scenario, timing, overrides=()):
    """Add the run's model, scenario, timing, rig, supply and overrides to the custom data."""
    meta = Path(bag) / 'metadata.yaml'
    info = yaml.safe_load(meta.read_text())
    custom = info['rosbag2_bagfile_information'].setdefault('custom_data', {}) or {}
    for key, value in {'model': scenario.model(), 'scenario': scenario.name,
                       'rate_hz': scenario.rate_hz(), 'rig': scenario.rig('plant'),
                       'v_max': scenario.plant_options().v_max, 'timing': timing,
                       'source': 'amb run', 'overrides': list(overrides)}.items():
        custom[f'amb_ros.{key}'] = json.dumps(value)
    info['rosbag2_bagfile_information']['custom_data'] = custom
    meta.write_text(yaml.safe_dump(info))


def start_network(scenario, timing, duration, bag, storage='mcap', domain=None, log_dir=None):
    """
    Start the five nodes; return ``(processes, env, params path)``.

    Parameters
    ----------
    scenario : Scenario
        Loaded, overridden scenario.
    timing : str
        ``lockstep`` or ``realtime``.
    duration : float
        Run length [s] (lockstep: the plant stops after it).
    bag : Path
        Bag folder for the recorder.
    storage : str
        ``mcap`` or ``sqlite3``.
    domain : int, optional
        ROS_DOMAIN_ID (default: a random one in 100..200).
    log_dir : Path, optional
        Folder of the node logs (default: a new temporary folder).

    """
    from ..core.warmup import compile_kernels
    compile_kernels(stretch=False)  # the nodes then load the cache instead of compiling
    env = isolated_env(domain)
    params = params_file(scenario, timing, duration, bag, storage)
    processes = {}
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix='amb_run_logs_'))
    try:
        for name in START_ORDER:
            log = open(log_dir / f'{name}.log', 'w')
            processes[name] = subprocess.Popen(
                executable(name) + ['--ros-args', '--params-file', str(params)], env=env,
                stdout=log, stderr=subprocess.STDOUT)
    except BaseException:
        for process in processes.values():
            stop(process)
        raise
    return processes, env, params, log_dir


def run_network(args):
    """Run a scenario as a node network, then analyze and plot the bag."""
    from .cli import report
    scenario = Scenario.load(args.scenario).override(args.param).validate()
    timing = args.timing or scenario.timing()
    duration = args.duration or scenario.duration()
    bag = Path(args.bag) if args.bag else Path('runs') / (
        f'{scenario.name}_{timing}_{time.strftime("%Y%m%d-%H%M%S")}')
    if bag.exists():
        raise ValueError(f'bag {bag} already exists')
    processes, env, params, log_dir = start_network(scenario, timing, duration, bag,
                                                    args.storage, args.domain)
    try:
        print(f'amb run: {scenario.name} ({timing}, {duration:g} s) on ROS_DOMAIN_ID '
              f'{env["ROS_DOMAIN_ID"]}; logs in {log_dir}', file=sys.stderr)
        plant = processes['plant']
        if timing == 'lockstep':
            deadline = time.monotonic() + 60.0 + duration * scenario.rate_hz() * 0.01
            while plant.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
                if any(p.poll() not in (None, 0) for n, p in processes.items() if n != 'plant'):
                    break
        else:
            time.sleep(duration + 1.0)
    finally:
        codes = {name: stop(processes[name]) for name in STOP_ORDER}
        params.unlink(missing_ok=True)
    failed = {n: c for n, c in codes.items() if c not in (0, -2, 130)}
    if failed or not (bag / 'metadata.yaml').exists():
        raise ValueError(f'node(s) failed: {failed}; see the logs in {log_dir}')
    annotate_bag(bag, scenario, timing, args.param)
    return report(bag, scenario.name, args)
