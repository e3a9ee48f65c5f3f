"""
Estimate Gs, Go and Gc from a recorded excitation and the controller input.

Two estimators, as a measurement engineer would use them:

- stepped sine (``line_estimates``): each line's window holds an integer number of periods in
  an integer number of samples, so the single DFT bin at the line has no leakage; the window
  starts after the line has settled.
- broadband (``h1_estimates``): Welch-averaged cross spectra, the H1 estimator
  ``H = S_ye / S_ee`` with the magnitude-squared coherence
  ``|S_ye|^2 / (S_ee S_yy)`` (Bendat & Piersol, Random Data, eqs. (9.65), (9.72)); for a
  periodic excitation the segment is one period with a rectangular window (no leakage).

Ratios are taken through the excitation: ``Gs = S_vi,e / S_e,e``, ``Gc = S_v0,e / S_e,e``,
``Go = -S_v0,e / S_vi,e``, so sensor noise on Vi biases none of them.
"""

import math

import numpy as np

ZONE_LIMITS = (3.0, 4.0, 5.0)  # peak |Gs| boundaries of zones A/B, B/C, C/D (ISO 14839-3)
MIN_COHERENCE = 0.9


def db(x):
    """Return ``20 log10 |x|`` [dB] of an array of complex gains."""
    with np.errstate(divide='ignore'):
        return 20.0 * np.log10(np.abs(x))


def line_estimates(e, vi, windows):
    """
    Stepped-sine line estimates: one DFT bin per line over its settled window.

    The window holds ``m`` whole cycles in ``W`` samples, so the line is DFT bin ``m`` and
    leaks nothing. Its quality: the noise per bin is the power of Vi outside the line and its
    2nd and 3rd harmonics spread over the other bins; ``coherence = snr / (1 + snr)`` with
    ``snr`` the line's power over that noise (the coherence of an H1 estimate with noise on
    the output, Bendat & Piersol eq. (9.76)); ``distortion`` the amplitude of the 2nd and
    3rd harmonics of Vi relative to the line (THD).

    Parameters
    ----------
    e, vi : ndarray, shape (n,)
        Excitation E and controller input Vi of one DOF [m or rad].
    windows : sequence of (int, int, int)
        Per line: first sample, sample count W and cycle count m (the line is at bin m of
        the W-sample DFT, i.e. ``m rate / W`` Hz).

    Returns
    -------
    dict
        ``e``, ``vi`` (complex line amplitudes, shape (lines,)), ``coherence`` and
        ``distortion`` per line.

    """
    ce, cv, coh, thd = [], [], [], []
    for start, count, cycles in windows:
        spec_e = np.fft.rfft(e[start:start + count]) * (2.0 / count)
        spec_v = np.fft.rfft(vi[start:start + count]) * (2.0 / count)
        ce.append(spec_e[cycles])
        cv.append(spec_v[cycles])
        power = np.abs(spec_v) ** 2
        power[0] = 0.0
        harmonics = [h * cycles for h in (2, 3) if h * cycles < power.size]
        line, harm = power[cycles], power[harmonics].sum()
        others = power.size - 2 - len(harmonics)
        noise = max(power.sum() - line - harm, 0.0) / max(others, 1)
        snr = line / noise if noise > 0.0 else np.inf
        coh.append(1.0 if not np.isfinite(snr) else snr / (1.0 + snr))
        thd.append(np.sqrt(harm / line) if line > 0.0 else np.inf)
    return {'e': np.array(ce), 'vi': np.array(cv), 'coherence': np.array(coh),
            'distortion': np.array(thd)}


