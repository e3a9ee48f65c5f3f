"""
Zero-bias control with control Lyapunov functions, Tsiotras, Wilson & Bartlett Secs. 3-4.

Non-dimensional states (3): ``x1 = kappa (x - x_ref)``, ``x2 = kappa x'``, ``x3 = Phi`` (the
generalized flux ``phi1 - phi2``), ``u = e / N``, ``kappa = m mu0 A_g``;
``x1' = x2, x2' = x3^[2], x3' = u``. Notation ``a^[q] = sgn(a) a^q`` as in the Appendix, i.e.
``sgn(a) |a|^q`` for even q and ``|a|^q`` for odd q.

- ``clf_praly``: Proposition 1, eqs. (19)-(21): ``sigma = -k1 x1 - k2 x2``,
  ``u0 = sgn(sigma) |sigma|^(1/2)`` (20), ``V0 = z^T P z`` with ``A^T P + P A = -I`` (15),
  ``Theta = gamma (x3 - u0)`` (21).
- ``clf_sontag``: Sontag's formula (5) with the clf (18), generalized with the weight q of
  ``(L_g V)^4`` (``q = 1`` is (5) as printed). Sontag's formula is not invariant under a
  scaling of V, and in the SI units of (3) (``x1 ~ 1e-12``) the printed formula barely acts
  (``u = -L_g V`` where ``L_f V = 0``); the scenario uses ``q = 1e10``, which gives the
  settling time of the Praly law at the same initial state.

The quotient in (19) has the removable singularity ``x3^[2p] = u0^[2p]``, i.e. ``x3 = u0``:
both bracketed terms carry a factor ``(u0 - x3)``. It is evaluated through divided differences
``D_q(a, b) = (a^[q] - b^[q]) / (a - b)`` written in closed form, which is the continuous
extension and never divides by zero away from ``x3 = u0 = 0``. At ``x3 = u0 = 0`` with
``x2 != 0`` the law is genuinely unbounded; there the divisor is floored at ``divisor_floor``
and the amplifier limit does the rest.

The coil voltages realise the complementary flux condition: for ``Phi > 0`` coil c1 gets
``e = N u`` (plus ``R i`` when the rig has resistance) and c2 is driven to zero flux, and the
other way round for ``Phi < 0``; at ``Phi = 0`` the sign of u chooses the coil.
"""

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from .base import Law, LawError
from ..params import Params, param


@dataclass(frozen=True)
class ClfGains(Params):
    """Gains of Tsiotras et al. (values of their Fig. 2)."""

    k1: float = param(10000.0, '1/s^2', 1e-6, 1e12, 'stabilizing function gain k1 (12)')
    k2: float = param(200.0, '1/s', 1e-6, 1e8, 'stabilizing function gain k2 (12)')
    p: int = param(1, '', 1, 10, 'desingularizing power p')
    alpha: float = param(0.75, '', 0.5, 20.0, 'exponent of V0 (homogeneity: (2p+1)/4)')
    beta: float = param(1.0, '', 1e-12, 1e12, 'weight of V0^alpha')
    gamma: float = param(30.0, '1/s', 0.0, 1e8, 'Theta = gamma (x3 - u0), eq. (21)')
    divisor_floor: float = param(1e-12, 'Wb', 0.0, 1.0, 'floor of |x3| + |u0| at the origin')
    q: float = param(1.0, '', 1e-12, 1e30, "clf_sontag: weight of (L_g V)^4 in Sontag's formula")

    def check(self):
        """Require ``alpha > 1/2`` (so that V0^alpha is C^1)."""
        if self.alpha <= 0.5:
            from ..params import ParameterError
            raise ParameterError('alpha must exceed 1/2 for V0^alpha to be C^1')


def spow(a, q):
    """``a^[q]`` of the Appendix: ``sgn(a) |a|^q`` for even q, ``|a|^q`` for odd q."""
    return np.sign(a) * abs(a) ** q if q % 2 == 0 else abs(a) ** q


def divided_difference(a, b, q):
    """
    ``(a^[q] - b^[q]) / (a - b)`` for even q, continuous at ``a = b``.

    For equal signs it is ``sum_k |a|^k |b|^(q-1-k)``, for opposite signs
    ``(|a|^q + |b|^q) / (|a| + |b|)``; both are >= 0.
    """
    if a * b >= 0.0:
        x, y = abs(a), abs(b)
        return sum(x ** k * y ** (q - 1 - k) for k in range(q))
    return (abs(a) ** q + abs(b) ** q) / (abs(a) + abs(b))


