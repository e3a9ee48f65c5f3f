"""
``controller`` node: runs the active law on each sensor sample and publishes the voltages.

It pairs ``sensors`` and ``flux`` of the same stamp (laws that need no flux do not wait for it),
answers with ``voltage`` stamped with that sample, and publishes its reference. ``law``,
``shadow_laws``, ``fallback_law``, the reference and every gain (``<law>.<gain>``) change at
runtime: a change is validated by building and configuring the law first, refused with the
reason if that fails, and swapped in at the next sample with a bumpless reset.
``controller/active_law`` (transient local) always names the law now driving the coils.
"""

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from .common import (INPUT_QOS, LATCHED_QOS, LOOP_QOS, BadMessage, Diagnostics, RateMeter,
                     accept_sensors, declare_params, declare_rig, declare_structural,
                     group_changes, joint_state, read_joint, run_node, stamp_ns)
from ..core.controller_core import ControllerCore, ControllerParams
from ..core.laws import LAWS, LawError, laws_for
from ..core.params import ParameterError
from ..core.reference import ReferenceGenerator
from ..core.signals import FluxEstimate, Measurement

_CONTROLLER_FIELDS = set(ControllerParams.__dataclass_fields__)


class ControllerNode(Node):
    """The controller node."""

    def __init__(self):
        super().__init__('controller')
        model, rate, self.timing = declare_structural(self)
        self.plant = declare_rig(self, model)
        params = ControllerParams.from_dict(declare_params(self, ControllerParams))
        gains = {name: declare_params(self, LAWS[name].Gains, name + '.')
                 for name in laws_for(model)}
        self.core = ControllerCore(self.plant, params, gains, 1.0 / rate)
        self.counts = {'rejected': 0, 'samples': 0, 'fallbacks': 0, 'switches': 0}
        self.rate = RateMeter()
        self.sensors = {}
        self.fluxes = {}
        self.last_stamp = -1
        self.t0 = None
        self.last_voltage = None
        self.pending_reference = None
        self.pending_speed = None
        self.pub_voltage = self.create_publisher(JointState, 'voltage', LOOP_QOS)
        self.pub_reference = self.create_publisher(JointState, 'reference', LOOP_QOS)
        self.pub_law = self.create_publisher(String, 'controller/active_law', LATCHED_QOS)
        self.pub_shadow = {}
        self.create_subscription(JointState, 'sensors', self.on_sensors, INPUT_QOS)
        self.create_subscription(JointState, 'flux', self.on_flux, INPUT_QOS)
        self.add_on_set_parameters_callback(self.on_set)
        Diagnostics(self, self.status)
        self.announce()

    # -- parameters ------------------------------------------------------------------------
    def on_set(self, params):
        changes = group_changes(params, '')
        core = self.core
        try:
            speed = changes.pop('rig.rotor_speed', None)  # speed-dependent laws follow it
            unknown = [k for k in changes if k not in _CONTROLLER_FIELDS
                       and k.split('.')[0] not in LAWS]
            if unknown:
                raise ParameterError(f'unknown parameter(s) {", ".join(unknown)}')
            own = {k: v for k, v in changes.items() if k in _CONTROLLER_FIELDS}
            new = core.params.replace(**own) if own else core.params
            gains = {}
            for key, value in changes.items():
                if '.' in key:
                    law, gain = key.split('.', 1)
                    gains.setdefault(law, dict(core.gains.get(law, {})))[gain] = value
            active = new.law
            # Build first: the candidate law, new shadows, the fallback and the reference.
            candidate = None
            if active != core.law.NAME or active in gains:
                candidate = core.build(active, gains.get(active))
            shadows = ({n: core.build(n, gains.get(n)) for n in new.shadow_laws}
                       if 'shadow_laws' in own or set(gains) & set(new.shadow_laws) else None)
            if 'fallback_law' in own:
                core.build(new.fallback_law)
            for law, values in gains.items():
                if law != active and law not in new.shadow_laws:
                    LAWS[law].Gains.from_dict(values)
            if set(own) & {'setpoint', 'setpoint_step', 'setpoint_step_time', 'decay_amplitude',
                           'decay_rate'}:
                ReferenceGenerator(new, self.plant.ndof, core.reference.nominal)
                self.pending_reference = new
        except (LawError, ParameterError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        # Commit: everything was validated.
        if speed is not None:
            self.pending_speed = float(speed)
        for law, values in gains.items():
            core.gains[law] = values
        core.params = new
        if candidate is not None:
            core.pending = candidate
        if shadows is not None:
            core.shadows = shadows
            self.pub_shadow = {n: p for n, p in self.pub_shadow.items() if n in shadows}
        return SetParametersResult(successful=True)

    # -- inputs ----------------------------------------------------------------------------
    def needs_flux(self):
        core = self.core
        laws = [core.pending or core.law] + list(core.shadows.values())
        return any(law.NEEDS_FLUX for law in laws)

    def on_sensors(self, msg):
        meas = accept_sensors(self, msg)
        if meas is None:
            return
        stamp = meas.stamp_ns
        if stamp <= self.last_stamp:
            if stamp == self.last_stamp and self.last_voltage is not None:
                self.pub_voltage.publish(self.last_voltage)  # a resend: the same answer
            return
        if self.t0 is None:  # the law's time runs from the first sample (realtime stamps
            self.t0 = stamp  # are wall-clock; lockstep starts at 0 either way)
        self.sensors[stamp] = meas
        self.try_compute(stamp)

    def on_flux(self, msg):
        try:
            flux, force = read_joint(msg, self.plant.COILS, ('position', 'effort'))
        except BadMessage as err:
            self.counts['rejected'] += 1
            self.get_logger().warn(f'flux rejected: {err}', throttle_duration_sec=1.0)
            return
        stamp = stamp_ns(msg)
        if stamp <= self.last_stamp:
            return
        self.fluxes[stamp] = FluxEstimate(stamp, flux, force)
        self.try_compute(stamp)

    def try_compute(self, stamp):
        meas = self.sensors.get(stamp)
        flux = self.fluxes.get(stamp)
        if meas is None or (flux is None and self.needs_flux()):
            return
        self.last_stamp = stamp
        for store in (self.sensors, self.fluxes):  # drop this and older samples
            for old in [s for s in store if s <= stamp]:
                del store[old]
        self.compute(meas, flux)

    # -- one sample ------------------------------------------------------------------------
    def compute(self, meas, flux):
        core = self.core
        if self.pending_reference is not None:
            core.reference.configure(self.pending_reference)
            self.pending_reference = None
        if self.pending_speed is not None:
            self.plant.rotor_speed, self.pending_speed = self.pending_speed, None
        before = core.law.NAME
        switching = core.pending is not None
        stamp = meas.stamp_ns
        local = Measurement(stamp - self.t0, meas.gaps, meas.gap_rates, meas.currents)
        out, info, shadow = core.compute(local, flux)
        name = self.plant.NAME
        self.last_voltage = joint_state(stamp, self.plant.COILS, (), (), out, name)
        self.pub_voltage.publish(self.last_voltage)
        ref = core.ref
        self.pub_reference.publish(joint_state(stamp, self.plant.DOFS, ref.position,
                                               ref.velocity, ref.acceleration, name))
        for law, values in shadow.items():
            pub = self.pub_shadow.get(law)
            if pub is None:
                pub = self.pub_shadow[law] = self.create_publisher(
                    JointState, f'controller/shadow/{law}', LOOP_QOS)
            pub.publish(joint_state(stamp, self.plant.COILS, (), (), values, name))
        if info['fallback']:
            self.counts['fallbacks'] += 1
            self.get_logger().error(f'law {before} gave a bad output: fell back to '
                                    f'{core.law.NAME}')
        if switching or core.law.NAME != before:
            self.counts['switches'] += int(switching)
            self.announce()
        self.counts['samples'] += 1
        self.rate.tick()

    def announce(self):
        self.pub_law.publish(String(data=self.core.law.NAME))

    def status(self):
        values = dict(self.counts, loop_rate_hz=round(self.rate.rate(), 1),
                      active_law=self.core.law.NAME,
                      shadow_laws=','.join(self.core.shadows))
        level = 1 if self.counts['fallbacks'] else 0
        return level, 'fallback law active' if level else 'ok', values


def main(args=None):
    """Run the controller node."""
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
