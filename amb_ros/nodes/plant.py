"""
``plant`` node: integrates the selected rig and closes the loop at a fixed rate.

realtime: a wall timer steps the plant at ``rate_hz`` holding the latest voltage; a voltage
that does not answer the sample just published is a stale step. lockstep: the plant publishes
``/clock`` for sample k, waits for the disturbance of k (when ``wait_for_disturbance``),
publishes the sensors of k, waits for the voltage stamped k and then integrates to k+1.
Watchdog: with no valid voltage for ``watchdog_ms`` the coils are de-energized (0 V, they
free-wheel through R and the rotor lands on the backup bearing) until voltages return; in
lockstep the plant waits ``lockstep_timeout_s``, reports on ``/diagnostics`` and stops.

Start: in both timings the first sample waits until the loop's peers are matched (the
sensors subscribers ``expected_subscribers``, the controller's voltage, the estimator's flux,
and, with a recorder expected, every subscriber of the plant's topics that the graph shows),
logging what is missing every 2 s; realtime starts anyway after ``START_WAIT_S``. So a
recorder started first records every sample from the first.

Hostile input: voltages beyond ``voltage_bound``, wrenches beyond ``sync.wrench_bound`` and
sensor injections beyond ``sync.injection_bound`` are refused and counted; stamps ahead of the
present sample or older than the last accepted are refused and counted; the stores by stamp
are bounded. A sub-step the integrator had to rescue (an input or rate so large that the
state would not be finite or would pass the backup bearing) reports ERROR on
``/diagnostics``; the rotor is then held by the backup bearing.
"""

import time

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .common import (INPUT_QOS, LOOP_QOS, BadMessage, Diagnostics, RateMeter, declare_params,
                     declare_rig, declare_structural, joint_state, read_joint, run_node,
                     stage_changes, stamp_ns)
from ..core.plant_runner import PlantRunner
from ..core.plants import PlantParams
from .sync import (ACCEPTED, AHEAD_SAMPLES, REPEAT, StampStore, check_wrench, injection_bound,
                   window_gate, wrench_bound)

