"""
Zero-bias one-DOF bearing of Tsiotras, Wilson & Bartlett: two opposed magnets, one at a time.

Mechanics ``m x'' = F1 - F2`` with ``F = Phi |Phi| / (mu0 A_g)`` for the generalized flux
(eq. (1)); Faraday's law ``Phi' = e / N`` with the coil resistance neglected as in the paper
(eq. (2)); the option ``resistance > 0`` adds it. Magnet c1 sits on the +x side. Table 1
parameters (mu0 = 4 pi 1e-7 H/m as in the table; the text's 1.25e-6 is rounded).
"""

from dataclasses import dataclass

import numpy as np

from .base import MU0, Plant
from ..params import Params, param


@dataclass(frozen=True)
class ZeroBiasRig(Params):
    """Table 1 of Tsiotras et al."""

    mass: float = param(14.16, 'kg', 1e-3, 1e4, 'mass of the bar m')
    area: float = param(1531.79e-6, 'm^2', 1e-6, 1.0, 'air gap area A_g')
    turns: float = param(400.0, '', 1.0, 1e5, 'coil turns N')
    gap: float = param(0.55e-3, 'm', 1e-5, 1e-2, 'nominal gap g0')
    resistance: float = param(0.0, 'Ohm', 0.0, 1e3, 'coil resistance (0 as in the paper)')
    clearance: float = param(0.45e-3, 'm', 1e-6, 1e-2, 'travel to the backup bearing')

    @property
    def kappa(self):
        """Scale ``kappa = m mu0 A_g`` of the non-dimensional states x1, x2 (eq. (3))."""
        return self.mass * MU0 * self.area


class ZeroBias(Plant):
    """Tsiotras et al. zero-bias bearing, eqs. (1)-(3)."""

    NAME = 'zero_bias'
    DOFS = ('x',)
    COILS = ('c1', 'c2')
    Rig = ZeroBiasRig
    DESCRIPTION = 'Tsiotras et al. zero-bias 1-DOF bearing, complementary flux (1 DOF)'

    def _build(self):
        r = self.rig
        self.J = np.array([[-1.0], [1.0]])  # c1 on +x: g1 = g0 - x, g2 = g0 + x
        self.g0 = np.full(2, r.gap)
        self.M = np.array([[r.mass]])
        self.R = np.full(2, r.resistance)
        self.N = np.full(2, r.turns)
        self.area = np.full(2, r.area)
        self.gap_min = self.g0 - r.clearance
        self.gap_max = self.g0 + r.clearance

    def wrench_to_generalized(self, force, torque):
        """Force along x."""
        return np.array([float(force[0])])

    def equilibrium(self):
        """Return the origin ``(x, x', Phi) = 0`` (zero bias)."""
        return np.zeros(self.nx), np.zeros(2)
