"""
Analytic sensitivity of the linearized sampled loop of the PID baseline.

The loop as ``amb sim`` runs it, linearized at its operating point, sample k:

- plant: ``x' = A x + B v`` from ``Plant.linearize`` at the settled state, discretized with
  the input held over the sample (zero-order hold, ``x[k+1] = Ad x[k] + Bd v_applied[k]``,
  ``Ad = e^(A Te)``, Franklin, Powell & Workman, Digital Control, eq. (4.58)); with the
  computation delay ``v_applied[k] = v[k-1]``;
- sensors: gaps ``g0 + J (q + E)``, currents ``i(g0 + J q, phi)`` (linearized);
- PID (``laws/pid.py``): ``q_f[k] = a q_f[k-1] + (1 - a) u[k]``, ``I[k] = I[k-1] - ki Te u``,
  ``Q = -kp u - kd (q_f[k] - q_f[k-1]) / Te + I[k]`` with ``u = J^+ (g - g0)`` the controller
  input Vi; pair currents ``i0 +/- f / (4 K i0)`` (single coils ``f / (2 K i0)``), inner
  loop ``v = R i_ref + L(g) w_c (i_ref - i)`` (at the operating point ``i_ref = i``, so
  ``dL/dg`` drops out).

The flux estimator is part of the loop but the PID reads no flux, so it does not enter.
``Gs(z) = Vi / E = (I + P C)^-1`` as a state-space model; the DOF's entry is the diagonal
one (the other axes closed). With the generalized disturbance force as the input (held over
the sample like the voltages) the same model gives the compliance ``Vi / d``. The operating
point comes from a noise-free run of the loop.
"""

import numpy as np
from scipy.linalg import expm

SETTLE_S = 0.5


def operating_point(scenario, settle=SETTLE_S):
    """
    Settled state of the loop without noise or excitation.

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario.
    settle : float
        Settling time [s].

    Returns
    -------
    x : ndarray, shape (nx,)
        Plant state ``[q, qdot, phi]``.
    loop : Loop
        The loop (its plant, controller) the state belongs to.

    """
    from ..simulation import Loop
    from .measurement import BASE_OVERRIDES, overridden
    names = ('noise_position', 'noise_velocity', 'noise_current', 'quant_position',
             'quant_current')
    quiet = [f'plant.{k}:=0.0' for k in names]
    sc = overridden(scenario, list(BASE_OVERRIDES) + quiet + ['disturbance.injection_kind:=none'])
    loop = Loop(sc)
    loop.run(int(round(settle * loop.rate_hz)))
    return loop.runner.x.copy(), loop


def zoh(A, B, dt):
    """
    Zero-order-hold discretization ``(Ad, Bd)`` of ``x' = A x + B u`` at period ``dt`` [s].

    The block exponential ``expm([[A, B], [0, 0]] dt)`` (Van Loan 1978).
    """
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    e = expm(block * dt)
    return e[:n, :n], e[:n, n:]


def current_jacobian(plant, x_op):
    """
    Jacobian of the current sensor ``i(g0 + J q, phi)`` at ``x_op`` (central differences).

    Returns
    -------
    ndarray, shape (nc, nx)
        ``di/dx`` [A per unit of the state]; the velocity columns are zero.

    """
    nd, nc = plant.ndof, plant.ncoil
    q_op, phi_op = x_op[:nd], x_op[2 * nd:]
    g_op = plant.gaps(q_op)
    Ci = np.zeros((nc, plant.nx))
    for j in range(nd):
        h = 1e-7 * max(abs(q_op[j]), float(np.atleast_1d(plant.clearance_box())[j]))
        dq = np.zeros(nd)
        dq[j] = h
        Ci[:, j] = (plant.current(plant.gaps(q_op + dq), phi_op)
                    - plant.current(plant.gaps(q_op - dq), phi_op)) / (2 * h)
    for c in range(nc):
        h = 1e-7 * max(abs(phi_op[c]), plant.area[c] * 0.3)
        dphi = np.zeros(nc)
        dphi[c] = h
        Ci[:, 2 * nd + c] = (plant.current(g_op, phi_op + dphi)
                             - plant.current(g_op, phi_op - dphi)) / (2 * h)
    return Ci


