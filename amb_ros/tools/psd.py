"""
Welch's power spectral density with numpy alone (importing ``scipy.signal`` takes ~1 s).

The estimate of ``scipy.signal.welch(x, fs, window='hann', nperseg, axis=0,
detrend='constant')``: periodic Hann window, 50 % overlap, the mean of each segment removed,
the mean of the segments' periodograms, one-sided density scaling. The test compares the two.
"""

import numpy as np


def welch(x, fs, nperseg):
    """
    One-sided PSD of the columns of ``x`` by Welch's method.

    Parameters
    ----------
    x : ndarray, shape (n,) or (n, m)
        Samples along axis 0.
    fs : float
        Sample rate [Hz].
    nperseg : int
        Segment length [samples], 1 <= nperseg <= n.

    Returns
    -------
    f : ndarray, shape (nperseg // 2 + 1,)
        Frequencies [Hz].
    p : ndarray, shape (nperseg // 2 + 1,) or (nperseg // 2 + 1, m)
        PSD [unit^2 / Hz].

    """
    x = np.asarray(x, dtype=float)
    nperseg = int(nperseg)
    step = nperseg - nperseg // 2
    k = np.arange(nperseg)
    win = 0.5 - 0.5 * np.cos(2.0 * np.pi * k / nperseg)
    segments = np.lib.stride_tricks.sliding_window_view(x, nperseg, axis=0)[::step]
    segments = segments - segments.mean(axis=-1, keepdims=True)  # (nseg, [m,] nperseg)
    spectra = np.fft.rfft(win * segments, n=nperseg, axis=-1)
    p = (spectra.real ** 2 + spectra.imag ** 2) / (fs * np.sum(win * win))
    if nperseg % 2:
        p[..., 1:] *= 2.0
    else:
        p[..., 1:-1] *= 2.0
    p = p.mean(axis=0)
    return np.fft.rfftfreq(nperseg, 1.0 / fs), np.moveaxis(p, -1, 0)
