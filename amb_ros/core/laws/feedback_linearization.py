"""
Feedback linearization of the balance beam, Baloh, Tao & Allaire Secs. 4-6.

Outputs ``h1 = theta`` (relative degree 3) and ``h2`` (relative degree 1). The diffeomorphism
(18) ``z = (theta, theta', c1 (phi2^2 - phi1^2), h2)`` turns the beam into the decoupled
3 + 1 chains (22); pole placement on the chains gives ``u = (u1, u2)``:
``u1 = theta_ref''' - k . (z1..z3 - ref)``, ``u2 = -k4 (h2 - h2_ref)``.

- ``fl_flux_sum``: ``h2 = (phi1 + phi2) / 2`` tracks the bias r; the linearizing feedback
  (20) ``v = beta^-1 (u - alpha)`` with beta, alpha of (19). Near ``phi1 + phi2 = 0`` (the
  start from zero flux) beta is inverted by damped least squares on rows scaled to unit norm at
  the nominal flux, so the flux channel acts first.
- ``fl_flux_product``: ``h2 = phi1 phi2`` is held at epsilon; (21). Its beta vanishes at zero
  flux, and at small flux the continuous inverse (20) extrapolates ``d(phi^2)/dt = 2 phi phi'``
  far beyond one sample (a start from zero flux asks for 10^4 V and overshoots). The law
  therefore applies (20) over the sample through the closed-form inverse of the
  diffeomorphism: the chain states one sample ahead, ``z3+ = z3 + Te u1``,
  ``h2+ = h2 + Te u2``, give the fluxes ``phi2+ = sqrt((Z + sqrt(Z^2 + 4 P^2)) / 2)``,
  ``phi1+ = P / phi2+`` (``Z = z3+ / c1``, ``P = h2+ > 0``), both positive, and Faraday's law
  over the sample gives ``v = N (phi+ - phi) / Te + R i``. As ``Te -> 0`` this is exactly
  ``beta^-1 (u - alpha)`` of (21) (``test_laws`` checks it).

The paper states r and epsilon as flux densities (T and T^2), so ``h2_ref = r A`` or
``epsilon A^2``. ``c1 = La / (J mu0 A)`` (see ``plants/beam.py`` for the correction of (5)).
The drift ``alpha`` uses the coil voltage equation with the measured current,
``dphi/dt|_{v=0} = -R i / N``, which is ``-c2 (g0 +/- La theta) phi`` of (19)/(21) for the
rig's reluctance. The laws work from the estimated flux, as the paper's Sec. 6 does.
"""

from dataclasses import dataclass

import numpy as np

from . import kinds
from .base import Law, LawError, chain_coefficients, pack, reference_array
from ..jit import inline, njit
from ..params import Params, param
from ..plants.kernels import dof_rates, dofs_from_gaps


@dataclass(frozen=True)
class FluxSumGains(Params):
    """Gains of the flux-sum law."""

    poles: tuple = param((-150.0, -150.0, -150.0), '1/s', -1e5, -1e-3,
                         'closed-loop poles of the theta chain z1..z3')
    flux_pole: float = param(-400.0, '1/s', -1e6, -1e-3, 'pole of the flux channel z4')
    bias: float = param(0.4, 'T', 0.0, 2.0, 'bias flux density r of (phi1 + phi2) / 2A')


@dataclass(frozen=True)
class FluxProductGains(Params):
    """Gains of the flux-product law."""

    poles: tuple = param((-150.0, -150.0, -150.0), '1/s', -1e5, -1e-3,
                         'closed-loop poles of the theta chain z1..z3')
    flux_pole: float = param(-400.0, '1/s', -1e6, -1e-3, 'pole of the flux channel z4')
    epsilon: float = param(1e-4, 'T^2', 1e-12, 1.0, 'flux density product B1 B2, eq. (23)')


class _BeamLinearization(Law):
    """Shared part of the two beam laws: the chain states and inputs u1, u2."""

    PLANTS = ('beam',)
    NEEDS_FLUX = True
    STATE = ('z1', 'z3', 'h2_error')
    STATE_SIZE = 0

    def design(self):
        if len(self.gains.poles) != 3:
            raise LawError(f'{self.NAME}: poles needs 3 values (the theta chain is third order)')
        self.k = chain_coefficients(self.gains.poles)
        self.k4 = -self.gains.flux_pole
        self.c1 = self.plant.c1
        self.n = self.plant.rig.turns
        self.area = self.plant.rig.area
        self.STATE_SIZE = 0

    def pack(self, h2_ref, *extra):
        """Constants of the kernels: ``k (3), k4, c1, N, h2_ref`` then the law's own."""
        return pack(self.k, self.k4, self.c1, self.n, h2_ref, *extra)


