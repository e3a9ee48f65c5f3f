"""
``flux_estimator`` node: ``sensors`` in, ``flux`` out (same stamp), method changeable at runtime.

It propagates with the voltage of the previous sample; in lockstep it holds sensor sample k
until the voltage stamped k-1 has arrived, so the result does not depend on message order.
"""

from rclpy.node import Node
from sensor_msgs.msg import JointState

from .common import (INPUT_QOS, LOOP_QOS, BadMessage, Diagnostics, RateMeter, accept_sensors,
                     declare_params, declare_rig, declare_structural, joint_state, read_joint,
                     run_node, stage_changes, stamp_ns)
from ..core.estimators import EstimatorParams, FluxEstimator


class FluxEstimatorNode(Node):
    """The flux estimator node."""

    def __init__(self):
        super().__init__('flux_estimator')
        model, rate, self.timing = declare_structural(self)
        params = EstimatorParams.from_dict(declare_params(self, EstimatorParams))
        self.plant = declare_rig(self, model)
        self.period_ns = int(round(1e9 / rate))
        self.estimator = FluxEstimator(self.plant, params, self.period_ns * 1e-9)
        self.voltages = {}        # stamp -> voltage, the last few
        self.held = None          # lockstep: sensors waiting for the voltage of k-1
        self.last = None          # (stamp, flux message) of the last estimate
        self.first = None
        self.counts = {'rejected': 0, 'estimates': 0}
        self.residual = 0.0
        self.rate = RateMeter()
        self.pub = self.create_publisher(JointState, 'flux', LOOP_QOS)
        self.create_subscription(JointState, 'sensors', self.on_sensors, INPUT_QOS)
        self.create_subscription(JointState, 'voltage', self.on_voltage, INPUT_QOS)
        stage_changes(self, self.estimator.prepare, self.estimator.commit)
        Diagnostics(self, self.status)

    def on_voltage(self, msg):
        try:
            (v,) = read_joint(msg, self.plant.COILS, ('effort',))
        except BadMessage:
            self.counts['rejected'] += 1
            return
        stamp = stamp_ns(msg)
        self.voltages[stamp] = v
        if len(self.voltages) > 64:
            self.voltages.pop(min(self.voltages))
        if self.held is not None and stamp == self.held.stamp_ns - self.period_ns:
            meas, self.held = self.held, None
            self.estimate(meas)

    def on_sensors(self, msg):
        meas = accept_sensors(self, msg)
        if meas is None:
            return
        if self.last is not None and meas.stamp_ns <= self.last[0]:
            if meas.stamp_ns == self.last[0]:  # a resend: answer the same again
                self.pub.publish(self.last[1])
            return
        if self.first is None:
            self.first = meas.stamp_ns
        previous = meas.stamp_ns - self.period_ns
        if (self.timing == 'lockstep' and meas.stamp_ns != self.first
                and previous not in self.voltages):
            self.held = meas
            return
        self.estimate(meas)

    def estimate(self, meas):
        previous = meas.stamp_ns - self.period_ns
        if self.timing == 'lockstep':
            v_prev = self.voltages.get(previous)
        else:  # realtime: the latest voltage is the one held by the plant
            v_prev = self.voltages[max(self.voltages)] if self.voltages else None
        est = self.estimator.update(meas, v_prev)
        alg = self.plant.flux_from_current(meas.gaps, meas.currents)
        self.residual = float(abs(est.flux - alg).max())
        msg = joint_state(meas.stamp_ns, self.plant.COILS, est.flux, (), est.force,
                          self.plant.NAME)
        self.last = (meas.stamp_ns, msg)
        self.pub.publish(msg)
        self.counts['estimates'] += 1
        self.rate.tick()

    def status(self):
        values = dict(self.counts, loop_rate_hz=round(self.rate.rate(), 1),
                      method=self.estimator.params.method, residual_wb=f'{self.residual:.3e}')
        return 0, 'ok', values


def main(args=None):
    """Run the flux estimator node."""
    return run_node(FluxEstimatorNode, args, kernels=True)


if __name__ == '__main__':
    raise SystemExit(main())
