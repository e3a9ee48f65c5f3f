"""
``plant`` node: integrates the selected rig and closes the loop at a fixed rate.

realtime: the plant steps on absolute deadlines of the monotonic clock at ``rate_hz``
(``pacing.Deadlines``; a timer only wakes it) holding the latest voltage; a voltage that does
not answer the sample just published is a stale step. A step taken after the next deadline
had passed is late (``deadline_misses``); the deadlines it passed are skipped
(``skipped_deadlines``), not made up by a burst, so the rig's time falls behind the wall clock
by them and the achieved rate (``/diagnostics``) says so; every sample is still published.
lockstep: the plant publishes ``/clock`` for sample k, waits for the disturbance of k (when
``wait_for_disturbance``), publishes the sensors of k, waits for the voltage stamped k (with
``wait_for_flux`` also for the flux estimate of k, so that no node of the loop can fall behind it)
and then integrates to k+1. After ``run_steps`` samples it stops; with ``hold_at_end`` (as
``amb run`` starts it) it keeps its writers and their history until it is stopped, so a recorder
behind the loop still gets the tail (the recorder then ends the run: ``lockstep_samples``).
Watchdog: with no valid voltage for ``watchdog_ms`` the coils are de-energized (0 V, they
free-wheel through R and the rotor lands on the backup bearing) until voltages return; in
lockstep the plant waits ``lockstep_timeout_s``, reports on ``/diagnostics`` and stops.

Start: in both timings the first sample waits until the loop's peers are matched (the
sensors subscribers ``expected_subscribers``, the controller's voltage, the estimator's flux,
and, with a recorder expected, every subscriber of the plant's topics that the graph shows),
logging what is missing every 2 s; realtime starts anyway after ``START_WAIT_S``. So a
recorder started first records every sample from the first.

Hostile input: voltages beyond ``voltage_bound``, wrenches beyond ``sync.wrench_bound`` (a
multiple of the rig's own force capacity) and sensor injections beyond
``sync.injection_bound`` are refused and counted; stamps ahead of the present sample or older
than the last accepted are refused and counted; the stores by stamp are bounded. A wrench or
an injection expires as a voltage does: held for ``watchdog_ms`` at most (wall time in
realtime, rig time in lockstep), then the plant goes on without it (``inputs_expired``). A
sub-step the integrator had to rescue (an input or rate so large that the state would not be
finite or would pass the backup bearing) reports ERROR on ``/diagnostics``; the rotor is then
held by the backup bearing. The integrator's work per sample is bounded for any finite input
(``integrator.max_trials``).
"""

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock as RosClock, ClockType
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .base import AmbNode
from .diagnostics import LatencyWindow
from .lifecycle import run_node
from .messages import input_qos
from .pacing import Deadlines
from .parameters import declare_params, declare_rig, declare_structural, stage_changes
from ..core.bag import topics as T
from ..core.plant_runner import PlantRunner
from ..core.plants import PlantParams
from ..core.wire import ClockWire, JointWire, WrenchWire
from .sync import (ACCEPTED, AHEAD_SAMPLES, REPEAT, HeldInput, StampStore, check_wrench,
                   injection_bound, window_gate, wrench_bound)

START_WAIT_S = 10.0   # realtime: longest wait for the peers before the first sample [s]
START_SETTLE_S = 1.0  # every peer matched this long before the first sample [s]


