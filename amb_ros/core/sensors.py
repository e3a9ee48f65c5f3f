"""Sensor model of the plant: gap, gap-rate and current sensors, seeded noise, resolution."""

import numpy as np

from .signals import Measurement


class SensorModel:
    """
    Turn the true plant state into one ``Measurement``.

    Parameters
    ----------
    plant : Plant
        The rig (for gaps and coil currents).
    options : PlantParams
        ``noise_*``, ``quant_*`` and ``seed``.

    """

    def __init__(self, plant, options):
        self.plant = plant
        self.options = options
        self.rng = np.random.default_rng(options.seed)

    def true_outputs(self, x):
        """
        Return ``(gaps, gap_rates, currents, forces)`` of state ``x`` without sensor errors.

        Every array has shape (ncoil,), in [m], [m/s], [A], [N].
        """
        plant = self.plant
        q, qd, phi = plant.split(x)
        g = plant.gaps(q)
        return g, plant.gap_rates(qd), plant.current(g, phi), plant.force(g, phi)

    def measure(self, stamp_ns, x, injection=None):
        """
        Sample the sensors.

        Parameters
        ----------
        stamp_ns : int
            Sample time [ns].
        x : ndarray, shape (nx,)
            True state.
        injection : ndarray, shape (ndof,), optional
            Additive excitation on the measured DOF positions [m or rad]
            (``sensor_injection``); it reaches the gaps through ``J``.

        """
        o = self.options
        g, rate, i, _ = self.true_outputs(x)
        if injection is not None:
            g = g + self.plant.J @ injection
        if o.noise_position > 0.0 or o.noise_velocity > 0.0 or o.noise_current > 0.0:
            n = g.size
            noise = self.rng.standard_normal(3 * n)
            g = g + o.noise_position * noise[:n]
            rate = rate + o.noise_velocity * noise[n:2 * n]
            i = i + o.noise_current * noise[2 * n:]
        if o.quant_position > 0.0:
            g = np.round(g / o.quant_position) * o.quant_position
        if o.quant_current > 0.0:
            i = np.round(i / o.quant_current) * o.quant_current
        return Measurement(stamp_ns, g, rate, i)
