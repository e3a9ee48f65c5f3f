"""
The closed loop over a stretch of samples in one compiled function.

Between scripted events nothing outside the loop acts on it, so ``amb sim`` runs the whole
stretch here: per sample exactly the stage kernels the nodes call one by one (``sensors.measure``,
``estimators.estimate``, ``controller_core.control``, ``plant_runner.advance``), in lockstep
order, writing every quantity straight into the recording's arrays. The inputs that do not
depend on the loop (disturbance, sensor injection, reference, sensor noise draws) are tabulated
for the stretch beforehand.
"""

from collections import namedtuple

import numpy as np

from .controller_core import control
from .estimators import estimate
from .jit import njit
from .plant_runner import advance, plant_outputs
from .sensors import measure

# Per-sample outputs of a stretch, each with the samples along axis 0.
Trace = namedtuple('Trace', (
    'gaps', 'rates', 'currents',        # sensors (n, nc) [m], [m/s], [A]
    'flux_est', 'force_est',            # flux estimate (n, nc) [Wb], [N]
    'voltage',                          # command (n, nc) [V or N]
    'q', 'qd', 'q_force',               # truth per DOF (n, nd)
    'flux', 'force',                    # truth per coil (n, nc) [Wb], [N]
    'info', 'shadow',                   # law internals (n, NINFO), shadows (n, nshadow, nc)
    'slot', 'fallback', 'touchdown', 'saturated',  # (n,) driving slot and flags
))

PlantState = namedtuple('PlantState', (
    'arrays', 'speed', 'amplifier', 'v_max', 'delay', 'steps', 'errors',
    'x', 'pending', 'volts', 'fractions', 'work'))
EstimatorState = namedtuple('EstimatorState', ('arrays', 'blended', 'blend', 'state'))
ControllerState = namedtuple('ControllerState', (
    'arrays', 'kinds', 'p_all', 'p_off', 's_all', 's_off', 'limit'))


@njit
def run_stretch(plant, est, ctl, dt, t0, active, reset_active, v_prev, has_v, noise,
                injection, disturbance, refs, out, row0):
    """
    Run ``len(refs)`` samples of the closed loop from the present plant state.

    Parameters
    ----------
    plant : PlantState
        Plant arrays, operating point, amplifier and the mutable state ``x``, ``pending``.
    est : EstimatorState
        Estimator arrays, method and filter state.
    ctl : ControllerState
        Law slots (see ``controller_core.control``).
    dt : float
        Sample period [s].
    t0 : float
        Time of the first sample of the stretch [s].
    active : int
        Slot driving the coils at the start.
    reset_active : bool
        Reset the active slot at the first sample (a switch was just applied).
    v_prev : ndarray, shape (nc,)
        Command of the sample before the stretch (the estimator's applied voltage); updated.
    has_v : bool
        Whether ``v_prev`` is known.
    noise : ndarray, shape (n, 3 nc)
        Sensor noise draws.
    injection, disturbance : ndarray, shape (n, nd)
        Sensor injection [m or rad] and generalized disturbance [N or N m] per sample.
    refs : ndarray, shape (n, 4, nd)
        Reference per sample.
    out : Trace
        Recording arrays; rows ``row0 .. row0 + n - 1`` are written.
    row0 : int
        First row of the stretch in ``out``.

    Returns
    -------
    int
        The slot driving the coils after the stretch.

    """
    n = refs.shape[0]
    nc = v_prev.size
    nd = out.q.shape[1]
    # Everything taken out of the tuples once: a view made per sample costs a reference count.
    pa, x, pending, errors = plant.arrays, plant.x, plant.pending, plant.errors
    gaps, rates, currents = np.empty(nc), np.empty(nc), np.empty(nc)
    flux_est, force_est, force, q_force = np.empty(nc), np.empty(nc), np.empty(nc), np.empty(nd)
    command, info = np.empty(nc), np.empty(out.info.shape[1])
    shadow = np.empty(out.shadow.shape[1:])
    o_gaps, o_rates, o_currents = out.gaps, out.rates, out.currents
    o_flux_est, o_force_est, o_voltage = out.flux_est, out.force_est, out.voltage
    o_q, o_qd, o_q_force, o_flux, o_force = out.q, out.qd, out.q_force, out.flux, out.force
    o_info, o_shadow = out.info, out.shadow
    o_slot, o_fallback, o_touchdown, o_saturated = (out.slot, out.fallback, out.touchdown,
                                                    out.saturated)
    for k in range(n):
        r = row0 + k
        t = t0 + k * dt
        measure(pa, x, injection[k], noise[k], errors, gaps, rates, currents)
        plant_outputs(pa, x, force, q_force)
        estimate(est.arrays, est.blended, est.blend, dt, est.state, gaps, currents, v_prev,
                 has_v or k > 0, flux_est, force_est)
        active, fell_back, _zeroed = control(
            ctl.arrays, ctl.kinds, ctl.p_all, ctl.p_off, ctl.s_all, ctl.s_off, active,
            reset_active and k == 0, t, dt, gaps, rates, currents, flux_est, refs[k],
            ctl.limit, command, info, shadow)
        for c in range(nc):
            o_gaps[r, c], o_rates[r, c], o_currents[r, c] = gaps[c], rates[c], currents[c]
            o_flux_est[r, c], o_force_est[r, c] = flux_est[c], force_est[c]
            o_voltage[r, c], o_force[r, c], o_flux[r, c] = command[c], force[c], x[2 * nd + c]
            v_prev[c] = command[c]
        for j in range(nd):
            o_q[r, j], o_qd[r, j], o_q_force[r, j] = x[j], x[nd + j], q_force[j]
        for e in range(info.size):
            o_info[r, e] = info[e]
        for j in range(shadow.shape[0]):
            for c in range(nc):
                o_shadow[r, j, c] = shadow[j, c]
        o_slot[r] = active
        o_fallback[r] = fell_back
        touched, saturated, _trials = advance(
            pa, plant.speed, plant.amplifier, plant.v_max, plant.delay, x, command, pending,
            disturbance[k], dt, plant.steps, plant.volts, plant.fractions, plant.work)
        o_touchdown[r] = touched
        o_saturated[r] = saturated
    return active
