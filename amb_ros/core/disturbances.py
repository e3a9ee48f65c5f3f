"""
External excitation: force/torque on the rotor and additive sensor-side excitation.

Kinds (``DISTURBANCES``): none, step, impulse, sine (e.g. Baloh et al.'s 0.8 N m, 2 Hz torque),
chirp (linear swept sine from ``frequency`` to ``frequency_end`` over ``duration``), noise
(seeded white noise through a first-order low-pass of ``bandwidth``), unbalance (a force of
``amplitude`` rotating at ``frequency`` in the y-z plane, i.e. synchronous unbalance
``m e Omega^2`` at the rotor speed). The sensor injection also takes ``multisine``: every
harmonic ``k f0`` of ``injection_frequency`` up to ``frequency_end``, Schroeder phases
``-pi k (k - 1) / K`` (low crest factor), each line of amplitude ``A / sqrt(K)`` (the rms of a
sine of amplitude A); periodic in ``1 / f0``. Each is active from ``start_time`` for ``duration``
(0 = for ever) and is evaluated at the sample time, then held over the sample.
"""

import math
from dataclasses import dataclass

import numpy as np

from .changes import Staged
from .params import ParameterError, Params, param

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
                                choices=('none', 'step', 'sine', 'chirp', 'noise',
                                         'multisine'))
    injection_dof: int = param(0, '', 0, 5, 'index of the DOF whose measurement is excited')
    injection_amplitude: float = param(0.0, 'm or rad', -1e-2, 1e-2, 'excitation amplitude')
    injection_frequency: float = param(10.0, 'Hz', 0.0, 1e5, 'excitation frequency')


def waveform(kind, t, amplitude, frequency, frequency_end, duration, dt, noise):
    """
    Values of one signal kind at times ``t`` since its start.

    Parameters
    ----------
    kind : str
        One of ``KINDS`` (not unbalance, which has two components).
    t : ndarray, shape (n,)
        Time since the start [s], >= 0.
    amplitude, frequency, frequency_end, duration, dt : float
        As in ``DisturbanceParams``; ``dt`` is the sample period [s].
    noise : ndarray, shape (n,)
        Filtered unit-rms noise samples (used by ``noise`` only).

    Returns
    -------
    ndarray, shape (n,)

    """
    if kind == 'step':
        return np.full(t.shape, float(amplitude))
    if kind == 'impulse':
        return np.where(t < dt, amplitude / dt, 0.0)
    if kind == 'sine':
        return amplitude * np.sin(2.0 * np.pi * frequency * t)
    if kind == 'chirp':
        span = duration if duration > 0.0 else 1.0
        rate = (frequency_end - frequency) / span
        return amplitude * np.sin(2.0 * np.pi * (frequency * t + 0.5 * rate * t * t))
    if kind == 'noise':
        return amplitude * noise
    if kind == 'multisine':
        return multisine(t, amplitude, frequency, frequency_end)
    return np.zeros(t.shape)


def multisine(t, amplitude, f0, f_end):
    """
    Schroeder-phased multisine on every harmonic of ``f0`` up to ``f_end``.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time since the start [s].
    amplitude : float
        rms of the sum times sqrt(2) (each of the K lines has amplitude ``amplitude / sqrt(K)``).
    f0, f_end : float
        Line spacing and highest line [Hz].

    Returns
    -------
    ndarray, shape (n,)

    """
    count = int(math.floor(f_end / f0 + 1e-9)) if f0 > 0.0 else 0
    out = np.zeros(t.shape)
    for k in range(1, count + 1):
        phase = -math.pi * k * (k - 1) / count  # Schroeder (1970)
        out += np.sin(2.0 * np.pi * k * f0 * t + phase)
    return out * (amplitude / math.sqrt(count)) if count else out


