"""
``amb bench``: performance, always as a ratio against a baseline measured in the same run.

Sections (``--only``): ``sim`` (real-time factor of amb sim per paper scenario, with and
without the bag, against a bare compiled RK4 loop of the same plant; then the whole command as
a user times it, ``bench_command``: end-to-end factor and start-up beside the in-loop factor),
``laws`` (compute time
per sample of each law against the PID on the same rig, and of each plant step against the
beam), ``bag`` (the CDR codec against rosbags' serializer; the bulk bag writer against
rosbags' Writer fed ready bytes), ``analyze`` (a 60 s, 1 kHz bag against rosbags'
deserializer; a 10 s, 10 kHz bag against reading its bytes and the former record walk,
``bench_command.bench_read``), ``network`` (lockstep steps/s of the node network against its
transport floor (``transport_floor``: the same processes, topics and QoS doing no work) and a
bare rclpy chain of three processes over the loop's critical path, measured back to back, for
the default transports, shared memory only, UDP only, best effort, and on SCHED_FIFO where
the machine permits it; CPU microseconds per sample of every node beside the floor's; the
rig composed in one process against the split network, in lockstep and in realtime at 1, 2
and 5 kHz, ``bench_compose``; realtime achieved rate, stale fraction and latency at 500 Hz,
1 kHz, 2 kHz beside the floor's),
``levitate`` (the realtime scenario ``beam_pid_1khz`` for 60 s: rate, stale fraction, margin to
the backup stops), ``soak`` (the network in realtime for 10 minutes, 1 with ``--quick``,
``AMB_SOAK_MINUTES`` to choose: the resident memory slope of every node, from
``/proc/PID/status``), ``worst`` (the plant step under the worst finite input against the
normal step, ``bench_worst``), ``sweep`` (``amb sweep`` on one and two Dask workers against
the same points in one plain loop, ``bench_sweep``).
"""

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..core.bag.cdr import JointStateCodec
from ..core.bag.writer import typestore, write_recording
from ..core.jit import njit
from ..core.plant_runner import advance
from ..core.plants import PLANTS, make_plant
from ..core.scenario import Scenario
from ..core.simulation import Loop, simulate
from . import bench_compose
from .bench_compose import plant_wall

PAPER = ['baloh_beam_sum_sine', 'baloh_beam_product_sine', 'queiroz_disk_backstepping',
         'mouille_shaft_inversion', 'mouille_shaft_ideal_actuator', 'tsiotras_zero_bias_clf',
         'tsiotras_zero_bias_sontag', 'tandon_ball_fl_step']


REPEATS = 3  # timings are the best of this many runs


def _timed(func, *args):
    start = time.perf_counter()
    out = func(*args)
    return out, time.perf_counter() - start


@njit
def _bare_loop(pa, speed, amplifier, v_max, x, v, d, dt, steps, volts, fractions, work, n):
    """Run the limit of ``amb sim``: the plant's compiled steps alone, holding ``v``."""
    pending = np.zeros(v.size)
    for _ in range(n):
        advance(pa, speed, amplifier, v_max, False, x, v, pending, d, dt, steps, volts,
                fractions, work)


def bare_plant_rtf(scenario, duration):
    """
    Real-time factor of a bare compiled RK4 loop of the scenario's plant.

    The same rig, amplifier (linear, chopper or ideal force) and RK4 sub-steps as the
    scenario, holding the equilibrium voltages: no law, no sensors, no estimator, no recording.
    """
    loop = Loop(scenario)
    runner = loop.runner
    x, v = runner.plant.equilibrium()
    if runner.amplifier == 2:  # ideal force: the command is the coil force
        v = runner.plant.force(runner.plant.gaps(x[:runner.plant.ndof]),
                               x[2 * runner.plant.ndof:])
    n = int(round(duration / runner.dt))
    args = (runner.plant.arrays, runner.speed, runner.amplifier, float(runner.options.v_max),
            x.copy(), np.asarray(v, dtype=float), np.zeros(runner.plant.ndof), runner.dt,
            runner.steps, runner.volts, runner.fractions, runner.work)
    _bare_loop(*args, 10)
    elapsed = min(_timed(_bare_loop, *args, n)[1] for _ in range(REPEATS))
    return n * runner.dt / elapsed


