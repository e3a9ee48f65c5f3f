"""
Planar rotor disk of de Queiroz & Dawson: four stator magnets act on a disk in x and y.

Mechanics (1), flux linkage model (29)-(30) ``lambda_i = L_i(y) I_i`` with
``L_i(y) = L0 / (2 (g0 + (-1)^i y) + L1)``, electrical dynamics (3)-(4) and force (31).
Written with flux ``phi = lambda / N`` the model is a reluctance magnet with
``R(g) = (2 g + L1) / (mu0 A)`` and ``L0 = mu0 N^2 A``; the paper lumps N and A into L0, so a
pole area is chosen and ``N = sqrt(L0 / (mu0 A))`` follows. Parameters (42); no gravity
(Fig. 1 is a top view).
"""

from dataclasses import dataclass

import numpy as np

from .base import MU0, Plant
from ..params import Params, param


@dataclass(frozen=True)
class DiskRig(Params):
    """Physical constants of the planar rotor disk, de Queiroz & Dawson (42)."""

    mass: float = param(2.0, 'kg', 1e-3, 1e3, 'rotor mass m')
    gap: float = param(1e-3, 'm', 1e-5, 1e-2, 'nominal gap g0 = r_s - r_r')
    l0: float = param(3.0e-4, 'H m', 1e-8, 1.0, 'flux linkage constant L0 = mu0 N^2 A')
    l1: float = param(1.25e-5, 'm', 0.0, 1e-2, 'iron path as equivalent gap L1')
    resistance: float = param(1.0, 'Ohm', 0.0, 1e3, 'coil resistance R1..R4')
    area: float = param(6e-4, 'm^2', 1e-6, 1.0, 'pole area A (sets N with L0)')
    clearance: float = param(8e-4, 'm', 1e-6, 1e-2, 'travel to the backup bearing')
    bias_current: float = param(0.0636, 'A', 0.0, 100.0, 'coil current of the nominal point')


class Disk(Plant):
    """de Queiroz & Dawson planar rotor disk, eqs. (1)-(4), (29)-(31)."""

    NAME = 'disk'
    DOFS = ('x', 'y')
    COILS = ('y1', 'y2', 'x3', 'x4')
    Rig = DiskRig
    DESCRIPTION = 'de Queiroz & Dawson planar rotor disk: four magnets, x and y (2 DOF)'

    def _build(self):
        r = self.rig
        # Coil i has gap g0 + (-1)^i y (eq. (30)); coils 3, 4 the same in x.
        self.J = np.array([[0.0, -1.0], [0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]])
        self.g0 = np.full(4, r.gap)
        self.M = np.eye(2) * r.mass
        self.R = np.full(4, r.resistance)
        self.N = np.full(4, np.sqrt(r.l0 / (MU0 * r.area)))
        self.area = np.full(4, r.area)
        self.g_iron = np.full(4, r.l1)
        self.gap_min = self.g0 - r.clearance
        self.gap_max = self.g0 + r.clearance

    def wrench_to_generalized(self, force, torque):
        """Planar force on the disk centre."""
        return np.array([float(force[0]), float(force[1])])

    def equilibrium(self):
        """Centred disk, every coil at the bias current."""
        x = np.zeros(self.nx)
        g = self.g0
        x[4:] = self.flux_from_current(g, np.full(4, self.rig.bias_current))
        return x, self.holding_voltage(x)
