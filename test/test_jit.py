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
