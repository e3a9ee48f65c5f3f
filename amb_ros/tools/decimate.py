"""
What a plot of a long run draws: the samples a pixel can show, not every sample.

A time series of n samples drawn into c pixel columns shows, per column, a vertical stroke
from its smallest to its largest value, joined to the next column. ``columns`` keeps exactly
the samples that draw this (per column the first, the smallest, the largest and the last,
in time order: the M4 aggregation), so the picture is that of every sample and a 60 s run
costs about what a 1 s one does. ``pixels`` thins a parametric curve (an orbit, a flux plane)
to the points where it enters another pixel of the page.
"""

import numpy as np

COLUMNS = 1170  # the report page width [pixels]: no axis is wider
ROWS = 990      # the report page height [pixels]


def columns(t, y, width=COLUMNS):
    """
    Keep the samples of a time series that a plot ``width`` pixels wide can show.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time [s] (any unit), normally increasing; columns are equal stretches of time, or of
        samples when ``t`` is not sorted.
    y : ndarray, shape (n,)
        Values.
    width : int
        Pixel columns.

    Returns
    -------
    t, y : ndarray, shape (m,)
        The kept samples in time order, m <= 4 width (all of them when n <= 4 width).

    """
    t, y = np.asarray(t), np.asarray(y)
    n = len(t)
    if n <= 4 * width:
        return t, y
    if np.all(t[1:] >= t[:-1]) and t[-1] > t[0]:
        edges = np.searchsorted(t, np.linspace(t[0], t[-1], width + 1)[:-1], 'left')
    else:
        edges = np.linspace(0, n, width + 1)[:-1].astype(np.int64)
    edges = np.unique(edges)
    counts = np.diff(np.append(edges, n))
    index = np.arange(n)
    picks = [edges, edges + counts - 1]
    for reduce in (np.minimum, np.maximum):
        extreme = np.repeat(reduce.reduceat(y, edges), counts)
        picks.append(np.minimum.reduceat(np.where(y == extreme, index, n), edges))
    keep = np.unique(np.concatenate(picks))
    keep = keep[keep < n]  # a column of NaN has no extreme
    return t[keep], y[keep]


def pixels(x, y, size=(COLUMNS, ROWS)):
    """
    Keep the points of a curve ``(x, y)`` where it enters another pixel of its bounding box.

    Parameters
    ----------
    x, y : ndarray, shape (n,)
        The curve.
    size : (int, int)
        Pixels across and up the box (the page's: no axis is larger).

    Returns
    -------
    x, y : ndarray, shape (m,)
        The points kept, in order, the first and the last always; non-finite points kept
        (they break the line as they did).

    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(x)
    if n <= 2 * size[0]:
        return x, y
    finite = np.isfinite(x) & np.isfinite(y)
    if not finite.any():
        return x, y
    cells = []
    for values, count in ((x, size[0]), (y, size[1])):
        lo, hi = values[finite].min(), values[finite].max()
        scale = count / (hi - lo) if hi > lo else 0.0
        cells.append(np.where(finite, np.floor((np.where(finite, values, lo) - lo) * scale),
                              -1.0))
    moved = (cells[0][1:] != cells[0][:-1]) | (cells[1][1:] != cells[1][:-1])
    keep = np.concatenate(([True], moved)) | ~finite
    keep[-1] = True
    return x[keep], y[keep]