def bench_sim(duration):
    """Real-time factor of amb sim per paper scenario, with and without the bag, vs the limit."""
    print(f'\n## amb sim: real-time factor ({duration:g} s of each paper scenario at its rate; '
          'bars >= 50 without / >= 10 with the bag, chopper shaft >= 10 / >= 2)')
    print(f'{"scenario":30s} {"rate":>6s} {"no bag":>8s} {"bag":>7s} {"bare loop":>10s} '
          f'{"/ bare":>7s}  bars')
    with tempfile.TemporaryDirectory() as tmp:
        for name in PAPER:
            simulate(Scenario.load(name), 0.01)  # compile (or load the cache) first
            t_sim = t_bag = float('inf')
            for k in range(REPEATS):  # best of a few: the machine is shared
                rec, t = _timed(simulate, Scenario.load(name), duration)
                t_sim = min(t_sim, t)
                t_bag = min(t_bag, _timed(write_recording, rec, Path(tmp) / f'{name}_{k}')[1])
            simulated = len(rec['stamp_ns']) / rec.rate_hz
            no_bag, bag = simulated / t_sim, simulated / (t_sim + t_bag)
            bare = bare_plant_rtf(Scenario.load(name), duration)
            low = name == 'mouille_shaft_inversion'  # the chopper-fed shaft
            met = no_bag >= (10.0 if low else 50.0) and bag >= (2.0 if low else 10.0)
            print(f'{name:30s} {rec.rate_hz:6.0f} {no_bag:8.1f} {bag:7.1f} {bare:10.1f} '
                  f'{no_bag / bare:7.2f}  {"met" if met else "NOT met"}')


def bench_laws(samples):
    """Compute time per sample of every law (ratio to the PID) and plant step (to the beam)."""
    from ..core.integrator import ZohStepper, single_segment
    from ..core.laws import LAWS, make_law
    from ..core.signals import FluxEstimate, Measurement, Reference
    print(f'\n## per-sample compute time ({samples} samples each)')
    print(f'{"law":20s} {"rig":10s} {"us/sample":>10s} {"/ pid":>7s}')
    for plant_name in sorted(PLANTS):
        plant = make_plant(plant_name)
        x, v = plant.equilibrium()
        if plant_name == 'zero_bias':
            x[2] = 1e-4
        q, qd, phi = plant.split(x)
        g = plant.gaps(q)
        meas = Measurement(0, g, plant.gap_rates(qd), plant.current(g, phi))
        flux = FluxEstimate(0, phi, plant.force(g, phi))
        ref = Reference.hold(q)
        times = {}
        for name in sorted(LAWS):
            if plant_name not in LAWS[name].PLANTS:
                continue
            law = make_law(name, plant, None, 1e-4)
            start = time.perf_counter()
            for _ in range(samples):
                law.compute(0.0, meas, flux, ref)
            times[name] = (time.perf_counter() - start) / samples * 1e6
        for name, us in times.items():
            print(f'{name:20s} {plant_name:10s} {us:10.1f} {us / times["pid"]:7.2f}')
    print(f'\n{"plant step (RK4, 1 sub-step)":30s} {"us/sample":>10s} {"/ beam":>7s}')
    base = None
    for plant_name in ('beam', 'disk', 'shaft', 'zero_bias', 'ball'):
        plant = make_plant(plant_name)
        x, v = plant.equilibrium()
        stepper = ZohStepper(plant, 1e-4)
        seg, d = single_segment(v), np.zeros(plant.ndof)
        start = time.perf_counter()
        for _ in range(samples):
            stepper.step(0.0, x, seg, d)
        us = (time.perf_counter() - start) / samples * 1e6
        base = base or us
        print(f'{plant_name:30s} {us:10.1f} {us / base:7.2f}')


