"""
``amb run``: every node of a scenario as its own process, recorded, stopped in order.

Each process is exactly the executable ``ros2 run amb_ros <name>`` starts, with the scenario
as its params file, on an isolated ROS domain (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``)
whose DDS ports cannot collide with the kernel's ephemeral ports (``domains``). A domain the
run picks itself is checked to be unused first (no node discovered on it within
``DOMAIN_PROBE_S``) and reserved for the run, so two runs or test sessions on one machine never
share it. A domain given with ``--domain`` is refused only when a node with one of the rig's own
full names runs there (another rig); an observer started first is welcome.
With a namespace (``amb run --namespace rig1``) every node runs as ``/rig1/<name>``
(``-r __ns:=/rig1``) on its own ``/rig1/clock`` (``-r /clock:=/rig1/clock``), so rigs side by
side on one domain neither share topics nor follow each other's lockstep clock.
Stop order: plant, disturbance, controller, flux estimator, recorder (the recorder last, so it
keeps every message), each with SIGINT and a bounded wait. Every node runs in its own process
group, so the terminal's Ctrl-C reaches ``amb run`` alone, which then stops them in that order
and still reports; each node gets SIGTERM when ``amb run`` dies (``PR_SET_PDEATHSIG``), even by
SIGKILL, and removes the run's params file on its way out.
"""

import ctypes
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from ..core.bag.completeness import bag_completeness, describe_missing
from ..core.bag.reader import read_bag
from ..core.params import ParameterError
from ..core.scenario import Scenario, node_fqn, normalize_namespace
from ..nodes import EXECUTABLES
from ..nodes.scheduling import PRIORITY_MAX
from .domains import Reservation, max_safe_domain, unsafe_reason
from .plan import run_plan, START_ORDER, STOP_ORDER
from .transports import DEFAULT_TRANSPORT, transport_env

DOMAINS = (1, max_safe_domain())  # range of the random ROS_DOMAIN_ID (0: everyone's default)
DOMAIN_PROBE_S = 1.0    # how long a domain is watched for nodes before it is taken [s]
DOMAIN_TRIES = 8        # random domains tried before giving up
PR_SET_PDEATHSIG = 1    # prctl option (linux/prctl.h)


def executable(name):
    """
    Command that starts node ``name`` as ``ros2 run amb_ros <name>`` would, never via PATH.

    The scripts are looked for where this very install put them: beside the running
    interpreter (a virtual environment's ``bin``) and in the ``lib/amb_ros`` of the prefix
    this package lies in (colcon, ``install_scripts``); else the node's module runs under the
    running interpreter. A program of the same generic name earlier on PATH (``container``,
    ``recorder``) is never started with the run's arguments.
    """
    if name not in EXECUTABLES:
        raise ValueError(f'{name!r} is not an amb_ros executable ({", ".join(EXECUTABLES)})')
    package = Path(__file__).resolve().parents[1]  # <prefix>/lib/pythonX.Y/site-packages/amb_ros
    for folder in (Path(sys.executable).parent, package.parents[2] / 'amb_ros'):
        candidate = folder / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return [str(candidate)]
    return [sys.executable, '-m', f'amb_ros.nodes.{name}']


def isolated_env(domain=None, transport=DEFAULT_TRANSPORT):
    """
    Environment of the child processes: own ROS domain, traffic on this host only.

    ``transport`` (``transports.TRANSPORTS``): UDP on loopback (the default) or shared memory
    only, each by a Fast DDS profile with subnet discovery, or Fast DDS's own (shared memory +
    UDP, localhost discovery).
    """
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain if domain is not None else random.randint(*DOMAINS))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.update(transport_env(transport))
    env.setdefault('PYTHONUNBUFFERED', '1')
    return env


def domain_nodes(domain, wait=DOMAIN_PROBE_S, settle=0.0):
    """
    Full names of the nodes discovered on a ROS domain (localhost discovery) within ``wait``.

    Parameters
    ----------
    domain : int
        ROS_DOMAIN_ID to watch.
    wait : float
        Longest watch for a first node [s].
    settle : float
        Once a node is seen, how much longer to watch for more [s] (each node is a participant
        of its own, discovered apart; 0: return at the first).

    Returns
    -------
    list of str
        ``/plant``, ``/rig1/controller``, ...; empty when the domain is unused.

    """
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # as the nodes will see it
    context = Context()
    try:
        rclpy.init(context=context, domain_id=int(domain),
                   signal_handler_options=SignalHandlerOptions.NO)
        probe = rclpy.create_node('amb_run_domain_probe', context=context,
                                  start_parameter_services=False, enable_rosout=False)
        deadline = time.monotonic() + wait
        names = set()
        while time.monotonic() < deadline:
            time.sleep(0.05)
            seen = {node_fqn(n, ns) for n, ns in probe.get_node_names_and_namespaces()
                    if n != 'amb_run_domain_probe'}
            if seen and not names:  # the first node: watch ``settle`` more for the others
                deadline = time.monotonic() + settle
            names |= seen
            if names and not settle:
                break
        probe.destroy_node()
        return sorted(names)
    finally:
        rclpy.try_shutdown(context=context)
        if saved is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved


