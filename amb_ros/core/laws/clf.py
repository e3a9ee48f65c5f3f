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
  (``u = -L_g V`` where ``L_f V = 0``; from x(0) = 0.2 mm the rotor has not moved after
  0.3 s). The scenario uses ``q = 1e10``: from x(0) = 0.2 mm its 2 % settling time is
  0.086 s, faster than the 0.136 s of the Praly law from the same state (measured with
  ``metrics.settling_time``); it falls as q grows: 0.196 s at q = 1e8, 0.122 s at 1e9,
  0.069 s at 1e11.

The quotient in (19) has the removable singularity ``x3^[2p] = u0^[2p]``, i.e. ``x3 = u0``:
both bracketed terms carry a factor ``(u0 - x3)``. It is evaluated through divided differences
``D_q(a, b) = (a^[q] - b^[q]) / (a - b)`` written in closed form, which is the continuous
extension and never divides by zero away from ``x3 = u0 = 0``. At ``x3 = u0 = 0`` with
``x2 != 0`` the law is genuinely unbounded; there the divisor is floored at ``divisor_floor``
(``divisor_floor^(2p-1)``, and at least the smallest normal float when the floor is 0) and the
amplifier limit does the rest.

The coil voltages realise the complementary flux condition: for ``Phi > 0`` coil c1 gets
``e = N u`` (plus ``R i`` when the rig has resistance) and c2 is driven to zero flux, and the
other way round for ``Phi < 0``; at ``Phi = 0`` the sign of u chooses the coil.
"""

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_lyapunov

from . import kinds
from .base import Law, LawError, pack
from ..jit import njit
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


@njit
def spow(a, q):
    """``a^[q]`` of the Appendix: ``sgn(a) |a|^q`` for even q, ``|a|^q`` for odd q."""
    if q % 2 == 0:
        return np.sign(a) * np.abs(a) ** q
    return np.abs(a) ** q


@njit
def divided_difference(a, b, q):
    """
    ``(a^[q] - b^[q]) / (a - b)`` for even q, continuous at ``a = b``.

    For equal signs it is ``sum_k |a|^k |b|^(q-1-k)``, for opposite signs
    ``(|a|^q + |b|^q) / (|a| + |b|)``; both are >= 0.
    """
    x, y = np.abs(a), np.abs(b)
    n = int(q)
    if a * b >= 0.0:
        total = 0.0
        for k in range(n):
            total += x ** k * y ** (n - 1 - k)
        return total
    return (x ** n + y ** n) / (x + y)


# Packed constants (``_ZeroBiasClf.pack``): k1, k2, p, alpha, beta, gamma, divisor_floor, q,
# kappa, turns, P (2 x 2, row-major).
_K1, _K2, _P, _ALPHA, _BETA, _GAMMA, _FLOOR, _Q, _KAPPA, _TURNS, _PMAT = range(11)


@njit
def sigma_u0(p, x1, x2):
    """``sigma = -k1 x1 - k2 x2`` of (12) and ``u0 = sgn(sigma) |sigma|^(1/2)`` of (20)."""
    sigma = -p[_K1] * x1 - p[_K2] * x2
    return sigma, np.sign(sigma) * np.sqrt(np.abs(sigma))


@njit
def clf_v0(p, x1, x2):
    """``V0 = z^T P z`` of (15) with ``z = (x1, x2)`` (>= 0: rounding is clipped)."""
    v0 = (p[_PMAT] * x1 * x1 + (p[_PMAT + 1] + p[_PMAT + 2]) * x1 * x2
          + p[_PMAT + 3] * x2 * x2)
    return max(v0, 0.0)


@njit
def clf_lyapunov(p, x1, x2, x3):
    """Evaluate the clf V of (18) at the non-dimensional state ``(x1, x2, x3)``."""
    n = int(p[_P])
    _, u0 = sigma_u0(p, x1, x2)
    v0 = clf_v0(p, x1, x2)
    return (np.abs(x3) ** (2 * n + 1) / (2 * n + 1) - x3 * spow(u0, 2 * n)
            + 2 * n / (2 * n + 1) * np.abs(u0) ** (2 * n + 1) + p[_BETA] * v0 ** p[_ALPHA])


@njit
def praly_control(p, x1, x2, x3):
    """``u = x3'`` of (19) with the continuous extension at ``x3 = u0``."""
    n = int(p[_P])
    k1, k2, alpha, beta = p[_K1], p[_K2], p[_ALPHA], p[_BETA]
    sigma, u0 = sigma_u0(p, x1, x2)
    v0 = clf_v0(p, x1, x2)
    dv0_dx2 = 2.0 * (p[_PMAT + 2] * x1 + p[_PMAT + 3] * x2)
    d2p = divided_difference(x3, u0, 2 * n)
    d2 = divided_difference(x3, u0, 2)
    # Floored divisor; never exactly zero (a zero floor at x3 = u0 = 0 keeps the tiniest).
    d2p = max(d2p, p[_FLOOR] ** (2 * n - 1), 2.2250738585072014e-308)
    # (19): both terms carry (u0 - x3) = -(x3 - u0); divide it out against psi.
    term1 = -n * np.abs(sigma) ** (n - 1) * (k1 * x2 + k2 * spow(x3, 2))
    term2 = 0.0
    if v0 > 0.0:
        term2 = -alpha * beta * v0 ** (alpha - 1.0) * dv0_dx2 * d2
    return (term1 + term2) / d2p - p[_GAMMA] * (x3 - u0)


