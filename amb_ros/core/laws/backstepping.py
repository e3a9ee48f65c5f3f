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

``V = m r^2 / 2 + sum eta_i^2 / 2`` of (21) (summed over both axes) is reported in the info.
"""

from dataclasses import dataclass

import numpy as np

from .base import Law
from ..params import Params, param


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
    PLANTS = ('disk',)
    Gains = BacksteppingGains
    DESCRIPTION = 'de Queiroz & Dawson backstepping, flux linkage model (29)-(36)'

    # (axis DOF index, coil indices with (-1)^i = -1 and +1)
    AXES = ((1, 0, 1), (0, 2, 3))

    def design(self):
        rig = self.plant.rig
        self.m, self.g0, self.l0, self.l1 = rig.mass, rig.gap, rig.l0, rig.l1
        self.R = self.plant.R

    def compute(self, t, meas, flux, ref):
        q, qd = self.dofs(meas)
        current = meas.currents
        v = np.zeros(4)
        lyapunov = 0.0
        for dof, odd, even in self.AXES:
            v_axis, value = self._axis(q[dof], qd[dof], current[[odd, even]],
                                       ref.position[dof], ref.velocity[dof],
                                       ref.acceleration[dof], ref.jerk[dof],
                                       self.R[[odd, even]])
            v[[odd, even]] = v_axis
            lyapunov += value
        return v, {'V': lyapunov}

    def _axis(self, y, yd, current, y_d, yd_d, ydd_d, yddd_d, resistance):
        g = self.gains
        m, l0 = self.m, self.l0
        sign = np.array([1.0, -1.0])                      # (-1)^(i+1) for i = 1, 2
        den = 2.0 * (self.g0 - sign * y) + self.l1        # 2 (g0 + (-1)^i y) + L1
        e, e_dot = y_d - y, yd_d - yd
        r = e_dot + g.alpha * e                           # (5)
        f_d = m * ydd_d + m * g.alpha * e_dot + g.ks * r  # (9)
        root = np.sqrt(f_d * f_d + g.gamma0 ** 2)
        gamma_d = 0.5 * (sign * f_d + root)               # (36)
        i_d = den * np.sqrt(gamma_d / l0)                 # (34)
        force = sign * l0 * current ** 2 / den ** 2       # (31), signed along +y
        y_ddot = force.sum() / m                          # (15)
        # (14) with the jerk term; partials of (9) below (14).
        f_d_dot = (m * yddd_d + (m * g.alpha + g.ks) * ydd_d + g.ks * g.alpha * yd_d
                   - g.ks * g.alpha * yd - (m * g.alpha + g.ks) * y_ddot)
        di_dfd = den / (4.0 * np.sqrt(gamma_d * l0)) * (sign + f_d / root)  # (40)
        di_dy = -2.0 * sign * np.sqrt(gamma_d / l0)       # (41) with f_d held fixed
        inductance = l0 / den                             # (30)
        back_emf = sign * 2.0 * l0 * current / den ** 2   # B_i = d lambda_i / dy, (4)
        omega = (di_dfd * f_d_dot + di_dy * yd
                 + (resistance * current + back_emf * yd) / inductance)  # (17)
        u = sign * l0 / den ** 2 * (i_d + current) * r    # (32)
        eta = i_d - current                               # (6)
        v = inductance * (g.ke * eta + omega + u)         # (18)
        return v, 0.5 * m * r * r + 0.5 * float(eta @ eta)  # (21)