class _ZeroBiasClf(Law):
    """Shared part: states, u0, V0, P and the complementary coil drive."""

    PLANTS = ('zero_bias',)
    NEEDS_FLUX = True
    Gains = ClfGains

    def design(self):
        g = self.gains
        self.A = np.array([[0.0, 1.0], [-g.k1, -g.k2]])  # (13)
        if np.any(np.linalg.eigvals(self.A).real >= 0.0):
            raise LawError(f'{self.NAME}: k1, k2 must make A of (13) Hurwitz')
        self.P = solve_continuous_lyapunov(self.A.T, -np.eye(2))  # A^T P + P A = -I
        rig = self.plant.rig
        self.kappa = rig.kappa
        self.turns = rig.turns

    def states(self, meas, flux, ref):
        """Non-dimensional ``(x1, x2, x3)`` of (3)."""
        q, qd = self.dofs(meas)
        x1 = self.kappa * (q[0] - ref.position[0])
        x2 = self.kappa * qd[0]
        return x1, x2, float(flux.flux[0] - flux.flux[1])

    def _common(self, x1, x2):
        """``sigma``, ``u0``, ``z`` and ``V0 = z^T P z`` of a state (12), (15), (20)."""
        sigma, u0 = self.sigma_u0(x1, x2)
        z = np.array([x1, x2])
        return sigma, u0, z, float(z @ self.P @ z)

    def sigma_u0(self, x1, x2):
        """``sigma`` of (12) and ``u0`` of (20)."""
        sigma = -self.gains.k1 * x1 - self.gains.k2 * x2
        return sigma, np.sign(sigma) * np.sqrt(abs(sigma))

    def lyapunov(self, x1, x2, x3):
        """Evaluate the clf V of (18)."""
        g = self.gains
        p = g.p
        sigma, u0, z, v0 = self._common(x1, x2)
        return (abs(x3) ** (2 * p + 1) / (2 * p + 1) - x3 * spow(u0, 2 * p)
                + 2 * p / (2 * p + 1) * abs(u0) ** (2 * p + 1) + g.beta * v0 ** g.alpha)

    def compute(self, t, meas, flux, ref):
        x1, x2, x3 = self.states(meas, flux, ref)
        u = self.control(x1, x2, x3)
        return self.coil_voltages(x3, u, meas, flux), {
            'V': self.lyapunov(x1, x2, x3), 'u': u}

    def coil_voltages(self, x3, u, meas, flux):
        """Complementary flux drive of the two coils [V], shape (2,)."""
        e = self.turns * u
        active = 0 if (x3 > 0.0 or (x3 == 0.0 and u >= 0.0)) else 1
        other = 1 - active
        v = np.zeros(2)
        r = self.plant.R
        v[active] = (e if active == 0 else -e) + r[active] * meas.currents[active]
        # Dead-beat the idle coil's flux to zero over one sample.
        v[other] = -self.turns * flux.flux[other] / self.dt + r[other] * meas.currents[other]
        return v


class ClfPraly(_ZeroBiasClf):
    """Tsiotras et al. Proposition 1, eqs. (19)-(21)."""

    NAME = 'clf_praly'
    DESCRIPTION = 'Tsiotras et al. Praly-type clf control law, Proposition 1 (19)-(21)'

    def control(self, x1, x2, x3):
        """``u = x3'`` of (19) with the continuous extension at ``x3 = u0``."""
        g = self.gains
        p = g.p
        sigma, u0, z, v0 = self._common(x1, x2)
        dv0_dx2 = 2.0 * float(self.P[1] @ z)
        d2p = divided_difference(x3, u0, 2 * p)
        d2 = divided_difference(x3, u0, 2)
        d2p = max(d2p, g.divisor_floor ** (2 * p - 1))
        # (19): both terms carry (u0 - x3) = -(x3 - u0); divide it out against psi.
        term1 = -p * abs(sigma) ** (p - 1) * (g.k1 * x2 + g.k2 * spow(x3, 2))
        term2 = (-g.alpha * g.beta * v0 ** (g.alpha - 1.0) * dv0_dx2 * d2) if v0 > 0.0 else 0.0
        return (term1 + term2) / d2p - g.gamma * (x3 - u0)


class ClfSontag(_ZeroBiasClf):
    """Sontag's universal formula (5) with the clf (18)."""

    NAME = 'clf_sontag'
    DESCRIPTION = "Tsiotras et al. Sontag's formula (5) with the clf (18)"

    def control(self, x1, x2, x3):
        """``u`` of (5), in the rationalized form where ``L_f V <= 0``."""
        g = self.gains
        p = g.p
        sigma, u0, z, v0 = self._common(x1, x2)
        dsigma = np.array([-g.k1, -g.k2])
        dv_dz = p * abs(sigma) ** (p - 1) * (u0 - x3) * dsigma
        if v0 > 0.0:
            dv_dz = dv_dz + g.alpha * g.beta * v0 ** (g.alpha - 1.0) * 2.0 * (self.P @ z)
        lfv = dv_dz[0] * x2 + dv_dz[1] * spow(x3, 2)
        lgv = spow(x3, 2 * p) - spow(u0, 2 * p)
        b4 = g.q * lgv ** 4
        if lgv == 0.0:
            return 0.0
        root = np.sqrt(lfv * lfv + b4)
        if lfv <= 0.0:
            return -g.q * lgv ** 3 / (root - lfv)
        return -(lfv + root) / lgv
