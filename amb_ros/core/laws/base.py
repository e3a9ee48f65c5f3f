"""
The interface every control law shares: configure (design, may refuse), reset, compute.

A law is built for one plant model and one sample period; ``compute(t, meas, flux, ref)``
returns the coil voltages [V] (or coil forces [N] for a perfect-actuator law) and an info
dict of named scalars (Lyapunov function values, saturation flags).
"""

import numpy as np

from ..params import ParameterError, Params


class LawError(ParameterError):
    """A law cannot run here: unsupported rig, or its design fails."""


class Law:
    """
    Base class of a control law.

    Parameters
    ----------
    plant : Plant
        The controller's model of the rig.
    gains : dict or Params, optional
        Gains (validated against ``Gains``).
    dt : float
        Sample period [s].

    Raises
    ------
    LawError
        If the law does not support the rig or the design fails.

    """

    NAME = ''
    PLANTS = ()
    NEEDS_FLUX = False
    OUTPUT = 'voltage'
    Gains = Params
    DESCRIPTION = ''

    def __init__(self, plant, gains=None, dt=1e-4):
        self.configure(plant, gains, dt)
        self.reset()

    def configure(self, plant, gains, dt):
        """Check the rig, validate the gains and design the law (may raise LawError)."""
        if plant.NAME not in self.PLANTS:
            raise LawError(f'law {self.NAME} does not support the {plant.NAME} rig '
                           f'(it runs on: {", ".join(self.PLANTS)})')
        self.plant = plant
        self.dt = float(dt)
        try:
            self.gains = gains if isinstance(gains, Params) else self.Gains.from_dict(gains)
        except ParameterError as err:
            raise LawError(f'{self.NAME}: {err}') from None
        self.design()

    def design(self):
        """Compute the law's constant matrices from gains and plant (override)."""

    def reset(self, meas=None, flux=None, ref=None):
        """Clear internal states (integrators, filters) for a bumpless start at ``meas``."""

    def compute(self, t, meas, flux, ref):
        """
        One control sample.

        Parameters
        ----------
        t : float
            Sample time [s].
        meas : Measurement
            Sensor sample.
        flux : FluxEstimate or None
            Estimated fluxes of the same sample (None for laws with ``NEEDS_FLUX`` false).
        ref : Reference
            Desired motion per DOF.

        Returns
        -------
        ndarray, shape (ncoil,)
            Coil voltages [V] (coil forces [N] when ``OUTPUT == 'force'``).
        dict
            Named diagnostic scalars.

        """
        raise NotImplementedError

    def dofs(self, meas):
        """DOF positions and velocities from the measured gaps and gap rates, shape (ndof,)."""
        plant = self.plant
        return plant.dofs_from_gaps(meas.gaps), plant.J_pinv @ meas.gap_rates


def chain_coefficients(poles):
    """
    State-feedback gains that place the poles of an integrator chain (Brunovsky form).

    Parameters
    ----------
    poles : sequence of float or complex
        Desired closed-loop poles [1/s], all in the open left half plane, complex ones in
        conjugate pairs.

    Returns
    -------
    ndarray, shape (n,)
        ``k`` such that ``u = -k @ [z1, ..., zn]`` gives ``s^n + k[n-1] s^(n-1) + ... + k[0]``.

    Raises
    ------
    LawError
        If a pole is not in the open left half plane or the coefficients are not real.

    """
    poles = np.asarray(poles, dtype=complex)
    if poles.size == 0 or np.any(poles.real >= 0.0):
        raise LawError(f'poles must lie in the open left half plane, got {poles.tolist()}')
    coeffs = np.poly(poles)
    if np.any(np.abs(coeffs.imag) > 1e-9 * np.abs(coeffs).max()):
        raise LawError('complex poles must come in conjugate pairs')
    return coeffs.real[1:][::-1].copy()
