"""
The transport floor of the node network: its five processes, topics and QoS, no work.

``amb bench`` runs this beside the network to tell what the nodes cost from what rclpy, Fast
DDS and two cores allow. Plant, estimator, controller, disturbance and recorder exchange every
message the network exchanges per sample, each topic with the same readers (the edges of the
loop), the same sizes (ready CDR of the beam's codecs), QoS (``LOOP_QOS`` writers,
``input_qos`` loop readers: reliable in lockstep, best effort in realtime; a recorder on
``LOOP_QOS`` writing every message into an mcap bag), executor and scheduler. Nothing is
computed, checked or joined beyond waiting for the stamps the network waits for:

- plant: publishes ``sensors``, ``/clock`` (lockstep), ``truth/rotor`` and ``truth/coils`` of
  sample k; reads ``voltage``, ``flux`` (lockstep), ``disturbance`` and ``sensor_injection``;
  lockstep: sample k+1 once the voltage and flux of k and the disturbance of k+1 are in;
  realtime: a wall timer at the rate, a step whose voltage has not come is stale;
- estimator: ``sensors`` in, ``flux`` of each sensor sample out (the algebraic map the
  scenarios run reads no voltage);
- controller: ``sensors`` and ``flux`` in, ``voltage``, ``reference``, ``controller/state`` of
  each sensor sample out (the beam's PID needs no flux: it answers the sensors);
- disturbance: ``disturbance`` and ``sensor_injection`` two samples ahead of each ``/clock``
  (lockstep) or on its own timer (realtime).

``python -m amb_ros.tools.transport_floor lockstep|realtime [--rate HZ] [--samples N]
[--compose] [--priority P]`` prints one JSON line: ``rate`` [samples/s of wall time],
``stale`` (realtime), ``cpu_us`` per sample and process, ``recorded`` (distinct samples in the
bag per topic: a sample the plant resent counts once). As the network's plant starts once its
recorder has matched every writer and ends once the recorder has every sample, the floor's
plant starts once the recorder has matched every other writer, and in lockstep the recorder
is stopped once it holds every sample (30 s at most).
"""

import argparse
import json
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ..core.wire import stamp_of
from .launcher import free_domain, isolated_env
from .transports import DEFAULT_TRANSPORT

ROLES = ('recorder', 'controller', 'estimator', 'disturbance', 'plant')
COMPOSED = ('estimator', 'controller', 'disturbance')
LEAD = 2  # samples the disturbance runs ahead of /clock, as the node does
RESEND_S = 0.5  # lockstep: a sample unanswered this long is sent again [s]


def templates():
    """Return the serialized loop messages of the beam (stamp 0), by topic."""
    import numpy as np

    from ..core.bag import topics as T
    from ..core.plants import PLANTS
    from ..core.simulation import state_names
    from ..core.wire import ClockWire, JointWire, WrenchWire
    beam = PLANTS['beam']
    coils, dofs = beam.COILS, beam.DOFS
    c, d = np.full(len(coils), 1e-3), np.full(len(dofs), 1e-3)
    names = state_names('beam')
    return {
        T.SENSORS: JointWire(T.SENSORS, coils, 'beam').encode(0, c, c, c),
        T.TRUTH_ROTOR: JointWire(T.TRUTH_ROTOR, dofs, 'beam').encode(0, d, d, d),
        T.TRUTH_COILS: JointWire(T.TRUTH_COILS, coils, 'beam').encode(0, c, c),
        T.FLUX: JointWire(T.FLUX, coils, 'beam').encode(0, c, c),
        T.VOLTAGE: JointWire(T.VOLTAGE, coils, 'beam').encode(0, c),
        T.REFERENCE: JointWire(T.REFERENCE, dofs, 'beam').encode(0, d, d, d),
        T.CONTROLLER_STATE: JointWire(T.CONTROLLER_STATE, names, 'beam').encode(
            0, np.zeros(len(names))),
        T.SENSOR_INJECTION: JointWire(T.SENSOR_INJECTION, dofs, 'beam').encode(0, d),
        T.DISTURBANCE: WrenchWire('beam').encode(0, [0.0] * 6),
        '/clock': ClockWire.encode(0),
    }


def restamp(template, ns):
    """``template`` with its stamp set to ``ns`` [ns] (every loop message has it at 4..12)."""
    from ..core.wire import ClockWire
    return template[:4] + ClockWire.encode(ns)[4:12] + template[12:]