class FluxSum(_BeamLinearization):
    """Baloh et al. (19)-(20): h2 = (phi1 + phi2) / 2 = r."""

    NAME = 'fl_flux_sum'
    KIND = kinds.FL_FLUX_SUM
    Gains = FluxSumGains
    DESCRIPTION = 'Baloh et al. feedback linearization, constant flux sum (19)-(20)'

    def design(self):
        super().design()
        nominal = max(self.gains.bias, 0.01) * self.area
        # Unit-norm rows at the nominal flux: the rows of beta differ by ~1e8.
        self.row_scale = self.n * np.array([1.0 / (2.0 * np.sqrt(2.0) * self.c1 * nominal),
                                            np.sqrt(2.0)])
        self.damping = 1e-12
        self.params = self.pack(self.gains.bias * self.area, self.row_scale, self.damping)


class FluxProduct(_BeamLinearization):
    """Baloh et al. (21): h2 = phi1 phi2 = epsilon, applied over the sample."""

    NAME = 'fl_flux_product'
    KIND = kinds.FL_FLUX_PRODUCT
    Gains = FluxProductGains
    DESCRIPTION = 'Baloh et al. feedback linearization, constant flux product (21)'

    def design(self):
        super().design()
        self.params = self.pack(self.gains.epsilon * self.area ** 2)

    def fluxes_from_chain(self, z3, h2):
        """
        Inverse of the diffeomorphism's flux part: ``(phi1, phi2)`` from ``z3`` and ``h2``.

        Parameters
        ----------
        z3 : float
            ``c1 (phi2^2 - phi1^2)`` [rad/s^2].
        h2 : float
            ``phi1 phi2`` [Wb^2], > 0.

        Returns
        -------
        ndarray, shape (2,)
            The positive solution [Wb].

        """
        return np.array(fluxes_from_chain(self.c1, float(z3), float(h2)))

    def continuous_feedback(self, meas, flux, ref):
        """``beta^-1 (u - alpha)`` of (20) with beta, alpha of (21), for comparison [V]."""
        phi = np.ascontiguousarray(flux.flux, dtype=float)
        _, u1, u2, _, _ = beam_chain(self.plant.arrays, self.params,
                                     np.ascontiguousarray(meas.gaps, dtype=float),
                                     np.ascontiguousarray(meas.gap_rates, dtype=float), phi,
                                     reference_array(ref), phi[0] * phi[1])
        c1 = self.c1
        drift = -self.plant.R * meas.currents / self.n
        beta = np.array([[-2.0 * c1 * phi[0], 2.0 * c1 * phi[1]], [phi[1], phi[0]]]) / self.n
        alpha = np.array([2.0 * c1 * (phi[1] * drift[1] - phi[0] * drift[0]),
                          phi[1] * drift[0] + phi[0] * drift[1]])
        return np.linalg.solve(beta, np.array([u1, u2]) - alpha)


# -- kernels -------------------------------------------------------------------------------
@inline
def beam_chain(pa, p, gaps, rates, phi, ref, h2):
    """
    States and inputs of the linear chains (22) of Baloh et al.

    ``z = (theta, theta', c1 (phi2^2 - phi1^2))`` about the reference,
    ``u1 = theta_ref''' - k . z``, ``u2 = -k4 (h2 - h2_ref)``; ``h2`` is the law's flux output
    and ``p`` starts with ``k (3), k4, c1, N, h2_ref`` (``_BeamLinearization.pack``).

    Returns
    -------
    z3 : float
        ``c1 (phi2^2 - phi1^2)`` [rad/s^2].
    u1, u2 : float
        Inputs of the theta chain [rad/s^3] and of the flux channel [Wb/s or Wb^2/s].
    h2_error : float
        ``h2 - h2_ref``.
    e1 : float
        ``theta - theta_ref`` [rad].

    """
    nd = pa.M.shape[0]
    q = np.empty(nd)
    qd = np.empty(nd)
    dofs_from_gaps(pa, gaps, q)
    dof_rates(pa, rates, qd)
    z3 = p[4] * (phi[1] ** 2 - phi[0] ** 2)  # (18)
    e1 = q[0] - ref[0, 0]
    u1 = ref[3, 0] - (p[0] * e1 + p[1] * (qd[0] - ref[1, 0]) + p[2] * (z3 - ref[2, 0]))
    h2_error = h2 - p[6]
    return z3, u1, -p[3] * h2_error, h2_error, e1


