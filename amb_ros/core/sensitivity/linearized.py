"""
Analytic sensitivity of a loop closed by a static (memoryless) nonlinear law, linearized.

A law without internal state computes its coil voltages from one sample's measurements:
``v = u(g, r, i, phi_est, ref)``. Around the loop's operating point its local linear gain is
the Jacobian of ``u`` with respect to the measured gaps g, gap rates r and currents i (central
differences of the law's own kernel, ``ControllerCore.compute``); the estimated flux must not
enter (``du/dphi = 0``, checked), so the estimator's dynamics drop out. The loop is then the
one of ``theory.pid_loop`` with this gain in place of the PID and its current loop:

- plant ``x[k+1] = Ad x[k] + Bd v_applied[k]`` (zero-order hold of ``Plant.linearize``, the
  operating point's rotor speed), ``v_applied[k] = v[k-1]`` with the computation delay;
- sensors: gaps ``g0 + J (q + E)`` (the injection E enters the gaps only), rates ``J qdot``,
  currents ``i(g0 + J q, phi)``;
- law: ``v[k] = v_op + Kg dg + Kr dr + Ki di``; output ``Vi = J^+ (g - g0)``.

The reference is held at its operating-point value (the measurement clears the scripted
reference terms, ``measurement.BASE_OVERRIDES``). A law that reads its own state between
samples (a PID's integrator and filter, an adaptive estimate) is refused: its Jacobian is not
the whole of its linearization.
"""

from types import SimpleNamespace

import numpy as np

from ..signals import Measurement
from .theory import SETTLE_S, current_jacobian, frequency_response, operating_point, zoh


def law_jacobian(loop, x_op, flux=None):
    """
    Local linear gain of a static law at an operating point, by central differences.

    Parameters
    ----------
    loop : Loop
        The loop (its controller core runs the law).
    x_op : ndarray, shape (nx,)
        Plant state ``[q, qdot, phi]`` of the operating point.
    flux : ndarray, shape (nc,), optional
        Estimated flux at the operating point [Wb] (the true one by default).

    Returns
    -------
    v_op : ndarray, shape (nc,)
        Law output at the operating point [V].
    Kg, Kr, Ki : ndarray, shape (nc, nc)
        ``dv/dg`` [V/m], ``dv/dr`` [V s/m], ``dv/di`` [V/A].

    Raises
    ------
    ValueError
        The law keeps state between samples, does not output voltages, or reads the flux.

    """
    ctrl = loop.controller
    law = ctrl.law
    if law.STATE_SIZE or np.size(getattr(law, 'state', ())):
        raise ValueError(f'{law.NAME} keeps state between samples: its Jacobian is not its '
                         'linearization')
    if law.OUTPUT != 'voltage':
        raise ValueError(f'{law.NAME} outputs {law.OUTPUT}, not coil voltages')
    plant = loop.plant
    nd, nc = plant.ndof, plant.ncoil
    q, qd, phi = x_op[:nd], x_op[nd:2 * nd], x_op[2 * nd:]
    g = plant.g0 + plant.J @ q
    r = plant.J @ qd
    i = plant.current(g, phi)
    phi = np.array(phi if flux is None else flux, dtype=float)
    stamp = int(loop.runner.stamp_ns)

    def out(gg, rr, ii, ff):
        meas = Measurement(stamp, np.array(gg), np.array(rr), np.array(ii))
        return np.array(ctrl.compute(meas, SimpleNamespace(flux=np.array(ff)))[0])

    v_op = out(g, r, i, phi)
    jac = []
    scales = (np.maximum(1e-6 * np.abs(g), 1e-10), np.full(nc, 1e-6),
              np.maximum(1e-6 * np.abs(i), 1e-7), np.maximum(1e-6 * np.abs(phi), 1e-12))
    base = (g, r, i, phi)
    for which, scale in enumerate(scales):
        K = np.zeros((nc, nc))
        for c in range(nc):
            lo, hi = [list(map(np.copy, base)) for _ in range(2)]
            hi[which][c] += scale[c]
            lo[which][c] -= scale[c]
            K[:, c] = (out(*hi) - out(*lo)) / (2.0 * scale[c])
        jac.append(K)
    Kg, Kr, Ki, Kf = jac
    if np.max(np.abs(Kf) * np.abs(phi)) > 1e-6 * max(1.0, float(np.max(np.abs(v_op)))):
        raise ValueError(f'{law.NAME} reads the estimated flux: the estimator enters the '
                         'loop')
    return v_op, Kg, Kr, Ki


