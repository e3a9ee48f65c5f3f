"""
Reference trajectories per DOF: a setpoint, a scripted step and an exponential approach.

``position(t) = setpoint + step * [t >= step_time] + amplitude * exp(-rate t)`` with its
derivatives; the exponential term is de Queiroz & Dawson's ``y_d = 0.5 e^-t mm`` (Sec. V).
"""

from dataclasses import dataclass

import numpy as np

from .params import Params, param
from .signals import Reference


@dataclass(frozen=True)
class ReferenceParams(Params):
    """Reference settings of the controller node (per DOF arrays; empty = zero)."""

    setpoint: tuple = param((), 'm or rad', description='desired DOF positions (a change at '
                            'runtime is a step)')
    setpoint_step: tuple = param((), 'm or rad', description='step added at setpoint_step_time')
    setpoint_step_time: float = param(0.0, 's', 0.0, 1e6, 'time of the scripted step')
    decay_amplitude: tuple = param((), 'm or rad', description='amplitude of the exponential '
                                   'reference term')
    decay_rate: float = param(1.0, '1/s', 0.0, 1e6, 'rate of the exponential reference term')


def _vector(values, n, default=0.0):
    if not values:
        return np.full(n, default)
    if len(values) != n:
        raise ValueError(f'expected {n} values per DOF, got {len(values)}')
    return np.asarray(values, dtype=float)


class ReferenceGenerator:
    """
    Evaluate the reference at time t.

    Parameters
    ----------
    params : ReferenceParams
        Settings.
    ndof : int
        Number of DOFs.
    nominal : ndarray, shape (ndof,)
        Setpoint used when ``setpoint`` is empty (the rig's nominal position).

    """

    def __init__(self, params, ndof, nominal):
        self.ndof = ndof
        self.nominal = np.asarray(nominal, dtype=float)
        self.configure(params)

    def configure(self, params):
        """Apply new settings (validated lengths)."""
        n = self.ndof
        self.setpoint = (_vector(params.setpoint, n) if params.setpoint
                         else self.nominal.copy())
        self.step = _vector(params.setpoint_step, n)
        self.step_time = params.setpoint_step_time
        self.decay = _vector(params.decay_amplitude, n)
        self.rate = params.decay_rate
        self.params = params

    def __call__(self, t):
        """Return the ``Reference`` at time ``t`` [s]."""
        pos = self.setpoint + (self.step if t >= self.step_time else 0.0)
        if not np.any(self.decay):
            return Reference.hold(pos)
        e = self.decay * np.exp(-self.rate * t)
        r = self.rate
        return Reference(pos + e, -r * e, r * r * e, -r ** 3 * e)