@njit
def fluxes_from_chain(c1, z3, h2):
    """
    Positive ``(phi1, phi2)`` [Wb] of ``z3 = c1 (phi2^2 - phi1^2)`` and ``h2 = phi1 phi2 > 0``.

    ``phi2^2 = (Z + sqrt(Z^2 + 4 P^2)) / 2`` with ``Z = z3 / c1``, ``P = h2``, in the
    cancellation-free form ``2 P^2 / (sqrt(Z^2 + 4 P^2) - Z)`` when ``Z < 0``.
    """
    big_z, p = z3 / c1, h2
    root = np.sqrt(big_z * big_z + 4.0 * p * p)
    phi2_sq = 0.5 * (big_z + root) if big_z >= 0.0 else 2.0 * p * p / (root - big_z)
    phi2 = np.sqrt(phi2_sq)
    return p / phi2, phi2


@njit
def fl_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas):
    """Reset nothing: both beam laws are static."""


@njit
def flux_sum_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """
    Baloh et al. (20) ``v = beta^-1 (u - alpha)`` with beta, alpha of (19), h2 = (phi1 + phi2)/2.

    beta is inverted by damped least squares on rows scaled by ``row_scale``
    (``v = B^T (B B^T + d I)^-1 r``, 2x2, written out), exact away from ``phi1 + phi2 = 0``.
    ``info`` = z1, z3, h2_error.
    """
    c1, n = p[4], p[5]
    s0, s1, damping = p[7], p[8], p[9]
    z3, u1, u2, h2_error, e1 = beam_chain(pa, p, gaps, rates, flux, ref,
                                          0.5 * (flux[0] + flux[1]))
    drift0 = -pa.R[0] * currents[0] / n  # dphi/dt at v = 0
    drift1 = -pa.R[1] * currents[1] / n
    b00 = -2.0 * c1 * flux[0] / n * s0   # beta of (19), rows scaled
    b01 = 2.0 * c1 * flux[1] / n * s0
    b10 = 0.5 / n * s1
    b11 = 0.5 / n * s1
    r0 = (u1 - 2.0 * c1 * (flux[1] * drift1 - flux[0] * drift0)) * s0  # u - alpha of (19)
    r1 = (u2 - 0.5 * (drift0 + drift1)) * s1
    # (20) by damped least squares: det(B B^T + d I) = det(B)^2 + d tr(B B^T) + d^2 > 0.
    a00 = b00 * b00 + b01 * b01
    a11 = b10 * b10 + b11 * b11
    a01 = b00 * b10 + b01 * b11
    det_b = b00 * b11 - b01 * b10
    det = det_b * det_b + damping * (a00 + a11) + damping * damping
    y0 = ((a11 + damping) * r0 - a01 * r1) / det
    y1 = ((a00 + damping) * r1 - a01 * r0) / det
    out[0] = b00 * y0 + b10 * y1
    out[1] = b01 * y0 + b11 * y1
    info[0] = e1
    info[1] = z3
    info[2] = h2_error


@njit
def flux_product_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """
    Baloh et al. (21) over the sample: chain states one sample ahead, inverse diffeomorphism.

    ``z3+ = z3 + Te u1``, ``h2+ = max(h2 + Te u2, 1e-6 h2_ref)`` (the branch phi1 phi2 > 0),
    ``phi+ = fluxes_from_chain(z3+, h2+)`` and Faraday's law (3) over the sample,
    ``v = N (phi+ - phi) / Te + R i``. ``info`` = z1, z3, h2_error.
    """
    c1, n, h2_ref = p[4], p[5], p[6]
    h2 = flux[0] * flux[1]
    z3, u1, u2, h2_error, e1 = beam_chain(pa, p, gaps, rates, flux, ref, h2)
    h2_next = max(h2 + dt * u2, 1e-6 * h2_ref)
    phi1, phi2 = fluxes_from_chain(c1, z3 + dt * u1, h2_next)
    out[0] = n * (phi1 - flux[0]) / dt + pa.R[0] * currents[0]  # Faraday, eq. (3)
    out[1] = n * (phi2 - flux[1]) / dt + pa.R[1] * currents[1]
    info[0] = e1
    info[1] = z3
    info[2] = h2_error
