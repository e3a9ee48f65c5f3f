"""
Hostile but valid-looking input: future and restarted stamps, floods, huge values, late start.

Each test reproduces one way a participant of the domain (or a bag played onto it) broke the
rig, and checks what the node does instead: the sample is refused and counted, a restart is
followed, the stores stay bounded, the plant's state stays finite and inside the backup
bearing, and a recorder started first records every sample from the first. The network tests
run on their own ROS domain (``rosnet``) with bounded waits.
"""

import re
import time

import numpy as np
import pytest
import rclpy
import yaml
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from amb_ros.core.bag.reader import read_bag
from amb_ros.core.plant_runner import PlantRunner
from amb_ros.core.plants import PlantParams, make_plant
from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import simulate
from amb_ros.tools.launcher import stop
from rosnet import Network, isolate, wait_for

isolate()

RIGS = ('beam', 'disk', 'shaft', 'zero_bias', 'ball')
# A short lockstep beam loop without noise (fast to run, deterministic).
RATE = 1000.0
LOCKSTEP = [f'/**.rate_hz:={RATE}', 'plant.start_at_equilibrium:=true',
            'plant.initial_position:=[0.0]', 'plant.computation_delay:=false',
            'plant.noise_position:=0.0', 'plant.noise_velocity:=0.0', 'plant.noise_current:=0.0',
            'plant.quant_position:=0.0', 'plant.quant_current:=0.0', 'plant.b_sat:=0.0',
            'controller.pid.omega:=100.0', 'controller.pid.current_bandwidth:=1500.0',
            'plant.lockstep_timeout_s:=10.0']
REALTIME = ['/**.rate_hz:=500.0', 'controller.pid.omega:=40.0', 'plant.b_sat:=0.0',
            'controller.pid.current_bandwidth:=150.0', 'plant.watchdog_ms:=100.0',
            'disturbance.start_time:=1000.0', 'plant.computation_delay:=false']
START = 300  # [s] bound of a network's start (every node may compile the kernels first)
DEEP = 1e-9  # [m] what a gap may lie beyond its stop after a rescued step (rounding)


# -- case 4: the integrator ----------------------------------------------------------------
@pytest.mark.parametrize('model', RIGS)
@pytest.mark.parametrize('rate', [100.0, 500.0, 1000.0])
def test_the_plant_stays_finite_and_inside_the_bearing_for_any_accepted_input(model, rate):
    """
    +-1000 V on every coil of an unlimited amplifier (``v_max`` 0) and random wrenches.

    Before: the beam went NaN after 11 samples at 500 Hz, the shaft after 4.
    """
    plant = make_plant(model, None, PlantParams())
    runner = PlantRunner(plant, rate)
    rng = np.random.default_rng(7)
    for k in range(150):
        volts = rng.choice([-1000.0, 1000.0], plant.ncoil)
        wrench = (rng.uniform(-1e5, 1e5, 3), rng.uniform(-1e4, 1e4, 3))
        runner.advance(volts, wrench)
        assert np.all(np.isfinite(runner.x)), (model, rate, k)
        gaps = plant.gaps(runner.x[:plant.ndof])
        assert np.all(gaps >= plant.gap_min - DEEP), (model, rate, k, gaps)
        assert np.all(gaps <= plant.gap_max + DEEP), (model, rate, k, gaps)
    assert runner.rescues > 0  # and the rescue was reported


def test_non_finite_and_huge_commands_are_bounded_by_the_amplifier():
    """An unlimited amplifier is still bounded; a NaN command applies 0 V (counted)."""
    plant = make_plant('beam', None, PlantParams())
    runner = PlantRunner(plant, 10_000.0)
    runner.advance(np.array([np.nan, 1e300]))
    assert np.all(np.isfinite(runner.x)) and runner.saturated


@pytest.mark.parametrize('rate', ['200.0', '500.0', '1000.0', '2000.0'])
def test_touchdown_holds_at_every_rate_of_the_shaft_pid(rate):
    """``amb sim shaft_pid -p /**.rate_hz:=500.0``: finite, never through the backup bearing."""
    scenario = Scenario.load('shaft_pid').override([f'/**.rate_hz:={rate}'])
    rec = simulate(scenario, 0.5)
    plant = rec.plant
    q = rec['q']
    assert np.all(np.isfinite(q))
    gaps = q @ plant.J.T + plant.g0
    assert gaps.min() >= plant.gap_min.min() - DEEP
    assert gaps.max() <= plant.gap_max.max() + DEEP


