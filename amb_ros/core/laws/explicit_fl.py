"""
Explicit feedback linearization of the maglev ball, Tandon, Narayan & Kumar Sec. IV.

Linearizing coordinates (10): ``w1 = x1``, ``w2 = x2``, ``w3 = g - (C/m) (x3 / x1)^2`` with
x1 the position, x2 the velocity and x3 the coil current (measured). They bring the ball into
the Brunovsky chain ``w1' = w2, w2' = w3, w3' = v``; ``v`` places the chain's poles around the
reference, ``v = r''' - k0 (w1 - r) - k1 (w2 - r') - k2 (w3 - r'')``.

The feedback (11) solves ``w3' = v`` for the voltage. Differentiating w3 gives
``w3' = (2C/m) (x3^2 / x1^3) x2 - (2C/m) (x3 / x1^2) x3'`` (the paper's (10) prints ``x1``
where ``x2`` belongs). With the full inductance ``L(x) = L + 2C/x`` of the plant
(``plants/ball.py``), ``L(x1) x3' = u - R x3 + 2C x2 x3 / x1^2``, so

``u = R x3 - 2C x2 x3 / x1^2 + L(x1) m x1^2 / (2 C x3) ((2C/m) x3^2 x2 / x1^3 - v)``;

with ``L(x1) = L`` this is exactly the paper's (11) solved for u. The current is floored at
``current_floor`` in the division (no force-rate authority at zero current).
"""

from dataclasses import dataclass

import numpy as np

from .base import Law, LawError, chain_coefficients
from ..params import Params, param


@dataclass(frozen=True)
class ExplicitFlGains(Params):
    """Gains of the explicit feedback linearization."""

    poles: tuple = param((-30.0, -30.0, -30.0), '1/s', -1e5, -1e-3,
                         'closed-loop poles of the Brunovsky chain w1..w3')
    current_floor: float = param(1e-3, 'A', 1e-9, 10.0, 'floor of the current in (11)')


class ExplicitFl(Law):
    """Tandon et al. (10)-(11) on the full ball model."""

    NAME = 'explicit_fl'
    PLANTS = ('ball',)
    Gains = ExplicitFlGains
    DESCRIPTION = 'Tandon et al. explicit feedback linearization (10)-(11)'

    def design(self):
        if len(self.gains.poles) != 3:
            raise LawError(f'{self.NAME}: poles needs 3 values (the chain is third order)')
        self.k = chain_coefficients(self.gains.poles)
        rig = self.plant.rig
        self.c, self.m, self.g, self.R = rig.c, rig.mass, rig.gravity, rig.resistance

    def coordinates(self, x1, x2, x3):
        """Return the linearizing coordinates ``(w1, w2, w3)`` of (10)."""
        return x1, x2, self.g - self.c / self.m * (x3 / x1) ** 2

    def compute(self, t, meas, flux, ref):
        x1 = float(meas.gaps[0])
        x2 = float(meas.gap_rates[0])
        x3 = float(meas.currents[0])
        w = np.array(self.coordinates(x1, x2, x3))
        err = w - np.array([ref.position[0], ref.velocity[0], ref.acceleration[0]])
        v = ref.jerk[0] - self.k @ err
        c, m = self.c, self.m
        i = max(x3, self.gains.current_floor)
        i_dot = (2.0 * c / m * i * i * x2 / x1 ** 3 - v) * m * x1 * x1 / (2.0 * c * i)
        u = self.R * x3 - 2.0 * c * x2 * x3 / x1 ** 2 + self.plant.inductance(x1) * i_dot
        return np.array([u]), {'w3': w[2]}
