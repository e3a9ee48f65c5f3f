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

from . import kinds
from .base import Law, LawError, chain_coefficients, pack
from ..jit import njit
from ..params import Params, param
from ..plants.kernels import coil_inductance


@dataclass(frozen=True)
class ExplicitFlGains(Params):
    """Gains of the explicit feedback linearization."""

    poles: tuple = param((-30.0, -30.0, -30.0), '1/s', -1e5, -1e-3,
                         'closed-loop poles of the Brunovsky chain w1..w3')
    current_floor: float = param(1e-3, 'A', 1e-9, 10.0, 'floor of the current in (11)')


class ExplicitFl(Law):
    """Tandon et al. (10)-(11) on the full ball model."""

    NAME = 'explicit_fl'
    KIND = kinds.EXPLICIT_FL
    PLANTS = ('ball',)
    STATE = ('w3',)
    STATE_SIZE = 0
    Gains = ExplicitFlGains
    DESCRIPTION = 'Tandon et al. explicit feedback linearization (10)-(11)'

    def design(self):
        if len(self.gains.poles) != 3:
            raise LawError(f'{self.NAME}: poles needs 3 values (the chain is third order)')
        self.k = chain_coefficients(self.gains.poles)
        rig = self.plant.rig
        self.c, self.m, self.g, self.R = rig.c, rig.mass, rig.gravity, rig.resistance
        self.STATE_SIZE = 0
        self.params = pack(self.k, self.c, self.m, self.g, self.gains.current_floor)

    def coordinates(self, x1, x2, x3):
        """Return the linearizing coordinates ``(w1, w2, w3)`` of (10)."""
        return x1, x2, tandon_w3(self.c, self.m, self.g, float(x1), float(x3))


# -- kernels -------------------------------------------------------------------------------
@njit
def tandon_w3(c, m, g, x1, x3):
    """Tandon et al. (10): ``w3 = g - (C/m) (x3 / x1)^2`` [m/s^2]."""
    return g - c / m * (x3 / x1) ** 2


@njit
def explicit_fl_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas):
    """Reset nothing: the law is static."""


@njit
def explicit_fl_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """
    Tandon et al. (11) on the full model: the voltage that gives ``w3' = v``.

    ``v = r''' - k . (w - r)`` places the chain's poles; ``p`` = k (3), C, m, g, current
    floor (``ExplicitFl.design``). ``info[0]`` = w3.
    """
    c, m, g, floor = p[3], p[4], p[5], p[6]
    x1, x2, x3 = gaps[0], rates[0], currents[0]
    w3 = tandon_w3(c, m, g, x1, x3)
    v = ref[3, 0] - (p[0] * (x1 - ref[0, 0]) + p[1] * (x2 - ref[1, 0])
                     + p[2] * (w3 - ref[2, 0]))
    i = max(x3, floor)
    # w3' = (2C/m) (x3^2 / x1^3) x2 - (2C/m) (x3 / x1^2) x3' solved for x3' (floored current).
    i_dot = (2.0 * c / m * i * i * x2 / x1 ** 3 - v) * m * x1 * x1 / (2.0 * c * i)
    # L(x1) x3' = u - R x3 + 2C x2 x3 / x1^2 (plants/ball.py) solved for u.
    out[0] = pa.R[0] * x3 - 2.0 * c * x2 * x3 / x1 ** 2 + coil_inductance(pa, 0, x1) * i_dot
    info[0] = w3