class PlantNode(AmbNode):
    """The rig simulator node."""

    def __init__(self):
        super().__init__('plant', ('stale', 'deadline_misses', 'skipped_deadlines',
                                   'touchdowns', 'saturated',
                                   'watchdog_trips', 'stamp_ahead', 'stamp_backwards',
                                   'rescued_steps', 'inputs_expired'))
        model, rate, self.timing = declare_structural(self, clock_source=True)
        options = PlantParams.from_dict(declare_params(self, PlantParams))
        self.plant = declare_rig(self, model, options)
        self.runner = PlantRunner(self.plant, rate)
        self.run_steps = self.declare_parameter('run_steps', 0, ParameterDescriptor(
            description='stop after this many samples (0 = run until stopped)')).value
        self.wait_disturbance = self.declare_parameter(
            'wait_for_disturbance', False, ParameterDescriptor(
                description='lockstep: wait for the disturbance of each sample',
                read_only=True)).value
        self.wait_flux = self.declare_parameter('wait_for_flux', False, ParameterDescriptor(
            description='lockstep: wait for the flux estimate of each sample as well as its '
            'voltage (so a restarted estimator loses no sample)', read_only=True)).value
        self.hold = self.declare_parameter('hold_at_end', False, ParameterDescriptor(
            description='lockstep: after run_steps keep the node (its writers and their '
            'history) until it is stopped, so a recorder behind the loop still gets the tail',
            read_only=True)).value
        self.expected = self.declare_parameter('expected_subscribers', 2, ParameterDescriptor(
            description='lockstep: sensors subscribers to wait for before the first sample',
            read_only=True)).value
        self.timeout = self.declare_parameter('lockstep_timeout_s', 5.0, ParameterDescriptor(
            description='lockstep: longest wait for an answer before stopping [s]')).value
        self.voltage_bound = self.declare_parameter('voltage_bound', 1e4, ParameterDescriptor(
            description='largest physical |voltage| (or |force|) accepted [V or N]')).value
        self.rescued_seen = 0     # rescued_steps at the last diagnostics
        self.latency = LatencyWindow()  # realtime: sample stamp -> arrival of its voltage
        plant, frame = self.plant, self.plant.NAME
        bound = injection_bound()
        self.wires = {
            T.SENSORS: JointWire(T.SENSORS, plant.COILS, frame),
            T.TRUTH_ROTOR: JointWire(T.TRUTH_ROTOR, plant.DOFS, frame),
            T.TRUTH_COILS: JointWire(T.TRUTH_COILS, plant.COILS, frame),
            T.VOLTAGE: JointWire(T.VOLTAGE, plant.COILS, frame, {
                'effort': (-self.voltage_bound, self.voltage_bound)}),
            T.SENSOR_INJECTION: JointWire(T.SENSOR_INJECTION, plant.DOFS, frame,
                                          {'position': (-bound, bound)}),
            T.DISTURBANCE: WrenchWire(frame),  # finite; its effect is bounded below
            T.FLUX: JointWire(T.FLUX, plant.COILS, frame),
        }
        period_ns = self.runner.period_ns
        self.gates = {'disturbance': window_gate('realtime', period_ns),
                      'sensor_injection': window_gate('realtime', period_ns)}
        self.window_ns = AHEAD_SAMPLES * period_ns  # lockstep: the plant is the present
        self.voltage = None          # latest valid command and its stamp
        self.voltage_stamp = -1
        self.flux_stamp = -1         # lockstep: the latest flux estimate's stamp
        self.last_valid = time.monotonic()
        self.tripped = False
        self.wrench_bound = wrench_bound(self.plant)
        self.wrench = None
        self.wrenches, self.injections = StampStore(), StampStore()  # lockstep: by stamp
        self.injection = np.zeros(self.plant.ndof)
        watchdog = options.watchdog_ms * 1e-3
        self.held = {'disturbance': HeldInput(watchdog), 'sensor_injection': HeldInput(watchdog)}
        self.cached = None
        self.run_over = False   # run_steps samples done (lockstep with hold_at_end: still up)
        self.clock_sent = None  # lockstep: the stamp /clock was last published for [ns]
        self.start_ns = 0
        self.state = 'starting'
        self.ready_since = None
        self.resend_after = 0.5
        self.progress = time.monotonic()
        self.created = time.monotonic()
        self.began = self.created
        self.reported_missing = self.created
        self.pub_sensors = self.create_loop_publisher(JointState, 'sensors')
        self.pub_rotor = self.create_loop_publisher(JointState, 'truth/rotor')
        self.pub_coils = self.create_loop_publisher(JointState, 'truth/coils')
        inputs = input_qos(self.timing)
        self.subscribe_bytes(JointState, 'voltage', self.on_voltage, inputs)
        self.subscribe_bytes(WrenchStamped, 'disturbance', self.on_disturbance, inputs)
        self.subscribe_bytes(JointState, 'sensor_injection', self.on_injection, inputs)
        self.recorder_unmatched = None  # what the run's recorder says it has no writer for
        self.recorder_watch = None
        if self.expected >= 3:  # a recorder expected: it must have matched every loop writer
            self.recorder_watch = self.create_subscription(
                DiagnosticArray, '/diagnostics', self.on_diagnostics, 50)
        stage_changes(self, self.prepare, self.commit)
        self.start_diagnostics()
        self.summary = dict(rig=model, rate_hz=rate, timing=self.timing,
                            amplifier=options.amplifier, run_steps=self.run_steps or None)
        if self.timing == 'realtime':
            self.start_timer = self.create_timer(0.01, self.realtime_watch)
        else:
            self.pub_clock = self.create_loop_publisher(Clock, '/clock')
            if self.wait_flux:
                self.subscribe_bytes(JointState, 'flux', self.on_flux, inputs)
            self.create_timer(0.01, self.lockstep_watch)

    # -- inputs ----------------------------------------------------------------------------
    def on_voltage(self, data):
        taken = self.take(self.wires[T.VOLTAGE], data, 'voltage')
        if taken is None:
            return
        stamp, (v,) = taken
        if not self.stamp_ok('voltage', stamp, self.voltage_stamp, self.sample_stamp()):
            return
        if self.timing == 'realtime' and stamp == self.sample_stamp() != self.voltage_stamp:
            self.latency.add(time.time_ns() - stamp)  # the answer to the sample sent last
        self.voltage, self.voltage_stamp = v, stamp
        self.last_valid = time.monotonic()
        if self.tripped:
            self.tripped = False
            self.get_logger().info('voltages are back: watchdog released')
        if self.state == 'wait_voltage' and self.answered():
            self.lockstep_advance()

    def on_flux(self, data):
        """Lockstep with ``wait_for_flux``: note the estimate of the present sample."""
        taken = self.take(self.wires[T.FLUX], data, 'flux')
        if taken is None or taken[0] != self.sample_stamp():
            return  # a resend or another sample's: only the present one counts
        self.flux_stamp = taken[0]
        if self.state == 'wait_voltage' and self.answered():
            self.lockstep_advance()

    def on_diagnostics(self, msg):
        """Note which loop topics the recorder of this namespace has no writer for (starting)."""
        name = self.get_namespace().rstrip('/') + '/recorder'
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if values.get('node') == name and 'writers_unmatched' in values:
                text = values['writers_unmatched']
                self.recorder_unmatched = set() if text == 'none' else set(text.split(','))

    def recorder_lacks(self):
        """
        List the loop topics the run's recorder has not matched a writer of yet.

        Only when a node named ``recorder`` runs in this namespace (another recorder, such as
        ``ros2 bag record``, says nothing on ``/diagnostics``); ``None`` until it has said.
        """
        ns = self.get_namespace()
        if ('recorder', ns) not in self.get_node_names_and_namespaces():
            return []
        if self.recorder_unmatched is None:
            return None
        required = set(T.PER_SAMPLE_TOPICS)
        if not self.wait_disturbance:  # no disturbance node: its topics may stay unmatched
            required -= set(T.LEAD_TOPICS)
        return sorted(required & self.recorder_unmatched)

    def answered(self):
        """Lockstep: the voltage (and with ``wait_for_flux`` the flux) of sample k are in."""
        ns = self.sample_stamp()
        return self.voltage_stamp == ns and (not self.wait_flux or self.flux_stamp == ns)

    def on_disturbance(self, data):
        taken = self.take(self.wires[T.DISTURBANCE], data, 'disturbance')
        if taken is None:
            return
        stamp, values = taken
        why = check_wrench(self.plant, values, self.wrench_bound)
        if why is not None:
            self.reject('disturbance', why)
            return
        if not self.input_stamp_ok('disturbance', stamp):
            return
        if self.timing == 'realtime':
            self.held['disturbance'].put((values[:3], values[3:]), time.monotonic())
            return
        self.wrenches.put(stamp, (values[:3], values[3:]))
        self.check_disturbance()

    def check_disturbance(self):
        """Lockstep: measure sample k once its wrench and injection are both here."""
        ns = self.sample_stamp()
        if self.state == 'wait_disturbance' and ns in self.wrenches and ns in self.injections:
            self.lockstep_measure()

    def on_injection(self, data):
        taken = self.take(self.wires[T.SENSOR_INJECTION], data, 'sensor_injection')
        if taken is None:
            return
        stamp, (values,) = taken
        if not self.input_stamp_ok('sensor_injection', stamp):
            return
        if self.timing == 'realtime':
            self.held['sensor_injection'].put(values, time.monotonic())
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
        self.wires[T.VOLTAGE].bounds['effort'] = (-self.voltage_bound, self.voltage_bound)

    # -- one sample ------------------------------------------------------------------------
    def sample_stamp(self):
        """Stamp of the present sample k [ns]."""
        return self.start_ns + self.runner.stamp_ns

    def publish_sample(self, clock=False):
        """Measure sample k and publish sensors (then ``/clock`` if ``clock``) and truth."""
        runner = self.runner
        runner.injection = self.injection
        if self.cached is not None and self.cached[0] == runner.k:
            sensors, rotor, coils = self.cached[1]  # a resend: the same sample, no new noise
        else:
            meas, truth = runner.sample()
            ns, w = self.sample_stamp(), self.wires
            sensors = w[T.SENSORS].encode(ns, meas.gaps, meas.gap_rates, meas.currents)
            rotor = w[T.TRUTH_ROTOR].encode(ns, truth['q'], truth['qd'], truth['Q'])
            coils = w[T.TRUTH_COILS].encode(ns, truth['flux'], truth['force'])
            self.cached = (runner.k, (sensors, rotor, coils))
        self.pub_sensors.publish(sensors)
        if clock:
            self.publish_clock()
        self.pub_rotor.publish(rotor)
        self.pub_coils.publish(coils)

    def hold_inputs(self, now_s):
        """Take the held wrench and injection at ``now_s`` [s]; expired ones are dropped."""
        timeout = self.runner.options.watchdog_ms * 1e-3  # as the voltage's watchdog
        for held in self.held.values():
            held.timeout_s = timeout
        self.wrench = self.held['disturbance'].get(now_s)
        injection = self.held['sensor_injection'].get(now_s)
        self.injection = np.zeros(self.plant.ndof) if injection is None else injection
        self.counts['inputs_expired'] = sum(h.expired for h in self.held.values())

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
            self.run_over = True
            self.finished = not (self.hold and self.timing == 'lockstep')

    # -- start ----------------------------------------------------------------------------
    def missing_peers(self):
        """
        List what the loop still lacks before the first sample (empty when ready).

        E = ``expected_subscribers`` (estimator, controller, and a recorder when 3): E
        sensors subscribers and E - 1 voltage subscribers (the plant's own among them; the
        estimator reads the voltage only for its ``blended`` method), the voltage and flux
        publishers, E - 1 flux subscribers, E - 2 subscribers of the truth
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
        need('voltage subscribers', self.count_subscribers('voltage'), e - 1)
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
        if self.recorder_watch is not None:
            lacks = self.recorder_lacks()
            if lacks is None:
                missing.append('the recorder\'s report of its writers')
            elif lacks:
                missing.append(f'the recorder\'s writers of {", ".join(lacks)}')
        return missing

    def stop_watching_recorder(self):
        """Stop reading the recorder's reports: the loop runs."""
        if self.recorder_watch is not None:
            self.destroy_subscription(self.recorder_watch)
            self.recorder_watch = None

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
        self.stop_watching_recorder()
        self.state = 'running'
        self.start_ns = self.get_clock().now().nanoseconds
        self.last_valid = time.monotonic()
        self.deadlines = Deadlines(self.runner.period_ns, time.monotonic_ns())
        self.publish_sample()
        self.get_logger().info(f'first sample stamped {self.start_ns} ns')
        self.create_timer(self.runner.dt, self.tick_realtime,  # the deadlines' clock
                          clock=RosClock(clock_type=ClockType.STEADY_TIME))

    def tick_realtime(self):
        if not self.deadlines.due(time.monotonic_ns()):
            return  # woken before the deadline (timer jitter)
        now = time.monotonic()
        command = self.voltage
        if self.voltage_stamp != self.sample_stamp():
            self.counts['stale'] += 1
        if now - self.last_valid > self.runner.options.watchdog_ms * 1e-3:
            if not self.tripped:
                self.tripped = True
                self.counts['watchdog_trips'] += 1
                self.get_logger().warn('no valid voltage: watchdog de-energizes the coils')
            command = None
        self.hold_inputs(now)
        self.advance(command)
        self.publish_sample()

    # -- lockstep --------------------------------------------------------------------------
    def lockstep_watch(self):
        if self.state == 'starting':
            if self.ready_to_start():
                self.lockstep_begin()
            return
        if self.run_over:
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
        self.stop_watching_recorder()
        self.state = 'running'
        self.began = time.monotonic()
        self.get_logger().info('lockstep: every peer matched; first sample')
        self.lockstep_clock()

    def lockstep_resend(self):
        """Publish the present sample's clock (and sensors) again; peers dedupe by stamp."""
        self.publish_clock()
        if self.state == 'wait_voltage':
            self.publish_sample()

    def publish_clock(self):
        self.clock_sent = self.sample_stamp()
        self.pub_clock.publish(ClockWire.encode(self.clock_sent))

    def lockstep_clock(self):
        """
        Begin sample k: measure it when its disturbance is here, else ask with ``/clock``.

        The sensors go out first (the critical path: estimator and controller); ``/clock``,
        which wakes the disturbance node and the recorder, follows them.
        """
        self.progress = time.monotonic()
        self.created = time.monotonic()
        self.reported_missing = self.created
        self.resend_after = 0.5
        ns = self.sample_stamp()
        if self.wait_disturbance and (ns not in self.wrenches or ns not in self.injections):
            self.state = 'wait_disturbance'
            self.publish_clock()
        else:
            self.lockstep_measure()

    def lockstep_measure(self):
        ns = self.sample_stamp()
        if ns in self.wrenches:
            self.held['disturbance'].put(self.wrenches.pop(ns), ns * 1e-9)
        if ns in self.injections:
            self.held['sensor_injection'].put(self.injections.pop(ns), ns * 1e-9)
        for store in (self.wrenches, self.injections):
            store.discard(lambda s: s < ns)
        self.hold_inputs(ns * 1e-9)  # a missing sample holds the last, watchdog_ms at most
        self.state = 'wait_voltage'
        self.publish_sample(clock=self.clock_sent != ns)
        if self.answered():  # already
            self.lockstep_advance()

    def lockstep_advance(self):
        self.advance(self.voltage)
        if self.run_over:
            self.state = 'done'
            wall = time.monotonic() - self.began
            held = '; holding the writers until stopped (hold_at_end)' if self.hold else ''
            self.get_logger().info(f'lockstep: {self.runner.k} samples in {wall:.3f} s of wall '
                                   f'time ({self.runner.k / max(wall, 1e-9):.0f} samples/s)'
                                   f'{held}')
            return
        self.lockstep_clock()

    # -- health ----------------------------------------------------------------------------
    def realtime_figures(self):
        """
        Late steps, stale fraction, achieved rate and loop latency of the run so far.

        ``stale_fraction``: stale steps over the steps; ``achieved_rate_fraction``: samples
        published per second of wall time since the first, over ``rate_hz``;
        ``loop_latency_us_p50``/``p99``: from a sample's stamp to the arrival of the voltage
        that answers it, over the last 10000 answers.
        """
        steps = max(self.deadlines.steps, 1)
        wall = (time.monotonic_ns() - self.deadlines.start_ns) * 1e-9
        p50, p99 = self.latency.percentiles(50, 99)
        return {'deadline_misses': self.deadlines.late,
                'skipped_deadlines': self.deadlines.skipped,
                'stale_fraction': round(self.counts['stale'] / steps, 6),
                'achieved_rate_fraction': round(self.deadlines.steps * self.runner.dt
                                                / max(wall, 1e-9), 6),
                'loop_latency_us_p50': p50, 'loop_latency_us_p99': p99}

    def status(self):
        values = dict(self.counts, loop_rate_hz=round(self.rate.rate(), 1), timing=self.timing,
                      sample=self.runner.k, state=self.state, watchdog=self.tripped,
                      touchdown_now=self.runner.touchdown)
        if self.timing == 'realtime' and self.state == 'running':
            values.update(self.realtime_figures())  # the deadlines' counts among them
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
