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

    setpoint: tuple = param((), 'm or rad', -1.0, 1.0,
                            description='desired DOF positions (a change at runtime is a step)')
    setpoint_step: tuple = param((), 'm or rad', -1.0, 1.0,
                                 description='step added at setpoint_step_time')
    setpoint_step_time: float = param(0.0, 's', 0.0, 1e6, 'time of the scripted step')
    decay_amplitude: tuple = param((), 'm or rad', -1.0, 1.0,
                                   description='amplitude of the exponential reference term')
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

    def table(self, times, out=None):
        """
        Tabulate the reference at sample times ``times`` [s], shape (n, 4, ndof).

        Rows per sample: position [m or rad], velocity, acceleration, jerk; written into
        ``out`` when it is given (shape (n, 4, ndof)), and returned.
        """
        times = np.asarray(times, dtype=float)
        if out is None:
            out = np.zeros((times.size, 4, self.ndof))
        else:
            out[:, 1:] = 0.0
        out[:, 0] = self.setpoint + np.where(times[:, None] >= self.step_time, self.step, 0.0)
        if np.any(self.decay):
            r = self.rate
            e = self.decay * np.exp(-r * times[:, None])
            out[:, 0] += e
            out[:, 1] = -r * e
            out[:, 2] = r * r * e
            out[:, 3] = -r ** 3 * e
        return out

    def __call__(self, t):
        """Return the ``Reference`` at time ``t`` [s]."""
        row = self.table([t])[0]
        return Reference(row[0], row[1], row[2], row[3])
