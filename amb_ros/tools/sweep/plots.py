"""
Pages of a sweep (``amb sweep --plot``), written into the sweep folder.

- One axis: each chosen metric against it, the points that are not ``ok`` marked by status.
- Two axes: a heatmap per metric over the grid, the region of ``ok`` points outlined; the
  peak sensitivity map carries the ISO 14839-3 zone boundaries as contours.
- Monte Carlo: a histogram and the empirical CDF of each metric with its 5, 50 and 95 %
  points, and the share of the runs in each status.
"""

import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ...core.sensitivity.estimation import db, ZONE_LIMITS  # noqa: E402
from .point import STATUSES  # noqa: E402

DPI = 110
MARKERS = {'unstable': 'x', 'touchdown': 'v', 'saturated': 's', 'error': 'D'}


def default_metrics(rows):
    """
    Return the metrics drawn by default.

    Those of the settling time, the worst DOF's peak sensitivity and RMS error that have a
    finite value in some row.
    """
    names = ('settling_time_s', 'peak_sensitivity_db', 'rms_error_max')
    return [n for n in names if np.isfinite(metric(rows, n)).any()] or ['rms_error_max']


def metric(rows, name):
    """
    Values of ``name`` per row (NaN where missing).

    Two kinds are derived: ``peak_sensitivity_db`` (the largest of the DOFs' peaks) and
    ``<metric>_max`` (the largest over the DOFs or coils of a per-DOF metric, e.g.
    ``rms_error_max``).
    """
    def keys(row):
        if name == 'peak_sensitivity_db':
            return [k for k in row if k.startswith('sensitivity.') and k.endswith('.peak_db')]
        if name.endswith('_max') and name not in row:
            return [k for k in row if k.startswith(name[:-4] + '.')]
        return [name]

    def one(row):
        values = [row.get(k) for k in keys(row)]
        values = [float(v) for v in values if _is_number(v)]
        return max(values) if values else math.nan
    return np.array([one(r) for r in rows], dtype=float)


def plot_sweep(rows, plan, folder, title, metrics=None):
    """
    Write the pages of a sweep; return their paths.

    Parameters
    ----------
    rows : list of dict
        The rows, in point order.
    plan : Plan
        The sweep's axes.
    folder : Path
        Sweep folder.
    title : str
        Scenario name for the titles.
    metrics : list of str, optional
        Metric names (default ``default_metrics``).

    """
    metrics = metrics or default_metrics(rows)
    if plan.samples:
        return [monte_carlo_page(rows, metrics, folder / 'monte_carlo.png', title)]
    numeric = [a for a in plan.axes if all(_is_number(v) for v in a.values)]
    if len(plan.axes) == 2 and len(numeric) == 2:
        return [heatmap_page(rows, plan.axes, metrics, folder / 'heatmap.png', title)]
    return [line_page(rows, plan.axes[0], metrics, folder / 'sweep.png', title)]


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _status(rows):
    return np.array([r['status'] for r in rows])


def line_page(rows, axis, metrics, path, title):
    """Each metric against the first axis (other axes' points overlaid)."""
    x = [r[axis.name] for r in rows]
    numeric = all(_is_number(v) for v in x)
    positions = np.array(x, dtype=float) if numeric else np.array(
        [list(axis.values).index(v) for v in x], dtype=float)
    status = _status(rows)
    fig, axes = plt.subplots(len(metrics), 1, figsize=(8, 2.6 * len(metrics)), sharex=True,
                             squeeze=False)
    for ax, name in zip(axes[:, 0], metrics):
        y = metric(rows, name)
        ok = status == 'ok'
        ax.plot(positions[ok], y[ok], 'o', color='C0', label='ok')
        for kind, marker in MARKERS.items():
            bad = status == kind
            if bad.any():
                shown = np.where(np.isfinite(y[bad]), y[bad], np.nanmin(y) if np.isfinite(
                    y).any() else 0.0)
                ax.plot(positions[bad], shown, marker, color='C3', label=kind)
        ax.set_ylabel(name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc='best')
    last = axes[-1, 0]
    last.set_xlabel(axis.name)
    if not numeric:
        last.set_xticks(range(len(axis.values)), [str(v) for v in axis.values])
    fig.suptitle(f'{title}: sweep of {axis.name} ({len(rows)} points)')
    return _save(fig, path)


