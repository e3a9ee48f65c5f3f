"""
Dispatch from a law's ``KIND`` to its compiled reset and compute kernels.

One dispatcher for every law keeps the closed loop a single compiled function with a fixed
signature (numba cannot cache a loop that takes the law kernel as a function argument), so
``amb sim`` runs whole stretches of samples without the interpreter whatever the active, fallback
and shadow laws are. The signatures are those of ``laws/base.py``.
"""

import numpy as np

from .pid import pid_compute, pid_reset
from ..jit import njit

PID = 7


@njit
def law_reset(kind, pa, p, s, gaps, rates, currents, flux, ref, has_meas):
    """Reset the state ``s`` of the law ``kind`` (bumpless at the sample when ``has_meas``)."""
    if kind == PID:
        pid_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas)


@njit
def law_compute(kind, pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """Run one sample of the law ``kind``: its command into ``out``, internals into ``info``."""
    if kind == PID:
        pid_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
    else:
        out[:] = np.nan
