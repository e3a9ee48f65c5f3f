"""What the report draws of a long run: the same pixels with fewer samples, the same spectra."""

import numpy as np
import pytest
from scipy.signal import welch as scipy_welch

from amb_ros.tools.decimate import columns, pixels
from amb_ros.tools.psd import welch


def column_extremes(t, y, edges):
    """Smallest and largest value of each time column ``[edges[k], edges[k + 1])``."""
    k = np.clip(np.searchsorted(edges, t, 'right') - 1, 0, len(edges) - 2)
    lo = np.full(len(edges) - 1, np.inf)
    hi = np.full(len(edges) - 1, -np.inf)
    np.minimum.at(lo, k, y)
    np.maximum.at(hi, k, y)
    return lo, hi


@pytest.mark.parametrize('seed', range(5))
def test_each_pixel_column_keeps_its_extremes_first_and_last(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5000, 200000))
    t = np.cumsum(rng.uniform(0.5, 1.5, n)) if seed % 2 else np.arange(n) * 1e-4
    y = np.cumsum(rng.standard_normal(n)) + 50.0 * (rng.random(n) < 1e-3)
    width = int(rng.integers(50, 1200))
    td, yd = columns(t, y, width)
    assert len(td) <= 4 * width and np.all(np.diff(td) > 0)
    assert td[0] == t[0] and td[-1] == t[-1] and yd[0] == y[0] and yd[-1] == y[-1]
    edges = np.linspace(t[0], t[-1], width + 1)
    full, kept = column_extremes(t, y, edges), column_extremes(td, yd, edges)
    assert all(np.array_equal(a, b) for a, b in zip(full, kept))
    assert set(zip(td.tolist(), yd.tolist())) <= set(zip(t.tolist(), y.tolist()))


def test_a_short_series_is_drawn_whole():
    t, y = np.arange(100.0), np.sin(np.arange(100.0))
    assert all(np.array_equal(a, b) for a, b in zip(columns(t, y, 50), (t, y)))


@pytest.mark.parametrize('seed', range(3))
def test_a_curve_keeps_every_pixel_it_passes(seed):
    rng = np.random.default_rng(seed)
    phase = np.cumsum(rng.uniform(0.0, 0.001, 100000))
    x, y = np.cos(phase) * (1 + 0.1 * phase), np.sin(3 * phase)
    xd, yd = pixels(x, y, (300, 200))

    def cells(a, b):
        cx = np.floor((a - x.min()) / (x.max() - x.min()) * 300)
        cy = np.floor((b - y.min()) / (y.max() - y.min()) * 200)
        keep = np.concatenate(([True], (np.diff(cx) != 0) | (np.diff(cy) != 0)))
        return list(zip(cx[keep].tolist(), cy[keep].tolist()))

    assert len(xd) < len(x) // 2
    assert cells(xd, yd) == cells(x, y)
    assert (xd[-1], yd[-1]) == (x[-1], y[-1])


@pytest.mark.parametrize('n, m, nperseg, fs', [(60000, 2, 4096, 1e4), (1000, 1, 1000, 500.0),
                                               (777, 3, 333, 10.0), (5000, 0, 512, 2.0)])
def test_welch_is_scipys(n, m, nperseg, fs):
    rng = np.random.default_rng(n)
    x = rng.standard_normal((n, m) if m else n) + 3.0
    f, p = welch(x, fs, nperseg)
    f_ref, p_ref = scipy_welch(x, fs=fs, window='hann', nperseg=nperseg, axis=0,
                               detrend='constant')
    assert np.array_equal(f, f_ref) and p.shape == p_ref.shape
    assert np.allclose(p, p_ref, rtol=1e-12, atol=0.0)
