"""
Magnetic levitation ball of Tandon, Narayan & Kumar: one coil above a steel ball.

Eqs. (2)-(6): ``m x'' = m g - C (i / x)^2`` with x the ball's distance below the magnet and
``L(x) = L + L0 x0 / x``, ``L0 x0 = 2 C`` (eq. (3)). The state is the flux linkage per turn
``phi = L(x) i / N``, so Kirchhoff's law (1) is ``N phi' = u - R i`` exactly; the paper's
(4)-(6) drop the term ``(2C / x) di/dt``, which at the design point (0.02 H) is larger than
L itself, so the plant keeps it (the law in ``laws/explicit_fl.py`` uses the same full model).

Design-example parameters: C = 1e-4 N m^2/A^2, m = 0.05 kg, R/L = 100 1/s and 1/L = 100 1/H
give L = 0.01 H and R = 1 Ohm; the example's ``2C/L = 2 (0.0001)/0.001`` uses L = 0.001 H but
then prints 0.02, which is ``2C/L`` for L = 0.01 H, so L = 0.01 H is the consistent value.
N = 1000 turns and the pole area ``A = 4 C / (mu0 N^2)`` (from ``C = mu0 N^2 A / 4``) set
the flux density reported.
"""

from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .base import MU0, Plant
from ..params import Params, param


@dataclass(frozen=True)
class BallRig(Params):
    """Design example of Tandon et al."""

    mass: float = param(0.05, 'kg', 1e-4, 100.0, 'ball mass m')
    c: float = param(1e-4, 'N m^2/A^2', 1e-8, 1.0, 'force constant C = L0 x0 / 2')
    inductance: float = param(0.01, 'H', 1e-5, 10.0, 'coil inductance L without the ball')
    resistance: float = param(1.0, 'Ohm', 1e-3, 1e3, 'coil resistance R')
    turns: float = param(1000.0, '', 1.0, 1e5, 'coil turns N')
    gravity: float = param(9.81, 'm/s^2', 0.0, 100.0, 'gravity g (x points down)')
    position: float = param(0.01, 'm', 1e-4, 1.0, 'equilibrium position x0')
    x_min: float = param(2e-3, 'm', 1e-5, 1.0, 'ball touches the magnet face')
    x_max: float = param(0.02, 'm', 1e-4, 1.0, 'ball rests on its support')


class Ball(Plant):
    """Tandon et al. maglev ball with the full inductance L(x)."""

    NAME = 'ball'
    DOFS = ('x',)
    COILS = ('coil',)
    Rig = BallRig
    COIL_MODEL = K.BALL
    DESCRIPTION = 'Tandon et al. maglev ball: one coil, gravity, L(x) = L + 2C/x (1 DOF)'

    def _build(self):
        r = self.rig
        self.J = np.array([[1.0]])  # the gap is the ball position x itself
        self.g0 = np.zeros(1)
        self.M = np.array([[r.mass]])
        self.R = np.full(1, r.resistance)
        self.N = np.full(1, r.turns)
        self.area = np.full(1, 4.0 * r.c / (MU0 * r.turns ** 2))
        self.gap_min = np.full(1, r.x_min)
        self.gap_max = np.full(1, r.x_max)
        self.gravity = np.array([r.mass * r.gravity])
        self.ball_constants = (r.inductance, r.c)  # L(x) = L + 2C/x, F = C (i/x)^2 (2)-(3)

    def wrench_to_generalized(self, force, torque):
        """Map a force along +x (downwards) onto the ball."""
        return np.array([float(force[0])])

    def state_scale(self):
        """Positions around x0, flux of the hover current."""
        r = self.rig
        i0 = r.position * np.sqrt(r.mass * r.gravity / r.c)
        return np.array([r.position, 0.1, self._inductance(r.position) * i0 / r.turns])

    def _inductance(self, x):
        """``L(x) = L + 2 C / x`` [H] at ball position ``x`` [m] (eq. (3))."""
        return self.rig.inductance + 2.0 * self.rig.c / x

    def clearance_box(self):
        """Half range of x around x0 within the limits [m]."""
        r = self.rig
        return min(r.position - r.x_min, r.x_max - r.position)

    def equilibrium(self):
        """Hover at x0 with ``C i0^2 / x0^2 = m g``."""
        r = self.rig
        i0 = r.position * np.sqrt(r.mass * r.gravity / r.c)
        x = np.array([r.position, 0.0, self._inductance(r.position) * i0 / r.turns])
        return x, self.R * i0
