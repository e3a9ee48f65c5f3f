"""
Excitation plans for the sensor injection: stepped sine, multisine, chirp.

Every plan is expressed with the disturbance generator's ``injection_*`` parameters (and, for
the stepped sine, scripted changes of them), so the same plan runs in ``amb sim`` and through
the node network. Sample-exact periodicity: a stepped-sine line has ``m`` cycles in ``W``
samples (``f = m rate / W``) after its settling time, and starts with the phase the previous
line ended with (no jump); a multisine's base frequency is
``rate / P`` with ``P`` samples per period.
"""

import math
from dataclasses import dataclass, field

import numpy as np

SIGNALS = ('stepped_sine', 'multisine', 'chirp')


@dataclass
class Plan:
    """
    A measurement on one DOF: what to inject and which samples to evaluate.

    Attributes
    ----------
    signal : str
        One of ``SIGNALS``.
    rate_hz : float
        Control rate [Hz].
    samples : int
        Run length [samples].
    overrides : list of str
        ``disturbance.injection_*:=value`` overrides of the scenario (DOF index not set).
    events : list of (float, str)
        Scripted changes ``(rig time [s], 'disturbance.param:=value')`` (stepped sine).
    windows : list of (int, int, int)
        Stepped sine: first sample, sample count, cycles per evaluated window.
    start : int
        Broadband: first evaluated sample.
    nperseg : int
        Broadband: Welch segment [samples].
    periodic : bool
        Broadband: the excitation repeats every ``nperseg`` samples.
    frequencies : ndarray
        Stepped sine: line frequencies [Hz]; multisine: the excited lines [Hz].

    """

    signal: str
    rate_hz: float
    samples: int
    overrides: list = field(default_factory=list)
    events: list = field(default_factory=list)
    windows: list = field(default_factory=list)
    start: int = 0
    nperseg: int = 0
    periodic: bool = False
    frequencies: np.ndarray = None

    @property
    def duration(self):
        """Run length [s]."""
        return self.samples / self.rate_hz


def _check_band(band, rate_hz):
    f1, f2 = float(band[0]), float(band[1])
    nyquist = 0.5 * rate_hz
    if not (0.0 < f1 < f2):
        raise ValueError(f'band {f1:g} .. {f2:g} Hz: need 0 < F1 < F2')
    if f2 >= nyquist:
        raise ValueError(f'band end {f2:g} Hz is not below the Nyquist frequency '
                         f'{nyquist:g} Hz')
    return f1, f2


def stepped_sine(rate_hz, band, amplitude, resolution=None, lead_in=0.2, cycles=1,
                 window_min=0.1, settle=0.3, lines=None, per_decade=30):
    """
    Plan a stepped sine over ``band``: log-spaced lines, or one every ``resolution`` Hz.

    Each line: ``settle`` s to settle, then one evaluated window of ``m`` whole cycles in
    ``W`` samples (``m >= cycles``, window >= ``window_min`` s; the line's frequency is
    ``m rate / W``). A line starts at the phase the previous one ended with (``start_time``
    shifted), so the excitation has no jump. The injection starts after ``lead_in`` s.

    Parameters
    ----------
    rate_hz : float
        Control rate [Hz].
    band : (float, float)
        First and last line [Hz].
    amplitude : float
        Sine amplitude [m or rad].
    resolution : float, optional
        Line spacing [Hz]; by default ``per_decade`` log-spaced lines per decade.
    lead_in : float
        Quiet time before the first line [s].
    cycles : int
        Least cycles per evaluated window.
    window_min : float
        Least evaluated window [s].
    settle : float
        Settling time of each line [s].
    lines : array_like, optional
        Target line frequencies [Hz] (instead of the grid).
    per_decade : int
        Lines per decade of the default grid.

    Returns
    -------
    Plan

    """
    f1, f2 = _check_band(band, rate_hz)
    if lines is None and resolution is None:
        count = max(2, int(math.ceil(per_decade * math.log10(f2 / f1))) + 1)
        targets = np.geomspace(f1, f2, count)
    elif lines is None:
        targets = np.arange(f1, f2 + 0.5 * resolution, resolution)
    else:
        targets = np.asarray(lines, dtype=float)
    k = int(round(lead_in * rate_hz))
    settle_n = int(math.ceil(settle * rate_hz))
    windows, events, freqs = [], [], []
    phase = 0.0  # cycles of the previous line at the boundary (mod 1)
    start0 = None
    for target in targets:
        m = max(int(cycles), int(math.ceil(window_min * target)))
        width = int(round(m * rate_hz / target))
        f = m * rate_hz / width
        when = k / rate_hz
        start = when - phase / f  # the sine continues with the phase it had
        if start < 0.0:
            start += math.ceil(-start * f) / f  # whole cycles later: the same phase
        start0 = start if start0 is None else start0
        events.append((when, f'disturbance.injection_frequency:={float(f)!r}'))
        events.append((when, f'disturbance.start_time:={float(start)!r}'))
        k += settle_n
        windows.append((k, width, m))
        freqs.append(f)
        k += width
        phase = ((k / rate_hz - start) * f) % 1.0
    overrides = ['disturbance.injection_kind:=sine',
                 f'disturbance.injection_amplitude:={float(amplitude)!r}',
                 f'disturbance.injection_frequency:={float(freqs[0])!r}',
                 f'disturbance.start_time:={float(start0)!r}', 'disturbance.duration:=0.0']
    return Plan('stepped_sine', rate_hz, k, overrides, events, windows,
                frequencies=np.array(freqs))