#: The random domain of this process's run, held until the process ends.
RUN_DOMAIN = Reservation()


def free_domain(domain=None, probe=None, rng=random, namespace=None, reservation=RUN_DOMAIN):
    """
    Return the ROS domain of a run: ``domain`` if given and free for the rig, else an empty one.

    Parameters
    ----------
    domain : int, optional
        The requested domain. It is refused only when a node with one of the rig's own full
        names runs there (another rig: ``/plant``, or ``/NS/plant`` with a namespace); an
        observer started first (a ``ros2 topic echo``, a Foxglove bridge, a user's monitor)
        is welcome.
    probe : callable, optional
        ``probe(domain) -> list of full node names``; default ``domain_nodes``, which for a
        requested domain watches ``DOMAIN_PROBE_S`` longer once it sees a node, to see them
        all.
    rng : random.Random
        Source of the random domains.
    namespace : str, optional
        The run's namespace (``/`` by default).
    reservation : Reservation
        Where a random domain is reserved (skipped when another run or test session holds it).
        A random domain is always one with no node on it.

    Raises
    ------
    ParameterError
        The requested domain runs nodes of the rig's names or its ports reach the ephemeral
        range, or every random one tried was taken.

    """
    if domain is not None:
        reason = unsafe_reason(domain)
        if reason:
            raise ParameterError(reason)
        ns = normalize_namespace(namespace or '/')
        ours = {node_fqn(name, ns) for name in STOP_ORDER}
        seen = probe(int(domain)) if probe else domain_nodes(int(domain), settle=DOMAIN_PROBE_S)
        clash = sorted(set(seen) & ours)
        if clash:
            raise ParameterError(f'ROS_DOMAIN_ID {domain} already runs {", ".join(clash)} '
                                 '(another rig of these names); choose another --domain or '
                                 '--namespace')
        return int(domain)
    probe = probe or domain_nodes  # a random domain is skipped at its first node
    tried = []
    for _ in range(DOMAIN_TRIES):
        candidate = rng.randint(*DOMAINS)
        if candidate in tried:
            continue
        tried.append(candidate)
        if not reservation.take([candidate]):
            continue
        if not probe(candidate):
            return candidate
        reservation.release([candidate])
    raise ParameterError(f'no free ROS domain found (tried {", ".join(map(str, tried))})')


def _child_setup(parent):
    """Run in each node before exec: own process group, SIGTERM when ``amb run`` dies."""
    os.setpgid(0, 0)
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: no parent-death signal
        pass
    if os.getppid() != parent:  # amb run died before prctl took effect
        os.kill(os.getpid(), signal.SIGTERM)


def namespace_args(namespace=None):
    """
    ROS arguments that put a node in ``namespace`` with the rig's own clock.

    ``-r __ns:=/rig1`` moves the node and its relative topics (``sensors`` becomes
    ``/rig1/sensors``); ``-r /clock:=/rig1/clock`` moves the absolute ``/clock`` the lockstep
    plant publishes and every sim-time node follows. Nothing at the root namespace.
    """
    namespace = normalize_namespace(namespace)
    if namespace == '/':
        return []
    return ['-r', f'__ns:={namespace}', '-r', f'/clock:={namespace}/clock']


def spawn(name, params, env, log, namespace=None, args=()):
    """
    Start node ``name`` with the params file; own process group, dies with this process.

    Parameters
    ----------
    name : str
        Executable name.
    args : sequence of str
        Arguments before ``--ros-args`` (the nodes of a ``container``).
    params : Path
        Params file.
    env : dict
        Its environment (``isolated_env``).
    log : file
        Where its stdout and stderr go.
    namespace : str, optional
        The rig's namespace (``namespace_args``).

    """
    parent = os.getpid()
    env = dict(env, AMB_RUN_PARAMS=str(params))
    return subprocess.Popen(executable(name) + list(args)
                            + ['--ros-args', '--params-file', str(params)]
                            + namespace_args(namespace),
                            env=env, stdout=log, stderr=subprocess.STDOUT,
                            preexec_fn=lambda: _child_setup(parent))