def bench_bag(count):
    """CDR codec vs rosbags' serializer; the bulk bag writer vs rosbags' Writer fed bytes."""
    store = typestore()
    ty = store.types
    names = ['l1', 'l2', 'l3', 'l4', 'r1', 'r2', 'r3', 'r4']
    arr = np.linspace(0.1, 0.8, 8)
    codec = JointStateCodec(names, 'shaft')
    stamp = ty['builtin_interfaces/msg/Time'](sec=1, nanosec=2)
    msg = ty['sensor_msgs/msg/JointState'](
        header=ty['std_msgs/msg/Header'](stamp=stamp, frame_id='shaft'),
        name=names, position=arr, velocity=arr, effort=arr)
    _, t_ours = _timed(lambda: [codec.encode(k, arr, arr, arr) for k in range(count)])
    _, t_ref = _timed(lambda: [store.serialize_cdr(msg, 'sensor_msgs/msg/JointState')
                               for _ in range(count)])
    print(f'\n## bag ({count} JointState messages of the shaft, 8 coils)')
    print(f'encode: ours {t_ours / count * 1e6:.2f} us, rosbags {t_ref / count * 1e6:.2f} us '
          f'-> {t_ref / t_ours:.1f}x faster')
    from ..core.bag.bulk import bench_bag_write
    seconds = count / 10000.0
    result = bench_bag_write(seconds, 10000.0)
    print(f'bulk writer, {seconds:g} s of the beam at 10 kHz ({result["messages"]} messages; '
          'the limit: rosbags Writer fed the ready bytes one write per message)')
    for storage in ('mcap', 'sqlite3'):
        print(f'  {storage:7s}: bulk {result[f"{storage}_bulk_msg_s"]:10.0f} msg/s, rosbags '
              f'Writer {result[f"{storage}_rosbags_msg_s"]:9.0f} msg/s -> '
              f'{result[f"{storage}_ratio"]:.2f}x')


def bench_analyze(seconds):
    """``amb analyze`` of a long 1 kHz bag, against deserializing it with rosbags alone."""
    from rosbags.highlevel import AnyReader
    from ..core.bag.reader import read_bag
    from ..core.metrics import analyze
    scenario = Scenario.load('baloh_beam_product_sine').override(['/**.rate_hz:=1000.0'])
    run = simulate(scenario, seconds)
    with tempfile.TemporaryDirectory() as tmp:
        bag = write_recording(run, Path(tmp) / 'long')
        _, t_ours = _timed(lambda: analyze(read_bag(bag)))
        store = typestore()

        def rosbags_only():
            with AnyReader([bag], default_typestore=store) as reader:
                for conn, _, raw in reader.messages():
                    reader.deserialize(raw, conn.msgtype)

        _, t_ref = _timed(rosbags_only)
    print(f'\n## amb analyze of a {seconds:g} s bag at 1 kHz (all loop topics; target < 3 s '
          'for 60 s)')
    print(f'read + metrics {t_ours:.2f} s; rosbags deserialize alone {t_ref:.2f} s '
          f'-> {t_ref / t_ours:.1f}x faster')


def _chain(peers, head, env):
    """Run bare chain processes ``peers`` and ``head`` (echo_chain roles); head's steps/s."""
    tool = [sys.executable, '-m', 'amb_ros.tools.echo_chain']
    started = [subprocess.Popen(tool + role, env=env) for role in peers]
    try:
        out = subprocess.run(tool + head, env=env, capture_output=True, text=True, timeout=180)
        return float(out.stdout.strip().splitlines()[-1])
    finally:
        for process in started:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(5)
            except subprocess.TimeoutExpired:
                process.kill()


def _echo_chain(hops, count, env):
    """Steps/s of the bare echo chain through ``hops`` relays."""
    return _chain([['relay', str(i)] for i in range(hops)], ['head', str(count), str(hops)],
                  env)


