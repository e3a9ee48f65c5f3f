"""
The one place the core's compiled kernels are configured.

Every per-sample kernel is ``numba.njit`` with an on-disk cache (numba writes it next to the
package, or under ``NUMBA_CACHE_DIR`` when that is set, e.g. for a read-only install space) and
numpy's error model, so a division by zero gives inf/nan, as numpy does, instead of raising:
the controller's sanity check then hands over to the fallback law. ``NUMBA_DISABLE_JIT=1``
runs the same functions interpreted (the tests compare both).
"""

import numba

njit = numba.njit(cache=True, error_model='numpy', nogil=True)
