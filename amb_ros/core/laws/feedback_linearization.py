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

from .base import Law, LawError, chain_coefficients
from ..params import Params, param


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

    def design(self):
        if len(self.gains.poles) != 3:
            raise LawError(f'{self.NAME}: poles needs 3 values (the theta chain is third order)')
        self.k = chain_coefficients(self.gains.poles)
        self.k4 = -self.gains.flux_pole
        self.c1 = self.plant.c1
        self.n = self.plant.rig.turns
        self.area = self.plant.rig.area

    def chain_inputs(self, meas, phi, ref):
        """
        States and inputs of the linear chains (22).

        Returns
        -------
        z3 : float
            ``c1 (phi2^2 - phi1^2)`` [rad/s^2].
        u1, u2 : float
            Inputs of the theta chain [rad/s^3] and of the flux channel [Wb/s or Wb^2/s].
        h2, h2_ref : float
            Flux output and its reference.

        """
        theta, theta_dot = (a[0] for a in self.dofs(meas))
        z3 = self.c1 * (phi[1] ** 2 - phi[0] ** 2)
        z = np.array([theta - ref.position[0], theta_dot - ref.velocity[0],
                      z3 - ref.acceleration[0]])
        u1 = ref.jerk[0] - self.k @ z
        h2, h2_ref = self.h2(phi)
        return z3, u1, -self.k4 * (h2 - h2_ref), h2, h2_ref, z[0]


class FluxSum(_BeamLinearization):
    """Baloh et al. (19)-(20): h2 = (phi1 + phi2) / 2 = r."""

    NAME = 'fl_flux_sum'
    Gains = FluxSumGains
    DESCRIPTION = 'Baloh et al. feedback linearization, constant flux sum (19)-(20)'

    def design(self):
        super().design()
        nominal = max(self.gains.bias, 0.01) * self.area
        # Unit-norm rows at the nominal flux: the rows of beta differ by ~1e8.
        self.row_scale = self.n * np.array([1.0 / (2.0 * np.sqrt(2.0) * self.c1 * nominal),
                                            np.sqrt(2.0)])
        self.damping = 1e-12

    def h2(self, phi):
        """``h2 = (phi1 + phi2) / 2`` and ``r A`` [Wb]."""
        return 0.5 * (phi[0] + phi[1]), self.gains.bias * self.area

    def compute(self, t, meas, flux, ref):
        phi = flux.flux
        z3, u1, u2, h2, h2_ref, e1 = self.chain_inputs(meas, phi, ref)
        c1 = self.c1
        drift = -self.plant.R * meas.currents / self.n  # dphi/dt at v = 0
        beta = np.array([[-2.0 * c1 * phi[0], 2.0 * c1 * phi[1]], [0.5, 0.5]]) / self.n  # (19)
        alpha = np.array([2.0 * c1 * (phi[1] * drift[1] - phi[0] * drift[0]),
                          0.5 * (drift[0] + drift[1])])                                 # (19)
        beta = beta * self.row_scale[:, None]
        rhs = (np.array([u1, u2]) - alpha) * self.row_scale
        # (20) by damped least squares: exact away from phi1 + phi2 = 0.
        v = beta.T @ np.linalg.solve(beta @ beta.T + self.damping * np.eye(2), rhs)
        return v, {'z1': e1, 'z3': z3, 'h2_error': h2 - h2_ref}


class FluxProduct(_BeamLinearization):
    """Baloh et al. (21): h2 = phi1 phi2 = epsilon, applied over the sample."""

    NAME = 'fl_flux_product'
    Gains = FluxProductGains
    DESCRIPTION = 'Baloh et al. feedback linearization, constant flux product (21)'

    def h2(self, phi):
        """``h2 = phi1 phi2`` and ``epsilon A^2`` [Wb^2]."""
        return phi[0] * phi[1], self.gains.epsilon * self.area ** 2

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
        big_z, p = z3 / self.c1, h2
        root = np.sqrt(big_z * big_z + 4.0 * p * p)
        # phi2^2 = (Z + root) / 2, in the cancellation-free form when Z < 0.
        phi2_sq = 0.5 * (big_z + root) if big_z >= 0.0 else 2.0 * p * p / (root - big_z)
        phi2 = np.sqrt(phi2_sq)
        return np.array([p / phi2, phi2])

    def compute(self, t, meas, flux, ref):
        phi = flux.flux
        z3, u1, u2, h2, h2_ref, e1 = self.chain_inputs(meas, phi, ref)
        dt = self.dt
        h2_next = max(h2 + dt * u2, 1e-6 * h2_ref)  # the branch phi1 phi2 > 0
        target = self.fluxes_from_chain(z3 + dt * u1, h2_next)
        v = self.n * (target - phi) / dt + self.plant.R * meas.currents  # Faraday, eq. (3)
        return v, {'z1': e1, 'z3': z3, 'h2_error': h2 - h2_ref}

    def continuous_feedback(self, meas, flux, ref):
        """``beta^-1 (u - alpha)`` of (20) with beta, alpha of (21), for comparison [V]."""
        phi = flux.flux
        _, u1, u2, _, _, _ = self.chain_inputs(meas, phi, ref)
        c1 = self.c1
        drift = -self.plant.R * meas.currents / self.n
        beta = np.array([[-2.0 * c1 * phi[0], 2.0 * c1 * phi[1]], [phi[1], phi[0]]]) / self.n
        alpha = np.array([2.0 * c1 * (phi[1] * drift[1] - phi[0] * drift[0]),
                          phi[1] * drift[0] + phi[0] * drift[1]])
        return np.linalg.solve(beta, np.array([u1, u2]) - alpha)