def _loop_chain(count, env):
    """Steps/s of the bare three-process chain over the loop's critical path."""
    return _chain([['loop_estimator'], ['loop_controller']], ['loop_plant', str(count)], env)


def cpu_s(pid):
    """CPU time (user + system) of a running process [s] from ``/proc/PID/stat``, or None."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            fields = stat.read().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _lockstep_cpu(name, duration, env, priority=0):
    """
    CPU seconds of every node over a lockstep run of ``duration`` [s] of rig time.

    The recorder ends the run once it has every sample: it is reaped with ``os.wait4`` for
    its own usage; the others (the plant holds its writers until then) are read just before
    they are stopped.
    """
    from .launcher import start_network, stop, STOP_ORDER
    scenario = Scenario.load(name)
    with tempfile.TemporaryDirectory() as tmp:
        procs, _, params, _ = start_network(scenario, 'lockstep', duration, Path(tmp) / 'bag',
                                            domain=int(env['ROS_DOMAIN_ID']),
                                            priority=priority)
        cpu = {}
        try:
            recorder = procs['recorder']  # it ends a lockstep run once it has every sample
            _, status, usage = os.wait4(recorder.pid, 0)
            recorder.returncode = os.waitstatus_to_exitcode(status)
            cpu['recorder'] = usage.ru_utime + usage.ru_stime
            for node, process in procs.items():
                if node != 'recorder':
                    cpu[node] = cpu_s(process.pid)
        finally:
            for node in STOP_ORDER:
                stop(procs[node])
            params.unlink(missing_ok=True)
        return cpu


@contextlib.contextmanager
def _environ(**values):
    """Set environment variables (None removes one) for the processes started inside."""
    saved = {name: os.environ.get(name) for name in values}
    for name, value in values.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _network_run(name, timing, duration, overrides, env, compose=False, priority=0):
    """
    Run the network; return (samples per wall second, loop timing, bag recording).

    The plant stops itself after ``duration`` of samples in either timing (``run_steps``;
    realtime counts from its first sample, after the nodes have loaded and matched). Lockstep:
    the rate the plant logs at its end (its first to its last sample); realtime: from the bag's
    receive times. (None, None, None) when the bag holds fewer than two sensor samples.
    """
    from ..core.bag.reader import read_bag
    from ..core.metrics import loop_timing
    from .launcher import annotate_bag, start_network, stop, STOP_ORDER
    scenario = Scenario.load(name).override(overrides)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bag'
        procs, _, params, logs = start_network(scenario, timing, duration, bag,
                                               domain=int(env['ROS_DOMAIN_ID']), compose=compose,
                                               priority=priority)
        try:  # a lockstep run is ended by its recorder (the plant holds its writers)
            procs['recorder' if timing == 'lockstep' else 'plant'].wait(300)
        except subprocess.TimeoutExpired:
            pass
        finally:
            for node in STOP_ORDER:
                stop(procs[node])
            params.unlink(missing_ok=True)
        if not (bag / 'metadata.yaml').exists():
            return None, None, None
        annotate_bag(bag, scenario, timing)  # the rig in the bag's custom data, as amb run does
        data = read_bag(bag)
        sensors, voltage = data.joint('sensors'), data.joint('voltage')
        if sensors is None or len(sensors) < 2:
            return None, None, None
        timing_stats = loop_timing(sensors.stamp_ns, sensors.bag_ns, voltage.stamp_ns,
                                   voltage.bag_ns)
        if timing == 'lockstep':
            wall = plant_wall(logs)
            rate = round(duration * scenario.rate_hz()) / wall if wall else None
        else:
            rate = (len(sensors) - 1) / ((sensors.bag_ns[-1] - sensors.bag_ns[0]) * 1e-9)
        return rate, timing_stats, data


def _bag_gaps(data, samples):
    """Say which loop topics of a lockstep bag lack samples of ``samples`` ('' if none)."""
    short = []
    for topic in ('sensors', 'flux', 'voltage', 'reference'):
        series = data.joint(topic)
        n = 0 if series is None else len(series)
        if n < samples:
            short.append(f'{topic} {n}/{samples}')
    return ('; bag lacks ' + ', '.join(short)) if short else ''


def fifo_permitted():
    """Whether this machine lets a process of ours run on SCHED_FIFO (tried on a child)."""
    from ..nodes.scheduling import apply_priority
    child = subprocess.Popen(['sleep', '5'])
    try:
        return apply_priority(1, child.pid).startswith('SCHED_FIFO')
    finally:
        child.kill()
        child.wait()


#: Transport, QoS, composition and scheduling variants measured side by side: (environment of
#: every process, estimator + controller + disturbance in one container, realtime_priority,
#: DDS transport of ``transports.TRANSPORTS``).
VARIANTS = {
    'default (UDP on loopback), reliable': ({}, False, 0, 'udp'),
    'Fast DDS\'s own (--transport fastdds)': ({}, False, 0, 'fastdds'),
    'shared memory only (--transport shm)': ({}, False, 0, 'shm'),
    'best effort': ({'AMB_LOOP_RELIABILITY': 'best_effort'}, False, 0, 'udp'),
    'SCHED_FIFO 50 (--realtime-priority 50)': ({}, False, 50, 'udp'),
}
FIFO = 50  # the realtime priority measured


def _floor(timing, **options):
    """Figures of one ``transport_floor`` run, or None (said) when its loop stalled."""
    from . import transport_floor
    try:
        return transport_floor.run(timing, **options)
    except RuntimeError as err:
        print(f'transport floor ({timing}, {options}): {err}')
        return None


def _cpu_table(label, per_node):
    shown = ', '.join(f'{n} {v:.0f}' for n, v in per_node.items())
    print(f'{label:10s} CPU per sample [us]: {shown}; total {sum(per_node.values()):.0f}')


def bench_network(quick):
    """
    Lockstep network against its transport floor and the bare chain; CPU per sample; realtime.

    Every lockstep figure is a triple run back to back in the same environment: the network;
    its transport floor (``transport_floor``: the same five processes, topics, readers, QoS,
    executor and scheduler, no work); the bare three-process chain over the critical path.
    """
    from .launcher import free_domain, isolated_env
    domain = free_domain()
    env = isolated_env(domain)
    steps = 600 if quick else 6000
    fifo = fifo_permitted()
    if not fifo:
        print('\nSCHED_FIFO is not permitted here (CAP_SYS_NICE or an rtprio limit): the FIFO '
              'variants are left out')
    print(f'\n## network lockstep (beam_pid, {steps} samples; EventsExecutor, keep-last 10000, '
          f'CDR bytes)')
    for label, (values, compose, priority, transport) in VARIANTS.items():
        if priority and not fifo:
            continue
        with _environ(**values):
            run_env = dict(isolated_env(domain, transport), **values)
            rate, _, data = _network_run('beam_pid', 'lockstep', steps / 10000.0, [], run_env,
                                         compose, priority)
            floor = _floor('lockstep', samples=steps, compose=compose, priority=priority,
                           transport=transport)
            loop = _loop_chain(steps, run_env)
        if rate is None:
            print(f'{label:42s}: the network did not finish')
            continue
        floor = floor['rate'] if floor else float('nan')
        print(f'{label:42s}: network {rate:5.0f} steps/s; floor {floor:5.0f}; bare chain '
              f'{loop:5.0f} -> {rate / loop:.2f} of the chain, {rate / floor:.2f} of the floor '
              f'(the floor {floor / loop:.2f} of the chain){_bag_gaps(data, steps)}')
    chain = _echo_chain(4, steps, env)
    print(f'bare echo chain of 5 processes: {chain:.0f} steps/s')
    for priority in () if quick else (0, FIFO) if fifo else (0,):  # quick: too short to tell
        short, long = (_lockstep_cpu('beam_pid', n / 10000.0, env, priority)
                       for n in (steps // 2, steps))  # the difference removes the startup
        extra = steps - steps // 2
        per_node = {n: (long[n] - short[n]) / extra * 1e6 for n in long
                    if long[n] is not None and short.get(n) is not None}
        floor = _floor('lockstep', samples=steps, priority=priority)
        tag = f'FIFO {priority}' if priority else 'normal'
        _cpu_table(f'{tag}: network', per_node)
        if floor:
            _cpu_table(f'{tag}: floor', floor['cpu_us'])
    bench_compose.bench_lockstep(quick, env, _environ, _network_run)
    tags = [('normal', 0)] + ([(f'FIFO {FIFO}', FIFO)] if fifo else [])
    bench_compose.bench_realtime(quick, env, _network_run, tags)
    print('\n## network realtime (beam_pid_1khz at each rate, 5 s from the first sample; floor: '
          'the same topology, no work)')
    for priority in (0, FIFO) if fifo else (0,):
        tag = f'FIFO {priority}' if priority else 'normal'
        for hz in (500, 1000, 2000):
            achieved, stats, _ = _network_run('beam_pid_1khz', 'realtime', 2.0 if quick else 5.0,
                                              [f'/**.rate_hz:={hz:.1f}'], env,
                                              priority=priority)
            floor = _floor('realtime', rate=hz, samples=int(hz * (2 if quick else 5)),
                           priority=priority)
            where = (f'floor {floor["rate"] / hz:.3f} of the rate, stale {floor["stale"]:.4f}'
                     if floor else 'floor stalled')
            if achieved is None:
                print(f'{tag:7s} {hz:5d} Hz: the bag holds no samples; {where}')
                continue
            if stats['stale_fraction'] is None:  # no voltage answered a sample in the bag
                print(f'{tag:7s} {hz:5d} Hz: plant ran at {achieved / hz:.3f} of the rate; no '
                      f'voltage matched a sample; {where}')
                continue
            print(f'{tag:7s} {hz:5d} Hz: plant ran at {achieved / hz:.3f} of the rate, stale '
                  f'{stats["stale_fraction"]:.4f}, latency p50 {stats["loop_latency_us_p50"]:.0f}'
                  f' us, p99 {stats["loop_latency_us_p99"]:.0f} us; {where}')


def bench_levitate(quick):
    """Run the realtime scenario at 1 kHz for 60 s (10 s quick); report how it levitated."""
    from .launcher import free_domain, isolated_env
    env = isolated_env(free_domain())
    seconds = 10.0 if quick else 60.0
    print(f'\n## realtime beam_pid_1khz for {seconds:g} s')
    achieved, stats, data = _network_run('beam_pid_1khz', 'realtime', seconds, [], env)
    if achieved is None:
        print('the bag holds no samples')
        return
    plant = data.plant
    gaps = data['q'] @ plant.J.T + plant.g0            # true air gaps [m], (n, coils)
    margin = np.minimum(gaps - plant.gap_min, plant.gap_max - gaps)  # to the stops [m]
    end = margin[-int(achieved):]                      # the last second
    print(f'plant {achieved:.1f} Hz ({achieved / 1000.0:.3f}), stale '
          f'{stats["stale_fraction"]:.4f}; samples at a stop {int((margin <= 0).sum())} of '
          f'{margin.size}; least margin to a stop {margin.min() * 1e6:.0f} um (clearance '
          f'{(plant.g0 - plant.gap_min).min() * 1e6:.0f} um), in the last second '
          f'{end.min() * 1e6:.0f} um')


def rss_mb(pid):
    """Resident set size of a process [MB] (``VmRSS`` of ``/proc/PID/status``), or None."""
    try:
        with open(f'/proc/{pid}/status') as status:
            for line in status:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def rss_slope(times_s, rss, settle_s):
    """
    Least-squares slope of resident memory over time, after a settling time.

    Parameters
    ----------
    times_s, rss : sequence of float
        Sample times [s] and resident sizes [MB].
    settle_s : float
        Samples before this time are left out (startup allocations) [s].

    Returns
    -------
    float or None
        Slope [MB/min]; None with fewer than 3 samples after ``settle_s``.

    """
    t = np.asarray(times_s, dtype=float)
    y = np.asarray(rss, dtype=float)
    keep = t >= settle_s
    if keep.sum() < 3:
        return None
    return float(np.polyfit(t[keep] / 60.0, y[keep], 1)[0])


def bench_soak(quick):
    """Run the realtime network for N minutes; print every node's memory slope [MB/min]."""
    from .launcher import STOP_ORDER, domain_nodes, start_network, stop
    minutes = float(os.environ.get('AMB_SOAK_MINUTES', 1.0 if quick else 10.0))
    period = 2.0 if minutes <= 2.0 else 5.0
    settle = min(30.0, 0.2 * minutes * 60.0)  # after every node is in the graph [s]
    overrides = ['/**.rate_hz:=1000.0', 'plant.computation_delay:=false', 'plant.b_sat:=0.0',
                 'controller.pid.omega:=40.0', 'controller.pid.current_bandwidth:=150.0',
                 'disturbance.kind:=noise', 'disturbance.amplitude:=0.05']
    scenario = Scenario.load('beam_pid').override(overrides).validate()
    print(f'\n## soak (realtime beam_pid at 1 kHz, {minutes:g} min from when every node is '
          f'up, RSS every {period:g} s, slope after {settle:g} s)')
    with tempfile.TemporaryDirectory() as tmp:
        procs, env, params, _ = start_network(scenario, 'realtime', minutes * 60.0,
                                              Path(tmp) / 'bag')
        samples = {name: ([], []) for name in procs}
        try:
            deadline, seen = time.monotonic() + 300.0, set()
            while not set(procs) <= seen and time.monotonic() < deadline:  # kernels loaded
                names = domain_nodes(int(env['ROS_DOMAIN_ID']), 2.0, settle=1.0)
                seen.update(n.rsplit('/', 1)[-1] for n in names)
            start = time.monotonic()
            while time.monotonic() - start < minutes * 60.0:
                now = time.monotonic() - start
                for name, process in procs.items():
                    value = rss_mb(process.pid) if process.poll() is None else None
                    if value is not None:
                        samples[name][0].append(now)
                        samples[name][1].append(value)
                time.sleep(period)
        finally:
            codes = {name: stop(procs[name]) for name in STOP_ORDER}
            params.unlink(missing_ok=True)
    print(f'{"node":16s} {"RSS start":>10s} {"RSS end":>10s} {"slope":>12s}  exit')
    for name in STOP_ORDER:
        times, rss = samples[name]
        slope = rss_slope(times, rss, settle)
        first = f'{rss[0]:.1f} MB' if rss else '-'
        last = f'{rss[-1]:.1f} MB' if rss else '-'
        shown = f'{slope:+.2f} MB/min' if slope is not None else '-'
        print(f'{name:16s} {first:>10s} {last:>10s} {shown:>12s}  {codes[name]}')


def main(args):
    """Run the selected sections."""
    sections = args.only or ['sim', 'laws', 'bag', 'analyze', 'network']
    if 'sim' in sections:
        bench_sim(0.5 if args.quick else 2.0)
        from .bench_command import bench_command
        bench_command(args.quick)
    if 'laws' in sections:
        bench_laws(200 if args.quick else 2000)
    if 'bag' in sections:
        bench_bag(5000 if args.quick else 100000)
    if 'analyze' in sections:
        bench_analyze(6.0 if args.quick else 60.0)
        from .bench_command import bench_read
        bench_read(2.0 if args.quick else 10.0)
    if 'network' in sections:
        bench_network(args.quick)
    if 'levitate' in sections:
        bench_levitate(args.quick)
    if 'soak' in sections:
        bench_soak(args.quick)
    if 'worst' in sections:
        from .bench_worst import bench_worst
        bench_worst(20 if args.quick else 200)
    if 'sweep' in sections:
        from .bench_sweep import bench_sweep
        bench_sweep(args.quick)
    return 0