class DisturbanceGenerator(Staged):
    """
    Evaluate the wrench and the sensor injection for a stretch of samples.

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
        super().__init__()
        self.dt = float(dt)
        self.ndof = ndof
        self.configure(params)

    def configure(self, params):
        """Apply new settings; the noise restarts from its seed."""
        if params.injection_dof >= self.ndof:
            raise ParameterError(f'injection_dof {params.injection_dof} >= {self.ndof} DOFs')
        self.params = params
        self.rng = np.random.default_rng(params.seed)
        self.noise_state = np.zeros(1)
        a = 1.0 - math.exp(-2.0 * math.pi * params.bandwidth * self.dt)
        self.noise_filter = (np.array([a]), np.array([1.0, a - 1.0]))
        self.noise_scale = math.sqrt((2.0 - a) / a)

    def _prepare(self, changes):
        new = self.params.replace(**changes)
        if new.injection_dof >= self.ndof:
            raise ParameterError(f'injection_dof {new.injection_dof} >= {self.ndof} DOFs')
        return new

    def _apply(self, params):
        self.configure(params)

    def _active(self, t):
        p = self.params
        return (t >= p.start_time) & ((p.duration <= 0.0) | (t < p.start_time + p.duration))

    def _noise(self, count):
        """
        Draw the next ``count`` samples of the filtered noise, unit rms.

        A first-order low-pass of unit white noise (``scipy.signal.lfilter`` carrying its
        state, so a stretch drawn at once equals the same samples drawn one by one).
        """
        if count == 0:
            return np.zeros(0)
        from scipy.signal import lfilter
        b, a = self.noise_filter
        y, self.noise_state = lfilter(b, a, self.rng.standard_normal(count),
                                      zi=self.noise_state)
        return y * self.noise_scale

    def table(self, times):
        """
        Wrench and sensor injection at sample times ``times`` [s] (in order, consecutive).

        Pending changes are applied first. Noise draws are taken per sample in the order
        injection, then wrench, as the nodes take them.

        Returns
        -------
        wrench : ndarray, shape (n, 6)
            Force [N] and torque [N m] in the rig frame.
        injection : ndarray, shape (n, ndof)
            Additive excitation on the measured DOF positions [m or rad].

        """
        self.apply_pending()
        p = self.params
        t = np.asarray(times, dtype=float)
        n = t.size
        active = self._active(t)
        tau = t - p.start_time
        inj_on = active & (p.injection_kind != 'none')
        wr_on = active & (p.kind != 'none')
        draws_inj = inj_on & (p.injection_kind == 'noise')
        draws_wr = wr_on & (p.kind == 'noise')
        order = np.stack((draws_inj, draws_wr), axis=1).ravel()  # injection first per sample
        noise = np.zeros(2 * n)
        noise[order] = self._noise(int(order.sum()))
        noise_inj, noise_wr = noise[0::2], noise[1::2]
        wrench = np.zeros((n, 6))
        injection = np.zeros((n, self.ndof))
        if p.kind == 'unbalance':
            angle = 2.0 * np.pi * p.frequency * tau
            wrench[:, 1] = np.where(wr_on, p.amplitude * np.cos(angle), 0.0)
            wrench[:, 2] = np.where(wr_on, p.amplitude * np.sin(angle), 0.0)
        elif p.kind != 'none':
            values = waveform(p.kind, np.maximum(tau, 0.0), p.amplitude, p.frequency,
                              p.frequency_end, p.duration, self.dt, noise_wr)
            wrench[:, CHANNELS.index(p.channel)] = np.where(wr_on, values, 0.0)
        if p.injection_kind != 'none':
            values = waveform(p.injection_kind, np.maximum(tau, 0.0), p.injection_amplitude,
                              p.injection_frequency, p.frequency_end, p.duration, self.dt,
                              noise_inj)
            injection[:, p.injection_dof] = np.where(inj_on, values, 0.0)
        return wrench, injection

    def wrench(self, t):
        """External wrench ``(force, torque)`` at time ``t`` [s], shapes (3,), (3,)."""
        w, _ = self.table([t])
        return w[0, :3], w[0, 3:]


DISTURBANCES = {k: k for k in KINDS}