@njit
def sontag_control(p, x1, x2, x3):
    """``u`` of Sontag's formula (5), in the rationalized form where ``L_f V <= 0``."""
    n = int(p[_P])
    k1, k2, alpha, beta, q = p[_K1], p[_K2], p[_ALPHA], p[_BETA], p[_Q]
    sigma, u0 = sigma_u0(p, x1, x2)
    v0 = clf_v0(p, x1, x2)
    # dV/dz of (18): the u0 terms through dsigma/dz = (-k1, -k2), plus beta V0^alpha.
    c = n * np.abs(sigma) ** (n - 1) * (u0 - x3)
    dv_dz1, dv_dz2 = -k1 * c, -k2 * c
    if v0 > 0.0:
        w = alpha * beta * v0 ** (alpha - 1.0) * 2.0
        dv_dz1 += w * (p[_PMAT] * x1 + p[_PMAT + 1] * x2)
        dv_dz2 += w * (p[_PMAT + 2] * x1 + p[_PMAT + 3] * x2)
    lfv = dv_dz1 * x2 + dv_dz2 * spow(x3, 2)
    lgv = spow(x3, 2 * n) - spow(u0, 2 * n)
    if lgv == 0.0:
        return 0.0
    root = np.sqrt(lfv * lfv + q * lgv ** 4)
    if lfv <= 0.0:
        den = root - lfv
        if den > 0.0:
            return -q * lgv ** 3 / den
        return -np.sqrt(q) * lgv  # lfv = 0 and (L_g V)^4 underflowed: the exact value
    return -(lfv + root) / lgv


@njit
def clf_states(pa, p, gaps, rates, flux, ref):
    """Non-dimensional ``(x1, x2, x3)`` of (3) from the measured gaps, rates and the fluxes."""
    x, xd = 0.0, 0.0  # J^+ (g - g0) and J^+ gdot of the one DOF
    for c in range(gaps.size):
        x += pa.J_pinv[0, c] * (gaps[c] - pa.g0[c])
        xd += pa.J_pinv[0, c] * rates[c]
    kappa = p[_KAPPA]
    return kappa * (x - ref[0, 0]), kappa * xd, flux[0] - flux[1]


@njit
def clf_voltages(pa, p, dt, x3, u, currents, flux, out):
    """
    Complementary flux drive of the two coils [V] into ``out`` (2,).

    The coil on the side of ``Phi`` (the sign of u at ``Phi = 0``) gets ``e = N u`` (plus
    ``R i``); the idle coil's flux is dead-beaten to zero over one sample.
    """
    turns = p[_TURNS]
    e = turns * u
    active = 0 if (x3 > 0.0 or (x3 == 0.0 and u >= 0.0)) else 1
    other = 1 - active
    out[active] = (e if active == 0 else -e) + pa.R[active] * currents[active]
    out[other] = -turns * flux[other] / dt + pa.R[other] * currents[other]


@njit
def clf_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas):
    """Nothing to reset: both clf laws are static."""


@njit
def praly_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """One sample of (19)-(21): ``info`` = (V of (18), u)."""
    x1, x2, x3 = clf_states(pa, p, gaps, rates, flux, ref)
    u = praly_control(p, x1, x2, x3)
    clf_voltages(pa, p, dt, x3, u, currents, flux, out)
    info[0] = clf_lyapunov(p, x1, x2, x3)
    info[1] = u


@njit
def sontag_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """One sample of Sontag's formula (5): ``info`` = (V of (18), u)."""
    x1, x2, x3 = clf_states(pa, p, gaps, rates, flux, ref)
    u = sontag_control(p, x1, x2, x3)
    clf_voltages(pa, p, dt, x3, u, currents, flux, out)
    info[0] = clf_lyapunov(p, x1, x2, x3)
    info[1] = u


class _ZeroBiasClf(Law):
    """Shared part: design, states, u0, V0, P and the clf (18)."""

    PLANTS = ('zero_bias',)
    NEEDS_FLUX = True
    STATE = ('V', 'u')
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
        self.STATE_SIZE = 0
        self.params = pack(g.k1, g.k2, g.p, g.alpha, g.beta, g.gamma, g.divisor_floor, g.q,
                           self.kappa, self.turns, self.P)

    def sigma_u0(self, x1, x2):
        """``sigma`` of (12) and ``u0`` of (20)."""
        return sigma_u0(self.params, x1, x2)

    def lyapunov(self, x1, x2, x3):
        """Evaluate the clf V of (18)."""
        return clf_lyapunov(self.params, x1, x2, x3)


class ClfPraly(_ZeroBiasClf):
    """Tsiotras et al. Proposition 1, eqs. (19)-(21)."""

    NAME = 'clf_praly'
    KIND = kinds.CLF_PRALY
    DESCRIPTION = 'Tsiotras et al. Praly-type clf control law, Proposition 1 (19)-(21)'

    def control(self, x1, x2, x3):
        """``u = x3'`` of (19) with the continuous extension at ``x3 = u0``."""
        return praly_control(self.params, x1, x2, x3)


class ClfSontag(_ZeroBiasClf):
    """Sontag's universal formula (5) with the clf (18)."""

    NAME = 'clf_sontag'
    KIND = kinds.CLF_SONTAG
    DESCRIPTION = "Tsiotras et al. Sontag's formula (5) with the clf (18)"

    def control(self, x1, x2, x3):
        """``u`` of (5), in the rationalized form where ``L_f V <= 0``."""
        return sontag_control(self.params, x1, x2, x3)
