"""
``controller`` node: runs the active law on each sensor sample and publishes the voltages.

It pairs ``sensors`` and ``flux`` of the same stamp (laws that need no flux do not wait for it),
answers with ``voltage`` stamped with that sample, and publishes its reference. ``law``,
``shadow_laws``, ``fallback_law``, the reference and every gain (``<law>.<gain>``) change at
runtime: a change is validated by building and configuring the law first, refused with the
reason if that fails, and swapped in at the next sample with a bumpless reset.
``controller/active_law`` (transient local) always names the law now driving the coils.
Stamps pass ``sync.StampGate``: a sensor sample far ahead of the present or older than the
last one is refused and counted, a plant restart (stamps from 0 again) resets the law and is
followed; the fluxes waiting for their sensors are a bounded store.
"""

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from .base import AmbNode
from .lifecycle import run_node
from .messages import input_qos, LATCHED_QOS, sensor_wire
from .parameters import declare_params, declare_rig, declare_structural, stage_changes
from ..core.bag import topics as T
from ..core.controller_core import ControllerCore, ControllerParams
from ..core.laws import LAWS, laws_for
from ..core.signals import FluxEstimate, Measurement
from ..core.simulation import state_names
from ..core.wire import JointWire
from .sync import ACCEPTED, AHEAD, REPEAT, RESTART, SampleJoin, window_gate


