"""
Backstepping of the planar rotor disk, de Queiroz & Dawson Secs. III-V, both axes.

Per axis (y with coils 1, 2; x with coils 3, 4 as "i odd / i even"):

- tracking errors (5) ``e = y_d - y``, ``r = e' + alpha e``; desired force (9)
  ``f_d = m y_d'' + m alpha e' + k_s r``;
- desired currents (34), (36) ``I_di = den_i sqrt(gamma_di / L0)``,
  ``gamma_di = ((-1)^(i+1) f_d + sqrt(f_d^2 + gamma0^2)) / 2``, ``den_i = 2 (g0 + (-1)^i y) + L1``;
- voltage (18) ``v_i = L_i (k_e eta_i + Omega_i + u_i)`` with ``eta_i = I_di - I_i`` (6),
  ``Omega_i`` of (17) and ``u_i`` of (32).

Corrections of the printed equations, each checked against its derivation:

- (14) lists ``d f_d / d y_d'' * y_d''``; the chain rule gives the jerk ``y_d'''`` there.
- (41) adds the f_d chain to ``dI_di/dy``; with f_d held fixed the partial is only
  ``2 (-1)^i sqrt(gamma_di / L0)`` (the f_d chain is already in (14) through ``f_d'``).
- (19) prints ``(F(I_d) - F(I)) / dI_d``; the denominator is ``eta_i`` (footnote 3 and (24)).
- The summary of Sec. V prints ``f_d = m y_d' + ...``; (9) has ``m y_d''``.

Evaluation: ``gamma_di`` of (36) is computed without cancellation, as
``gamma0^2 / (2 (sqrt(f_d^2 + gamma0^2) + |f_d|))`` for the coil whose sign opposes f_d, and
(40) uses ``(-1)^(i+1) + f_d / sqrt(f_d^2 + gamma0^2) = 2 (-1)^(i+1) gamma_di /
sqrt(f_d^2 + gamma0^2)``, i.e. ``dI_di/df_d = (-1)^(i+1) den_i sqrt(gamma_di / L0) /
(2 sqrt(f_d^2 + gamma0^2))``: the same values, with no division by a vanishing gamma_di.

``V = m r^2 / 2 + sum eta_i^2 / 2`` of (21) (summed over both axes) is reported in the info.
"""

from dataclasses import dataclass

import numpy as np

from . import kinds
from .base import Law, pack
from ..jit import njit
from ..params import Params, param
from ..plants.kernels import dof_rates, dofs_from_gaps


@dataclass(frozen=True)
class BacksteppingGains(Params):
    """Gains (43) of de Queiroz & Dawson."""

    alpha: float = param(2.0, '1/s', 1e-6, 1e5, 'filtered tracking error gain alpha')
    ks: float = param(5.0, 'N s/m', 1e-6, 1e7, 'force gain k_s')
    ke: float = param(10.0, '1/s', 1e-6, 1e7, 'current error gain k_e')
    gamma0: float = param(0.6, 'N', 1e-9, 1e4, 'threshold winding current parameter gamma0')


class Backstepping(Law):
    """de Queiroz & Dawson integrator backstepping on both axes of the disk."""

    NAME = 'backstepping'
    KIND = kinds.BACKSTEPPING
    STATE = ('V',)
    PLANTS = ('disk',)
    Gains = BacksteppingGains
    DESCRIPTION = 'de Queiroz & Dawson backstepping, flux linkage model (29)-(36)'

    # (axis DOF index, coil indices with (-1)^i = -1 and +1)
    AXES = ((1, 0, 1), (0, 2, 3))

    def design(self):
        rig = self.plant.rig
        self.m, self.g0, self.l0, self.l1 = rig.mass, rig.gap, rig.l0, rig.l1
        self.R = self.plant.R
        self.STATE_SIZE = 0
        self.params = self.pack()

    def pack(self):
        """Constants of the kernels, in the order ``backstepping_compute`` reads them."""
        g = self.gains
        return pack(self.m, self.g0, self.l0, self.l1, g.alpha, g.ks, g.ke, g.gamma0,
                    len(self.AXES), np.ravel(self.AXES))


