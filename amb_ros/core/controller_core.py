"""
The controller side of the loop: the active law, runtime switching, shadows and the fallback.

Shared by the controller node and the in-process simulator. A switch builds and configures the
new law first (refused with the reason if it does not support the rig or its design fails),
resets it to the present sample and swaps it in at the next tick; the same holds for gain
changes. A non-finite or out-of-range output makes the controller fall back to
``fallback_law`` for good, and the event is counted.
"""

from dataclasses import dataclass

import numpy as np

from .laws import LAWS, LawError, make_law
from .params import param
from .reference import ReferenceGenerator, ReferenceParams


@dataclass(frozen=True)
class ControllerParams(ReferenceParams):
    """Parameters of the controller node besides the per-law gains."""

    law: str = param('pid', '', description='active control law', choices=tuple(sorted(LAWS)))
    shadow_laws: tuple = param((), '', description='laws run in shadow on the same inputs',
                               items=str)
    fallback_law: str = param('pid', '', description='safe law after a bad output',
                              choices=tuple(sorted(LAWS)))
    output_limit: float = param(1e4, 'V or N', 0.0, 1e7,
                                'largest sane output; beyond it the fallback takes over')


class ControllerCore:
    """
    Run the active law on each sample.

    Parameters
    ----------
    plant : Plant
        The controller's model of the rig.
    params : ControllerParams
        Law selection and reference.
    gains : dict of str to dict
        Gains per law name (missing laws use their defaults).
    dt : float
        Sample period [s].

    """

    def __init__(self, plant, params, gains, dt):
        self.plant = plant
        self.dt = dt
        self.gains = {k: dict(v) for k, v in (gains or {}).items()}
        x_eq, _ = plant.equilibrium()
        self.reference = ReferenceGenerator(params, plant.ndof, x_eq[:plant.ndof])
        self.params = params
        self.law = self.build(params.law)
        self.shadows = {name: self.build(name) for name in params.shadow_laws}
        self.pending = None
        self.fallbacks = 0
        self.ref = None  # the reference of the last sample computed

    def build(self, name, gains=None):
        """Build and configure a law for this rig (raises LawError with the reason)."""
        gains = self.gains.get(name, {}) if gains is None else gains
        return make_law(name, self.plant, gains, self.dt)

    def request_switch(self, name, gains=None):
        """
        Prepare a switch to law ``name`` (or new gains of it) for the next tick.

        Raises
        ------
        LawError
            The law does not support the rig or its design fails; nothing changes.

        """
        law = self.build(name, gains)
        if gains is not None:
            self.gains[name] = dict(gains)
        self.pending = law

    def set_shadows(self, names):
        """Replace the shadow laws (each built first; raises LawError on any failure)."""
        self.shadows = {name: self.build(name) for name in names}

    def compute(self, meas, flux):
        """
        Commands for one sample.

        Returns
        -------
        ndarray, shape (ncoil,)
            Coil voltages [V] (forces [N] for an ideal-actuator law).
        dict
            The active law's info plus ``law`` and ``fallback``.
        dict of str to ndarray
            What each shadow law would have commanded.

        """
        t = meas.t
        ref = self.ref = self.reference(t)
        if self.pending is not None:
            self.pending.reset(meas, flux, ref)
            self.law, self.pending = self.pending, None
        out, info = self._run(self.law, t, meas, flux, ref)
        fallback = False
        if not self._sane(out):
            self.fallbacks += 1
            fallback = True
            self.law = self.build(self.params.fallback_law)
            self.law.reset(meas, flux, ref)
            out, info = self._run(self.law, t, meas, flux, ref)
            if not self._sane(out):
                out = np.zeros(self.plant.ncoil)
        shadow = {}
        for name, law in self.shadows.items():
            s_out, _ = self._run(law, t, meas, flux, ref)
            shadow[name] = s_out
        info = dict(info, law=self.law.NAME, fallback=fallback)
        return out, info, shadow

    def _run(self, law, t, meas, flux, ref):
        try:
            with np.errstate(all='ignore'):
                return law.compute(t, meas, flux if law.NEEDS_FLUX else None, ref)
        except (ArithmeticError, ValueError, np.linalg.LinAlgError):
            return np.full(self.plant.ncoil, np.nan), {}

    def _sane(self, out):
        return bool(np.all(np.isfinite(out)) and np.all(np.abs(out) <= self.params.output_limit))


__all__ = ['ControllerCore', 'ControllerParams', 'LawError']
