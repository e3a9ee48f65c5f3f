"""
Industry baseline on every rig: bias current plus PID on position with an inner current loop.

Outer loop per DOF: ``Q = kp e + kd (r' - y'_f) + ki int e`` with the derivative taken on
the measured position through a first-order filter (no setpoint kick) and conditional
integration as anti-windup (the integrator holds while a coil voltage is at its limit).
Gains come from a target natural frequency and damping of each DOF, plus the negative
stiffness of the bias magnets at the nominal gap: ``kp = M w^2 + k_neg``, ``kd = 2 zeta w M``,
``ki = kp / Ti``. The known weight is fed forward.

Force allocation: opposed coil pairs share the bias current i0 and take ``i0 +/- ic`` with
``ic = f / (4 K i0)`` (exact for the differential drive at the nominal gap, ``K = F / i^2``
there); a coil without an opposite (the maglev ball) takes the tangent
``i = i0 + (F - K i0^2) / (2 K i0)`` around its hover current. Inner loop:
``v = R i_ref + L(g) w_c (i_ref - i)``.
"""

from dataclasses import dataclass

import numpy as np

from .base import Law
from ..params import Params, param


@dataclass(frozen=True)
class PidGains(Params):
    """Gains of the PID baseline (normalized by each DOF's mass or inertia)."""

    omega: float = param(250.0, 'rad/s', 1e-3, 1e5, 'target natural frequency of each DOF')
    zeta: float = param(0.7, '', 0.0, 10.0, 'target damping ratio')
    integral_time: float = param(0.05, 's', 0.0, 1e4, 'integral time Ti (0 = no integral)')
    derivative_filter: float = param(5.0, '', 0.5, 1e3, 'derivative filter corner / omega')
    bias_flux_density: float = param(0.3, 'T', 0.0, 2.0, 'bias of opposed pairs at g0')
    current_bandwidth: float = param(3000.0, 'rad/s', 1.0, 1e6, 'inner current loop w_c')
    voltage_limit: float = param(0.0, 'V', 0.0, 1e5, 'amplifier limit for anti-windup '
                                 '(0 = none)')


class Pid(Law):
    """Bias-current PID with inner current loop, on every rig."""

    NAME = 'pid'
    PLANTS = ('beam', 'disk', 'shaft', 'zero_bias', 'ball')
    Gains = PidGains
    DESCRIPTION = 'bias current + PID on position with inner current loop (baseline)'

    def design(self):
        plant = self.plant
        g = self.gains
        J = plant.J
        self.pairs = []
        self.single = []
        used = set()
        for a in range(plant.ncoil):
            if a in used:
                continue
            match = [b for b in range(a + 1, plant.ncoil)
                     if b not in used and np.allclose(J[b], -J[a])]
            if match:
                self.pairs.append((a, match[0]))
                used.update((a, match[0]))
            else:
                self.single.append(a)
                used.add(a)
        x_eq, _ = plant.equilibrium()
        q0 = x_eq[:plant.ndof]
        g_nom = plant.gaps(q0)
        unit = plant.force(g_nom, plant.flux_from_current(g_nom, np.ones(plant.ncoil)))
        self.k_force = unit  # K = F / i^2 at the nominal gap [N/A^2]
        self.i_bias = np.zeros(plant.ncoil)
        for a, b in self.pairs:
            for c in (a, b):
                phi = g.bias_flux_density * plant.area[c]
                self.i_bias[c] = plant.current(g_nom[c:c + 1], np.array([phi]))[0]
        for c in self.single:  # hover current from the rig's equilibrium
            self.i_bias[c] = plant.current(g_nom, x_eq[2 * plant.ndof:])[c]
        rows = [-J[a] for a, _ in self.pairs] + [-J[c] for c in self.single]
        self.alloc = np.linalg.pinv(np.array(rows).T)  # generalized force -> pair forces
        mass = np.diag(plant.M)
        k_neg = self._negative_stiffness(q0)
        self.kp = mass * g.omega ** 2 + np.maximum(k_neg, 0.0)
        self.kd = 2.0 * g.zeta * g.omega * mass
        self.ki = self.kp / g.integral_time if g.integral_time > 0.0 else np.zeros_like(mass)
        self.tau = 1.0 / (g.derivative_filter * g.omega)
        self.filter = np.exp(-self.dt / self.tau)

    def _negative_stiffness(self, q0, h=1e-7):
        """``dQ/dq`` of the magnets at constant bias currents, diagonal [N/m or N m/rad]."""
        plant = self.plant
        k = np.zeros(plant.ndof)
        for j in range(plant.ndof):
            dq = np.zeros(plant.ndof)
            dq[j] = h
            q_plus, q_minus = self._bias_force(q0 + dq), self._bias_force(q0 - dq)
            k[j] = (q_plus[j] - q_minus[j]) / (2 * h)
        return k

    def _bias_force(self, q):
        plant = self.plant
        g = plant.gaps(q)
        return plant.generalized_force(plant.force(g, plant.flux_from_current(g, self.i_bias)))

    def reset(self, meas=None, flux=None, ref=None):
        n = self.plant.ndof
        self.integral = np.zeros(n)
        self.q_filtered = None
        self.saturated = False
        if meas is None or ref is None:
            return
        q, _ = self.dofs(meas)
        self.q_filtered = q.copy()
        # Bumpless: the integrator takes over the force the magnets exert now.
        plant = self.plant
        now = plant.generalized_force(plant.force(
            meas.gaps, plant.flux_from_current(meas.gaps, meas.currents)))
        command = now + plant.gravity
        self.integral = command - self.kp * (ref.position - q)

    def compute(self, t, meas, flux, ref):
        plant = self.plant
        g = self.gains
        q = plant.dofs_from_gaps(meas.gaps)
        if self.q_filtered is None:
            self.q_filtered = q.copy()
        previous = self.q_filtered
        self.q_filtered = self.filter * previous + (1.0 - self.filter) * q
        rate = (self.q_filtered - previous) / self.dt
        e = ref.position - q
        if not self.saturated and g.integral_time > 0.0:
            self.integral = self.integral + self.ki * e * self.dt
        command = self.kp * e + self.kd * (ref.velocity - rate) + self.integral
        command = command - plant.gravity  # the magnets carry the weight
        forces = self.alloc @ command
        i_ref = self.i_bias.copy()
        for f, (a, b) in zip(forces, self.pairs):
            ic = f / (4.0 * self.k_force[a] * self.i_bias[a]) if self.i_bias[a] > 0 else 0.0
            i_ref[a] = max(self.i_bias[a] + ic, 0.0)
            i_ref[b] = max(self.i_bias[b] - ic, 0.0)
        for f, c in zip(forces[len(self.pairs):], self.single):
            k, i0 = self.k_force[c], self.i_bias[c]
            i_ref[c] = max(i0 + (f - k * i0 * i0) / (2.0 * k * i0), 0.0)
        v = (plant.R * i_ref
             + plant.inductance(meas.gaps) * g.current_bandwidth * (i_ref - meas.currents))
        if g.voltage_limit > 0.0:
            clipped = np.clip(v, -g.voltage_limit, g.voltage_limit)
            self.saturated = bool(np.any(clipped != v))
            v = clipped
        return v, {'i_ref_max': float(i_ref.max())}
