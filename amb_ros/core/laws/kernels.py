"""
Dispatch from a law's ``KIND`` to its compiled reset and compute kernels.

One dispatcher for every law keeps the closed loop a single compiled function with a fixed
signature (numba cannot cache a loop that takes the law kernel as a function argument), so
``amb sim`` runs whole stretches of samples without the interpreter whatever the active, fallback
and shadow laws are. The signatures are those of ``laws/base.py``.
"""

import numpy as np

from .explicit_fl import explicit_fl_compute, explicit_fl_reset
from .feedback_linearization import fl_reset, flux_product_compute, flux_sum_compute
from .digital_inversion import digital_inversion_compute, digital_inversion_reset
from .pid import pid_compute, pid_reset
from .backstepping import backstepping_compute, backstepping_reset
from .clf import clf_reset, praly_compute, sontag_compute
from .kinds import (BACKSTEPPING, CLF_PRALY, CLF_SONTAG, DIGITAL_INVERSION, EXPLICIT_FL,
                    FL_FLUX_PRODUCT, FL_FLUX_SUM, PID)
from ..jit import inline


@inline
def law_reset(kind, pa, p, s, gaps, rates, currents, flux, ref, has_meas):
    """Reset the state ``s`` of the law ``kind`` (bumpless at the sample when ``has_meas``)."""
    if kind == PID:
        pid_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas)
    elif kind == BACKSTEPPING:
        backstepping_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas)
    elif kind == CLF_PRALY or kind == CLF_SONTAG:
        clf_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas)
    elif kind == DIGITAL_INVERSION:
        digital_inversion_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas)
    elif kind == FL_FLUX_SUM or kind == FL_FLUX_PRODUCT:
        fl_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas)
    elif kind == EXPLICIT_FL:
        explicit_fl_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas)


@inline
def law_compute(kind, pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """Run one sample of the law ``kind``: its command into ``out``, internals into ``info``."""
    if kind == PID:
        pid_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
    elif kind == BACKSTEPPING:
        backstepping_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
    elif kind == CLF_PRALY:
        praly_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
    elif kind == CLF_SONTAG:
        sontag_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
    elif kind == DIGITAL_INVERSION:
        digital_inversion_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
    elif kind == FL_FLUX_SUM:
        flux_sum_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
    elif kind == FL_FLUX_PRODUCT:
        flux_product_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
    elif kind == EXPLICIT_FL:
        explicit_fl_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info)
    else:
        out[:] = np.nan