def params_file(scenario, timing, duration, bag, storage, namespace=None, priority=0):
    """
    Write the run's plan (``plan.run_plan``) as a ROS params file.

    One section per node, named by its full name (``/plant``, or ``/rig1/plant`` in a
    namespace), holding what the scenario gives that node and this run's settings; the
    parameters are ``run_plan``'s.

    Returns
    -------
    Path
        A temporary YAML file.

    """
    return run_plan(scenario, timing, duration, bag, storage, namespace, priority).write()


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
    """
    Add the run's model, scenario, timing, rig, supply and overrides to the custom data.

    A namespaced run also records its namespace (``amb_ros.namespace``, e.g. ``"/rig1"``).
    """
    meta = Path(bag) / 'metadata.yaml'
    info = yaml.safe_load(meta.read_text())
    custom = info['rosbag2_bagfile_information'].setdefault('custom_data', {}) or {}
    values = {'model': scenario.model(), 'scenario': scenario.name,
              'rate_hz': scenario.rate_hz(), 'rig': scenario.rig('plant'),
              'v_max': scenario.plant_options().v_max, 'timing': timing,
              'source': 'amb run', 'overrides': list(overrides)}
    if scenario.namespace != '/':
        values['namespace'] = scenario.namespace
    for key, value in values.items():
        custom[f'amb_ros.{key}'] = json.dumps(value)
    info['rosbag2_bagfile_information']['custom_data'] = custom
    meta.write_text(yaml.safe_dump(info))


#: The nodes ``--compose`` runs in one ``container`` process, delivering in process between
#: them (``nodes.intraprocess``): the whole rig, the recorder included.
COMPOSED = ('recorder', 'flux_estimator', 'controller', 'disturbance', 'plant')


def _compile_kernels():
    """
    Compile (or load) the core's kernels; a Ctrl-C meanwhile is raised once they are done.

    A KeyboardInterrupt raised inside numba's callbacks is printed and dropped by ctypes, and
    the run would go on.
    """
    from ..core.warmup import compile_kernels
    if threading.current_thread() is not threading.main_thread():
        compile_kernels(stretch=False)
        return
    interrupted = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: interrupted.append(signum))
    try:
        compile_kernels(stretch=False)
    finally:
        signal.signal(signal.SIGINT, previous)
    if interrupted:
        raise KeyboardInterrupt


def start_network(scenario, timing, duration, bag, storage='mcap', domain=None, log_dir=None,
                  compose=False, priority=0, transport=DEFAULT_TRANSPORT):
    """
    Start the five nodes; return ``(processes, env, params path, log folder)``.

    With ``compose`` the ``COMPOSED`` nodes share one ``container`` process (each of their
    names maps to it in ``processes``).

    The nodes run in the scenario's namespace (``Scenario.in_namespace``; at the root by
    default), each with ``namespace_args``.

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
        ROS_DOMAIN_ID (default: a random free one in ``DOMAINS``). In a namespace, a given
        domain may hold other rigs; it is refused when it has nodes of the same namespace.
    log_dir : Path, optional
        Folder of the node logs (default: a new temporary folder).
    compose : bool
        Run the ``COMPOSED`` nodes in one process.
    priority : int
        ``realtime_priority`` of every node (0: the normal scheduler).
    transport : str
        DDS transport of every node (``transports.TRANSPORTS``).

    """
    _compile_kernels()  # the nodes then load the cache instead of compiling
    namespace = scenario.namespace
    env = isolated_env(free_domain(domain, namespace=namespace), transport)
    params = params_file(scenario, timing, duration, bag, storage, namespace, priority)
    processes = {}
    log_dir = Path(log_dir or tempfile.mkdtemp(prefix='amb_run_logs_'))
    try:
        for name in START_ORDER:
            if compose and name in COMPOSED:
                if COMPOSED[0] not in processes:
                    with open(log_dir / 'container.log', 'w') as log:
                        container = spawn('container', params, env, log, namespace, COMPOSED)
                    processes.update(dict.fromkeys(COMPOSED, container))
                continue
            with open(log_dir / f'{name}.log', 'w') as log:
                processes[name] = spawn(name, params, env, log, namespace)
    except BaseException:
        for process in processes.values():
            stop(process)
        params.unlink(missing_ok=True)
        raise
    return processes, env, params, log_dir