START_WAIT_S = 10.0   # realtime: longest wait for the peers before the first sample [s]
START_SETTLE_S = 1.0  # every peer matched this long before the first sample [s]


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
                       'saturated': 0, 'watchdog_trips': 0, 'stamp_ahead': 0,
                       'stamp_backwards': 0, 'rescued_steps': 0}
        self.rescued_seen = 0     # rescued_steps at the last diagnostics
        self.bounds = {'wrench': wrench_bound(rate), 'injection': injection_bound()}
        period_ns = self.runner.period_ns
        self.gates = {'disturbance': window_gate('realtime', period_ns),
                      'sensor_injection': window_gate('realtime', period_ns)}
        self.window_ns = AHEAD_SAMPLES * period_ns  # lockstep: the plant is the present
        self.voltage = None          # latest valid command and its stamp
        self.voltage_stamp = -1
        self.last_valid = time.monotonic()
        self.tripped = False
        self.wrench = None
        self.wrenches, self.injections = StampStore(), StampStore()  # lockstep: by stamp
        self.injection = np.zeros(self.plant.ndof)
        self.rate = RateMeter()
        self.cached = None
        self.start_ns = 0
        self.state = 'starting'
        self.ready_since = None
        self.resend_after = 0.5
        self.progress = time.monotonic()
        self.created = time.monotonic()
        self.reported_missing = self.created
        self.pub_sensors = self.create_publisher(JointState, 'sensors', LOOP_QOS)
        self.pub_rotor = self.create_publisher(JointState, 'truth/rotor', LOOP_QOS)
        self.pub_coils = self.create_publisher(JointState, 'truth/coils', LOOP_QOS)
        self.create_subscription(JointState, 'voltage', self.on_voltage, INPUT_QOS)
        self.create_subscription(WrenchStamped, 'disturbance', self.on_disturbance, INPUT_QOS)
        self.create_subscription(JointState, 'sensor_injection', self.on_injection, INPUT_QOS)
        stage_changes(self, self.prepare, self.commit)
        self.diagnostics = Diagnostics(self, self.status)
        if self.timing == 'realtime':
            self.start_timer = self.create_timer(0.01, self.realtime_watch)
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
        stamp = stamp_ns(msg)
        if not self.stamp_ok('voltage', stamp, self.voltage_stamp, self.sample_stamp()):
            return
        self.voltage, self.voltage_stamp = v, stamp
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
        reason = check_wrench(values, self.bounds['wrench'])
        if reason is not None:
            self.counts['rejected'] += 1
            self.get_logger().warn(f'disturbance rejected: {reason}', throttle_duration_sec=1.0)
            return
        stamp = stamp_ns(msg)
        if not self.input_stamp_ok('disturbance', stamp):
            return
        if self.timing == 'realtime':
            self.wrench = (values[:3], values[3:])
            return
        self.wrenches.put(stamp, (values[:3], values[3:]))
        self.check_disturbance()

    def check_disturbance(self):
        """Lockstep: measure sample k once its wrench and injection are both here."""
        ns = self.sample_stamp()
        if self.state == 'wait_disturbance' and ns in self.wrenches and ns in self.injections:
            self.lockstep_measure()

    def on_injection(self, msg):
        bound = self.bounds['injection']
        try:
            (values,) = read_joint(msg, self.plant.DOFS, ('position',),
                                   {'position': (-bound, bound)})
        except BadMessage as err:
            self.counts['rejected'] += 1
            self.get_logger().warn(f'sensor_injection rejected: {err}',
                                   throttle_duration_sec=1.0)
            return
        stamp = stamp_ns(msg)
        if not self.input_stamp_ok('sensor_injection', stamp):
            return
        if self.timing == 'realtime':
            self.injection = values
            return
        self.injections.put(stamp, values)
        self.check_disturbance()

    def stamp_ok(self, topic, stamp, low, high):
        """Accept ``stamp`` in ``[low, high]`` [ns]; count and log a refusal."""
        if low <= stamp <= high:
            return True
        kind = 'stamp_ahead' if stamp > high else 'stamp_backwards'
        self.counts[kind] += 1
        self.get_logger().warn(f'{topic} stamped {stamp} ns refused ({kind}; accepted '
                               f'{low} .. {high} ns)', throttle_duration_sec=1.0)
        return False

    def input_stamp_ok(self, topic, stamp):
        """
        Check the stamp of a disturbance or injection sample.

        lockstep: the present sample or one of the next few (they are sent ahead); realtime:
        not ahead of the wall clock, not older than the last one (``sync.StampGate``).
        """
        if self.timing == 'lockstep':
            ns = self.sample_stamp()
            if ns - self.window_ns <= stamp < ns:
                return False  # a late repeat of a sample already used: not an error
            return self.stamp_ok(topic, stamp, ns, ns + self.window_ns)
        gate = self.gates[topic]
        verdict = gate.check(stamp, self.get_clock().now().nanoseconds)
        if verdict in ACCEPTED or verdict == REPEAT:
            return True
        kind = 'stamp_ahead' if verdict == 'ahead' else 'stamp_backwards'
        self.counts[kind] += 1
        self.get_logger().warn(f'{topic} stamped {stamp} ns refused ({kind})',
                               throttle_duration_sec=1.0)
        return False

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
        if self.runner.rescued:
            self.counts['rescued_steps'] += 1
            self.get_logger().error('unsound integration step (input or rate beyond the rig): '
                                    'rotor held by the backup bearing',
                                    throttle_duration_sec=1.0)
        self.rate.tick()
        if self.run_steps and self.runner.k >= self.run_steps:
            self.finished = True

    # -- start ----------------------------------------------------------------------------
    def missing_peers(self):
        """
        List what the loop still lacks before the first sample (empty when ready).

        E = ``expected_subscribers`` (estimator, controller, and a recorder when 3): E
        sensors subscribers and E voltage subscribers (the plant's own among them), the
        voltage and flux publishers, E - 1 flux subscribers, E - 2 subscribers of the truth
        topics (the recorder), and every subscriber the graph shows on the plant's topics
        matched to its publisher.
        """
        e = self.expected
        missing = []

        def need(what, have, want):
            if have < want:
                missing.append(f'{what} {have} of {want}')

        need('sensors subscribers', self.pub_sensors.get_subscription_count(), e)
        need('voltage publishers', self.count_publishers('voltage'), 1)
        need('voltage subscribers', self.count_subscribers('voltage'), e)
        need('flux publishers', self.count_publishers('flux'), 1)
        need('flux subscribers', self.count_subscribers('flux'), e - 1)
        if self.wait_disturbance:
            need('disturbance publishers', self.count_publishers('disturbance'), 1)
            need('sensor_injection publishers', self.count_publishers('sensor_injection'), 1)
        for pub in (self.pub_sensors, self.pub_rotor, self.pub_coils):
            matched = pub.get_subscription_count()
            if pub is not self.pub_sensors:
                need(f'{pub.topic_name} subscribers', matched, e - 2)
            need(f'{pub.topic_name} subscribers matched', matched,
                 self.count_subscribers(pub.topic_name))
        return missing

    def ready_to_start(self, bound=None):
        """
        Tell whether the first sample may go out: every peer matched ``START_SETTLE_S``.

        Logs what is missing every 2 s; after ``bound`` [s] (realtime) it starts anyway.
        """
        now = time.monotonic()
        missing = self.missing_peers()
        if not missing:
            if self.ready_since is None:
                self.ready_since = now
            return now - self.ready_since > START_SETTLE_S
        self.ready_since = None
        if bound is not None and now - self.created > bound:
            self.get_logger().warn(f'starting after {bound:g} s without: {", ".join(missing)}')
            return True
        if now - self.reported_missing >= 2.0:
            self.reported_missing = now
            self.get_logger().info(f'waiting for the loop: {", ".join(missing)}')
        return False

    # -- realtime --------------------------------------------------------------------------
    def realtime_watch(self):
        """Start the realtime loop once its peers are matched (or after ``START_WAIT_S``)."""
        if self.state != 'starting' or not self.ready_to_start(START_WAIT_S):
            return
        self.start_timer.cancel()
        self.state = 'running'
        self.start_ns = self.get_clock().now().nanoseconds
        self.last_tick = time.monotonic()
        self.last_valid = time.monotonic()
        self.publish_sample()
        self.get_logger().info(f'first sample stamped {self.start_ns} ns')
        self.create_timer(self.runner.dt, self.tick_realtime)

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
            if self.ready_to_start():
                self.lockstep_begin()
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
        self.created = time.monotonic()
        self.reported_missing = self.created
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
            store.discard(lambda s: s < ns)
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

    def close(self):
        """After the last of ``run_steps``: let the subscribers acknowledge it (at most 1 s)."""
        if self.finished and self.state != 'timed_out':
            for pub in (self.pub_sensors, self.pub_rotor, self.pub_coils):
                pub.wait_for_all_acked(Duration(seconds=1.0))

    # -- health ----------------------------------------------------------------------------
    def status(self):
        values = dict(self.counts, loop_rate_hz=round(self.rate.rate(), 1), timing=self.timing,
                      sample=self.runner.k, state=self.state, watchdog=self.tripped,
                      touchdown_now=self.runner.touchdown)
        level, message = 0, 'ok'
        if self.tripped or self.runner.touchdown:
            level, message = 1, 'watchdog tripped' if self.tripped else 'touchdown'
        if self.counts['rescued_steps'] > self.rescued_seen:
            self.rescued_seen = self.counts['rescued_steps']
            level, message = 2, 'unsound integration step: rotor held by the backup bearing'
        if self.state == 'timed_out':
            level, message = 2, 'lockstep timed out'
        return level, message, values


def main(args=None):
    """Run the plant node."""
    return run_node(PlantNode, args, kernels=True)


if __name__ == '__main__':
    raise SystemExit(main())
