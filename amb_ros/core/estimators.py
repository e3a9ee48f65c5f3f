"""
Flux estimators: coil flux from measured current and gap, optionally blended with Faraday's law.

- ``algebraic``: ``phi = mu0 A N i / (2 g)`` generalized to each rig's reluctance
  (Baloh et al. eq. (24); ``plants.kernels.flux_of``). Sensor noise passes straight through.
- ``blended``: a complementary filter. Between samples the flux is propagated with the coil
  voltage equation ``N dphi/dt = v - R i`` (Baloh et al. eq. (3)) using the voltage applied over
  the last sample, then pulled towards the algebraic value with crossover ``crossover``
  [rad/s]: ``phi <- phi + (1 - exp(-w Te)) (phi_alg - phi)``. Below the crossover the estimate
  follows the algebraic map (no drift), above it Faraday's law (no sensor noise).

The maps are evaluated at the measured gap held at the rig's stop (no rotor comes closer to a
magnet than its backup bearing lets it), so no accepted gap, however small, makes a flux or a
force that is not finite.
"""

from dataclasses import dataclass

import numpy as np

from .changes import Staged
from .jit import inline
from .params import Params, param
from .plants.kernels import GAP_STOP, INV_N, R_COIL, flux_of, force_of
from .signals import FluxEstimate


@dataclass(frozen=True)
class EstimatorParams(Params):
    """Settings of the flux estimator node (changeable at runtime)."""

    method: str = param('algebraic', '', description='flux estimation method',
                        choices=('algebraic', 'blended'))
    crossover: float = param(200.0, 'rad/s', 0.1, 1e6,
                             'blended: crossover between Faraday integration and the map')


@inline
def estimate(pa, blended, blend, dt, state, gaps, currents, v_applied, has_v, flux, force):
    """
    Estimate the fluxes [Wb] and forces [N] of one sensor sample into ``flux``, ``force``.

    Parameters
    ----------
    pa : PlantArrays
        The estimator's model of the rig.
    blended : bool
        Complementary filter (else the algebraic map).
    blend : float
        Filter gain ``1 - exp(-w Te)``.
    dt : float
        Sample period Te [s].
    state : ndarray, shape (2 nc + 1,)
        Last estimate (nc), last current (nc), and 1.0 once they are valid; updated.
    gaps, currents : ndarray, shape (nc,)
        Measured gaps [m] and currents [A] of sample k.
    v_applied : ndarray, shape (nc,)
        Mean coil voltage applied from sample k-1 to k [V].
    has_v : bool
        Whether ``v_applied`` is known (not before the first answer).
    flux, force : ndarray, shape (nc,)
        Outputs: estimated fluxes [Wb] and magnet forces [N].

    """
    nc = gaps.size
    propagate = blended and has_v and state[2 * nc] > 0.0
    coil, model = pa.coil, pa.model
    for c in range(nc):
        g = max(gaps[c], coil[GAP_STOP, c])  # closer than the stop: sensor noise, or hostile
        phi_alg = flux_of(coil, model, c, g, currents[c])
        if propagate:
            i_mid = 0.5 * (state[nc + c] + currents[c])
            predicted = state[c] + dt * (v_applied[c] - coil[R_COIL, c] * i_mid) * coil[INV_N, c]
            phi = predicted + blend * (phi_alg - predicted)
        else:
            phi = phi_alg
        flux[c] = phi
        force[c] = force_of(coil, model, c, g, phi)
        state[c] = phi
        state[nc + c] = currents[c]
    state[2 * nc] = 1.0


class FluxEstimator(Staged):
    """
    Estimate every coil flux of a rig, sample by sample.

    Parameters
    ----------
    plant : Plant
        Model of the rig (reluctance map, R, N).
    params : EstimatorParams
        Method and crossover.
    dt : float
        Sample period [s].

    """

    def __init__(self, plant, params, dt):
        super().__init__()
        self.plant = plant
        self.dt = float(dt)
        self.state = np.zeros(2 * plant.ncoil + 1)
        self.configure(params)

    def configure(self, params):
        """Apply new settings (the state is kept, so a switch is bumpless)."""
        self.params = params
        self.blended = params.method == 'blended'
        self.blend = 1.0 - np.exp(-params.crossover * self.dt)

    def reset(self):
        """Forget the filter state; the next sample starts from the algebraic value."""
        self.state[:] = 0.0

    def _prepare(self, changes):
        return self.params.replace(**changes)

    def _apply(self, params):
        self.configure(params)

    def update(self, meas, v_applied):
        """
        Estimate the fluxes of one sensor sample (``estimate`` kernel).

        Parameters
        ----------
        meas : Measurement
            Sensor sample k.
        v_applied : ndarray, shape (ncoil,) or None
            Mean coil voltage applied from sample k-1 to k [V] (None before the first).

        Returns
        -------
        FluxEstimate

        """
        self.apply_pending()
        nc = self.plant.ncoil
        flux, force = np.empty(nc), np.empty(nc)
        has_v = v_applied is not None
        estimate(self.plant.arrays, self.blended, self.blend, self.dt, self.state,
                 np.asarray(meas.gaps, dtype=float), np.asarray(meas.currents, dtype=float),
                 np.asarray(v_applied, dtype=float) if has_v else np.zeros(nc), has_v, flux,
                 force)
        return FluxEstimate(meas.stamp_ns, flux, force)
