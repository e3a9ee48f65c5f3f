"""
Integration tests that start the real node processes.

Each session has its own ROS domain with localhost discovery; waits are bounded; every
process is ended by its PID.
"""

import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
import rclpy.executors
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from amb_ros.core.bag.reader import read_bag
from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import simulate
from amb_ros.nodes.disturbance import LEAD
from rosnet import Network, isolate, wait_for

pytestmark = pytest.mark.network  # every test here starts ROS nodes

isolate()

LOCKSTEP_BEAM = ['/**.rate_hz:=2000.0', 'plant.start_at_equilibrium:=true',
                 'plant.initial_position:=[0.0]', 'plant.computation_delay:=false',
                 'plant.noise_position:=0.0', 'plant.noise_velocity:=0.0',
                 'plant.noise_current:=0.0', 'plant.quant_position:=0.0',
                 'plant.quant_current:=0.0', 'plant.b_sat:=0.0', 'plant.v_max:=0.0',
                 'controller.pid.bias_flux_density:=0.4', 'controller.pid.omega:=100.0',
                 'controller.pid.current_bandwidth:=1500.0', 'controller.pid.voltage_limit:=0.0',
                 'controller.fl_flux_sum.poles:=[-60.0, -60.0, -60.0]',
                 'controller.fl_flux_sum.flux_pole:=-200.0', 'plant.lockstep_timeout_s:=30.0']
REALTIME_BEAM = ['/**.rate_hz:=500.0', 'controller.pid.omega:=40.0', 'plant.b_sat:=0.0',
                 'controller.pid.current_bandwidth:=150.0', 'plant.watchdog_ms:=100.0',
                 'disturbance.start_time:=1000.0', 'plant.computation_delay:=false']


class Probe:
    """An in-process rclpy node that listens to the loop and calls parameter services."""

    def __init__(self, domain=None):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('test_probe', context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.voltages = []
        self.laws = []
        self.diagnostics = {}
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(JointState, 'voltage', self.on_voltage, 100)
        self.node.create_subscription(String, 'controller/active_law',
                                      lambda m: self.laws.append(m.data), latched)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, 10)

    def on_voltage(self, msg):
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.voltages.append((t, list(msg.effort)))

    def on_diag(self, msg):
        for status in msg.status:  # named '<node>: loop'; the full name is a value
            values = {kv.key: kv.value for kv in status.values}
            self.diagnostics[values.get('node', status.name)] = values

    def spin(self, seconds=0.0):
        end = time.monotonic() + seconds
        self.executor.spin_once(timeout_sec=0.01)
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def kill_and_restart_controller(net, probe, down, back_within):
    """
    Kill the controller with kill -9 and start it again; return the plant's samples then.

    The plant's watchdog must trip; ``down`` seconds later the controller starts again, and
    the watchdog must clear within ``back_within`` seconds. Returned: the plant's sample
    counts at the kill and at the restart.
    """
    killed_at = int(probe.diagnostics['/plant']['sample'])
    net.kill('controller')
    assert wait_for(lambda: probe.diagnostics['/plant'].get('watchdog') == 'True', 10,
                    spin=probe.spin), probe.diagnostics.get('/plant')
    assert int(probe.diagnostics['/plant']['watchdog_trips']) >= 1
    probe.spin(down)
    restarted_at = int(probe.diagnostics['/plant']['sample'])
    net.start('controller')
    assert wait_for(lambda: probe.diagnostics['/plant'].get('watchdog') == 'False',
                    back_within, spin=probe.spin), (probe.diagnostics,
                                                    net.log('controller')[-1500:])
    return killed_at, restarted_at


def amb_param(net, *words):
    return subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'param', *words,
                           '--timeout', '10'], capture_output=True, text=True, timeout=60,
                          env=net.env)


@pytest.fixture(scope='module')
def lockstep(tmp_path_factory):
    net = Network(tmp_path_factory.mktemp('lockstep'), 'beam_pid', LOCKSTEP_BEAM + [
        'controller.shadow_laws:=[fl_flux_product]'], domain=1)
    try:
        probe = Probe(net.domain)
        try:
            yield net, probe
        finally:
            probe.close()
    finally:
        net.close()


#: The blended estimator reads the voltage of the sample before: every loop topic is in use.
EVERY_TOPIC = ['disturbance.start_time:=0.01', 'flux_estimator.method:=blended']


def run_equals_amb_sim(tmp_path, domain, composed=(), bit_for_bit=False):
    """
    Run ``beam_pid`` in lockstep for 0.03 s (``EVERY_TOPIC``); check its bag against amb sim.

    The sensors, voltage and flux equal ``amb sim``'s to 1e-12 (bit for bit when asked) and
    every loop topic holds one message per sample (the disturbance node's go out ahead).
    Returns the bag read back.
    """
    net = Network(tmp_path, 'beam_pid', EVERY_TOPIC, 'lockstep', duration=0.03, domain=domain,
                  composed=composed)
    try:
        assert net.wait_run(90.0) == 0, net.log('plant')[-3000:]
    finally:
        net.close()
    data = read_bag(net.bag)
    run = simulate(Scenario.load('beam_pid').override(EVERY_TOPIC), 0.03)
    sensors = data.joint('sensors')
    assert np.array_equal(sensors.stamp_ns, run['stamp_ns'])
    for got, want in ((sensors.position, run['gaps']), (sensors.velocity, run['gap_rates']),
                      (sensors.effort, run['currents']),
                      (data.joint('voltage').effort, run['voltage']),
                      (data.joint('flux').position, run['flux_est'])):
        if bit_for_bit:
            assert np.array_equal(got, want)
        else:
            assert np.all(np.abs(got - want) <= 1e-12 * np.maximum(np.abs(want), 1e-300))
    for topic in ('truth/rotor', 'truth/coils', 'flux', 'voltage', 'reference',
                  'controller/state', 'sensor_injection'):
        stamps = data.joint(topic).stamp_ns
        ahead = LEAD if topic == 'sensor_injection' else 0
        assert len(stamps) == len(run['stamp_ns']) + ahead, topic
        assert np.array_equal(stamps[:len(run['stamp_ns'])], run['stamp_ns']), topic
    return data


