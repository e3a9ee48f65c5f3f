"""
The one place the core's compiled kernels are configured.

Every per-sample kernel is ``numba.njit`` with an on-disk cache and numpy's error model, so a
division by zero gives inf/nan, as numpy does, instead of raising: the controller's sanity check
then hands over to the fallback law. ``NUMBA_DISABLE_JIT=1`` runs the same functions
interpreted (the tests compare both).

numba checks a cached kernel against its own source file only, not against the kernels it
calls in other files, so an edited plant map would leave a stale compiled loop behind. The
cache therefore lives in a folder named after a hash of the core files the kernels depend on
(``_sources``): under
``NUMBA_CACHE_DIR`` when that is set (e.g. for a read-only install space), else next to the
package (``amb_ros/core/__pycache__``), else in ``~/.cache/amb_ros``.

numba's index files are pickles: whoever can write into the cache folder runs code in every
process that loads it. A folder is used only when it, the folder of this source hash in it and
each folder above them are safe (``_trusted``): the two cache folders are real folders (not
links) owned by this user and writable by no one else, and every folder above is owned by this
user or root and writable by no one else unless it is sticky (as ``/tmp``). A folder another
local user created first, on shared storage for instance, is refused and the next candidate
is tried; with none left the kernels compile without a cache, and a warning says why.
"""

import ast
import hashlib
import os
import re
import shutil
import stat
import time
import warnings
from pathlib import Path

import numba

CORE = Path(__file__).resolve().parent


_RELATIVE = re.compile(r'^[ \t]*from[ \t]+\.', re.M)


def _statements(text):
    """Yield the relative import statements of a source text (``from .x import y``)."""
    for match in _RELATIVE.finditer(text):
        end = text.find('\n', match.start())
        end = len(text) if end < 0 else end
        line = text[match.start():end]
        if '(' in line and ')' not in line:
            close = text.find(')', match.start())
            end = len(text) if close < 0 else close + 1
        while text[match.start():end].rstrip().endswith('\\') and end < len(text):
            nxt = text.find('\n', end + 1)
            end = len(text) if nxt < 0 else nxt
        yield text[match.start():end].strip()


def _imports(path):
    """
    Core modules that ``path`` imports (relative imports resolved to files).

    Only the relative import statements are parsed (a full parse of every core file took
    0.2-0.4 s of every start); an import-like line inside a string adds a file at most.
    """
    package = path.parent
    found = set()
    for statement in _statements(path.read_text()):
        try:
            nodes = ast.parse(statement).body
        except SyntaxError:
            continue
        for node in nodes:
            if not isinstance(node, ast.ImportFrom) or not node.level:
                continue
            base = package
            for _ in range(node.level - 1):
                base = base.parent
            parts = node.module.split('.') if node.module else []
            names = [parts] if parts else [[alias.name] for alias in node.names]
            for name in names:
                target = base.joinpath(*name)
                for candidate in (target.with_suffix('.py'), target / '__init__.py'):
                    if candidate.is_file() and CORE in candidate.parents:
                        found.add(candidate)
            if parts:  # ``from .pkg import module``
                for alias in node.names:
                    candidate = base.joinpath(*parts, alias.name + '.py')
                    if candidate.is_file():
                        found.add(candidate)
    return found


def _sources():
    """
    Return the core files the compiled kernels depend on, sorted.

    Every module that uses this one (``jit``) defines kernels; numba also freezes the globals
    they read, so the modules those import, transitively, count too. The rest of the core (the
    bag tools, the sensitivity analysis, the wire codecs) can change without a recompile.
    """
    every = []
    for folder, subfolders, files in os.walk(CORE):
        subfolders[:] = sorted(d for d in subfolders if d != '__pycache__')
        every += [Path(folder) / f for f in files if f.endswith('.py')]
    here = CORE / 'jit.py'
    graph = {path: _imports(path) for path in every}
    todo = [path for path, deps in graph.items() if here in deps] + [here]
    needed = set()
    while todo:
        path = todo.pop()
        if path not in needed:
            needed.add(path)
            todo += graph.get(path, ())
    return sorted(needed)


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


_OTHERS_WRITE = stat.S_IWGRP | stat.S_IWOTH


def _untrusted(path):
    """
    Return why the cache folder ``path`` is not safe to load pickles from, or None.

    It must be a real folder owned by this user and writable by no one else, and every folder
    above it owned by this user or root and writable by no one else unless sticky.
    """
    uid = os.geteuid()
    info = os.lstat(path)
    if not stat.S_ISDIR(info.st_mode):
        return f'{path} is not a folder'
    if info.st_uid != uid:
        return f'{path} belongs to user {info.st_uid}, not to this user ({uid})'
    if info.st_mode & _OTHERS_WRITE:
        return f'{path} is writable by others (mode {stat.S_IMODE(info.st_mode):o})'
    for parent in Path(os.path.realpath(path)).parents:
        info = os.stat(parent)
        if info.st_uid not in (uid, 0):
            return f'{parent} belongs to user {info.st_uid}'
        if info.st_mode & _OTHERS_WRITE and not info.st_mode & stat.S_ISVTX:
            return f'{parent} is writable by others and not sticky'
    return None


def _cache_dir():
    name = f'numba-{_source_hash()}'
    user = os.environ.get('NUMBA_CACHE_DIR')
    candidates = ([Path(user) / 'amb_ros'] if user else
                  [CORE / '__pycache__', Path.home() / '.cache' / 'amb_ros'])
    refused = []
    for base in candidates:
        try:
            base.mkdir(mode=0o700, parents=True, exist_ok=True)
            if not os.access(base, os.W_OK):
                continue
            (base / name).mkdir(mode=0o700, exist_ok=True)
            why = _untrusted(base) or _untrusted(base / name)
            if why is not None:
                refused.append(why)
                continue
            os.utime(base / name)  # in use: not stale for the other sources' processes
            _remove_stale(base, name)
            return str(base / name)
        except OSError:
            continue
    if refused:
        warnings.warn(f'numba cache not used ({"; ".join(refused)}): the kernels compile '
                      f'without a cache', RuntimeWarning, stacklevel=2)
    return None


_dir = _cache_dir()
if _dir is not None:
    numba.config.CACHE_DIR = _dir

njit = numba.njit(cache=_dir is not None, error_model='numpy', nogil=True)


def cache_is_cold(folder=None):
    """
    Tell whether the kernels will compile rather than load (no cached kernel in the folder).

    Parameters
    ----------
    folder : str, optional
        Cache folder (default: this process's, None when the kernels run uncached).

    """
    folder = _dir if folder is None else folder
    return folder is None or next(Path(folder).rglob('*.nbi'), None) is None


# The kernels on the per-sample path (the stages of the compiled loop, the stepper, the
# right-hand side, the controller slots, small array helpers) are inlined where they are
# called: numba counts references on every array passed to a call, an atomic operation each.
# They stay callable from Python (the nodes call the stages one by one).
inline = numba.njit(cache=_dir is not None, error_model='numpy', nogil=True, inline='always')