def h1_estimates(e, outputs, rate_hz, nperseg, periodic=False):
    """
    Welch-averaged H1 estimates of several outputs against one excitation.

    Parameters
    ----------
    e : ndarray, shape (n,)
        Excitation.
    outputs : sequence of ndarray, shape (n,)
        Responses (e.g. Vi and V0).
    rate_hz : float
        Sample rate [Hz].
    nperseg : int
        Segment length [samples] (the resolution is ``rate_hz / nperseg``).
    periodic : bool
        The excitation repeats every ``nperseg`` samples: rectangular window, no overlap.
        Else a Hann window with 50 % overlap.

    Returns
    -------
    f : ndarray, shape (m,)
        Frequencies [Hz].
    h : list of ndarray, shape (m,)
        ``S_ye / S_ee`` per output (complex).
    coherence : list of ndarray, shape (m,)
        Magnitude-squared coherence per output.
    s_ee : ndarray, shape (m,)
        Auto spectrum of the excitation [unit^2/Hz].

    """
    from scipy.signal import csd, welch
    kw = dict(fs=rate_hz, nperseg=nperseg, detrend='constant')
    if periodic:
        kw.update(window='boxcar', noverlap=0)
    else:
        kw.update(window='hann', noverlap=nperseg // 2)
    f, s_ee = welch(e, **kw)
    hs, cohs = [], []
    for y in outputs:
        _, s_yy = welch(y, **kw)
        _, s_ye = csd(e, y, **kw)  # conj(E) Y
        with np.errstate(divide='ignore', invalid='ignore'):
            hs.append(s_ye / s_ee)
            cohs.append(np.abs(s_ye) ** 2 / (s_ee * s_yy))
    return f, hs, cohs, s_ee


def zone(peak, limits=ZONE_LIMITS):
    """
    ISO 14839-3 zone of a peak sensitivity.

    Parameters
    ----------
    peak : float
        Peak |Gs| (linear, not dB).
    limits : tuple of float
        Boundaries A/B, B/C, C/D (default 3, 4, 5, i.e. 9.5, 12, 14 dB).

    Returns
    -------
    str
        ``A``, ``B``, ``C`` or ``D`` (None for a NaN peak).

    """
    if not math.isfinite(peak):
        return None
    for name, limit in zip('ABC', limits):
        if peak < limit:
            return name
    return 'D'


def _crossings(x, f):
    """Interpolated frequencies where ``x`` (real, on grid ``f``) changes sign."""
    out = []
    for k in range(len(x) - 1):
        a, b = x[k], x[k + 1]
        if a == 0.0:
            out.append((k, 0.0))
        elif a * b < 0.0:
            out.append((k, a / (a - b)))
    return out


def margins(f, go):
    """
    Gain and phase margins from the open loop ``Go`` on a frequency grid.

    Gain margin: at each phase crossover (phase of Go through -180 deg, interpolated
    linearly between grid points) the distance of |Go| from 0 dB; an open-loop-unstable rig
    has crossovers where |Go| > 1 (a gain reduction destabilizes it), so the smallest
    distance either way is reported [dB]. Phase margin: the smallest ``|180 + angle Go|`` at
    a gain crossover (|Go| through 1) [deg].

    Parameters
    ----------
    f : ndarray, shape (m,)
        Frequencies [Hz], increasing.
    go : ndarray, shape (m,)
        Open-loop response (complex).

    Returns
    -------
    (float or None, float or None)
        Gain margin [dB], phase margin [deg] (None without a crossover in the grid).

    """
    f = np.asarray(f, dtype=float)
    go = np.asarray(go)
    if go.size < 2:
        return None, None
    mag = db(go)
    # phase relative to -180 deg, wrapped to (-180, 180]: a crossover is a sign change near 0
    rel = np.angle(-go, deg=True)
    gm = None
    for k, s in _crossings(rel, f):
        if abs(rel[k] - rel[k + 1]) > 180.0:  # the wrap at +/-180 (phase through 0), not -180
            continue
        value = abs(mag[k] + s * (mag[k + 1] - mag[k]))
        gm = value if gm is None else min(gm, value)
    pm = None
    for k, s in _crossings(mag, f):
        unwrapped = np.unwrap(np.deg2rad(rel[k:k + 2]))
        value = abs(np.rad2deg(unwrapped[0] + s * (unwrapped[1] - unwrapped[0])))
        pm = value if pm is None else min(pm, value)
    return (None if gm is None else float(gm)), (None if pm is None else float(pm))


def summarize(dof, f, gs, coherence, limits=ZONE_LIMITS, min_coherence=MIN_COHERENCE,
              extra=None):
    """
    Summarize one DOF: the retained lines, Gs/Go/Gc, peak, zone and margins.

    Parameters
    ----------
    dof : str
        DOF name.
    f : ndarray, shape (m,)
        Line frequencies [Hz].
    gs : ndarray, shape (m,)
        Sensitivity Vi / E (complex).
    coherence : ndarray, shape (m,)
        Coherence (or the line's clean share) per line.
    limits : tuple of float
        Zone boundaries (linear |Gs|).
    min_coherence : float
        Lines below it are dropped (and listed).
    extra : dict, optional
        More entries for the result (e.g. the linearity check).

    Returns
    -------
    dict
        JSON-ready: ``dof, frequency_hz, sensitivity_db, sensitivity_phase_deg, coherence,
        peak_sensitivity_db, peak_frequency_hz, zone, gain_margin_db, phase_margin_deg`` plus
        ``open_loop_db``, ``open_loop_phase_deg``, ``closed_loop_db``,
        ``closed_loop_phase_deg``, ``dropped_hz``, ``zone_limits``.

    """
    f = np.asarray(f, dtype=float)
    gs = np.asarray(gs, dtype=complex)
    coherence = np.asarray(coherence, dtype=float)
    keep = np.isfinite(coherence) & (coherence >= min_coherence) & np.isfinite(gs)
    dropped = f[~keep]
    f, gs, coherence = f[keep], gs[keep], coherence[keep]
    with np.errstate(divide='ignore', invalid='ignore'):
        go = 1.0 / gs - 1.0  # -V0 / Vi with V0 = Vi - E
    gc = gs - 1.0            # V0 / E
    if gs.size:
        k = int(np.argmax(np.abs(gs)))
        peak, peak_f = float(np.abs(gs[k])), float(f[k])
    else:
        peak, peak_f = float('nan'), None
    gm, pm = margins(f, go)
    out = {
        'dof': dof,
        'frequency_hz': f.tolist(),
        'sensitivity_db': db(gs).tolist(),
        'sensitivity_phase_deg': np.angle(gs, deg=True).tolist(),
        'coherence': coherence.tolist(),
        'peak_sensitivity_db': float(db(peak)) if math.isfinite(peak) else None,
        'peak_frequency_hz': peak_f,
        'zone': zone(peak, limits),
        'gain_margin_db': gm,
        'phase_margin_deg': pm,
        'open_loop_db': db(go).tolist(),
        'open_loop_phase_deg': np.angle(go, deg=True).tolist(),
        'closed_loop_db': db(gc).tolist(),
        'closed_loop_phase_deg': np.angle(gc, deg=True).tolist(),
        'dropped_hz': dropped.tolist(),
        'zone_limits': list(limits),
    }
    out.update(extra or {})
    return out