def static_law_loop(loop, x_op):
    """
    Closed-loop state-space model from the sensor injection E to the controller input Vi.

    Parameters
    ----------
    loop : Loop
        The loop of a static voltage-output law (``law_jacobian``).
    x_op : ndarray, shape (nx,)
        Operating point.

    Returns
    -------
    (A, B, C, D)
        Discrete model, input E (nd,), output Vi (nd,).

    """
    from .. import plants
    plant, ctrl = loop.plant, loop.controller.plant
    nd, nc, nx = plant.ndof, plant.ncoil, plant.nx
    v_op, Kg, Kr, Ki = law_jacobian(loop, x_op)
    speed = loop.runner.speed
    lin = plant if speed == plant.rotor_speed else plants.make_plant(
        loop.model, {**plant.rig.as_dict(), 'rotor_speed': speed}, plant.options)
    A, B = (np.asarray(m) for m in lin.linearize(x_op, v_op))
    Ad, Bd = zoh(A, B, loop.dt)
    Ci = current_jacobian(plant, x_op)
    Sq, Sqd = np.zeros((nd, nx)), np.zeros((nd, nx))
    Sq[:, :nd] = np.eye(nd)
    Sqd[:, nd:2 * nd] = np.eye(nd)
    Vx = Kg @ plant.J @ Sq + Kr @ plant.J @ Sqd + Ki @ Ci
    VE = Kg @ plant.J
    Pq = ctrl.J_pinv @ plant.J
    if plant.options.computation_delay:
        Acl = np.block([[Ad, Bd], [Vx, np.zeros((nc, nc))]])
        Bcl = np.vstack((np.zeros((nx, nd)), VE))
        C = np.hstack((Pq @ Sq, np.zeros((nd, nc))))
    else:
        Acl, Bcl, C = Ad + Bd @ Vx, Bd @ VE, Pq @ Sq
    return Acl, Bcl, C, Pq


def sensitivity(scenario, f, dof_index=None, settle=SETTLE_S):
    """
    Analytic sensitivity ``Gs = Vi / E`` of a static nonlinear law's loop, linearized.

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario (a static voltage-output law).
    f : array_like
        Frequencies [Hz].
    dof_index : int, optional
        DOF whose diagonal entry is returned (all diagonal entries by default).
    settle : float
        Settling time of the operating point [s].

    Returns
    -------
    ndarray, shape (len(f),) or (len(f), nd), complex
        Gs per frequency (and DOF).
    float
        Largest closed-loop pole magnitude (< 1: stable).

    """
    x_op, loop = operating_point(scenario, settle)
    model = static_law_loop(loop, x_op)
    h = frequency_response(model, np.asarray(f, dtype=float), loop.rate_hz)
    radius = float(np.max(np.abs(np.linalg.eigvals(model[0]))))
    diag = np.diagonal(h, axis1=1, axis2=2)
    return (diag if dof_index is None else diag[:, dof_index]), radius


def loop_model(scenario, settle=SETTLE_S):
    """
    Return the linearized sampled loop of a scenario (``theory.pid_loop`` or a static law).

    Returns
    -------
    model : (A, B, C, D)
        Discrete model, input E (nd,), output Vi (nd,).
    loop : Loop
        The loop at its operating point.

    Raises
    ------
    ValueError
        The law has no linearization here (state between samples, no voltage output, flux).

    """
    from .theory import pid_loop
    x_op, loop = operating_point(scenario, settle)
    if loop.controller.law.NAME == 'pid':
        return pid_loop(loop, x_op), loop
    return static_law_loop(loop, x_op), loop


def settle_time(model, rate_hz, floor=0.3, cap=5.0, count=5.0):
    """
    Settling time of a stepped-sine line: ``count`` time constants of the slowest pole [s].

    Parameters
    ----------
    model : (A, B, C, D)
        Discrete closed loop.
    rate_hz : float
        Its sample rate [Hz].
    floor, cap : float
        Least and largest settling time [s].
    count : float
        Time constants (5: a line switch's transient is down to e^-5, 0.7 %).

    Returns
    -------
    float
        The floor when the model is not stable (its decay says nothing).

    """
    radius = float(np.max(np.abs(np.linalg.eigvals(model[0]))))
    if not 0.0 < radius < 1.0:  # no decay to go by
        return floor
    tau = -1.0 / (np.log(radius) * rate_hz)
    return float(min(cap, max(floor, count * tau)))
