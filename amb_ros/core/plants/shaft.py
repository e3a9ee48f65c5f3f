"""
Horizontal rigid shaft of Mouille & Lottin: four DOF, eight magnets in two bearing planes.

DOFs ``y0, z0`` (centre of mass) and ``theta, psi`` (rotations about G_Y and G_Z) with the
gyroscopic coupling ``p jx / jy`` of the rotor speed p (the equations of motion of the
mechanical-model section). Gaps (3)-(4); force ``F = D i^2 / g^2`` (8), which is the
reluctance magnet with ``D = mu0 A N^2 / 4``. Disturbing forces ``Fy, Fz`` act at distance
``lb`` from G. Gravity acts along -z: the upper magnets l2, r2 carry the weight. The rig
numbers are chosen (the paper gives none): a 10 kg, 0.5 m spindle, 0.5 mm gaps, 100 V supply,
coil time constant L/R = 10 ms so that Te / tau <= 0.1 at every rate above 1 kHz.
"""

from dataclasses import dataclass

import numpy as np

from .base import MU0, Plant
from ..params import Params, param


@dataclass(frozen=True)
class ShaftRig(Params):
    """Physical constants of the horizontal shaft rig."""

    mass: float = param(10.0, 'kg', 1e-2, 1e4, 'rotor mass m')
    jx: float = param(0.05, 'kg m^2', 1e-6, 1e3, 'polar moment of inertia jx')
    jy: float = param(0.25, 'kg m^2', 1e-6, 1e3, 'transverse moment of inertia jy')
    l1: float = param(0.15, 'm', 1e-3, 10.0, 'G to left bearing plane')
    l2: float = param(0.20, 'm', 1e-3, 10.0, 'G to right bearing plane')
    lb: float = param(0.30, 'm', 0.0, 10.0, 'G to the disturbing force (tool)')
    gap: float = param(5e-4, 'm', 1e-5, 1e-2, 'nominal gap w')
    area: float = param(4e-4, 'm^2', 1e-6, 1.0, 'pole area A')
    turns: float = param(200.0, '', 1.0, 1e5, 'coil turns N')
    resistance: float = param(2.0, 'Ohm', 1e-3, 1e3, 'coil resistance R')
    clearance: float = param(4e-4, 'm', 1e-6, 1e-2, 'travel to the backup bearing')
    gravity: float = param(9.81, 'm/s^2', 0.0, 100.0, 'gravity along -z')
    rotor_speed: float = param(0.0, 'rad/s', -1e4, 1e4, 'spin speed p about G_X')


class Shaft(Plant):
    """Mouille & Lottin horizontal shaft with gyroscopic coupling."""

    NAME = 'shaft'
    DOFS = ('y0', 'z0', 'theta', 'psi')
    COILS = ('l1', 'l2', 'l3', 'l4', 'r1', 'r2', 'r3', 'r4')
    Rig = ShaftRig
    DESCRIPTION = 'Mouille & Lottin horizontal shaft: 8 magnets, gyroscopic coupling (4 DOF)'

    def _build(self):
        r = self.rig
        a, b = r.l1, r.l2
        # Rows: d(gap)/d(y0, z0, theta, psi), Mouille & Lottin eqs. (3)-(4).
        self.J = np.array([
            [0.0, 1.0, -a, 0.0],   # g_l1 = w + z0 - l1 theta
            [0.0, -1.0, a, 0.0],   # g_l2 = w - z0 + l1 theta
            [-1.0, 0.0, 0.0, -a],  # g_l3 = w - y0 - l1 psi
            [1.0, 0.0, 0.0, a],    # g_l4 = w + y0 + l1 psi
            [0.0, 1.0, b, 0.0],    # g_r1 = w + z0 + l2 theta
            [0.0, -1.0, -b, 0.0],  # g_r2 = w - z0 - l2 theta
            [-1.0, 0.0, 0.0, b],   # g_r3 = w - y0 + l2 psi
            [1.0, 0.0, 0.0, -b],   # g_r4 = w + y0 - l2 psi
        ])
        self.g0 = np.full(8, r.gap)
        self.M = np.diag([r.mass, r.mass, r.jy, r.jy])
        self.R = np.full(8, r.resistance)
        self.N = np.full(8, r.turns)
        self.area = np.full(8, r.area)
        self.gap_min = self.g0 - r.clearance
        self.gap_max = self.g0 + r.clearance
        self.gravity = np.array([0.0, -r.mass * r.gravity, 0.0, 0.0])
        self.rotor_speed = r.rotor_speed
        self.D = MU0 * r.area * r.turns ** 2 / 4.0  # eq. (8) constant [N m^2/A^2]

    def gyroscopic_matrix(self):
        """
        Gyroscopic coupling per unit speed p (the mechanical model of Mouille & Lottin).

        ``jy theta'' = -p jx psi'`` and ``jy psi'' = p jx theta'``.

        Returns
        -------
        ndarray, shape (4, 4)
            ``G`` with the generalized force ``p G qdot`` [kg m^2].

        """
        jx = self.rig.jx
        g = np.zeros((4, 4))
        g[2, 3] = -jx
        g[3, 2] = jx
        return g

    def wrench_to_generalized(self, force, torque):
        """Tool forces Fy, Fz at ``lb`` (torques -Fz lb on theta, Fy lb on psi)."""
        fy, fz = float(force[1]), float(force[2])
        lb = self.rig.lb
        return np.array([fy, fz, -fz * lb + float(torque[1]), fy * lb + float(torque[2])])

    def equilibrium(self):
        """Centred shaft, weight carried by the upper magnets l2, r2 only (no bias)."""
        r = self.rig
        weight = r.mass * r.gravity
        f = np.zeros(8)
        f[1] = weight * r.l2 / (r.l1 + r.l2)
        f[5] = weight * r.l1 / (r.l1 + r.l2)
        x = np.zeros(self.nx)
        x[8:] = np.sqrt(f * MU0 * self.area)
        return x, self.holding_voltage(x)
