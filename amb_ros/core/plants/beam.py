"""
Balance beam of Baloh, Tao & Allaire: a beam on a pivot between two horseshoe magnets.

States ``phi1, phi2, theta, theta_dot`` (eq. (6)), coil voltages in, disturbance torque
``d(t)`` (eq. (2)). Gaps ``g0 +/- La theta`` (reluctances of Sec. 2), currents from flux and
reluctance (eq. (24) inverted).

The paper prints the actuator torque (5) as ``(La / (mu0 A)) phi^2 La``, which has units of
N m^2; the derivative of the stored energy ``E = R(theta) phi^2 / 2`` with respect to theta
already is the torque, ``tau = -/+ La phi^2 / (mu0 A)``, so here ``c1 = La / (J mu0 A)``.

The paper gives no rig numbers. The rig below is chosen so that the paper's Fig. 3 case comes
out: a 0.8 N m, 2 Hz torque needs ``B^2 = 0.8 mu0 / (La A)`` in the active magnet, and with the
flux-product law (one magnet nearly off) the net rms flux density is
``sqrt(2/pi) * sqrt(0.8 mu0 / (La A)) = 0.32 T`` for ``La A = 6.25e-6 m^3``.
"""

from dataclasses import dataclass

import numpy as np

from .base import MU0, Plant
from ..params import Params, param


@dataclass(frozen=True)
class BeamRig(Params):
    """Physical constants of the balance beam rig."""

    inertia: float = param(0.2, 'kg m^2', 1e-5, 10.0, 'beam moment of inertia J')
    arm: float = param(0.05, 'm', 1e-3, 1.0, 'pivot to magnet distance La')
    area: float = param(1.25e-4, 'm^2', 1e-6, 1e-1, 'air gap area A of each magnet')
    turns: float = param(200.0, '', 1.0, 1e5, 'coil turns N')
    resistance: float = param(1.0, 'Ohm', 0.0, 1e3, 'coil resistance R')
    gap: float = param(5e-4, 'm', 1e-5, 1e-2, 'nominal air gap g0')
    clearance: float = param(4e-4, 'm', 1e-6, 1e-2, 'gap travel to the backup stop')
    bias: float = param(0.4, 'T', 0.0, 2.0, 'bias flux density of the nominal point')


class Beam(Plant):
    """Baloh et al. balance beam, eqs. (2)-(6)."""

    NAME = 'beam'
    DOFS = ('theta',)
    COILS = ('A1', 'A2')
    Rig = BeamRig
    DESCRIPTION = 'Baloh et al. balance beam: pivoted beam between two magnets (1 DOF)'

    def _build(self):
        r = self.rig
        la = r.arm
        self.J = np.array([[la], [-la]])  # g1,2 = g0 +/- La theta
        self.g0 = np.full(2, r.gap)
        self.M = np.array([[r.inertia]])
        self.R = np.full(2, r.resistance)
        self.N = np.full(2, r.turns)
        self.area = np.full(2, r.area)
        self.gap_min = self.g0 - r.clearance
        self.gap_max = self.g0 + r.clearance
        self.c1 = la / (r.inertia * MU0 * r.area)  # corrected c1, see module docstring
        self.c2 = 2.0 * r.resistance / (MU0 * r.turns ** 2 * r.area)  # eq. (6)

    def wrench_to_generalized(self, force, torque):
        """Torque about the pivot axis (z) acts on theta."""
        return np.array([float(torque[2])])

    def equilibrium(self):
        """Level beam with both magnets at the bias flux density."""
        x = np.zeros(self.nx)
        x[2:] = self.rig.bias * self.rig.area
        return x, self.holding_voltage(x)
