"""The compile cache: one folder per version of the core's sources, old ones cleared."""

import os
import time

from amb_ros.core import jit


def test_only_caches_unused_for_a_while_are_removed(tmp_path):
    for name in ('numba-current', 'numba-recent', 'numba-old'):
        (tmp_path / name / 'core').mkdir(parents=True)
    old = time.time() - 2 * jit.STALE_S
    os.utime(tmp_path / 'numba-old', (old, old))
    os.utime(tmp_path / 'numba-current', (old, old))
    jit._remove_stale(tmp_path, 'numba-current')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['numba-current', 'numba-recent']


def test_the_source_hash_walks_no_cache_folder(tmp_path, monkeypatch):
    (tmp_path / 'plants').mkdir()
    (tmp_path / 'plants' / 'beam.py').write_text('x = 1\n')
    (tmp_path / '__pycache__' / 'numba-old').mkdir(parents=True)
    (tmp_path / '__pycache__' / 'numba-old' / 'stale.py').write_text('y = 2\n')
    monkeypatch.setattr(jit, 'CORE', tmp_path)
    assert jit._sources() == [tmp_path / 'plants' / 'beam.py']
