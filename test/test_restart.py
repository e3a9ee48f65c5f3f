"""
Lockstep survives a restart of any loop node, and the bag loses nothing silently.

Before: a controller killed with kill -9 and restarted 0.5 s later let the loop go on, but the
bag lacked 229 of 6000 voltages: the plant advanced on the new controller's answers before the
recorder had matched it. The loop publishers keep their history for late-joining readers
(transient local), so the recorder receives what it missed when it matches; what a killed
node takes with it is named at the end of the run.
"""

import re
import time

import pytest
import rclpy
import rclpy.executors
from sensor_msgs.msg import JointState

from amb_ros.core.bag.completeness import bag_completeness, describe_missing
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


#: The topics each killed node publishes (the plant, never killed, publishes the rest).
KILLED = {'controller': ('voltage', 'reference', 'controller/state'),
          'flux_estimator': ('flux',), 'disturbance': ('disturbance', 'sensor_injection')}


def test_each_loop_node_killed_and_restarted_loses_at_most_its_sample_in_flight_and_says_so(
        tmp_path):
    """
    Kill -9 each loop node in turn: the run completes, at most a sample in flight is lost.

    The bag misses at most the one sample each killed node had in flight, named by the recorder.
    A node killed between two of its publishes of one sample (the controller sends the voltage
    first, the plant goes on with it, the reference and state of that sample are never sent),
    or before DDS handed its last samples over, takes them with it: the recorder then ends the
    run with exit 1 and one error line naming each incomplete topic and its count, the same
    counts the bag gives. Before, such a run lost up to 400 samples silently.
    """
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
        code = net.wait_run(START)
    finally:
        watch.close()
        net.close()
    assert code in (0, 1), (code, net.log('plant')[-2000:], net.log('recorder')[-1000:])
    data = read_bag(net.bag)
    counts = bag_completeness(data, STEPS, PERIOD_NS)
    missing = {topic: want - held for topic, (held, want) in counts.items() if held < want}
    for topic in ('sensors', 'truth/rotor', 'truth/coils'):
        assert topic not in missing, counts  # the plant was never killed: every sample
    for node, topics in KILLED.items():  # at most the sample in flight of each killed node
        assert all(missing.get(topic, 0) <= 1 for topic in topics), (node, missing)
    report = re.search(r'the bag lacks samples: (.*)', net.log('recorder'))
    assert (code == 1) == bool(missing) == (report is not None), (code, missing)
    if missing:  # named exactly as the bag counts it
        assert report.group(1).strip() == describe_missing(
            {f'/{t}': c for t, c in counts.items()}), (report.group(1), counts)