# -- the network -----------------------------------------------------------------------------
class Peer:
    """An in-process participant that publishes onto the loop and listens to it."""

    def __init__(self, domain):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('hostile_peer', context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.diagnostics = {}
        self.levels = {}
        self.rotor, self.flux = [], []
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)  # as the loop: recorded
        self.pubs = {name: self.node.create_publisher(kind, name, qos) for name, kind in (
            ('sensors', JointState), ('flux', JointState), ('voltage', JointState),
            ('disturbance', WrenchStamped), ('sensor_injection', JointState))}
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, 50)
        self.node.create_subscription(JointState, 'truth/rotor', self.rotor.append, 1000)
        self.node.create_subscription(JointState, 'flux', self.flux.append, 1000)

    def on_diag(self, msg):
        for status in msg.status:  # named '<node>: loop'; the full name is a value
            values = {kv.key: kv.value for kv in status.values}
            node = values.get('node', status.name)
            self.diagnostics[node] = values
            self.levels[node] = (status.level[0], status.message)

    def count(self, node, key):
        return int(self.diagnostics.get(node, {}).get(key, '0'))

    def spin(self, seconds=0.0):
        end = time.monotonic() + seconds
        self.executor.spin_once(timeout_sec=0.01)
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def joint(self, topic, ns, names, position=(), velocity=(), effort=()):
        msg = JointState(name=list(names), position=list(position), velocity=list(velocity),
                         effort=list(effort))
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(ns // 10**9), int(ns % 10**9)
        self.pubs[topic].publish(msg)

    def now_ns(self):
        return time.time_ns()

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def rss_kb(pid):
    """Resident set size of a process [kB]."""
    with open(f'/proc/{pid}/status') as status:
        for line in status:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    raise AssertionError('no VmRSS')


BEAM_SENSORS = dict(position=[5e-4, 5e-4], velocity=[0.0, 0.0], effort=[1.0, 1.0])


@pytest.mark.network
def test_one_future_sensor_sample_does_not_stop_the_loop(tmp_path):
    """
    Case 1: a ``sensors`` message stamped 10^6 s ahead, onto a running lockstep loop.

    Before: the controller and the estimator dropped every later sample (not newer than the
    last one seen), the plant timed out. Now: refused and counted, the run completes.
    """
    steps = 1500
    net = Network(tmp_path, 'beam_pid', LOCKSTEP, duration=steps / RATE, domain=1)
    peer = Peer(net.domain)
    try:
        assert wait_for(lambda: peer.count('/controller', 'samples') > 50, START,
                        spin=peer.spin), peer.diagnostics
        assert wait_for(lambda: peer.pubs['sensors'].get_subscription_count() >= 3, 30,
                        spin=peer.spin)  # estimator, controller, recorder
        for _ in range(3):
            peer.joint('sensors', 10**15, ('A1', 'A2'), **BEAM_SENSORS)
            peer.spin(0.05)
        code = net.wait_run(120, spin=lambda: peer.spin(0.1))  # the recorder ends it
        assert code == 0, (code, net.log('plant')[-2000:], net.log('recorder')[-1000:])
        # counted and logged (the sim-time diagnostics stop with the run's clock)
        for node in ('controller', 'flux_estimator'):
            assert 'sensors stamped 1000000000000000 ns refused (ahead' in net.log(node), node
    finally:
        peer.close()
        net.close()


@pytest.mark.network
def test_a_burst_of_old_sensor_samples_does_not_take_the_timeline_over(tmp_path):
    """
    A bag's burst onto a running lockstep loop: 30 consecutive older ``sensors`` samples.

    Before: the third was followed as a plant restart, and once the live loop was more than
    the window (1 s) past the burst every live sample was refused as ahead: the plant timed
    out. Now each is refused as old and the run completes.
    """
    steps = 2500
    net = Network(tmp_path, 'beam_pid', LOCKSTEP, duration=steps / RATE, domain=1)
    peer = Peer(net.domain)
    try:
        assert wait_for(lambda: peer.count('/controller', 'samples') > 1200, START,
                        spin=peer.spin), peer.diagnostics
        assert wait_for(lambda: peer.pubs['sensors'].get_subscription_count() >= 3, 30,
                        spin=peer.spin)
        for k in range(30):
            peer.joint('sensors', k * 10**6, ('A1', 'A2'), **BEAM_SENSORS)
        code = net.wait_run(120, spin=lambda: peer.spin(0.1))  # the recorder ends it
        assert code == 0, (code, net.log('plant')[-2000:], net.log('controller')[-2000:])
        for node in ('controller', 'flux_estimator'):
            assert 'refused (old' in net.log(node), node
            assert 'restart followed' not in net.log(node), node
    finally:
        peer.close()
        net.close()


@pytest.mark.network
def test_a_restarted_lockstep_plant_is_followed(tmp_path):
    """Case 1: a second lockstep plant (stamps from 0 again) runs to its end as the first."""
    steps = 300
    net = Network(tmp_path, 'beam_pid', LOCKSTEP, duration=steps / RATE, domain=2)
    peer = Peer(net.domain)
    try:
        assert net.wait_run(START) == 0, net.log('plant')[-2000:]
        assert stop(net.processes['plant']) == 0  # it held its writers for the recorder
        params = yaml.safe_load(net.params.read_text())  # the second one ends by itself,
        params['/plant']['ros__parameters'].update(  # with no recorder (it ended the first)
            hold_at_end=False, expected_subscribers=2)
        net.params.write_text(yaml.safe_dump(params))
        net.start('plant')
        code = None
        deadline = time.monotonic() + 120
        while code is None and time.monotonic() < deadline:
            peer.spin(0.1)
            code = net.processes['plant'].poll()
        assert code == 0, (code, net.log('plant')[-2000:], net.log('controller')[-2000:])
        for node in ('controller', 'flux_estimator', 'disturbance'):
            assert 'restart followed' in net.log(node), node
    finally:
        peer.close()
        net.close()


@pytest.mark.network
def test_a_flood_of_future_flux_leaves_the_controller_flat(tmp_path):
    """
    Case 2: 40,000 ``flux`` messages stamped ahead; before, each was kept (+32 MB).

    The controller's memory stays flat and its loop keeps running.
    """
    net = Network(tmp_path, 'beam_pid', LOCKSTEP, domain=3)  # runs until stopped
    peer = Peer(net.domain)
    try:
        assert wait_for(lambda: peer.count('/controller', 'samples') > 50, START,
                        spin=peer.spin), peer.diagnostics
        assert wait_for(lambda: peer.pubs['flux'].get_subscription_count() >= 2, 30,
                        spin=peer.spin)  # controller, recorder
        pid = net.processes['controller'].pid
        before = rss_kb(pid)
        base = 10**15
        for k in range(40_000):
            peer.joint('flux', base + k * 10**6, ('A1', 'A2'), position=[1e-5, 1e-5],
                       effort=[1.0, 1.0])
            if k % 200 == 0:
                peer.spin(0.02)
        samples = peer.count('/controller', 'samples')
        peer.spin(3.0)
        grown = rss_kb(pid) - before
        assert grown < 8_000, f'controller RSS grew by {grown} kB'
        assert peer.count('/controller', 'samples') > samples  # the loop runs on
        assert peer.count('/controller', 'stamp_ahead') > 0, peer.diagnostics
    finally:
        peer.close()
        net.close()


@pytest.mark.network
def test_huge_wrench_injection_and_voltage_are_refused(tmp_path):
    """
    Case 3: 1e308 on ``disturbance``, ``sensor_injection`` and ``voltage`` of a realtime loop.

    Before: the plant's state went NaN for good, the injection had no bound, and the blended
    estimator's every later flux was non-finite. Now each is refused and counted; the rotor
    stays finite and the estimates finite.

    The controller and the disturbance node are stopped first: their messages at the loop rate
    would share the inputs' keep-last-5 queues with the test's, and a node that lags drops
    the oldest unread (by design: it works on the newest), so not every bad message would be
    taken and counted. The plant and the estimator go on sampling.
    """
    net = Network(tmp_path, 'beam_pid', REALTIME + ['flux_estimator.method:=blended'],
                  'realtime', domain=4)
    peer = Peer(net.domain)
    try:
        assert wait_for(lambda: peer.count('/controller', 'samples') > 200, START,
                        spin=peer.spin), peer.diagnostics
        for topic, count in (('disturbance', 2), ('sensor_injection', 2), ('voltage', 3)):
            assert wait_for(lambda: peer.pubs[topic].get_subscription_count() >= count, 30,
                            spin=peer.spin), topic
        for node in ('controller', 'disturbance'):
            assert stop(net.processes[node]) == 0, node
        assert wait_for(lambda: peer.count('/plant', 'watchdog_trips') >= 1, 30,
                        spin=peer.spin), peer.diagnostics['/plant']
        peer.spin(1.0)  # a diagnostics period: the counts below are the settled ones
        rejected = {n: peer.count(n, 'rejected') for n in ('/plant', '/flux_estimator')}
        for _ in range(3):
            now = peer.now_ns()
            wrench = WrenchStamped()
            wrench.header.stamp.sec, wrench.header.stamp.nanosec = now // 10**9, now % 10**9
            wrench.header.frame_id = 'beam'
            w = wrench.wrench
            w.force.x = w.force.y = w.force.z = 1e308
            w.torque.x = w.torque.y = w.torque.z = 1e308
            peer.pubs['disturbance'].publish(wrench)
            peer.joint('sensor_injection', now, ('theta',), position=[1e308])
            peer.joint('voltage', now, ('A1', 'A2'), effort=[1e308, 1e308])
            peer.spin(0.1)
        peer.rotor.clear()
        peer.flux.clear()
        peer.spin(3.0)
        assert peer.rotor and peer.flux
        positions = np.array([m.position for m in peer.rotor])
        assert np.all(np.isfinite(positions)) and np.all(np.abs(positions) < 0.0081)
        assert all(np.all(np.isfinite(m.position)) for m in peer.flux)

        def counted():  # each bad message refused and counted once: 9 at the plant, 3 here
            return tuple(peer.count(n, 'rejected') - rejected[n] for n in rejected)

        assert wait_for(lambda: counted() == (9, 3), 10, spin=peer.spin), (counted(),
                                                                           peer.diagnostics)
    finally:
        peer.close()
        net.close()


@pytest.mark.network
def test_a_wrench_beyond_the_rig_is_refused_and_one_within_expires(tmp_path):
    """
    Realtime: a torque of 1e5 N m on the beam (40 times its force capacity), then one of 10 N m.

    Before: both were taken (the bound was 1e5 N s x rate, 5e7 N at 500 Hz) and the last
    one was held for ever. Now the first is refused, the second expires after
    ``watchdog_ms`` (counted), and the rotor stays within its bearing.
    """
    net = Network(tmp_path, 'beam_pid', REALTIME, 'realtime', domain=2)
    peer = Peer(net.domain)
    try:
        assert wait_for(lambda: peer.count('/controller', 'samples') > 200, START,
                        spin=peer.spin), peer.diagnostics
        assert wait_for(lambda: peer.pubs['disturbance'].get_subscription_count() >= 2, 30,
                        spin=peer.spin)
        net.kill('disturbance')  # its own zero wrench would renew the one held
        rejected = peer.count('/plant', 'rejected')
        for torque in (1e5, 10.0):
            now = peer.now_ns()
            wrench = WrenchStamped()
            wrench.header.stamp.sec, wrench.header.stamp.nanosec = now // 10**9, now % 10**9
            wrench.header.frame_id = 'beam'
            wrench.wrench.torque.z = wrench.wrench.torque.y = wrench.wrench.torque.x = torque
            peer.pubs['disturbance'].publish(wrench)
            peer.spin(0.05)
        assert wait_for(lambda: peer.count('/plant', 'inputs_expired') >= 1, 10,
                        spin=peer.spin), peer.diagnostics.get('/plant')
        assert peer.count('/plant', 'rejected') >= rejected + 1, peer.diagnostics['/plant']
        peer.rotor.clear()
        peer.spin(1.0)
        positions = np.array([m.position for m in peer.rotor])
        assert positions.size and np.all(np.abs(positions) < 0.0081)
    finally:
        peer.close()
        net.close()


@pytest.mark.network
def test_a_recorder_started_first_records_every_sample_from_the_first(tmp_path):
    """
    Case 8: realtime, every node started by hand, the recorder first.

    Before: the plant published from its construction, so a recorder or a controller not yet
    matched missed the first samples (89-1481 reported). Now the plant waits until its peers
    are matched.
    """
    steps = 400
    net = Network(tmp_path, 'beam_pid', REALTIME + [f'plant.run_steps:={steps}'],
                  'realtime', domain=0)
    try:
        assert net.wait_run(START) == 0, net.log('plant')[-2000:]
    finally:  # the plant's readers acknowledged its samples; the recorder drains at its stop
        net.close()
    first = re.search(r'first sample stamped (\d+) ns', net.log('plant'))
    assert first, net.log('plant')[-2000:]
    data = read_bag(net.bag)
    for topic in ('sensors', 'truth/rotor', 'truth/coils'):
        stamps = data.joint(topic).stamp_ns
        assert stamps[0] == int(first.group(1)), topic
        assert len(stamps) == steps + 1, (topic, len(stamps))  # samples 0 .. steps
        assert np.all(np.diff(stamps) == 2_000_000)
    # and the loop was closed from the start (before, a plant that started before its
    # controller had matched ran these 0.8 s without a single voltage in the bag)
    assert len(data.joint('voltage').stamp_ns) > steps // 2
