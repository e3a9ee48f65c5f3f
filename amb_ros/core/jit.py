"""
The one place the core's compiled kernels are configured.

Every per-sample kernel is ``numba.njit`` with an on-disk cache and numpy's error model, so a
division by zero gives inf/nan, as numpy does, instead of raising: the controller's sanity check
then hands over to the fallback law. ``NUMBA_DISABLE_JIT=1`` runs the same functions
interpreted (the tests compare both).

numba checks a cached kernel against its own source file only, not against the kernels it
calls in other files, so an edited plant map would leave a stale compiled loop behind. The
cache therefore lives in a folder named after a hash of every core source file: under
``NUMBA_CACHE_DIR`` when that is set (e.g. for a read-only install space), else next to the
package (``amb_ros/core/__pycache__``), else in ``~/.cache/amb_ros``.
"""

import hashlib
import os
import shutil
import time
from pathlib import Path

import numba

CORE = Path(__file__).resolve().parent


def _sources():
    """Every core source file, sorted; the caches under ``__pycache__`` are not walked."""
    found = []
    for folder, subfolders, files in os.walk(CORE):
        subfolders[:] = sorted(d for d in subfolders if d != '__pycache__')
        found += [Path(folder) / f for f in files if f.endswith('.py')]
    return sorted(found)


def _source_hash():
    digest = hashlib.sha1()
    for path in _sources():
        digest.update(path.relative_to(CORE).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


STALE_S = 600.0  # a cache of other sources untouched this long is removed


def _remove_stale(base, keep):
    """
    Remove the caches of earlier sources under ``base``, except ``keep``.

    Only those no process has opened for ``STALE_S`` (each one touches its own at start):
    another process (a node started before the sources changed, a compile in progress) may
    still be writing into a recent one.
    """
    now = time.time()
    for old in base.glob('numba-*'):
        try:
            if old.name != keep and now - old.stat().st_mtime > STALE_S:
                shutil.rmtree(old, ignore_errors=True)
        except OSError:
            continue


def _cache_dir():
    name = f'numba-{_source_hash()}'
    user = os.environ.get('NUMBA_CACHE_DIR')
    candidates = ([Path(user) / 'amb_ros'] if user else
                  [CORE / '__pycache__', Path.home() / '.cache' / 'amb_ros'])
    for base in candidates:
        try:
            base.mkdir(parents=True, exist_ok=True)
            if os.access(base, os.W_OK):
                (base / name).mkdir(exist_ok=True)
                os.utime(base / name)  # in use: not stale for the other sources' processes
                _remove_stale(base, name)
                return str(base / name)
        except OSError:
            continue
    return None


_dir = _cache_dir()
if _dir is not None:
    numba.config.CACHE_DIR = _dir

njit = numba.njit(cache=_dir is not None, error_model='numpy', nogil=True)

# The kernels on the per-sample path (the stages of the compiled loop, the stepper, the
# right-hand side, the controller slots, small array helpers) are inlined where they are
# called: numba counts references on every array passed to a call, an atomic operation each.
# They stay callable from Python (the nodes call the stages one by one).
inline = numba.njit(cache=_dir is not None, error_model='numpy', nogil=True, inline='always')
