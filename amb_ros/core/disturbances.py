"""
External excitation: force/torque on the rotor and additive sensor-side excitation.

Kinds (``DISTURBANCES``): none, step, impulse, sine (e.g. Baloh et al.'s 0.8 N m, 2 Hz torque),
chirp (linear swept sine from ``frequency`` to ``frequency_end`` over ``duration``), noise
(seeded white noise through a first-order low-pass of ``bandwidth``), unbalance (a force of
``amplitude`` rotating at ``frequency`` in the y-z plane, i.e. synchronous unbalance
``m e Omega^2`` at the rotor speed). Each is active from ``start_time`` for ``duration``
(0 = for ever) and is evaluated at the sample time, then held over the sample.
"""

import math
from dataclasses import dataclass

import numpy as np

from .params import Params, param

CHANNELS = ('force.x', 'force.y', 'force.z', 'torque.x', 'torque.y', 'torque.z')
KINDS = ('none', 'step', 'impulse', 'sine', 'chirp', 'noise', 'unbalance')


@dataclass(frozen=True)
class DisturbanceParams(Params):
    """Settings of the disturbance node (all changeable at runtime)."""

    kind: str = param('none', '', description='injected force/torque signal', choices=KINDS)
    channel: str = param('force.x', '', description='wrench component it acts on',
                         choices=CHANNELS)
    amplitude: float = param(0.0, 'N or N m', -1e5, 1e5, 'amplitude (impulse: N s)')
    frequency: float = param(1.0, 'Hz', 0.0, 1e5, 'frequency (chirp: start)')
    frequency_end: float = param(100.0, 'Hz', 0.0, 1e5, 'chirp end frequency')
    bandwidth: float = param(100.0, 'Hz', 0.01, 1e5, 'noise low-pass corner')
    start_time: float = param(0.0, 's', 0.0, 1e6, 'time the signal starts')
    duration: float = param(0.0, 's', 0.0, 1e6, 'how long it lasts (0 = for ever)')
    seed: int = param(1, '', 0, 2**31 - 1, 'noise seed')
    injection_kind: str = param('none', '', description='sensor-side excitation',
                                choices=('none', 'step', 'sine', 'chirp', 'noise'))
    injection_dof: int = param(0, '', 0, 5, 'index of the DOF whose measurement is excited')
    injection_amplitude: float = param(0.0, 'm or rad', -1e-2, 1e-2, 'excitation amplitude')
    injection_frequency: float = param(10.0, 'Hz', 0.0, 1e5, 'excitation frequency')


def waveform(kind, t, amplitude, frequency, frequency_end, duration, dt, noise):
    """
    Value of one signal kind at time ``t`` since its start.

    Parameters
    ----------
    kind : str
        One of ``KINDS`` (not unbalance, which has two components).
    t : float
        Time since the start [s], >= 0.
    amplitude, frequency, frequency_end, duration, dt : float
        As in ``DisturbanceParams``; ``dt`` is the sample period [s].
    noise : callable
        Returns the next filtered noise sample (unit rms before filtering).

    """
    if kind == 'step':
        return amplitude
    if kind == 'impulse':
        return amplitude / dt if t < dt else 0.0
    if kind == 'sine':
        return amplitude * math.sin(2.0 * math.pi * frequency * t)
    if kind == 'chirp':
        span = duration if duration > 0.0 else 1.0
        rate = (frequency_end - frequency) / span
        return amplitude * math.sin(2.0 * math.pi * (frequency * t + 0.5 * rate * t * t))
    if kind == 'noise':
        return amplitude * noise()
    return 0.0


class DisturbanceGenerator:
    """
    Evaluate the wrench and the sensor injection sample by sample.

    Parameters
    ----------
    params : DisturbanceParams
        Settings.
    dt : float
        Sample period [s].
    ndof : int
        Number of DOFs of the rig (for the injection vector).

    """

    def __init__(self, params, dt, ndof):
        self.dt = float(dt)
        self.ndof = ndof
        self.configure(params)

    def configure(self, params):
        """Apply new settings; the noise restarts from its seed."""
        if params.injection_dof >= self.ndof:
            raise ValueError(f'injection_dof {params.injection_dof} >= {self.ndof} DOFs')
        self.params = params
        self.rng = np.random.default_rng(params.seed)
        self.noise_state = 0.0
        self.noise_gain = 1.0 - math.exp(-2.0 * math.pi * params.bandwidth * self.dt)

    def _noise(self):
        a = self.noise_gain
        # First-order low-pass of unit white noise, scaled to unit rms output.
        self.noise_state += a * (self.rng.standard_normal() - self.noise_state)
        return self.noise_state * math.sqrt((2.0 - a) / a)

    def _active(self, t):
        p = self.params
        return t >= p.start_time and (p.duration <= 0.0 or t < p.start_time + p.duration)

    def wrench(self, t):
        """
        External wrench at time ``t``.

        Returns
        -------
        force, torque : ndarray, shape (3,)
            [N] and [N m] in the rig frame.

        """
        p = self.params
        wrench = np.zeros(6)
        if p.kind == 'none' or not self._active(t):
            return wrench[:3], wrench[3:]
        tau = t - p.start_time
        if p.kind == 'unbalance':
            angle = 2.0 * math.pi * p.frequency * tau
            wrench[1] = p.amplitude * math.cos(angle)
            wrench[2] = p.amplitude * math.sin(angle)
        else:
            wrench[CHANNELS.index(p.channel)] = waveform(
                p.kind, tau, p.amplitude, p.frequency, p.frequency_end, p.duration, self.dt,
                self._noise)
        return wrench[:3], wrench[3:]

    def injection(self, t):
        """Additive excitation on the measured DOF positions, shape (ndof,) [m or rad]."""
        p = self.params
        out = np.zeros(self.ndof)
        if p.injection_kind != 'none' and self._active(t):
            out[p.injection_dof] = waveform(
                p.injection_kind, t - p.start_time, p.injection_amplitude,
                p.injection_frequency, p.frequency_end, p.duration, self.dt, self._noise)
        return out


DISTURBANCES = {k: k for k in KINDS}