class Roles:
    """The floor's node roles on one executor (several when composed)."""

    def __init__(self, timing, rate, samples):
        import rclpy
        from ..core.bag import topics as T
        from ..nodes.lifecycle import make_executor
        self.rclpy, self.T = rclpy, T
        self.timing, self.samples = timing, samples
        self.period_ns = int(round(1e9 / rate))
        self.rate = rate
        self.msg = templates()
        self.executor = make_executor()
        self.nodes = []
        self.done = False
        self.close = []

    def node(self, name):
        node = self.rclpy.create_node(name)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def types(self, topic):
        from geometry_msgs.msg import WrenchStamped
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        return {self.T.DISTURBANCE: WrenchStamped, '/clock': Clock}.get(topic, JointState)

    def publisher(self, node, topic):
        from ..nodes.messages import LOOP_QOS
        pub = node.create_publisher(self.types(topic), topic, LOOP_QOS)
        template = self.msg[topic]
        return lambda ns: pub.publish(restamp(template, ns))

    def subscribe(self, node, topic, callback, qos=None):
        from ..core.wire import stamp_of
        from ..nodes.messages import input_qos
        node.create_subscription(self.types(topic), topic, lambda b: callback(stamp_of(b)),
                                 qos or input_qos(self.timing), raw=True)

    def estimator(self):
        T, n = self.T, self.node('flux_estimator')
        self.subscribe(n, T.SENSORS, self.publisher(n, T.FLUX))

    def controller(self):
        T, n = self.T, self.node('controller')
        outs = [self.publisher(n, t) for t in (T.VOLTAGE, T.REFERENCE, T.CONTROLLER_STATE)]

        def answer(ns):
            for out in outs:
                out(ns)
        self.subscribe(n, T.SENSORS, answer)
        self.subscribe(n, T.FLUX, lambda ns: None)

    def disturbance(self):
        T, n = self.T, self.node('disturbance')
        injection = self.publisher(n, T.SENSOR_INJECTION)
        wrench = self.publisher(n, T.DISTURBANCE)
        sent = [-1]

        def send(ns):
            injection(ns)
            wrench(ns)
        if self.timing == 'realtime':
            count = [0]

            def tick():
                count[0] += 1
                send(count[0] * self.period_ns)
            n.create_timer(1.0 / self.rate, tick)
            return

        last = [-1]

        def on_clock(ns):
            now = ns // self.period_ns
            if now == last[0]:  # the plant asks again: a message was lost
                send(ns)
            last[0] = now
            for k in range(now, now + LEAD + 1):
                if k > sent[0]:
                    send(k * self.period_ns)
                    sent[0] = k
        self.subscribe(n, '/clock', on_clock)

    def recorder(self, bag):
        from ..core.bag.writer import open_writer, typestore
        from ..core.wire import stamp_of
        from ..nodes.messages import LOOP_QOS
        writer, store = open_writer(bag), typestore()
        n = self.node('recorder')
        self.stamps = {topic: set() for topic in self.msg}  # distinct samples, as run() counts
        self.readers = {}

        def record(data, topic, connection):
            writer.write(connection, time.time_ns(), data)
            self.stamps[topic].add(stamp_of(data))
        for topic in self.msg:
            ty = self.types(topic)
            name = f'{ty.__module__.split(".")[0]}/msg/{ty.__name__}'
            conn = writer.add_connection(self.T.bag_topic(topic), name, typestore=store)
            self.readers[topic] = n.create_subscription(
                ty, topic, lambda b, t=topic, c=conn: record(b, t, c), LOOP_QOS, raw=True)
        self.close.append(writer.close)

    def recorder_says(self):
        """
        Return the check that prints, for ``run()``, ``matched`` and then ``complete``.

        ``matched`` once a writer of every topic but the plant's has matched it (the plant is
        started after that, as the network's plant starts only once its recorder has matched
        every writer); ``complete`` once it holds every sample of every topic (lockstep). A
        recorder that matched a writer after the loop had ended recorded nothing of it.
        """
        T = self.T
        said = set()
        plant_topics = {T.SENSORS, T.TRUTH_ROTOR, T.TRUTH_COILS, '/clock'}

        def tell():
            if 'matched' not in said and all(
                    reader.get_publisher_count() > 0 for topic, reader in self.readers.items()
                    if topic not in plant_topics):
                said.add('matched')
                print('matched', flush=True)
            if ('complete' in said or self.timing != 'lockstep'
                    or len(self.stamps[T.SENSORS]) < self.samples):  # one look per message
                return
            if all(len(s) >= self.samples for s in self.stamps.values()):
                said.add('complete')
                print('complete', flush=True)
        return tell

    def plant(self):
        """Run the plant's loop; return its wall rate and stale fraction."""
        T, n = self.T, self.node('plant')
        lockstep = self.timing == 'lockstep'
        topics = (T.SENSORS, '/clock') if lockstep else (T.SENSORS,)
        outs = [self.publisher(n, t) for t in topics + (T.TRUTH_ROTOR, T.TRUTH_COILS)]
        got = {'voltage': -1, 'flux': -1, 'disturbance': -1}
        state = {'k': 0, 'stale': 0}

        def note(kind):
            def on(ns):
                got[kind] = max(got[kind], ns // self.period_ns)
                if self.timing == 'lockstep':
                    advance()
            return on

        def publish(k):
            for out in outs:
                out(k * self.period_ns)

        def step():
            state['k'] += 1
            if state['k'] >= self.samples:
                self.done = True
            else:
                publish(state['k'])

        def advance():
            k = state['k']
            if (got['voltage'] >= k and got['flux'] >= k and got['disturbance'] >= k + 1
                    and not self.done):
                step()

        def tick():
            if got['voltage'] < state['k']:
                state['stale'] += 1
            step()
        self.subscribe(n, T.VOLTAGE, note('voltage'))
        if lockstep:  # the plant waits for the flux in lockstep only
            self.subscribe(n, T.FLUX, note('flux'))
        self.subscribe(n, T.DISTURBANCE, note('disturbance'))
        self.subscribe(n, T.SENSOR_INJECTION, lambda ns: None)
        matched = time.monotonic() + 20.0
        while time.monotonic() < matched and not all(
                n.count_subscribers(t) >= want for t, want in (
                    (T.SENSORS, 3), (T.VOLTAGE, 2), (T.FLUX, 3 if lockstep else 2))):
            self.executor.spin_once(timeout_sec=0.05)
        time.sleep(1.0)  # the peers match the plant's publishers too
        print('start', flush=True)
        cpu0, start = time.process_time(), time.monotonic()
        publish(0)
        if self.timing == 'realtime':
            n.create_timer(1.0 / self.rate, tick)
        progress = (0, time.monotonic())
        while not self.done:
            self.executor.spin_once(timeout_sec=0.05)
            if self.timing == 'lockstep':  # a message lost: send the sample again, as the
                if state['k'] != progress[0]:  # network's plant does after 0.5 s
                    progress = (state['k'], time.monotonic())
                elif time.monotonic() - progress[1] > RESEND_S:
                    progress = (state['k'], time.monotonic())
                    publish(state['k'])
        wall, cpu = time.monotonic() - start, time.process_time() - cpu0
        return {'rate': self.samples / wall, 'stale': state['stale'] / self.samples,
                'plant_cpu_us': cpu / self.samples * 1e6}


def role_main(args):
    """Run one process of the floor: ``args.role`` (``composed``: estimator + ... in one)."""
    import rclpy
    from ..nodes.scheduling import apply_priority
    rclpy.init()
    roles = Roles(args.timing, args.rate, args.samples)
    names = COMPOSED if args.role == 'composed' else (args.role,)
    for name in names:
        if name == 'recorder':
            roles.recorder(args.bag)
        elif name != 'plant':
            getattr(roles, name)()
    scheduler = apply_priority(args.priority)
    if args.priority and not scheduler.startswith('SCHED_FIFO'):
        print(f'transport_floor {args.role}: {scheduler}', file=sys.stderr)
    if args.role == 'plant':
        print(json.dumps(roles.plant()), flush=True)
        return 0
    signal.signal(signal.SIGINT, lambda *_: setattr(roles, 'done', True))
    signal.signal(signal.SIGTERM, lambda *_: setattr(roles, 'done', True))
    tell = roles.recorder_says() if args.role == 'recorder' else (lambda: None)
    while not roles.done:
        roles.executor.spin_once(timeout_sec=0.05)
        tell()
    for close in roles.close:
        close()
    return 0


def said_next(said, word, timeout):
    """Wait up to ``timeout`` [s] for the recorder process to print ``word``; say if it did."""
    deadline = time.monotonic() + timeout
    try:
        while said.get(timeout=max(deadline - time.monotonic(), 0.01)) != word:
            pass
    except queue.Empty:
        return False
    return True


def run(timing, rate=10000.0, samples=3000, compose=False, priority=0, domain=None,
        transport=None):
    """
    Run the floor once; return its figures (``rate``, ``stale``, ``cpu_us``, ``recorded``).

    ``transport``: the DDS transport of every process (``transports.TRANSPORTS``).

    ``cpu_us``: CPU time per sample [us] of each process from the plant's first sample to its
    last (the plant's own by ``process_time``, the others from ``/proc``).
    """
    from rosbags.rosbag2 import Reader

    from .bench import cpu_s
    env = isolated_env(free_domain(domain), transport or DEFAULT_TRANSPORT)
    tmp = Path(tempfile.mkdtemp(prefix='amb_floor_'))
    base = [sys.executable, '-m', 'amb_ros.tools.transport_floor', timing, '--rate', str(rate),
            '--samples', str(samples), '--priority', str(priority), '--bag', str(tmp / 'bag')]
    peers = [r for r in ROLES if r != 'plant' and not (compose and r in COMPOSED)]
    peers += ['composed'] if compose else []
    procs = {r: subprocess.Popen(base + ['--role', r], env=env,
                                 stdout=subprocess.PIPE if r == 'recorder' else None, text=True)
             for r in peers}
    said = queue.Queue()
    threading.Thread(target=lambda: [said.put(x.strip()) for x in procs['recorder'].stdout],
                     daemon=True).start()
    plant = None
    try:
        if not said_next(said, 'matched', 60.0):  # every writer but the plant's
            raise RuntimeError('the floor\'s recorder matched not every writer within 60 s')
        plant = subprocess.Popen(base + ['--role', 'plant'], env=env, stdout=subprocess.PIPE,
                                 text=True)
        lines = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x) for x in plant.stdout], daemon=True).start()
        deadline = time.monotonic() + 60.0 + 2.0 * samples / rate + samples / 100.0
        line = lines.get(timeout=60.0)
        cpu0 = {r: cpu_s(p.pid) for r, p in procs.items()} if line.startswith('start') else {}
        result = json.loads(lines.get(timeout=max(deadline - time.monotonic(), 1.0)))
        cpu1 = {r: cpu_s(p.pid) for r, p in procs.items()}
        plant.wait(30)
        if timing == 'lockstep':  # the recorder may be behind the loop: let it have the tail
            said_next(said, 'complete', 30.0)  # else the counts say what it lacks
    except queue.Empty:
        raise RuntimeError('the floor\'s loop stalled') from None
    finally:
        if plant is not None and plant.poll() is None:
            plant.kill()
            plant.wait()
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    if not result:
        raise RuntimeError('the floor\'s plant gave no result')
    cpu = {r: (cpu1[r] - cpu0[r]) / samples * 1e6 for r in cpu0
           if cpu0[r] is not None and cpu1.get(r) is not None}
    cpu['plant'] = result.pop('plant_cpu_us')
    with Reader(tmp / 'bag') as bag:  # distinct samples: a resent one (0.5 s unanswered) once
        stamps = {c.topic: set() for c in bag.connections}
        for connection, _, data in bag.messages():
            stamps[connection.topic].add(stamp_of(data))
    recorded = {topic: len(s) for topic, s in stamps.items()}
    shutil.rmtree(tmp, ignore_errors=True)
    result.update(cpu_us=cpu, recorded=recorded)
    return result


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('timing', choices=('lockstep', 'realtime'))
    p.add_argument('--rate', type=float, default=10000.0, help='sample rate [Hz]')
    p.add_argument('--samples', type=int, default=3000)
    p.add_argument('--compose', action='store_true',
                   help='estimator, controller and disturbance in one process')
    p.add_argument('--priority', type=int, default=0, help='SCHED_FIFO priority (0: normal)')
    p.add_argument('--role', help=argparse.SUPPRESS)
    p.add_argument('--bag', help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.role:
        return role_main(args)
    print(json.dumps(run(args.timing, args.rate, args.samples, args.compose, args.priority)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
