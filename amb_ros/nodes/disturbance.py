"""
``disturbance`` node: force/torque injection and sensor-side excitation.

It publishes ``disturbance`` and ``sensor_injection``; every setting changes at runtime.

lockstep: it answers each ``/clock`` tick of the plant with the wrench and injection of that
sample time and of the next ``LEAD`` ones (published ahead: the plant never waits for them, and
this node is off the loop's critical path).
realtime: a wall timer at ``rate_hz`` publishes them stamped with the present time, measured
from the first tick. A ``/clock`` stamp far ahead of the present or older than the last one
is refused and counted (``sync.StampGate``); a plant restart (the clock from 0 again) is
followed; the samples kept to answer a repeated tick are a bounded store.
"""

from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from .base import AmbNode
from .lifecycle import run_node
from .messages import input_qos
from .parameters import declare_params, declare_structural, stage_changes
from ..core.bag import topics as T
from ..core.disturbances import DisturbanceGenerator, DisturbanceParams
from ..core.params import lookup
from ..core.plants import PLANTS
from ..core.wire import ClockWire, JointWire, WrenchWire
from .sync import ACCEPTED, REPEAT, RESTART, StampStore, window_gate

LEAD = T.DISTURBANCE_LEAD  # lockstep: samples published ahead of /clock (< AHEAD_SAMPLES)


class DisturbanceNode(AmbNode):
    """The disturbance injection node."""

    def __init__(self):
        super().__init__('disturbance', ('published',))
        model, rate, self.timing = declare_structural(self)
        self.dofs = lookup(PLANTS, model, 'plant model').DOFS
        params = DisturbanceParams.from_dict(declare_params(self, DisturbanceParams))
        self.period_ns = int(round(1e9 / rate))
        self.generator = DisturbanceGenerator(params, self.period_ns * 1e-9, len(self.dofs))
        self.wrench_wire = WrenchWire(model)
        self.injection_wire = JointWire(T.SENSOR_INJECTION, self.dofs, model)
        self.sent = StampStore(8)  # stamp -> (wrench, injection) of the samples sent ahead
        self.sent_last = None      # the latest stamp published [ns]
        self.gate = window_gate('lockstep', self.period_ns)  # /clock: no other clock
        self.start_ns = None
        self.pub_wrench = self.create_loop_publisher(WrenchStamped, 'disturbance')
        self.pub_injection = self.create_loop_publisher(JointState, 'sensor_injection')
        stage_changes(self, self.generator.prepare, self.generator.commit)
        self.start_diagnostics()
        self.summary = dict(rig=model, rate_hz=rate, timing=self.timing, kind=params.kind,
                            channel=params.channel)
        if self.timing == 'lockstep':
            self.subscribe_bytes(Clock, '/clock', self.on_clock, input_qos(self.timing))
        else:
            self.create_timer(self.period_ns * 1e-9, self.on_timer)

    def on_clock(self, data):
        """
        Answer /clock of sample k, and publish up to sample k + ``LEAD`` ahead.

        Samples go out in order, each once (the noise must not advance twice); a repeated tick
        is answered from the cache. A parameter change therefore acts one sample later.
        """
        taken = self.take(ClockWire, data, '/clock')
        if taken is None:
            return
        stamp = taken
        verdict = self.gate.check(stamp)
        if verdict == RESTART:
            self.get_logger().warn(f'/clock went back to {stamp} ns: plant restart followed',
                                   throttle_duration_sec=1.0)
            self.sent.clear()
            self.sent_last = None
        elif verdict not in ACCEPTED and verdict != REPEAT:
            self.get_logger().warn(f'/clock {stamp} ns refused ({verdict}: present '
                                   f'{self.gate.last} ns)', throttle_duration_sec=1.0)
            return
        for k_stamp in range(stamp, stamp + (LEAD + 1) * self.period_ns, self.period_ns):
            if k_stamp in self.sent:
                if verdict == REPEAT and k_stamp == stamp:  # the plant asks for k again
                    self.pub_injection.publish(self.sent.get(k_stamp)[1])
                    self.pub_wrench.publish(self.sent.get(k_stamp)[0])
            elif self.sent_last is None or k_stamp > self.sent_last:
                self.publish(k_stamp, None)
        self.sent.discard(lambda s: s < stamp)

    def on_timer(self):
        now = self.get_clock().now().nanoseconds
        if self.start_ns is None:
            self.start_ns = now
        self.publish(now, (now - self.start_ns) * 1e-9)

    def publish(self, stamp, t):
        """Publish the wrench and injection at time ``t`` [s] (the stamp time if None)."""
        t = stamp * 1e-9 if t is None else t
        wrench, injected = self.generator.table([t])
        msg = self.wrench_wire.encode(stamp, wrench[0])
        injection = self.injection_wire.encode(stamp, injected[0])
        if self.timing == 'lockstep':  # kept to answer a resend of the tick
            self.sent.put(stamp, (msg, injection))
            self.sent_last = stamp
        self.pub_injection.publish(injection)
        self.pub_wrench.publish(msg)
        self.counts['published'] += 1

    def status(self):
        p = self.generator.params
        return 0, 'ok', {'kind': p.kind, 'channel': p.channel, 'amplitude': p.amplitude,
                         **self.counts, **self.gate.counts,
                         'dropped': self.sent.dropped}


def main(args=None):
    """Run the disturbance node."""
    return run_node(DisturbanceNode, args, kernels=True)


if __name__ == '__main__':
    raise SystemExit(main())