def pid_loop(loop, x_op, force_input=False):
    """
    Closed-loop state-space model from the sensor injection E to the controller input Vi.

    Parameters
    ----------
    loop : Loop
        The loop (``loop.controller.law`` must be the PID).
    x_op : ndarray, shape (nx,)
        Operating point.
    force_input : bool
        Input the generalized disturbance force d (nd,) held over the sample instead of E
        (``M qdd = d + ...``, the compliance ``Vi / d`` with E = 0).

    Returns
    -------
    (A, B, C, D)
        Discrete model, input E (or d) (nd,), output Vi (nd,).

    """
    law = loop.controller.law
    if law.NAME != 'pid':
        raise ValueError(f'the analytic sensitivity is for the pid law, not {law.NAME}')
    plant, ctrl = loop.plant, law.plant
    nd, nc, nx = plant.ndof, plant.ncoil, plant.nx
    dt = loop.dt
    q_op = x_op[:nd]
    v_op = plant.holding_voltage(x_op)
    A, B = plant.linearize(x_op, v_op)
    A, B = np.asarray(A), np.asarray(B)
    speed = loop.runner.speed
    if speed != plant.rotor_speed:  # the operating point's speed, not the nominal one
        from .. import plants
        rig = {**plant.rig.as_dict(), 'rotor_speed': speed}
        A, B = plants.make_plant(loop.model, rig, plant.options).linearize(x_op, v_op)
    B_force = np.zeros((nx, nd))
    B_force[nd:2 * nd] = np.linalg.inv(plant.M)
    Ad, B_all = zoh(A, np.hstack((B, B_force)), dt)
    Bd, Bd_force = B_all[:, :nc], B_all[:, nc:]
    Ci = current_jacobian(plant, x_op)
    # controller input u = J^+ (g - g0) = Pq (q + E)
    Pq = ctrl.J_pinv @ plant.J
    Sx = np.zeros((nd, nx))
    Sx[:, :nd] = Pq
    a = law.filter
    kp, kd = law.kp, law.kd
    ki = law.ki if law.gains.integral_time > 0.0 else np.zeros(nd)
    c_f = kd * (1.0 - a) / dt
    d_u = -kp - c_f - ki * dt
    Mi = np.zeros((nc, nd))
    npairs = len(law.pairs)
    for r, (ca, cb) in enumerate(law.pairs):
        if law.i_bias[ca] > 0.0:
            row = law.alloc[r] / (4.0 * law.k_force[ca] * law.i_bias[ca])
            Mi[ca], Mi[cb] = row, -row
    for s, c in enumerate(law.single):
        Mi[c] = law.alloc[npairs + s] / (2.0 * law.k_force[c] * law.i_bias[c])
    L = ctrl.inductance(ctrl.gaps(q_op))
    wc = law.gains.current_bandwidth
    Kv = np.diag(ctrl.R + L * wc)
    Lw = np.diag(L * wc)
    Vx = Kv @ Mi @ np.diag(d_u) @ Sx - Lw @ Ci
    VI = Kv @ Mi
    Vf = Kv @ Mi @ np.diag(c_f)
    VE = Kv @ Mi @ np.diag(d_u)
    delay = bool(plant.options.computation_delay)
    np_ = nc if delay else 0
    n = nx + np_ + 2 * nd
    Acl = np.zeros((n, n))
    Bcl = np.zeros((n, nd))
    ix, ip = slice(0, nx), slice(nx, nx + np_)
    ii, iq = slice(nx + np_, nx + np_ + nd), slice(nx + np_ + nd, n)
    if delay:
        Acl[ix, ix] = Ad
        Acl[ix, ip] = Bd
        Acl[ip, ix], Acl[ip, ii], Acl[ip, iq] = Vx, VI, Vf
        Bcl[ip] = VE
    else:
        Acl[ix, ix] = Ad + Bd @ Vx
        Acl[ix, ii], Acl[ix, iq] = Bd @ VI, Bd @ Vf
        Bcl[ix] = Bd @ VE
    Acl[ii, ix], Acl[ii, ii] = -np.diag(ki * dt) @ Sx, np.eye(nd)
    Bcl[ii] = -np.diag(ki * dt)
    Acl[iq, ix], Acl[iq, iq] = (1.0 - a) * Sx, np.diag(np.full(nd, a))
    Bcl[iq] = np.diag(np.full(nd, 1.0 - a))
    C = np.zeros((nd, n))
    C[:, ix] = Sx
    if force_input:  # the force acts on the plant only; E = 0
        Bcl = np.zeros((n, nd))
        Bcl[ix] = Bd_force
        return Acl, Bcl, C, np.zeros((nd, nd))
    return Acl, Bcl, C, np.eye(nd)


def frequency_response(model, f, rate_hz):
    """
    Response of a discrete model ``(A, B, C, D)`` at frequencies ``f`` [Hz].

    Returns
    -------
    ndarray, shape (len(f), ny, nu), complex

    """
    A, B, C, D = model
    out = np.empty((len(f), C.shape[0], B.shape[1]), dtype=complex)
    eye = np.eye(A.shape[0])
    for k, fk in enumerate(f):
        z = np.exp(2j * np.pi * fk / rate_hz)
        out[k] = C @ np.linalg.solve(z * eye - A, B) + D
    return out


def sensitivity(scenario, f, dof_index=None):
    """
    Analytic sensitivity ``Gs = Vi / E`` of the PID loop of a scenario.

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario (law ``pid``).
    f : array_like
        Frequencies [Hz].
    dof_index : int, optional
        DOF whose diagonal entry is returned (all diagonal entries by default).

    Returns
    -------
    ndarray, shape (len(f),) or (len(f), nd), complex
        Gs per frequency (and DOF).
    float
        Largest closed-loop pole magnitude (< 1: stable).

    """
    x_op, loop = operating_point(scenario)
    model = pid_loop(loop, x_op)
    h = frequency_response(model, np.asarray(f, dtype=float), loop.rate_hz)
    radius = float(np.max(np.abs(np.linalg.eigvals(model[0]))))
    diag = np.diagonal(h, axis1=1, axis2=2)
    return (diag if dof_index is None else diag[:, dof_index]), radius


def compliance(scenario, f, dof_index):
    """
    Analytic compliance ``Vi / d`` of one DOF of the PID loop of a scenario.

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario (law ``pid``).
    f : array_like
        Frequencies [Hz].
    dof_index : int
        DOF (its diagonal entry: the force and the displacement of that DOF).

    Returns
    -------
    ndarray, shape (len(f),), complex
        Compliance [m/N or rad/(N m)].

    """
    x_op, loop = operating_point(scenario)
    h = frequency_response(pid_loop(loop, x_op, force_input=True),
                           np.asarray(f, dtype=float), loop.rate_hz)
    return h[:, dof_index, dof_index]
