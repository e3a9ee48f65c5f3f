"""
Lockstep survives a restart of any loop node, and the bag loses nothing.

Before: a controller killed with kill -9 and restarted 0.5 s later let the loop go on, but the
bag lacked 229 of 6000 voltages: the plant advanced on the new controller's answers before the
recorder had matched it. The loop publishers keep their history for late-joining readers
(transient local), so the recorder receives what it missed when it matches.
"""

import time

import numpy as np
import pytest
import rclpy
import rclpy.executors
from sensor_msgs.msg import JointState

from amb_ros.core.bag.reader import read_bag
from amb_ros.core.wire import stamp_of
from rosnet import Network, isolate, wait_for

pytestmark = pytest.mark.network  # every test here starts ROS nodes

RATE = 1000.0
STEPS = 1200
PERIOD_NS = int(1e9 / RATE)
OVERRIDES = [f'/**.rate_hz:={RATE}', 'plant.computation_delay:=false',
             'controller.pid.omega:=100.0', 'controller.pid.current_bandwidth:=1500.0',
             'plant.lockstep_timeout_s:=60.0']
START = 300  # [s] bound of a start (the kernels may be compiled first)
LOOP = ('sensors', 'truth/rotor', 'truth/coils', 'flux', 'voltage', 'reference',
        'controller/state', 'sensor_injection')


def setup_module():
    isolate()


class Progress:
    """Follows the plant's sample stamps from outside the loop."""

    def __init__(self, domain):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('restart_watch', context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.latest = -1
        self.node.create_subscription(JointState, 'sensors', self.on_sensors, 100, raw=True)

    def on_sensors(self, data):
        self.latest = max(self.latest, stamp_of(data) // PERIOD_NS)

    def spin(self):
        self.executor.spin_once(timeout_sec=0.02)

    def close(self):
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def test_each_loop_node_killed_and_restarted_leaves_every_sample_in_the_bag(tmp_path):
    net = Network(tmp_path, 'beam_pid', OVERRIDES, duration=STEPS / RATE, domain=4)
    watch = Progress(net.domain)
    try:
        for node, at in (('controller', 200), ('flux_estimator', 500),
                         ('disturbance', 800)):
            assert wait_for(lambda: watch.latest >= at, START, spin=watch.spin), (
                node, watch.latest, net.log('plant')[-1500:])
            net.kill(node)
            time.sleep(0.5)
            net.start(node)
        assert net.wait_run(START) == 0, net.log('plant')[-2000:]
    finally:
        watch.close()
        net.close()
    data = read_bag(net.bag)
    sensors = np.unique(data.joint('sensors').stamp_ns)
    assert np.array_equal(sensors, np.arange(len(sensors)) * PERIOD_NS)  # no sample skipped
    assert len(sensors) >= STEPS
    for topic in LOOP[1:]:
        missing = np.setdiff1d(sensors, data.joint(topic).stamp_ns)
        assert missing.size == 0, (topic, missing.size, missing[:5])
    wrench_stamps = data.wrenches['/disturbance'][0]
    assert np.setdiff1d(sensors, wrench_stamps).size == 0
