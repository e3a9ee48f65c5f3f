"""
``flux_estimator`` node: ``sensors`` in, ``flux`` out (same stamp), method changeable at runtime.

The ``blended`` method propagates with the voltage of the previous sample: from the first time
it is chosen the node subscribes to ``voltage`` (transient local, so a subscription made while
the loop runs still gets the last voltages), and in lockstep it then holds sensor sample k until
the voltage stamped k-1 has arrived, so the result does not depend on message order. The
``algebraic`` map needs no voltage: a node that never ran ``blended`` does not subscribe to it
(one delivery less per sample).
Stamps pass ``sync.StampGate`` (a sample far ahead or older than the last one is refused and
counted, a plant restart resets the filter and is followed); voltages beyond the largest
command a controller can send (``sync.COMMAND_MAX``) are refused and counted, and the
voltages kept by stamp are a bounded store.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile
from sensor_msgs.msg import JointState

from .base import AmbNode
from .lifecycle import run_node
from .messages import input_qos, INPUT_QOS, sensor_wire
from .parameters import declare_params, declare_rig, declare_structural, stage_changes
from ..core.bag import topics as T
from ..core.estimators import EstimatorParams, FluxEstimator
from ..core.signals import Measurement
from ..core.wire import JointWire
from .sync import ACCEPTED, COMMAND_MAX, REPEAT, RESTART, SampleJoin, window_gate

#: The lockstep voltage subscription: transient local, so one made while the loop runs gets the
#: last voltages the controller sent (the one of the sample before included). In realtime the
#: estimator takes the latest voltage and subscribes like to any input.
LOCKSTEP_VOLTAGE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=INPUT_QOS.depth,
                                  reliability=INPUT_QOS.reliability,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)


class FluxEstimatorNode(AmbNode):
    """The flux estimator node."""

    def __init__(self):
        super().__init__('flux_estimator', ('estimates',))
        model, rate, self.timing = declare_structural(self)
        params = EstimatorParams.from_dict(declare_params(self, EstimatorParams))
        self.plant = declare_rig(self, model)
        self.period_ns = int(round(1e9 / rate))
        self.estimator = FluxEstimator(self.plant, params, self.period_ns * 1e-9)
        # lockstep: sample k propagates with the voltage of k-1; realtime with the latest one
        self.join = SampleJoin({'sensors': 0, 'voltage': -self.period_ns}, size=64)
        self.latest_voltage = None
        self.gate = window_gate(self.timing, self.period_ns)
        self.follow_clock(self.timing)
        self.last = None          # (stamp, flux message) of the last estimate
        self.first = None
        self.residual = 0.0
        plant = self.plant
        self.wires = {T.SENSORS: sensor_wire(plant),
                      T.VOLTAGE: JointWire(T.VOLTAGE, plant.COILS, plant.NAME,
                                           {'effort': (-COMMAND_MAX, COMMAND_MAX)}),
                      T.FLUX: JointWire(T.FLUX, plant.COILS, plant.NAME)}
        self.pub = self.create_loop_publisher(JointState, 'flux')
        self.subscribe_bytes(JointState, 'sensors', self.on_sensors, input_qos(self.timing))
        self.voltage_sub = None
        self.follow_method(params.method)
        stage_changes(self, self.estimator.prepare, self.commit)
        self.start_diagnostics()
        self.summary = dict(rig=model, rate_hz=rate, timing=self.timing, method=params.method)

    def follow_method(self, method):
        """Subscribe to ``voltage`` once a method that propagates with it is chosen."""
        if method == 'blended' and self.voltage_sub is None:
            qos = LOCKSTEP_VOLTAGE_QOS if self.timing == 'lockstep' else input_qos(self.timing)
            self.voltage_sub = self.subscribe_bytes(JointState, 'voltage', self.on_voltage, qos)

    def commit(self, prepared):
        """Commit a parameter set (``EstimatorParams``, applied at the next sample)."""
        self.estimator.commit(prepared)
        self.follow_method(prepared.method)

    def on_voltage(self, data):
        taken = self.take(self.wires[T.VOLTAGE], data, 'voltage')
        if taken is None:
            return
        stamp, (v,) = taken
        present = self.gate.present(self.clock_ns())
        if present is not None and stamp > present + self.gate.window_ns:
            self.gate.counts['stamp_ahead'] += 1
            self.get_logger().warn(f'voltage stamped {stamp} ns refused (ahead of the '
                                   f'present {present} ns)', throttle_duration_sec=1.0)
            return
        if self.timing == 'realtime':  # the plant holds the latest voltage: so does this
            self.latest_voltage = v
            return
        self.estimate(self.join.put('voltage', stamp, v, self.needs))

    def on_sensors(self, data):
        taken = self.take(self.wires[T.SENSORS], data, 'sensors')
        if taken is None:
            return
        stamp, (gaps, rates, currents) = taken
        meas = Measurement(stamp, gaps, rates, currents)
        verdict = self.gate.check(meas.stamp_ns, self.clock_ns())
        if verdict == REPEAT:
            if self.last is not None and meas.stamp_ns == self.last[0]:
                self.pub.publish(self.last[1])  # a resend: answer the same again
            else:  # the plant still waits for a sample held for a voltage that was lost
                self.estimate(self.join.complete(meas.stamp_ns, ('sensors',)))
            return
        if verdict == RESTART:
            self.get_logger().warn(f'the sensor stamps went back to {meas.stamp_ns} ns: plant '
                                   f'restart followed, the filter reset',
                                   throttle_duration_sec=1.0)
            self.join.restart(meas.stamp_ns, self.gate.window_ns, clear=('sensors',))
            self.last, self.first = None, None
            self.estimator.reset()
        elif verdict not in ACCEPTED:
            self.get_logger().warn(f'sensors stamped {meas.stamp_ns} ns refused ({verdict}: '
                                   f'present {self.gate.last} ns)', throttle_duration_sec=1.0)
            return
        if self.first is None:
            self.first = meas.stamp_ns
        self.estimate(self.join.put('sensors', meas.stamp_ns, meas, self.needs))

    def needs(self, stamp):
        """
        Parts sample ``stamp`` waits for.

        In lockstep, once subscribed to ``voltage``, the voltage of k-1 (not at the first).
        """
        if self.timing == 'lockstep' and self.voltage_sub is not None and stamp != self.first:
            return ('sensors', 'voltage')
        return ('sensors',)

    def estimate(self, joined):
        """Propagate a complete sample ``(stamp, parts)`` of the join (None: not yet)."""
        if joined is None:
            return
        stamp, parts = joined
        meas = parts['sensors']
        if self.timing == 'lockstep':
            v_prev = self.join.get('voltage', stamp - self.period_ns)
        else:
            v_prev = self.latest_voltage
        est = self.estimator.update(meas, v_prev)
        alg = self.plant.flux_from_current(meas.gaps, meas.currents)
        self.residual = float(abs(est.flux - alg).max())
        msg = self.wires[T.FLUX].encode(meas.stamp_ns, est.flux, est.force)
        self.last = (meas.stamp_ns, msg)
        self.pub.publish(msg)
        self.counts['estimates'] += 1
        self.rate.tick()

    def status(self):
        values = dict(self.counts, **self.gate.counts, dropped=self.join.dropped,
                      loop_rate_hz=round(self.rate.rate(), 1),
                      method=self.estimator.params.method, residual_wb=f'{self.residual:.3e}')
        return 0, 'ok', values


def main(args=None):
    """Run the flux estimator node."""
    return run_node(FluxEstimatorNode, args, kernels=True)


if __name__ == '__main__':
    raise SystemExit(main())
