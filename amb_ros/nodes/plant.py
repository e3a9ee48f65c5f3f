"""
``plant`` node: integrates the selected rig and closes the loop at a fixed rate.

realtime: a wall timer steps the plant at ``rate_hz`` holding the latest voltage; a voltage
that does not answer the sample just published is a stale step. lockstep: the plant publishes
``/clock`` for sample k, waits for the disturbance of k (when ``wait_for_disturbance``),
publishes the sensors of k, waits for the voltage stamped k and then integrates to k+1.
Watchdog: with no valid voltage for ``watchdog_ms`` the coils are de-energized (0 V, they
free-wheel through R and the rotor lands on the backup bearing) until voltages return; in
lockstep the plant waits ``lockstep_timeout_s``, reports on ``/diagnostics`` and stops.
"""

import time

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .common import (INPUT_QOS, LOOP_QOS, BadMessage, Diagnostics, RateMeter, declare_params,
                     declare_rig, declare_structural, joint_state, read_joint, run_node,
                     stage_changes, stamp_ns)
from ..core.plant_runner import PlantRunner
from ..core.plants import PlantParams


class PlantNode(Node):
    """The rig simulator node."""

    def __init__(self):
        super().__init__('plant')
        model, rate, self.timing = declare_structural(self)
        options = PlantParams.from_dict(declare_params(self, PlantParams))
        self.plant = declare_rig(self, model, options)
        self.runner = PlantRunner(self.plant, rate)
        self.run_steps = self.declare_parameter('run_steps', 0, ParameterDescriptor(
            description='stop after this many samples (0 = run until stopped)')).value
        self.wait_disturbance = self.declare_parameter(
            'wait_for_disturbance', False, ParameterDescriptor(
                description='lockstep: wait for the disturbance of each sample',
                read_only=True)).value
        self.expected = self.declare_parameter('expected_subscribers', 2, ParameterDescriptor(
            description='lockstep: sensors subscribers to wait for before the first sample',
            read_only=True)).value
        self.timeout = self.declare_parameter('lockstep_timeout_s', 5.0, ParameterDescriptor(
            description='lockstep: longest wait for an answer before stopping [s]')).value
        self.voltage_bound = self.declare_parameter('voltage_bound', 1e4, ParameterDescriptor(
            description='largest physical |voltage| (or |force|) accepted [V or N]')).value
        self.finished = False
        self.exit_code = 0
        self.counts = {'rejected': 0, 'stale': 0, 'deadline_misses': 0, 'touchdowns': 0,
                       'saturated': 0, 'watchdog_trips': 0}
        self.voltage = None          # latest valid command and its stamp
        self.voltage_stamp = -1
        self.last_valid = time.monotonic()
        self.tripped = False
        self.wrench = None
        self.wrenches, self.injections = {}, {}  # lockstep: by stamp (sent one sample ahead)
        self.injection = np.zeros(self.plant.ndof)
        self.rate = RateMeter()
        self.cached = None
        self.start_ns = 0
        self.state = 'starting'
        self.ready_since = None
        self.resend_after = 0.5
        self.progress = time.monotonic()
        self.pub_sensors = self.create_publisher(JointState, 'sensors', LOOP_QOS)
        self.pub_rotor = self.create_publisher(JointState, 'truth/rotor', LOOP_QOS)
        self.pub_coils = self.create_publisher(JointState, 'truth/coils', LOOP_QOS)
        self.create_subscription(JointState, 'voltage', self.on_voltage, INPUT_QOS)
        self.create_subscription(WrenchStamped, 'disturbance', self.on_disturbance, INPUT_QOS)
        self.create_subscription(JointState, 'sensor_injection', self.on_injection, INPUT_QOS)
        stage_changes(self, self.prepare, self.commit)
        self.diagnostics = Diagnostics(self, self.status)
        if self.timing == 'realtime':
            self.start_ns = self.get_clock().now().nanoseconds
            self.last_tick = time.monotonic()
            self.publish_sample()
            self.create_timer(self.runner.dt, self.tick_realtime)
        else:
            self.pub_clock = self.create_publisher(Clock, '/clock', LOOP_QOS)
            self.create_timer(0.01, self.lockstep_watch)

    # -- inputs ----------------------------------------------------------------------------
    def on_voltage(self, msg):
        try:
            (v,) = read_joint(msg, self.plant.COILS, ('effort',),
                              {'effort': (-self.voltage_bound, self.voltage_bound)})
        except BadMessage as err:
            self.counts['rejected'] += 1
            self.get_logger().warn(f'voltage rejected: {err}', throttle_duration_sec=1.0)
            return
        self.voltage, self.voltage_stamp = v, stamp_ns(msg)
        self.last_valid = time.monotonic()
        if self.tripped:
            self.tripped = False
            self.get_logger().info('voltages are back: watchdog released')
        if self.state == 'wait_voltage' and self.voltage_stamp == self.runner.stamp_ns + \
                self.start_ns:
            self.lockstep_advance()

    def on_disturbance(self, msg):
        w = msg.wrench
        values = np.array([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])
        if not np.all(np.isfinite(values)):
            self.counts['rejected'] += 1
            return
        self.wrenches[stamp_ns(msg)] = (values[:3], values[3:])
        if self.timing == 'realtime':
            self.wrench = self.wrenches.pop(stamp_ns(msg))
        self.check_disturbance()

    def check_disturbance(self):
        """Lockstep: measure sample k once its wrench and injection are both here."""
        ns = self.sample_stamp()
        if self.state == 'wait_disturbance' and ns in self.wrenches and ns in self.injections:
            self.lockstep_measure()

    def on_injection(self, msg):
        try:
            (values,) = read_joint(msg, self.plant.DOFS, ('position',))
        except BadMessage:
            self.counts['rejected'] += 1
            return
        self.injections[stamp_ns(msg)] = values
        if self.timing == 'realtime':
            self.injection = self.injections.pop(stamp_ns(msg))
        self.check_disturbance()

    NODE_ONLY = ('run_steps', 'lockstep_timeout_s', 'voltage_bound')

    def prepare(self, changes):
        """Prepare the runner's part of a parameter set; keep the node's own values aside."""
        node_only = {k: changes.pop(k) for k in self.NODE_ONLY if k in changes}
        return (self.runner.prepare(changes) if changes else None), node_only

    def commit(self, prepared):
        """Commit a set that succeeded (the runner applies it at the top of the next sample)."""
        change, node_only = prepared
        if change is not None:
            self.runner.commit(change)
        self.run_steps = node_only.get('run_steps', self.run_steps)
        self.timeout = node_only.get('lockstep_timeout_s', self.timeout)
        self.voltage_bound = node_only.get('voltage_bound', self.voltage_bound)

    # -- one sample ------------------------------------------------------------------------
    def sample_stamp(self):
        """Stamp of the present sample k [ns]."""
        return self.start_ns + self.runner.stamp_ns

    def publish_sample(self):
        """Measure sample k and publish sensors and truth."""
        runner = self.runner
        runner.injection = self.injection
        if self.cached is not None and self.cached[0] == runner.k:
            meas, truth = self.cached[1]  # a resend: the same sample, no new sensor noise
        else:
            meas, truth = runner.sample()
            self.cached = (runner.k, (meas, truth))
        ns = self.sample_stamp()
        frame = self.plant.NAME
        self.pub_sensors.publish(joint_state(ns, self.plant.COILS, meas.gaps, meas.gap_rates,
                                             meas.currents, frame))
        self.pub_rotor.publish(joint_state(ns, self.plant.DOFS, truth['q'], truth['qd'],
                                           truth['Q'], frame))
        self.pub_coils.publish(joint_state(ns, self.plant.COILS, truth['flux'], (),
                                           truth['force'], frame))

    def advance(self, command):
        """Integrate to the next sample."""
        self.runner.advance(command, self.wrench)
        self.counts['touchdowns'] += int(self.runner.touchdown)
        self.counts['saturated'] += int(self.runner.saturated)
        self.rate.tick()
        if self.run_steps and self.runner.k >= self.run_steps:
            self.finished = True

    # -- realtime --------------------------------------------------------------------------
    def tick_realtime(self):
        now = time.monotonic()
        if now - self.last_tick > 1.5 * self.runner.dt:  # a period was skipped
            self.counts['deadline_misses'] += 1
        self.last_tick = now
        command = self.voltage
        if self.voltage_stamp != self.sample_stamp():
            self.counts['stale'] += 1
        if time.monotonic() - self.last_valid > self.runner.options.watchdog_ms * 1e-3:
            if not self.tripped:
                self.tripped = True
                self.counts['watchdog_trips'] += 1
                self.get_logger().warn('no valid voltage: watchdog de-energizes the coils')
            command = None
        self.advance(command)
        self.publish_sample()

    # -- lockstep --------------------------------------------------------------------------
    def lockstep_watch(self):
        if self.state == 'starting':
            if self.graph_ready():
                if self.ready_since is None:
                    self.ready_since = time.monotonic()
                elif time.monotonic() - self.ready_since > 1.0:  # let every pair match
                    self.lockstep_begin()
            else:
                self.ready_since = None
            return
        if self.finished:
            return
        stalled = time.monotonic() - self.progress
        if stalled > self.resend_after:  # a message lost while peers matched: say it again
            self.resend_after += 0.5
            self.lockstep_resend()
        if stalled > self.timeout:
            self.get_logger().error(f'lockstep: no answer for sample {self.runner.k} within '
                                    f'{self.timeout:g} s; stopping')
            self.state = 'timed_out'
            self.diagnostics.publish()
            self.exit_code = 1
            self.finished = True

    def graph_ready(self):
        """Whether every peer of the loop is there (E = expected sensors subscribers)."""
        e = self.expected
        ok = (self.pub_sensors.get_subscription_count() >= e
              and self.count_publishers('voltage') >= 1 and self.count_subscribers('voltage') >= e
              and self.count_publishers('flux') >= 1
              and self.count_subscribers('flux') >= e - 1)
        if self.wait_disturbance:
            ok = ok and self.count_publishers('disturbance') >= 1 and \
                self.count_publishers('sensor_injection') >= 1
        return ok

    def lockstep_begin(self):
        self.state = 'running'
        self.lockstep_clock()

    def lockstep_resend(self):
        """Publish the present sample's clock (and sensors) again; peers dedupe by stamp."""
        self.publish_clock()
        if self.state == 'wait_voltage':
            self.publish_sample()

    def publish_clock(self):
        msg = Clock()
        ns = self.sample_stamp()
        msg.clock.sec, msg.clock.nanosec = int(ns // 10**9), int(ns % 10**9)
        self.pub_clock.publish(msg)

    def lockstep_clock(self):
        """Publish /clock of sample k, then wait for its disturbance (or measure)."""
        self.progress = time.monotonic()
        self.resend_after = 0.5
        ns = self.sample_stamp()
        self.publish_clock()
        if self.wait_disturbance and (ns not in self.wrenches or ns not in self.injections):
            self.state = 'wait_disturbance'
        else:
            self.lockstep_measure()

    def lockstep_measure(self):
        ns = self.sample_stamp()
        if ns in self.wrenches:
            self.wrench = self.wrenches.pop(ns)
        if ns in self.injections:
            self.injection = self.injections.pop(ns)
        for store in (self.wrenches, self.injections):
            for old in [s for s in store if s < ns]:
                del store[old]
        self.state = 'wait_voltage'
        self.publish_sample()
        if self.voltage_stamp == self.sample_stamp():  # answered already
            self.lockstep_advance()

    def lockstep_advance(self):
        self.advance(self.voltage)
        if self.finished:
            self.state = 'done'
            return
        self.lockstep_clock()

    # -- health ----------------------------------------------------------------------------
    def status(self):
        values = dict(self.counts, loop_rate_hz=round(self.rate.rate(), 1), timing=self.timing,
                      sample=self.runner.k, state=self.state, watchdog=self.tripped,
                      touchdown_now=self.runner.touchdown)
        level, message = 0, 'ok'
        if self.tripped or self.runner.touchdown:
            level, message = 1, 'watchdog tripped' if self.tripped else 'touchdown'
        if self.state == 'timed_out':
            level, message = 2, 'lockstep timed out'
        return level, message, values


def main(args=None):
    """Run the plant node."""
    return run_node(PlantNode, args, kernels=True)


if __name__ == '__main__':
    raise SystemExit(main())
