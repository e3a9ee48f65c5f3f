"""
The interface every control law shares: configure (design, may refuse), reset, compute.

A law is built for one plant model and one sample period; ``compute(t, meas, flux, ref)``
returns the coil voltages [V] (or coil forces [N] for a perfect-actuator law) and an info
dict of named scalars (Lyapunov function values, linearizing coordinates, duty ratios), the
law's ``STATE`` published on ``controller/state``.

The design (pole placement, Lyapunov solves, discretization) runs in Python with scipy at
configure time and packs its constants into the flat float array ``params``; each sample runs
the law's two compiled kernels (registered by ``KIND`` in ``laws/kernels.py``)::

    reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas)
    compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)

with ``pa`` the controller's ``PlantArrays``, ``p`` the packed constants, ``s`` the law's
mutable state (``STATE_SIZE`` floats: integrators, filters), the measured gaps [m], gap
rates [m/s] and currents [A] and the estimated fluxes [Wb] (nc,), the reference ``ref``
(4, nd) as rows position, velocity, acceleration, jerk, the output ``out`` (nc,) and ``info``
(``NINFO``,) whose first ``len(STATE)`` entries the law fills. The same kernels run in the
controller node (one call per sample) and in ``amb sim``'s compiled loop.
"""

import copy

import numpy as np

from ..params import ParameterError, Params

NINFO = 8  # length of the info vector every law kernel fills (controller/state)


def pack(*parts):
    """
    Concatenate scalars and arrays (flattened, C order) into one float64 array.

    The law kernels read them back in the same order with ``unpack`` helpers.
    """
    return np.concatenate([np.ravel(np.asarray(part, dtype=float)) for part in parts]
                          or [np.zeros(0)])


def reference_array(ref):
    """Stack a ``Reference`` into the kernels' (4, nd) array (position ... jerk)."""
    return np.ascontiguousarray(np.vstack((ref.position, ref.velocity, ref.acceleration,
                                           ref.jerk)), dtype=float)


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
    KIND = -1        # index of the law's kernels in ``laws/kernels.py``
    PLANTS = ()
    NEEDS_FLUX = False
    OUTPUT = 'voltage'
    STATE = ()       # names of the info entries (controller/state)
    STATE_SIZE = 0   # floats of mutable kernel state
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
        self.params = np.zeros(0)
        self.design()
        self.params = np.ascontiguousarray(self.params, dtype=float)
        self.state = np.zeros(self.STATE_SIZE)

    def design(self):
        """Compute the law's constants from gains and plant into ``self.params`` (override)."""

    def clone(self):
        """Return the same configured law with its own constants and state arrays."""
        twin = copy.copy(self)
        twin.params = self.params.copy()
        twin.state = self.state.copy()
        return twin

    def operating_point(self, speed):
        """Follow a new rotor speed [rad/s] (speed-dependent designs override)."""

    def reset(self, meas=None, flux=None, ref=None):
        """
        Clear internal states (integrators, filters) for a bumpless start at ``meas``.

        Without ``meas`` (or ``ref``) the state is cleared to its start values.
        """
        from .kernels import law_reset
        nc, nd = self.plant.ncoil, self.plant.ndof
        has = meas is not None and ref is not None
        zero = np.zeros(nc)
        law_reset(self.KIND, self.plant.arrays, self.params, self.state,
                  meas.gaps if has else zero, meas.gap_rates if has else zero,
                  meas.currents if has else zero,
                  flux.flux if (has and flux is not None) else zero,
                  reference_array(ref) if has else np.zeros((4, nd)), has)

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
            Named diagnostic scalars (``STATE``).

        """
        from .kernels import law_compute
        out = np.empty(self.plant.ncoil)
        info = np.zeros(NINFO)
        phi = flux.flux if flux is not None else np.zeros(self.plant.ncoil)
        with np.errstate(all='ignore'):
            law_compute(self.KIND, self.plant.arrays, self.params, self.state, float(t),
                        self.dt, _f64(meas.gaps), _f64(meas.gap_rates), _f64(meas.currents),
                        _f64(phi), reference_array(ref), out, info)
        return out, dict(zip(self.STATE, info.tolist()))

    def dofs(self, meas):
        """DOF positions and velocities from the measured gaps and gap rates, shape (ndof,)."""
        plant = self.plant
        return plant.dofs_from_gaps(meas.gaps), plant.J_pinv @ meas.gap_rates


def _f64(a):
    return np.ascontiguousarray(a, dtype=float)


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
