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
    'x', 'pending', 'volts', 'fractions'))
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
    command = np.empty(nc)
    for k in range(n):
        r = row0 + k
        t = t0 + k * dt
        x = plant.x
        measure(plant.arrays, x, injection[k], noise[k], plant.errors, out.gaps[r],
                out.rates[r], out.currents[r])
        plant_outputs(plant.arrays, x, out.force[r], out.q_force[r])
        nd = out.q.shape[1]
        out.q[r] = x[:nd]
        out.qd[r] = x[nd:2 * nd]
        out.flux[r] = x[2 * nd:]
        estimate(est.arrays, est.blended, est.blend, dt, est.state, out.gaps[r],
                 out.currents[r], v_prev, has_v or k > 0, out.flux_est[r], out.force_est[r])
        active, fell_back = control(
            ctl.arrays, ctl.kinds, ctl.p_all, ctl.p_off, ctl.s_all, ctl.s_off, active,
            reset_active and k == 0, t, dt, out.gaps[r], out.rates[r], out.currents[r],
            out.flux_est[r], refs[k], ctl.limit, command, out.info[r], out.shadow[r])
        out.voltage[r] = command
        out.slot[r] = active
        out.fallback[r] = fell_back
        touched, saturated = advance(
            plant.arrays, plant.speed, plant.amplifier, plant.v_max, plant.delay, x, command,
            plant.pending, disturbance[k], dt, plant.steps, plant.volts, plant.fractions)
        out.touchdown[r] = touched
        out.saturated[r] = saturated
        v_prev[:] = command
    return active
