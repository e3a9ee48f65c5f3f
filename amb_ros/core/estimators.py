"""
Flux estimators: coil flux from measured current and gap, optionally blended with Faraday's law.

- ``algebraic``: ``phi = mu0 A N i / (2 g)`` generalized to each rig's reluctance
  (Baloh et al. eq. (24); ``Plant.flux_from_current``). Sensor noise passes straight through.
- ``blended``: a complementary filter. Between samples the flux is propagated with the coil
  voltage equation ``N dphi/dt = v - R i`` (Baloh et al. eq. (3)) using the voltage applied over
  the last sample, then pulled towards the algebraic value with crossover ``crossover``
  [rad/s]: ``phi <- phi + (1 - exp(-w Te)) (phi_alg - phi)``. Below the crossover the estimate
  follows the algebraic map (no drift), above it Faraday's law (no sensor noise).
"""

from dataclasses import dataclass

import numpy as np

from .params import Params, param
from .signals import FluxEstimate


@dataclass(frozen=True)
class EstimatorParams(Params):
    """Settings of the flux estimator node (changeable at runtime)."""

    method: str = param('algebraic', '', description='flux estimation method',
                        choices=('algebraic', 'blended'))
    crossover: float = param(200.0, 'rad/s', 0.1, 1e6,
                             'blended: crossover between Faraday integration and the map')


class FluxEstimator:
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
        self.plant = plant
        self.dt = float(dt)
        self.configure(params)
        self.reset()

    def configure(self, params):
        """Apply new settings (the state is kept, so a switch is bumpless)."""
        self.params = params
        self.blend = 1.0 - np.exp(-params.crossover * self.dt)

    def reset(self):
        """Forget the filter state; the next sample starts from the algebraic value."""
        self.phi = None
        self.last_current = None

    def update(self, meas, v_applied):
        """
        Estimate the fluxes of one sensor sample.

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
        plant = self.plant
        phi_alg = plant.flux_from_current(meas.gaps, meas.currents)
        if self.params.method == 'algebraic' or self.phi is None or v_applied is None:
            phi = phi_alg
        else:
            i_mid = 0.5 * (self.last_current + meas.currents)
            predicted = self.phi + self.dt * (v_applied - plant.R * i_mid) / plant.N
            phi = predicted + self.blend * (phi_alg - predicted)
        self.phi = phi
        self.last_current = meas.currents
        return FluxEstimate(meas.stamp_ns, phi, plant.force(meas.gaps, phi))


ESTIMATORS = {'algebraic': 'Baloh et al. eq. (24): flux from current and gap',
              'blended': 'complementary filter of Faraday integration and eq. (24)'}