def test_lockstep_network_equals_amb_sim_sample_for_sample(tmp_path):
    data = run_equals_amb_sim(tmp_path, domain=2)
    wrenches = data.wrenches['/disturbance'][0]
    assert np.array_equal(wrenches, np.unique(wrenches))
    assert len(wrenches) == len(data.joint('sensor_injection').stamp_ns)


def test_law_switch_through_the_parameter_service_is_bumpless(lockstep):
    net, probe = lockstep
    assert wait_for(lambda: len(probe.voltages) > 400, 60, spin=probe.spin)
    assert probe.laws[-1] == 'pid'
    out = amb_param(net, 'set', 'controller', 'law', 'fl_flux_sum')
    assert out.stdout.strip() == 'Set parameter successful', out
    assert wait_for(lambda: probe.laws[-1] == 'fl_flux_sum', 30, spin=probe.spin)
    n_switch = len(probe.voltages)
    assert wait_for(lambda: len(probe.voltages) > n_switch + 200, 60, spin=probe.spin)
    v = np.array([e for _, e in probe.voltages])
    level = np.abs(v[n_switch - 300:n_switch - 150]).max()
    steps = np.abs(np.diff(v, axis=0)).max(axis=1)
    around = slice(n_switch - 150, n_switch + 150)
    # bumpless: no jump beyond a quarter of the holding voltage, no excursion beyond 1.5 times
    # it (an integrator not reset to the present state jumps by volts)
    assert steps[around].max() < 0.25 * level
    assert np.abs(v[around]).max() < 1.5 * level
    got = amb_param(net, 'get', 'controller', 'law').stdout.strip()
    assert got == 'String value is: fl_flux_sum'


def test_refused_switch_leaves_the_running_law_untouched(lockstep):
    net, probe = lockstep
    probe.spin(0.2)
    law = probe.laws[-1]
    out = amb_param(net, 'set', 'controller', 'law', 'backstepping')
    assert 'Setting parameter failed' in out.stdout and 'does not support the beam' in out.stdout
    out = amb_param(net, 'set', 'controller', f'{law}.omega' if law == 'pid'
                    else f'{law}.poles', '[-1.0, -2.0]')
    assert 'Setting parameter failed' in out.stdout
    out = amb_param(net, 'set', 'controller', 'fl_flux_sum.poles', '[-60.0, 5.0, -60.0]')
    assert 'Setting parameter failed' in out.stdout
    probe.spin(0.5)
    assert probe.laws[-1] == law
    assert amb_param(net, 'get', 'controller', 'law').stdout.strip() == f'String value is: {law}'
    count = len(probe.voltages)
    assert wait_for(lambda: len(probe.voltages) > count + 50, 30, spin=probe.spin)


def test_malformed_messages_are_rejected_and_counted(lockstep):
    net, probe = lockstep
    pub = probe.node.create_publisher(JointState, 'voltage', 10)
    sensors_pub = probe.node.create_publisher(JointState, 'sensors', 10)
    # matched by the plant, and by the estimator and the controller (the recorder takes no
    # volatile writer)
    assert wait_for(lambda: pub.get_subscription_count() >= 1
                    and sensors_pub.get_subscription_count() >= 2, 30, spin=probe.spin)
    bad = [JointState(name=['A1'], effort=[1.0]),
           JointState(name=['A1', 'A2'], effort=[float('nan'), 1.0]),
           JointState(name=['A1', 'A2'], effort=[1e9, 0.0]),
           JointState(name=['B1', 'B2'], effort=[0.0, 0.0])]
    for msg in bad:
        pub.publish(msg)
    sensors_pub.publish(JointState(name=['A1', 'A2'], position=[float('inf'), 0.0],
                                   velocity=[0.0, 0.0], effort=[0.0, 0.0]))
    count = len(probe.voltages)

    def counted():
        plant = probe.diagnostics.get('/plant', {})
        ctl = probe.diagnostics.get('/controller', {})
        return int(plant.get('rejected', 0)) >= 4 and int(ctl.get('rejected', 0)) >= 1

    assert wait_for(counted, 30, spin=probe.spin)
    assert wait_for(lambda: len(probe.voltages) > count + 50, 30, spin=probe.spin)


def test_amb_run_exits_1_naming_each_loop_topic_its_bag_lacks(tmp_path):
    """A recorder told to leave ``reference`` out: the run ends, ``amb run`` names the gap."""
    topics = '[sensors, flux, voltage, truth/rotor, truth/coils, controller/state, ' \
             'disturbance, sensor_injection, /clock]'
    out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'run', 'beam_pid',
                          '--duration', '0.01', '--no-plot', '--bag', str(tmp_path / 'bag'),
                          '-p', f'recorder.topics:={topics}'],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 1, out.stderr[-2000:]
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith('amb run: error: the bag') and 'reference 0 of 100' in last, last
    assert 'voltage' not in last and 'sensors' not in last  # the recorded topics are whole
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
