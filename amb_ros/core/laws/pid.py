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

from . import kinds
from .base import Law, pack
from ..jit import njit
from ..params import Params, param
from ..plants.kernels import (coil_flux, coil_force, coil_inductance, dofs_from_gaps,
                              generalized_force)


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
    KIND = kinds.PID
    STATE = ('i_ref_max',)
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
                self.i_bias[c] = plant.current(g_nom, g.bias_flux_density * plant.area)[c]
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
        self.params = self.pack()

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

    def pack(self):
        """Constants of the kernels, in the order ``_pid_views`` reads them."""
        g = self.gains
        self.STATE_SIZE = 2 * self.plant.ndof + 2  # integral, filtered q, has_q, saturated
        return pack(self.filter, float(g.integral_time > 0.0), g.voltage_limit,
                    g.current_bandwidth, len(self.pairs), len(self.single), self.kp, self.kd,
                    self.ki, self.i_bias, self.k_force, np.ravel(self.pairs), self.single,
                    self.alloc)


@njit
def _pid_views(p, nd, nc):
    """Slice the packed PID constants into views (see ``Pid.pack``)."""
    npairs, nsingle = int(p[4]), int(p[5])
    o = 6
    kp, kd, ki = p[o:o + nd], p[o + nd:o + 2 * nd], p[o + 2 * nd:o + 3 * nd]
    o += 3 * nd
    i_bias, k_force = p[o:o + nc], p[o + nc:o + 2 * nc]
    o += 2 * nc
    pairs = p[o:o + 2 * npairs]
    o += 2 * npairs
    single = p[o:o + nsingle]
    o += nsingle
    alloc = p[o:o + (npairs + nsingle) * nd].reshape((npairs + nsingle, nd))
    return kp, kd, ki, i_bias, k_force, pairs, single, alloc


@njit
def pid_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas):
    """
    Bumpless start: the integrator takes over the force the magnets exert now.

    State ``s``: integral (nd), filtered position (nd), has-filtered flag, saturated flag.
    """
    nd, nc = pa.M.shape[0], gaps.size
    kp = _pid_views(p, nd, nc)[0]
    s[:] = 0.0
    if not has_meas:
        return
    q = s[nd:2 * nd]
    dofs_from_gaps(pa, gaps, q)
    s[2 * nd] = 1.0
    force = np.empty(nc)
    for c in range(nc):
        force[c] = coil_force(pa, c, gaps[c], coil_flux(pa, c, gaps[c], currents[c]))
    now = np.empty(nd)
    generalized_force(pa, force, now)
    for j in range(nd):
        s[j] = now[j] + pa.gravity[j] - kp[j] * (ref[0, j] - q[j])


@njit
def pid_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """
    One PID sample: outer PID on position, force allocation, inner current loop.

    ``Q = kp e + kd (r' - y'_f) + ki int e - gravity``, pair currents ``i0 +/- f / (4 K i0)``
    (single coils: the tangent around the hover current), ``v = R i_ref + L w_c (i_ref - i)``.
    ``info[0]`` = largest reference current [A].
    """
    nd, nc = pa.M.shape[0], gaps.size
    kp, kd, ki, i_bias, k_force, pairs, single, alloc = _pid_views(p, nd, nc)
    filt, use_integral, v_limit, bandwidth = p[0], p[1] > 0.0, p[2], p[3]
    integral, q_f = s[:nd], s[nd:2 * nd]
    q = np.empty(nd)
    dofs_from_gaps(pa, gaps, q)
    if s[2 * nd] == 0.0:
        q_f[:] = q
        s[2 * nd] = 1.0
    command = np.empty(nd)
    for j in range(nd):
        previous = q_f[j]
        q_f[j] = filt * previous + (1.0 - filt) * q[j]
        rate = (q_f[j] - previous) / dt
        e = ref[0, j] - q[j]
        if s[2 * nd + 1] == 0.0 and use_integral:
            integral[j] += ki[j] * e * dt
        command[j] = kp[j] * e + kd[j] * (ref[1, j] - rate) + integral[j] - pa.gravity[j]
    i_ref = i_bias.copy()
    npairs = pairs.size // 2
    for r in range(npairs + single.size):
        f = 0.0
        for j in range(nd):
            f += alloc[r, j] * command[j]
        if r < npairs:
            a, b = int(pairs[2 * r]), int(pairs[2 * r + 1])
            ic = f / (4.0 * k_force[a] * i_bias[a]) if i_bias[a] > 0.0 else 0.0
            i_ref[a] = max(i_bias[a] + ic, 0.0)
            i_ref[b] = max(i_bias[b] - ic, 0.0)
        else:
            c = int(single[r - npairs])
            k, i0 = k_force[c], i_bias[c]
            i_ref[c] = max(i0 + (f - k * i0 * i0) / (2.0 * k * i0), 0.0)
    saturated = False
    for c in range(nc):
        v = (pa.R[c] * i_ref[c]
             + coil_inductance(pa, c, gaps[c]) * bandwidth * (i_ref[c] - currents[c]))
        if v_limit > 0.0 and abs(v) > v_limit:
            v = v_limit if v > 0.0 else -v_limit
            saturated = True
        out[c] = v
    if v_limit > 0.0:
        s[2 * nd + 1] = 1.0 if saturated else 0.0
    info[0] = i_ref.max()