def run_network(args):
    """Run a scenario as a node network, then analyze and plot the bag."""
    from .cli import report
    namespace = normalize_namespace(getattr(args, 'namespace', None))
    scenario = Scenario.load(args.scenario, namespace).override(args.param).validate()
    timing = args.timing or scenario.timing()
    duration = args.duration or scenario.duration()
    rig = '' if namespace == '/' else namespace.strip('/').replace('/', '_') + '_'
    bag = Path(args.bag) if args.bag else Path('runs') / (
        f'{scenario.name}_{rig}{timing}_{time.strftime("%Y%m%d-%H%M%S")}')
    plain = scenario.plain_sections()
    if namespace != '/' and plain:
        print(f'amb run: note: {scenario.name} has plain node sections ({", ".join(plain)}); '
              f'they apply here, but a node started by hand in {namespace} ignores them '
              f'(write them as /**/{plain[0]})', file=sys.stderr)
    if bag.exists():
        raise ValueError(f'bag {bag} already exists')
    priority = getattr(args, 'realtime_priority', 0)
    if not 0 <= priority <= PRIORITY_MAX:
        raise ValueError(f'--realtime-priority {priority}: not in 0..{PRIORITY_MAX}')
    try:
        processes, env, params, log_dir = start_network(
            scenario, timing, duration, bag, args.storage, args.domain,
            compose=getattr(args, 'compose', False),
            priority=priority, transport=getattr(args, 'transport', DEFAULT_TRANSPORT))
    except KeyboardInterrupt:
        print('amb run: interrupted before the nodes ran', file=sys.stderr)
        return 130
    interrupted = False
    try:
        where = '' if namespace == '/' else f' in {namespace}'
        print(f'amb run: {scenario.name} ({timing}, {duration:g} s){where} on ROS_DOMAIN_ID '
              f'{env["ROS_DOMAIN_ID"]}; logs in {log_dir}', file=sys.stderr)
        plant, recorder = processes['plant'], processes['recorder']
        if timing == 'lockstep':  # the recorder ends the run once it has every sample
            deadline = time.monotonic() + 60.0 + duration * scenario.rate_hz() * 0.01
            ender = recorder if duration > 0.0 else plant
            while ender.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
                if any(p.poll() not in (None, 0) for p in processes.values()):
                    break  # a node failed (the plant timed out, ...)
        else:  # the plant stops after run_steps, counted from its first sample
            deadline = time.monotonic() + 90.0 + 2.0 * duration
            while plant.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
    except KeyboardInterrupt:  # Ctrl-C: only this process got it (the nodes have own groups)
        interrupted = True
        print('amb run: interrupted; stopping the nodes (plant first, recorder last)',
              file=sys.stderr)
    finally:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # stop them all, in order
        params.unlink(missing_ok=True)  # first: a node that finds it still there was orphaned
        try:
            codes = {name: stop(processes[name]) for name in STOP_ORDER}
        finally:
            signal.signal(signal.SIGINT, previous)
    failed = {n: c for n, c in codes.items() if c not in (0, -2, 130)}
    if failed and len({id(p) for p in processes.values()}) == 1:  # composed: one process
        failed = {'container': max(failed.values())}
    if not (bag / 'metadata.yaml').exists() or any(n not in ('recorder', 'container')
                                                   for n in failed):
        raise ValueError(f'node(s) failed: {failed}; see the logs in {log_dir}')
    data = read_bag(bag)
    sensors = data.joint('sensors')
    if not interrupted and (sensors is None or len(sensors) == 0):
        raise ValueError(f'the bag {bag} holds no sensors samples: the loop never ran; see '
                         f'the logs in {log_dir}')
    steps = int(round(duration * scenario.rate_hz()))
    missing = ''
    if timing == 'lockstep' and steps and not interrupted:
        missing = describe_missing(bag_completeness(data, steps, round(1e9 / scenario.rate_hz())))
    if failed and not missing:  # a recorder that failed for another reason than a gap
        raise ValueError(f'node(s) failed: {failed}; see the logs in {log_dir}')
    annotate_bag(bag, scenario, timing, args.param)
    code = report(bag, scenario.name, args)
    if missing:
        print(f'amb run: error: the bag {bag} lacks samples of the run: {missing}; see the '
              f'logs in {log_dir}', file=sys.stderr)
        return 1
    return 130 if interrupted else code
