"""
One implementation, not two: every scenario compiled and interpreted agree to 1e-12.

The core's per-sample kernels (plant, stepper, sensors, estimator, laws, controller slots and
the compiled stretch loop ``loop.run_stretch``) are numba ``njit`` functions; with
``NUMBA_DISABLE_JIT=1`` the very same source runs as plain Python. For every scenario of
``list_scenarios()`` this runs ``simulate(Scenario.load(name), duration)`` compiled in the test
process and interpreted in ONE subprocess (this file run as a script, so the interpreter and
the imports are paid once), which writes its arrays to an ``.npz``. Then it compares:

* every field of every JointState topic of the Recording (``rec.joints``: sensors, flux,
  voltage, truth, sensor injection, reference, ``controller/state``, the shadows): position,
  velocity and effort, with ``|compiled - interpreted| <= 1e-12 * max |interpreted|`` per
  array and NaN exactly where NaN (``controller/state`` is NaN for the laws not driving);
* the disturbance wrench (``rec['wrench']``) with the same tolerance;
* the per-sample flags (``rec.samples``: fallback, touchdown, saturated) and the stamps and
  the ``controller/active_law`` changes exactly.

The durations keep the interpreted run short (a few hundred samples: 0.03 s at 10 kHz, all
15 scenarios in a few seconds) yet reach the dynamics that matter: the PID and Baloh start-up
scenarios start on the backup bearing or with zero flux, so contact, lift-off and the fast
start-up transient fall in the first samples; ``tandon_ball_fl_step`` runs past its setpoint
step at 0.05 s.

Most scenarios agree bit for bit. The few that do not differ by an ulp or so (up to ~6e-15,
``mouille_shaft_inversion``), first in a law's own output: numba compiles ``x ** 4`` with an
integer exponent to multiplications, ``(x * x) * (x * x)``, where CPython calls ``pow``, and
the two round differently about half the time.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amb_ros.core import jit
from amb_ros.core.scenario import Scenario, list_scenarios
from amb_ros.core.simulation import simulate

# The core sources this process runs: both runs must be of the same code (an edit of a core
# file between the two would show up as a disagreement that is none).
SOURCE = jit._source_hash()
RTOL = 1e-12
SCENARIOS = [name for name, _ in list_scenarios()]
# Scenarios whose interesting part starts later than the default window.
LONGER = {'tandon_ball_fl_step': 0.06}


def duration(name):
    """
    Run length of a scenario here [s].

    ``min(0.03, 300 / rate_hz)`` (a few hundred samples), longer where ``LONGER`` says.
    """
    rate = Scenario.load(name).rate_hz()
    return LONGER.get(name, min(0.03, 300.0 / rate))


def flatten(name, rec):
    """
    Collect the compared arrays of one run, keyed ``name|topic|field``.

    Returns
    -------
    dict of str to ndarray

    """
    out = {}
    for topic, series in rec.joints.items():
        key = f'{name}|{topic}'
        out[f'{key}|stamp_ns'] = series.stamp_ns
        for field in ('position', 'velocity', 'effort'):
            out[f'{key}|{field}'] = getattr(series, field)
    out[f'{name}||wrench'] = rec['wrench']
    for flag, values in rec.samples.items():
        out[f'{name}|samples|{flag}'] = values
    changes = [f'{stamp}:{law}' for stamp, law in rec.strings.get('/controller/active_law', [])]
    out[f'{name}|strings|active_law'] = np.array(changes, dtype=str)
    return out


def _save(path, names):
    """Run ``names`` (interpreted when NUMBA_DISABLE_JIT=1) and save their arrays to ``path``."""
    arrays = {}
    for name in names:
        rec = simulate(Scenario.load(name), duration(name))
        arrays.update(flatten(name, rec))
    # npz member names are file names: keep the keys free of the topics' slashes.
    arrays = {key.replace('/', '~'): value for key, value in arrays.items()}
    np.savez(path, source=np.array(SOURCE), **arrays)


def relative_difference(compiled, interpreted):
    """
    Largest ``|compiled - interpreted|`` over the largest ``|interpreted|`` of the array.

    NaN in one and not the other, or a shape difference, is ``inf``; an array that is zero
    (or NaN) throughout compares absolutely.
    """
    if compiled.shape != interpreted.shape:
        return np.inf
    a, b = np.asarray(compiled, dtype=float), np.asarray(interpreted, dtype=float)
    nan = np.isnan(b)
    if not np.array_equal(np.isnan(a), nan):
        return np.inf
    if not a.size or nan.all():
        return 0.0
    diff = np.abs(a - b)[~nan].max()
    scale = np.abs(b[~nan]).max()
    return diff / scale if scale > 0.0 else diff


def first_difference(compiled, interpreted):
    """Index of the first sample (axis 0) outside the tolerance, as a readable string."""
    a, b = np.asarray(compiled, dtype=float), np.asarray(interpreted, dtype=float)
    finite = ~np.isnan(b)
    scale = np.abs(b[finite]).max() if finite.any() else 0.0
    bad = ~(np.isnan(a) == np.isnan(b)) | (np.abs(np.nan_to_num(a - b)) > RTOL * scale)
    rows = np.flatnonzero(bad.reshape(len(bad), -1).any(axis=1))
    if not rows.size:
        return 'none'
    k = rows[0]
    return f'sample {k}: compiled {a[k]} interpreted {b[k]}'


@pytest.fixture(scope='module')
def interpreted(tmp_path_factory):
    """All scenarios run with NUMBA_DISABLE_JIT=1 in one subprocess, as a dict of arrays."""
    path = tmp_path_factory.mktemp('interpreted') / 'runs.npz'
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    done = subprocess.run([sys.executable, str(Path(__file__).resolve()), str(path),
                           *SCENARIOS], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    with np.load(path) as data:
        if str(data['source']) != SOURCE:
            pytest.fail('the core sources changed between the compiled and the interpreted run '
                        '(an edit while the test ran); run it again')
        return {key.replace('~', '/'): data[key] for key in data.files if key != 'source'}


@pytest.mark.parametrize('name', SCENARIOS)
def test_compiled_matches_interpreted(name, interpreted):
    compiled = flatten(name, simulate(Scenario.load(name), duration(name)))
    theirs = {key: value for key, value in interpreted.items() if key.startswith(name + '|')}
    assert sorted(compiled) == sorted(theirs)
    worst, failures = 0.0, []
    for key, mine in compiled.items():
        other = theirs[key]
        if mine.dtype.kind in 'biuU':  # flags, stamps, law changes: exactly
            if not np.array_equal(mine, other):
                where = (first_difference(mine, other) if mine.dtype.kind != 'U'
                         else f'compiled {mine.tolist()} interpreted {other.tolist()}')
                failures.append(f'{key}: not equal, {where}')
            continue
        rel = relative_difference(mine, other)
        worst = max(worst, rel)
        if not rel <= RTOL:
            failures.append(f'{key}: max relative difference {rel:.3g}, '
                            f'{first_difference(mine, other)}')
    print(f'{name}: max relative difference {worst:.3g}')
    assert not failures, '\n'.join(failures)


if __name__ == '__main__':
    _save(sys.argv[1], sys.argv[2:])
