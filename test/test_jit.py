"""The compile cache: one folder per version of the core's sources, old ones cleared."""

import os
import time

import pytest

from amb_ros.core import jit


def test_only_caches_unused_for_a_while_are_removed(tmp_path):
    for name in ('numba-current', 'numba-recent', 'numba-old'):
        (tmp_path / name / 'core').mkdir(parents=True)
    old = time.time() - 2 * jit.STALE_S
    os.utime(tmp_path / 'numba-old', (old, old))
    os.utime(tmp_path / 'numba-current', (old, old))
    jit._remove_stale(tmp_path, 'numba-current')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['numba-current', 'numba-recent']


def test_the_source_hash_covers_the_kernels_and_what_they_import(tmp_path, monkeypatch):
    (tmp_path / 'plants').mkdir()
    (tmp_path / 'jit.py').write_text('import numba\n')
    (tmp_path / 'plants' / '__init__.py').write_text('')
    (tmp_path / 'plants' / 'kernels.py').write_text('from ..jit import njit\nfrom .. import rig\n')
    (tmp_path / 'rig.py').write_text('from .plants.shapes import CONSTANT\n')
    (tmp_path / 'plants' / 'shapes.py').write_text('CONSTANT = 1\n')
    (tmp_path / 'tools.py').write_text('from .plants import kernels\n')  # uses, not used
    (tmp_path / '__pycache__' / 'numba-old').mkdir(parents=True)
    (tmp_path / '__pycache__' / 'numba-old' / 'stale.py').write_text('from ..jit import njit\n')
    monkeypatch.setattr(jit, 'CORE', tmp_path)
    assert jit._sources() == sorted([tmp_path / 'jit.py', tmp_path / 'plants' / 'kernels.py',
                                     tmp_path / 'rig.py', tmp_path / 'plants' / 'shapes.py'])
    before = jit._source_hash()
    (tmp_path / 'tools.py').write_text('x = 2\n')
    assert jit._source_hash() == before
    (tmp_path / 'plants' / 'shapes.py').write_text('CONSTANT = 2\n')
    assert jit._source_hash() != before


# -- the cache folder's owner: numba's index files are pickles --------------------------------
def _foreign(path, monkeypatch):
    """Make ``path`` another user's: chown it as root, else pose as another user."""
    if os.geteuid() == 0:
        os.chown(path, 65534, 65534)
    else:
        uid = os.geteuid() + 1
        monkeypatch.setattr(os, 'geteuid', lambda: uid)


def test_a_private_cache_folder_is_used(tmp_path, monkeypatch):
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path / 'cache'))
    folder = jit._cache_dir()
    assert folder is not None and folder.startswith(str(tmp_path / 'cache' / 'amb_ros'))
    for path in (tmp_path / 'cache' / 'amb_ros', folder):
        assert not os.stat(path).st_mode & 0o022  # writable by this user alone


def test_a_cache_folder_another_user_created_first_is_refused(tmp_path, monkeypatch):
    """
    ``NUMBA_CACHE_DIR`` on shared storage, where another local user made ``amb_ros`` first.

    Before: used as it was (its pickles run as code in every process that loads them).
    """
    (tmp_path / 'amb_ros').mkdir(mode=0o755)
    _foreign(tmp_path / 'amb_ros', monkeypatch)
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path))
    with pytest.warns(RuntimeWarning, match='belongs to user'):
        assert jit._cache_dir() is None


def test_a_hash_folder_planted_in_ones_own_cache_is_refused(tmp_path, monkeypatch):
    base = tmp_path / 'amb_ros'
    base.mkdir(mode=0o700)
    planted = base / f'numba-{jit._source_hash()}'
    planted.mkdir()
    _foreign(planted, monkeypatch)
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path))
    with pytest.warns(RuntimeWarning, match='numba cache not used'):
        assert jit._cache_dir() is None


@pytest.mark.parametrize('mode', [0o777, 0o775, 0o757])
def test_a_cache_folder_others_can_write_is_refused(tmp_path, monkeypatch, mode):
    (tmp_path / 'amb_ros').mkdir()
    os.chmod(tmp_path / 'amb_ros', mode)
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path))
    with pytest.warns(RuntimeWarning, match='writable by others'):
        assert jit._cache_dir() is None


def test_a_linked_cache_folder_is_refused(tmp_path, monkeypatch):
    (tmp_path / 'elsewhere').mkdir(mode=0o700)
    (tmp_path / 'cache').mkdir(mode=0o700)
    (tmp_path / 'cache' / 'amb_ros').symlink_to(tmp_path / 'elsewhere')
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path / 'cache'))
    with pytest.warns(RuntimeWarning, match='not a folder'):
        assert jit._cache_dir() is None


@pytest.mark.parametrize('mode, used', [(0o777, False), (0o1777, True), (0o755, True)])
def test_a_folder_above_must_be_sticky_if_others_can_write_it(tmp_path, monkeypatch, mode, used):
    """A shared folder others can write lets them swap ours for theirs, unless it is sticky."""
    shared = tmp_path / 'shared'
    shared.mkdir()
    os.chmod(shared, mode)
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(shared))
    if used:
        assert jit._cache_dir() is not None
    else:
        with pytest.warns(RuntimeWarning, match='not sticky'):
            assert jit._cache_dir() is None
