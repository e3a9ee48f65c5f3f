"""Sensor model of the plant: gap, gap-rate and current sensors, seeded noise, resolution."""

import numpy as np

from .jit import inline
from .plants.kernels import G0, current_of
from .signals import Measurement


@inline
def measure(pa, x, injection, noise, errors, gaps, rates, currents):
    """
    Sample the sensors of state ``x`` into ``gaps`` [m], ``rates`` [m/s], ``currents`` [A].

    Parameters
    ----------
    pa : PlantArrays
        The rig.
    x : ndarray, shape (nx,)
        True state.
    injection : ndarray, shape (nd,)
        Additive excitation on the measured DOF positions [m or rad] (``sensor_injection``);
        it reaches the gaps through ``J``.
    noise : ndarray, shape (3 nc,)
        Unit normal draws for the gap, rate and current noise (ignored without noise).
    errors : ndarray, shape (5,)
        rms noise of gap [m], rate [m/s], current [A]; gap and current resolution [m], [A]
        (0 = none).
    gaps, rates, currents : ndarray, shape (nc,)
        Outputs: measured gaps [m], gap rates [m/s] and currents [A].

    """
    nd = injection.size
    noisy = errors[0] > 0.0 or errors[1] > 0.0 or errors[2] > 0.0
    nc = gaps.size
    J, coil, model = pa.J, pa.coil, pa.model  # read once (each field read is counted)
    for c in range(nc):
        g_true = coil[G0, c]
        r = 0.0
        inj = 0.0
        for j in range(nd):
            g_true += J[c, j] * x[j]
            r += J[c, j] * x[nd + j]
            inj += J[c, j] * injection[j]
        g = g_true + inj
        i = current_of(coil, model, c, g_true, x[2 * nd + c])
        if noisy:
            g += errors[0] * noise[c]
            r += errors[1] * noise[nc + c]
            i += errors[2] * noise[2 * nc + c]
        if errors[3] > 0.0:
            g = np.round(g / errors[3]) * errors[3]
        if errors[4] > 0.0:
            i = np.round(i / errors[4]) * errors[4]
        gaps[c], rates[c], currents[c] = g, r, i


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
        self.rng = np.random.default_rng(options.seed)
        self.configure(options)

    def configure(self, options):
        """Take new noise and resolution settings (the noise stream goes on)."""
        self.options = options
        o = options
        self.errors = np.array([o.noise_position, o.noise_velocity, o.noise_current,
                                o.quant_position, o.quant_current])
        self.noisy = bool(np.any(self.errors[:3] > 0.0))

    def draws(self, count):
        """
        Draw unit normals for ``count`` samples, shape (count, 3 nc) (zeros without noise).

        The stream is the same whether drawn sample by sample or for a stretch at once.
        """
        nc = self.plant.ncoil
        if not self.noisy:
            return np.zeros((count, 3 * nc))
        return self.rng.standard_normal((count, 3 * nc))

    def measure(self, stamp_ns, x, injection=None):
        """
        Sample the sensors (``measure`` kernel).

        Parameters
        ----------
        stamp_ns : int
            Sample time [ns].
        x : ndarray, shape (nx,)
            True state.
        injection : ndarray, shape (ndof,), optional
            Additive excitation on the measured DOF positions [m or rad].

        """
        plant = self.plant
        nc = plant.ncoil
        inj = np.zeros(plant.ndof) if injection is None else np.asarray(injection, dtype=float)
        g, r, i = np.empty(nc), np.empty(nc), np.empty(nc)
        measure(plant.arrays, np.asarray(x, dtype=float), inj, self.draws(1)[0], self.errors,
                g, r, i)
        return Measurement(stamp_ns, g, r, i)
