"""
A sweep's folder and its files.

``sweep.yaml`` says what to run, ``points.jsonl`` holds the rows as they finish, and the
tables ``results.parquet`` and ``results.csv`` one row per point, in point order.

``points.jsonl`` is appended one line per finished point and flushed, so that a sweep killed
halfway leaves every finished row behind; ``amb sweep --resume DIR`` reads it and runs only
the points it lacks. A line cut by the kill is ignored (its point runs again).
"""

import csv
import json
import math
import os
from importlib import metadata as importlib_metadata
from pathlib import Path

import yaml

from ... import __version__
from .axes import Axis, Plan

SWEEP_FILE = 'sweep.yaml'
POINTS_FILE = 'points.jsonl'
PARQUET_FILE = 'results.parquet'
CSV_FILE = 'results.csv'
#: Dependencies whose versions a sweep records (they decide the numbers).
VERSIONED = ('numpy', 'numba', 'scipy', 'dask', 'distributed', 'pyarrow')


def versions():
    """Versions of the package and of ``VERSIONED`` that are installed."""
    out = {'amb_ros': __version__}
    for name in VERSIONED:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = None
    return out


def write_spec(folder, spec):
    """
    Write ``sweep.yaml`` (atomically).

    Parameters
    ----------
    folder : Path
        Sweep folder (created).
    spec : dict
        ``scenario``, ``data`` (the scenario's content), ``plan`` (Plan), ``duration`` and
        the options that change a row (``sensitivity``, ``saturation_limit``, ``bags``).

    """
    folder.mkdir(parents=True, exist_ok=True)
    plan = spec['plan']
    out = dict(spec, plan={'axes': [vars(a) | {'values': list(a.values)} for a in plan.axes],
                           'fixed': list(plan.fixed), 'samples': plan.samples,
                           'seed': plan.seed},
               versions=versions())
    tmp = folder / (SWEEP_FILE + '.tmp')
    tmp.write_text(yaml.safe_dump(out, sort_keys=False))
    os.replace(tmp, folder / SWEEP_FILE)


def read_spec(folder):
    """
    Read ``sweep.yaml`` back (the Plan rebuilt).

    Raises
    ------
    ValueError
        No sweep there, or a file that is not one.

    """
    path = Path(folder) / SWEEP_FILE
    if not path.is_file():
        raise ValueError(f'{folder}: no {SWEEP_FILE} (not a sweep folder)')
    try:
        spec = yaml.safe_load(path.read_text())
        raw = spec['plan']
        axes = [Axis(a['name'], a['kind'], tuple(a['values']), a.get('text', ''))
                for a in raw['axes']]
        spec['plan'] = Plan(axes, list(raw['fixed']), int(raw['samples']), int(raw['seed']))
        if not isinstance(spec['scenario'], str) or not isinstance(spec['data'], dict):
            raise TypeError('scenario or data of the wrong type')
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise ValueError(f'{path}: not a sweep description ({err})') from None
    return spec


def read_rows(folder):
    """Rows finished so far, by point number (a cut or foreign line is skipped)."""
    rows = {}
    path = Path(folder) / POINTS_FILE
    if not path.is_file():
        return rows
    with open(path) as handle:
        for line in handle:
            try:
                row = json.loads(line)
                rows[int(row['point'])] = row
            except (ValueError, KeyError, TypeError):
                continue
    return rows


class RowLog:
    """``points.jsonl`` opened for appending; ``add`` writes one row and flushes it."""

    def __init__(self, folder):
        path = Path(folder) / POINTS_FILE
        if path.is_file() and path.stat().st_size:
            with open(path, 'rb+') as handle:  # a line cut by a kill: end it, so rows follow
                handle.seek(-1, os.SEEK_END)
                if handle.read(1) != b'\n':
                    handle.write(b'\n')
        self.handle = open(path, 'a')

    def add(self, row):
        """Append one row (JSON, NaN as null) and flush it to the file."""
        self.handle.write(json.dumps(plain(row)) + '\n')
        self.handle.flush()

    def close(self):
        """Close the file."""
        self.handle.close()


def plain(row):
    """Return a row fit for JSON: a NaN or infinite number as null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in row.items()}


def columns(rows, first=()):
    """Column names of ``rows``: ``first`` (the varied parameters), then in order of appearance."""
    names = list(first)
    for row in rows:
        names.extend(k for k in row if k not in names)
    return names


def write_tables(folder, rows, first=()):
    """
    Write ``results.parquet`` and ``results.csv``: one row per point, in point order.

    Returns
    -------
    (Path, Path)

    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    rows = sorted(rows, key=lambda r: r['point'])
    names = columns(rows, first)
    table = pa.table({name: _array([r.get(name) for r in rows]) for name in names})
    parquet, text = Path(folder) / PARQUET_FILE, Path(folder) / CSV_FILE
    pq.write_table(table, parquet)
    with open(text, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for row in rows:
            writer.writerow(['' if row.get(n) is None else row.get(n) for n in names])
    return parquet, text


def _array(values):
    """One typed column: integers, numbers (int and float mixed), booleans or text."""
    import pyarrow as pa
    kinds = {type(v) for v in values if v is not None}
    if kinds <= {int}:
        return pa.array(values, pa.int64())
    if kinds <= {int, float}:
        return pa.array([None if v is None else float(v) for v in values], pa.float64())
    if kinds <= {bool} or kinds <= {str}:
        return pa.array(values)
    return pa.array([None if v is None else json.dumps(v) for v in values], pa.string())