def multisine(rate_hz, band, amplitude, resolution=1.0, lead_in=0.2, periods=10,
              settle_periods=1):
    """
    Periodic multisine on every multiple of ``f0 ~ resolution`` up to the band end.

    ``f0 = rate / P`` with ``P = round(rate / resolution)`` samples per period; evaluated over
    ``periods`` periods after ``settle_periods``, one Welch segment per period.

    Parameters
    ----------
    rate_hz : float
        Control rate [Hz].
    band : (float, float)
        Band [Hz]; the lines run from f0 to the band end (those below F1 are excited too
        but not reported).
    amplitude : float
        ``sqrt(2)`` times the rms of the sum [m or rad].
    resolution : float
        Line spacing [Hz].
    lead_in : float
        Quiet time before the excitation [s].
    periods, settle_periods : int
        Evaluated and settling periods.

    Returns
    -------
    Plan

    """
    _, f2 = _check_band(band, rate_hz)
    period = int(round(rate_hz / resolution))
    f0 = rate_hz / period
    k0 = int(round(lead_in * rate_hz))
    start = k0 + settle_periods * period
    count = int(math.floor(f2 / f0 + 1e-9))
    overrides = ['disturbance.injection_kind:=multisine',
                 f'disturbance.injection_amplitude:={float(amplitude)!r}',
                 f'disturbance.injection_frequency:={f0!r}',
                 f'disturbance.frequency_end:={count * f0 * (1 + 1e-12)!r}',
                 f'disturbance.start_time:={k0 / rate_hz!r}', 'disturbance.duration:=0.0']
    return Plan('multisine', rate_hz, start + periods * period, overrides, start=start,
                nperseg=period, periodic=True, frequencies=f0 * np.arange(1, count + 1))


def chirp(rate_hz, band, amplitude, resolution=1.0, lead_in=0.2, sweep=None, sweep_rate=3.0):
    """
    Plan one linear sweep across ``band``, Welch segments of ``1 / resolution`` s.

    The sweep starts two resolutions below the band and ends two above it (within 0.45 of
    the rate), so the band's edge bins are swept through; by default it sweeps at most
    ``sweep_rate`` Hz/s (at least 4 s), slow enough for the response to stay quasi-stationary
    through a resonance of a few Hz half-power width.

    Parameters
    ----------
    rate_hz : float
        Control rate [Hz].
    band : (float, float)
        Evaluated band [Hz].
    amplitude : float
        Sine amplitude [m or rad].
    resolution : float
        Welch resolution [Hz].
    lead_in : float
        Quiet time before the sweep [s].
    sweep : float, optional
        Sweep time [s].
    sweep_rate : float
        Largest sweep rate of the default sweep time [Hz/s].

    Returns
    -------
    Plan

    """
    f1, f2 = _check_band(band, rate_hz)
    lo = max(f1 - 2.0 * resolution, 0.5 * f1)
    hi = min(f2 + 2.0 * resolution, 0.45 * rate_hz)
    if sweep is None:
        sweep = max(4.0, (hi - lo) / sweep_rate)
    k0 = int(round(lead_in * rate_hz))
    n = int(round(sweep * rate_hz))
    nperseg = min(n, int(round(rate_hz / resolution)))
    overrides = ['disturbance.injection_kind:=chirp',
                 f'disturbance.injection_amplitude:={float(amplitude)!r}',
                 f'disturbance.injection_frequency:={lo!r}',
                 f'disturbance.frequency_end:={hi!r}',
                 f'disturbance.start_time:={k0 / rate_hz!r}',
                 f'disturbance.duration:={n / rate_hz!r}']
    return Plan('chirp', rate_hz, k0 + n, overrides, start=k0, nperseg=nperseg,
                periodic=False)


def make_plan(signal, rate_hz, band, amplitude, resolution=None, **options):
    """
    Build the plan of ``signal`` (one of ``SIGNALS``); see the functions of each.

    ``resolution`` None: log-spaced lines for the stepped sine, 1 Hz for the others.
    """
    if signal not in SIGNALS:
        raise ValueError(f'unknown signal {signal!r}; signals: {", ".join(SIGNALS)}')
    if resolution is None and signal != 'stepped_sine':
        resolution = 1.0
    return {'stepped_sine': stepped_sine, 'multisine': multisine,
            'chirp': chirp}[signal](rate_hz, band, amplitude, resolution, **options)