def heatmap_page(rows, axes, metrics, path, title):
    """Draw a heatmap per metric over a 2-D grid, the ``ok`` region outlined in white."""
    xs, ys = (np.array(sorted(set(float(v) for v in a.values))) for a in axes)
    grid_status = np.zeros((len(ys), len(xs)))
    index = {}
    for k, row in enumerate(rows):
        i = int(np.searchsorted(ys, float(row[axes[1].name])))
        j = int(np.searchsorted(xs, float(row[axes[0].name])))
        index[k] = (i, j)
        grid_status[i, j] = row['status'] == 'ok'
    fig, panels = plt.subplots(1, len(metrics), figsize=(5.2 * len(metrics), 4.4),
                               squeeze=False)
    for ax, name in zip(panels[0], metrics):
        values = metric(rows, name)
        grid = np.full((len(ys), len(xs)), np.nan)
        for k, (i, j) in index.items():
            grid[i, j] = values[k]
        mesh = ax.pcolormesh(xs, ys, grid, shading='nearest', cmap='viridis')
        fig.colorbar(mesh, ax=ax, label=name)
        if 0 < grid_status.sum() < grid_status.size:
            ax.contour(xs, ys, grid_status, levels=[0.5], colors='white', linewidths=1.5)
        if name == 'peak_sensitivity_db' and np.isfinite(grid).any():
            limits = [float(db(v)) for v in ZONE_LIMITS]
            lines = ax.contour(xs, ys, grid, levels=limits, colors='k', linewidths=0.8,
                               linestyles='--')
            ax.clabel(lines, fmt={lv: z for lv, z in zip(limits, ('A/B', 'B/C', 'C/D'))},
                      fontsize=7)
        for k, (i, j) in index.items():
            if rows[k]['status'] != 'ok':
                ax.text(xs[j], ys[i], rows[k]['status'][0].upper(), ha='center',
                        va='center', color='white', fontsize=7)
        ax.set_xlabel(axes[0].name)
        ax.set_ylabel(axes[1].name)
        ax.set_title(name, fontsize=9)
    fig.suptitle(f'{title}: {len(rows)} points; white line: edge of the ok region; '
                 'U unstable, T touchdown, S saturated, E error')
    return _save(fig, path)


def monte_carlo_page(rows, metrics, path, title):
    """Histogram and CDF of each metric (5/50/95 %), and the share in each status."""
    status = _status(rows)
    fig, panels = plt.subplots(len(metrics) + 1, 2, figsize=(10, 2.8 * (len(metrics) + 1)),
                               squeeze=False)
    for (hist, cdf), name in zip(panels[:-1], metrics):
        values = metric(rows, name)
        values = np.sort(values[np.isfinite(values)])
        hist.set_ylabel(name, fontsize=8)
        if values.size == 0:
            hist.text(0.5, 0.5, 'no finite value', ha='center', transform=hist.transAxes)
            cdf.axis('off')
            continue
        hist.hist(values, bins=min(50, max(5, values.size // 10)), color='C0')
        share = np.arange(1, values.size + 1) / values.size
        cdf.step(values, share, where='post')
        for q in (0.05, 0.5, 0.95):
            v = float(np.quantile(values, q))
            cdf.axvline(v, color='C3', linestyle=':', linewidth=0.8)
            cdf.text(v, q, f' {q:.0%}: {v:.3g}', fontsize=7, va='bottom')
        cdf.set_ylabel('CDF')
        for ax in (hist, cdf):
            ax.grid(True, alpha=0.3)
            ax.locator_params(axis='x', nbins=5)
            ax.ticklabel_format(axis='x', style='sci', scilimits=(-3, 4))
    bars, note = panels[-1]
    counts = [int(np.sum(status == s)) for s in STATUSES]
    bars.bar(STATUSES, np.array(counts) / max(1, len(rows)), color='C2')
    bars.set_ylabel('share of runs')
    for k, c in enumerate(counts):
        bars.text(k, c / max(1, len(rows)), str(c), ha='center', va='bottom', fontsize=8)
    note.axis('off')
    note.text(0, 0.5, f'{len(rows)} runs\nstable (ok): {counts[0] / max(1, len(rows)):.1%}',
              fontsize=11)
    fig.suptitle(f'{title}: Monte Carlo')
    return _save(fig, path)


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