class ControllerNode(AmbNode):
    """The controller node."""

    def __init__(self):
        super().__init__('controller', ('samples', 'fallbacks', 'zeroed', 'switches'))
        model, rate, self.timing = declare_structural(self)
        self.plant = declare_rig(self, model)
        params = ControllerParams.from_dict(declare_params(self, ControllerParams))
        gains = {name: declare_params(self, LAWS[name].Gains, name + '.')
                 for name in laws_for(model)}
        self.core = ControllerCore(self.plant, params, gains, 1.0 / rate)
        self.gate = window_gate(self.timing, int(round(1e9 / rate)))
        self.follow_clock(self.timing)
        self.join = SampleJoin({'sensors': 0, 'flux': 0})  # flux k pairs with sensors k
        self.t0 = None
        self.last_voltage = None
        self.state_names = state_names(model)
        plant, frame = self.plant, self.plant.NAME
        self.wires = {T.SENSORS: sensor_wire(plant),
                      T.FLUX: JointWire(T.FLUX, plant.COILS, frame),
                      T.VOLTAGE: JointWire(T.VOLTAGE, plant.COILS, frame),
                      T.REFERENCE: JointWire(T.REFERENCE, plant.DOFS, frame),
                      T.CONTROLLER_STATE: JointWire(T.CONTROLLER_STATE, self.state_names,
                                                    frame)}
        self.state = np.full(len(self.state_names), np.nan)
        column = {n: k for k, n in enumerate(self.state_names)}
        # controller/state columns of each law's info entries, looked up once
        self.state_columns = {law: [(e, column[f'{law}.{e}']) for e in LAWS[law].STATE]
                              for law in laws_for(model)}
        self.pub_voltage = self.create_loop_publisher(JointState, 'voltage')
        self.pub_reference = self.create_loop_publisher(JointState, 'reference')
        self.pub_law = self.create_publisher(String, 'controller/active_law', LATCHED_QOS)
        self.pub_state = self.create_loop_publisher(JointState, 'controller/state')
        self.pub_shadow = {}
        inputs = input_qos(self.timing)
        self.subscribe_bytes(JointState, 'sensors', self.on_sensors, inputs)
        self.subscribe_bytes(JointState, 'flux', self.on_flux, inputs)
        stage_changes(self, self.core.prepare, self.core.commit)
        self.start_diagnostics()
        self.summary = dict(rig=model, rate_hz=rate, timing=self.timing, law=params.law,
                            fallback_law=params.fallback_law,
                            shadow_laws=params.shadow_laws or None)
        self.announce()

    # -- inputs ----------------------------------------------------------------------------
    def needs_flux(self):
        core = self.core
        laws = list(core.slots) + [law for c in core.pending for law in
                                   (c.chosen, c.fallback, *(c.shadows or ())) if law]
        return any(law.NEEDS_FLUX for law in laws)

    def on_sensors(self, data):
        taken = self.take(self.wires[T.SENSORS], data, 'sensors')
        if taken is None:
            return
        stamp, (gaps, rates, currents) = taken
        verdict = self.gate.check(stamp, self.clock_ns())
        if verdict == REPEAT and stamp == self.join.done:
            if self.last_voltage is not None:
                self.pub_voltage.publish(self.last_voltage)  # a resend: the same answer
            return
        if verdict == RESTART:
            self.restart(stamp)
        elif verdict not in ACCEPTED and verdict != REPEAT:
            self.get_logger().warn(f'sensors stamped {stamp} ns refused ({verdict}: present '
                                   f'{self.gate.last} ns)', throttle_duration_sec=1.0)
            return
        if self.t0 is None:  # the law's time runs from the first sample (realtime stamps
            self.t0 = stamp  # are wall-clock; lockstep starts at 0 either way)
        self.compute(self.join.put('sensors', stamp, Measurement(stamp, gaps, rates, currents),
                                   self.needs))

    def restart(self, stamp):
        """Follow a restarted plant: its first sample ``stamp`` [ns] starts the law afresh."""
        self.get_logger().warn(f'the sensor stamps went back to {stamp} ns: plant restart '
                               f'followed, the law reset', throttle_duration_sec=1.0)
        self.join.restart(stamp, self.gate.window_ns, clear=('sensors',))
        self.last_voltage = None
        self.t0 = None
        self.core.reset_active = True

    def on_flux(self, data):
        taken = self.take(self.wires[T.FLUX], data, 'flux')
        if taken is None:
            return
        stamp, (flux, force) = taken
        present = self.gate.present(self.clock_ns())
        if present is not None and stamp > present + self.gate.window_ns:
            self.gate.counts['stamp_ahead'] += 1
            self.get_logger().warn(f'flux stamped {stamp} ns refused ({AHEAD}: present '
                                   f'{present} ns)', throttle_duration_sec=1.0)
            return
        self.compute(self.join.put('flux', stamp, FluxEstimate(stamp, flux, force), self.needs))

    def needs(self, stamp):
        """Parts sample ``stamp`` must have: the sensors, and the flux when a law uses it."""
        return ('sensors', 'flux') if self.needs_flux() else ('sensors',)

    # -- one sample ------------------------------------------------------------------------
    def compute(self, joined):
        """Run the law on a complete sample ``(stamp, parts)`` of the join (None: not yet)."""
        if joined is None:
            return
        meas, flux = joined[1]['sensors'], joined[1].get('flux')
        core = self.core
        before = core.law.NAME
        switching = any(c.chosen is not None for c in core.pending)
        stamp = meas.stamp_ns
        local = Measurement(stamp - self.t0, meas.gaps, meas.gap_rates, meas.currents)
        out, info, shadow = core.compute(local, flux)
        w = self.wires
        self.last_voltage = w[T.VOLTAGE].encode(stamp, out)
        self.pub_voltage.publish(self.last_voltage)  # the critical path: first
        ref = core.ref
        self.pub_reference.publish(w[T.REFERENCE].encode(stamp, ref.position, ref.velocity,
                                                         ref.acceleration))
        state = self.state
        state.fill(np.nan)
        for entry, k in self.state_columns[core.law.NAME]:
            state[k] = info[entry]
        state[-1] = float(info['fallback'])
        self.pub_state.publish(w[T.CONTROLLER_STATE].encode(stamp, state))
        for law, values in shadow.items():
            pub = self.pub_shadow.get(law)
            if pub is None:
                pub = self.pub_shadow[law] = self.create_loop_publisher(
                    JointState, f'{T.SHADOW_PREFIX}{law}')
            pub.publish(w[T.VOLTAGE].encode(stamp, values))
        if info['fallback']:
            self.counts['fallbacks'] += 1
            self.get_logger().error(f'law {before} gave a bad output: fell back to '
                                    f'{core.law.NAME}', throttle_duration_sec=1.0)
        if info['zeroed']:  # every sample while it lasts: the log at most once a second
            self.counts['zeroed'] += 1
            self.get_logger().error(f'the fallback law {core.law.NAME} gave a bad output too: '
                                    f'0 commanded ({self.counts["zeroed"]} samples)',
                                    throttle_duration_sec=1.0)
        if switching or core.law.NAME != before:
            self.counts['switches'] += int(switching)
            if core.law.NAME != before:
                self.get_logger().info(f'law switched: {before} -> {core.law.NAME}')
            self.announce()
        self.counts['samples'] += 1
        self.rate.tick()

    def announce(self):
        self.pub_law.publish(String(data=self.core.law.NAME))

    def status(self):
        values = dict(self.counts, **self.gate.counts,
                      dropped=self.join.dropped,
                      loop_rate_hz=round(self.rate.rate(), 1),
                      active_law=self.core.law.NAME,
                      shadow_laws=','.join(self.core.shadows))
        if self.counts['zeroed']:
            return 2, 'fallback law output out of range: 0 commanded', values
        level = 1 if self.counts['fallbacks'] else 0
        return level, 'fallback law active' if level else 'ok', values


def main(args=None):
    """Run the controller node."""
    return run_node(ControllerNode, args, kernels=True)


if __name__ == '__main__':
    raise SystemExit(main())