@njit
def backstepping_axis(p, y, yd, y_d, yd_d, ydd_d, yddd_d, i_odd, i_even, r_odd, r_even, v):
    """
    Voltages of one axis into ``v`` (2,) (coils with ``(-1)^i = -1``, ``+1``); returns V (21).

    ``p`` is the packed constants of ``Backstepping.pack``; ``y`` ... ``yddd_d`` the measured
    position and velocity and the desired position ... jerk of the axis, ``i_*`` the measured
    currents [A] and ``r_*`` the resistances [Ohm] of its two coils.
    """
    m, g0, l0, l1 = p[0], p[1], p[2], p[3]
    alpha, ks, ke, gamma0 = p[4], p[5], p[6], p[7]
    e, e_dot = y_d - y, yd_d - yd
    r = e_dot + alpha * e                             # (5)
    f_d = m * ydd_d + m * alpha * e_dot + ks * r      # (9)
    root = np.sqrt(f_d * f_d + gamma0 * gamma0)
    # (15) from the force (31), signed along +y, of both coils.
    y_ddot = 0.0
    for k in range(2):
        sign = 1.0 if k == 0 else -1.0                # (-1)^(i+1) for i = 1, 2
        den = 2.0 * (g0 - sign * y) + l1              # 2 (g0 + (-1)^i y) + L1
        current = i_odd if k == 0 else i_even
        y_ddot += sign * l0 * current * current / (den * den)
    y_ddot /= m
    # (14) with the jerk term; partials of (9) below (14).
    f_d_dot = (m * yddd_d + (m * alpha + ks) * ydd_d + ks * alpha * yd_d
               - ks * alpha * yd - (m * alpha + ks) * y_ddot)
    lyapunov = 0.5 * m * r * r                        # (21)
    for k in range(2):
        sign = 1.0 if k == 0 else -1.0
        current = i_odd if k == 0 else i_even
        resistance = r_odd if k == 0 else r_even
        den = 2.0 * (g0 - sign * y) + l1
        s_f = sign * f_d
        if s_f >= 0.0:                                # (36), cancellation-free
            gamma_d = 0.5 * (s_f + root)
        else:
            gamma_d = 0.5 * gamma0 * gamma0 / (root - s_f)
        scale = np.sqrt(gamma_d / l0)
        i_d = den * scale                             # (34)
        di_dfd = sign * den * scale / (2.0 * root)    # (40)
        di_dy = -2.0 * sign * scale                   # (41) with f_d held fixed
        inductance = l0 / den                         # (30)
        back_emf = sign * 2.0 * l0 * current / (den * den)  # B_i = d lambda_i / dy, (4)
        omega = (di_dfd * f_d_dot + di_dy * yd
                 + (resistance * current + back_emf * yd) * den / l0)  # (17)
        u = sign * l0 / (den * den) * (i_d + current) * r   # (32)
        eta = i_d - current                           # (6)
        v[k] = inductance * (ke * eta + omega + u)    # (18)
        lyapunov += 0.5 * eta * eta                   # (21)
    return lyapunov


@njit
def backstepping_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas):
    """Nothing to reset: the law is static."""


@njit
def backstepping_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """
    One sample on both axes: voltages (18) per coil, ``info[0]`` = V of (21) summed.

    DOFs from the gaps (least squares) and rates, reference rows position ... jerk.
    """
    nd = pa.M.shape[0]
    q = np.empty(nd)
    qd = np.empty(nd)
    dofs_from_gaps(pa, gaps, q)
    dof_rates(pa, rates, qd)
    v = np.empty(2)
    total = 0.0
    for a in range(int(p[8])):
        dof, odd, even = int(p[9 + 3 * a]), int(p[10 + 3 * a]), int(p[11 + 3 * a])
        total += backstepping_axis(p, q[dof], qd[dof], ref[0, dof], ref[1, dof], ref[2, dof],
                                   ref[3, dof], currents[odd], currents[even], pa.R[odd],
                                   pa.R[even], v)
        out[odd] = v[0]
        out[even] = v[1]
    info[0] = total
