"""
Digital control with actuator inversion of the horizontal shaft, Mouille & Lottin.

Step 1, perfect actuators. The mechanical model is discretized exactly with the forces held
over the sample (the paper's F, G, G' of (5)-(6), computed here with the matrix exponential;
``test_laws`` checks the rotation block against the closed form of (5)). The input
combinations ``V1 = U3 + U4``, ``V2 = U1 + U2``, ``V3 = b U1 + c U2``, ``V4 = b U3 + c U4``
(``b = l1/jy``, ``c = -l2/jy``) with ``U1 = F_l1 - F_l2``, ``U2 = F_r1 - F_r2``,
``U3 = F_l3 - F_l4``, ``U4 = F_r3 - F_r4`` decouple it into the translations y0 (2 states),
z0 (2 states) and the gyroscopic rotations theta, psi (4 states), (6)-(7). Each subsystem
gets discrete pole placement; the rotation gains depend on the rotor speed p and are
recomputed whenever p changes, so the closed-loop poles stay where they were placed. The known
weight is fed forward.

Step 2, actuator inversion. For each pair only the magnet on the side of the required force
works (the other gets duty ratio 0). With the coil current approximated by the affine arcs
(9) of Fig. 5, the mean force over the sample ``F = D/(g^2 Te) int i^2 dt`` is a polynomial of
degree five in the duty ratio gamma, reduced to its cubic part (the ``gamma^4, gamma^5`` terms
carry the factor ``R Te / L <= 0.1``); its one root in [0, 1] is found by safeguarded Newton.
Saturation rules of the simulation section: ``gamma = 1`` if the required force is at least the
mean force at ``gamma = 1``, ``gamma = 0`` if at most the one at ``gamma = 0``. The idle magnet
of a pair free-wheels with the time constant L/R and still pulls; its mean force over the
sample (the same cubic at ``gamma = 0``) is added to the working magnet's target, so the pair
delivers the required net force (the paper neglects this residual).

Compiled core: the design (discretization, pole placement) runs in Python at configure time;
each sample runs ``digital_inversion_compute``, which reads every gain from the packed
constants (layout in ``DigitalInversion.pack``). The rotor speed is an operating point:
``operating_point(speed)`` re-designs the rotation gains (when the speed moved by more than
``speed_tolerance``) and writes them into ``params`` in place (the controller's slots keep
views of it); the design starts from the rig's nominal speed.
"""

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from . import kinds
from .base import Law, LawError, pack
from ..jit import inline, njit
from ..params import Params, param
from ..plants.kernels import coil_inductance


@dataclass(frozen=True)
class DigitalInversionGains(Params):
    """Gains of the Mouille & Lottin controller (continuous-time pole locations)."""

    translation_poles: tuple = param((-150.0, -200.0), '1/s', -1e5, -1e-3,
                                     'poles of each translation subsystem (mapped z = e^sTe)')
    rotation_poles: tuple = param((-150.0, -180.0, -210.0, -240.0), '1/s', -1e5, -1e-3,
                                  'poles of the gyroscopic rotation subsystem')
    actuator: str = param('chopper', '', description='chopper: duty ratio by inversion; '
                          'ideal: output the coil forces [N]', choices=('chopper', 'ideal'))
    supply_voltage: float = param(100.0, 'V', 1.0, 1e4, 'chopper supply U')
    speed_tolerance: float = param(1e-3, 'rad/s', 0.0, 1e3, 'rotor speed change that '
                                   'triggers a new rotation design')


def zoh_discretize(a, b, dt):
    """
    Exact discretization with the input held over the sample.

    Parameters
    ----------
    a : ndarray, shape (n, n)
        Continuous state matrix.
    b : ndarray, shape (n, m)
        Continuous input matrix.
    dt : float
        Sample period [s].

    Returns
    -------
    F : ndarray, shape (n, n)
    G : ndarray, shape (n, m)

    """
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    e = expm(block * dt)
    return e[:n, :n], e[:n, n:]


def ackermann(f, g, poles):
    """
    State feedback gain ``k`` placing the poles of ``f - g k`` (single input, Ackermann).

    For one input the gain is unique, so this is what ``scipy.signal.place_poles`` returns, in
    a few microseconds instead of milliseconds. ``k = e_n^T C^-1 p(f)`` with the
    controllability matrix ``C = [g, f g, ..., f^(n-1) g]`` and ``p`` the polynomial with
    roots ``poles``.

    Parameters
    ----------
    f : ndarray, shape (n, n)
        Discrete state matrix.
    g : ndarray, shape (n,)
        Input vector.
    poles : array_like, shape (n,)
        Closed-loop poles (real, or complex in conjugate pairs).

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    LawError
        The pair is not controllable.

    """
    n = f.shape[0]
    ctrb = np.empty((n, n))
    column = np.asarray(g, dtype=float)
    for k in range(n):
        ctrb[:, k] = column
        column = f @ column
    coeffs = np.real(np.poly(poles))  # p(z) = z^n + c1 z^(n-1) + ... + cn
    p_of_f = np.zeros((n, n))
    for c in coeffs:
        p_of_f = p_of_f @ f + c * np.eye(n)  # Horner
    try:
        last_row = np.linalg.solve(ctrb.T, np.eye(n)[-1])  # e_n^T C^-1
    except np.linalg.LinAlgError:
        raise LawError('pole placement failed: the pair is not controllable') from None
    return last_row @ p_of_f


def rotation_model(omega):
    """
    Continuous rotation subsystem, states ``(theta, theta', psi, psi')``.

    ``theta'' = -omega psi' + a_theta``, ``psi'' = omega theta' + a_psi`` with
    ``omega = p jx / jy`` [rad/s]; inputs are the magnetic angular accelerations [rad/s^2].
    """
    a = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, 0.0, 0.0, -omega],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, omega, 0.0, 0.0]])
    b = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    return a, b


@njit
def chopper_cubic(i0, gap, inductance, resistance, supply, dt, d_const):
    """
    Cubic of the mean force over one chopper cycle of one coil (see ``mean_force_cubic``).

    Returns
    -------
    tuple of float
        ``(c0, c1, c2, c3)`` [N], lowest power of the duty ratio first.

    """
    a = i0
    s = (supply - resistance * i0) * dt / inductance  # rise of the on-arc (9)
    k = resistance * dt / inductance                  # relative fall of the off-arc (9)
    # (1 - gamma) (a + s gamma)^2 = p0 + p1 g + p2 g^2 + p3 g^3
    p0, p1, p2, p3 = a * a, 2.0 * a * s - a * a, s * s - 2.0 * a * s, -s * s
    # S = s0 + s1 g + s2 g^2
    s0, s1, s2 = 3.0 - 3.0 * k + k * k, 3.0 * k - 2.0 * k * k, k * k
    scale = d_const / (3.0 * gap ** 2)  # F = D / (g^2 Te) int i^2 dt, eq. (8)
    return (scale * (p0 * s0),
            scale * (p0 * s1 + p1 * s0 + 3.0 * a * a),
            scale * (p0 * s2 + p1 * s1 + p2 * s0 + 3.0 * a * s),
            scale * (p1 * s2 + p2 * s1 + p3 * s0 + s * s))


@njit
def duty_ratio(c0, c1, c2, c3, target, iterations):
    """
    Duty ratio of one coil: the root in [0, 1] of ``cubic(gamma) = target`` (see ``solve_duty``).

    Safeguarded Newton: a Newton step outside the bracket [lo, hi] kept around the root is
    replaced by bisection; then the saturation rules of the simulation section. The bracket is
    closed: at convergence the step lands on the bound the last iterate set, and bisecting
    there would throw the converged root away.
    """
    f_min, f_max = c0, c0 + c1 + c2 + c3
    lo, hi = 0.0, 1.0
    gamma = (target - f_min) / max(f_max - f_min, 1e-300)
    if gamma < 0.0:
        gamma = 0.0
    elif gamma > 1.0:
        gamma = 1.0
    for _ in range(iterations):
        value = c0 + gamma * (c1 + gamma * (c2 + gamma * c3)) - target
        if value < 0.0:
            lo = gamma
        if value >= 0.0:
            hi = gamma
        slope = c1 + gamma * (2.0 * c2 + 3.0 * gamma * c3)
        if slope > 0.0:
            newton = gamma - value / slope
            if lo <= newton <= hi:
                gamma = newton
                continue
        gamma = 0.5 * (lo + hi)
    if target >= f_max:
        gamma = 1.0
    if target <= f_min:
        gamma = 0.0
    return gamma


def mean_force_cubic(i0, gap, inductance, resistance, supply, dt, d_const):
    """
    Cubic ``c0 + c1 g + c2 g^2 + c3 g^3`` of the mean force over one chopper cycle.

    With the affine arcs (9), ``i(gamma Te) = i0 + s gamma`` (``s = (U - R i0) Te / L``) and
    the off-arc falling by the factor ``1 - k (1 - gamma)`` (``k = R Te / L``), the integral
    of ``i^2`` is ``Te/3 [gamma (i0^2 + i0 i1 + i1^2) + (1 - gamma) i1^2 S]`` with
    ``S = 3 - 3k(1-gamma) + k^2 (1-gamma)^2``; the degree-five polynomial is cut to its cubic.

    Parameters
    ----------
    i0, gap, inductance, resistance : ndarray, shape (k,)
        Current at the sample start [A], held gap [m], L [H], R [Ohm] of each coil.
    supply : float
        Chopper supply U [V].
    dt : float
        Sample (= switching) period Te [s].
    d_const : float or ndarray
        Force constant D of (8) [N m^2/A^2].

    Returns
    -------
    ndarray, shape (k, 4)
        Coefficients [N], lowest power of gamma first.

    """
    i0, gap, inductance, resistance, d_const = (
        np.ravel(a) for a in np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (
            i0, gap, inductance, resistance, d_const))))
    coeffs = np.empty((i0.size, 4))
    for c in range(i0.size):
        coeffs[c] = chopper_cubic(i0[c], gap[c], inductance[c], resistance[c], float(supply),
                                  float(dt), d_const[c])
    return coeffs


def solve_duty(coeffs, target, iterations=8):
    """
    Duty ratios with the saturation rules: the root in [0, 1] of ``cubic(gamma) = target``.

    Parameters
    ----------
    coeffs : ndarray, shape (k, 4)
        From ``mean_force_cubic``.
    target : ndarray, shape (k,)
        Required mean forces [N].
    iterations : int
        Safeguarded Newton steps (quadratic convergence; 8 reach machine precision).

    Returns
    -------
    ndarray, shape (k,)

    """
    coeffs = np.asarray(coeffs, dtype=float)
    target = np.asarray(target, dtype=float)
    gamma = np.empty(target.shape)
    for c in range(target.size):
        c0, c1, c2, c3 = coeffs[c]
        gamma[c] = duty_ratio(c0, c1, c2, c3, target[c], int(iterations))
    return gamma


class DigitalInversion(Law):
    """Mouille & Lottin decoupled digital state feedback with chopper inversion."""

    NAME = 'digital_inversion'
    KIND = kinds.DIGITAL_INVERSION
    STATE = ('U1', 'duty_max')
    PLANTS = ('shaft',)
    Gains = DigitalInversionGains
    DESCRIPTION = 'Mouille & Lottin decoupled digital control with actuator inversion'

    # Coil pairs (positive-force magnet, its opposite) of U1..U4.
    PAIRS = ((0, 1), (4, 5), (2, 3), (6, 7))

    def design(self):
        g = self.gains
        if len(g.translation_poles) != 2 or len(g.rotation_poles) != 4:
            raise LawError(f'{self.NAME}: needs 2 translation and 4 rotation poles')
        self.OUTPUT = 'force' if g.actuator == 'ideal' else 'voltage'
        dt = self.dt
        f_t, g_t = zoh_discretize(np.array([[0.0, 1.0], [0.0, 0.0]]),
                                  np.array([[0.0], [1.0]]), dt)
        self.k_translation = ackermann(f_t, g_t[:, 0], np.exp(np.asarray(
            g.translation_poles, dtype=float) * dt))
        rig = self.plant.rig
        self.unmix = np.linalg.inv(np.array([[1.0, 1.0], [rig.l1, -rig.l2]]))
        self.speed = None
        self._design_rotation(float(self.plant.rotor_speed))  # the rig's nominal speed
        self.STATE_SIZE = 0
        self.params = self.pack()

    def _place(self, f, g, poles):
        from scipy.signal import place_poles  # heavy import (1 s): only where it is used
        try:
            return place_poles(f, g, np.exp(np.asarray(poles) * self.dt)).gain_matrix
        except ValueError as err:
            raise LawError(f'{self.NAME}: pole placement failed: {err}') from None

    def _design_rotation(self, speed):
        """Redesign the rotation gains for rotor speed ``speed`` [rad/s] when it changed."""
        if self.speed is not None and abs(speed - self.speed) <= self.gains.speed_tolerance:
            return False
        rig = self.plant.rig
        self.omega = speed * rig.jx / rig.jy
        self.f_rot, self.g_rot = zoh_discretize(*rotation_model(self.omega), self.dt)
        self.k_rotation = self._place(self.f_rot, self.g_rot, self.gains.rotation_poles)
        self.speed = speed
        return True

    def operating_point(self, speed):
        """
        Follow the rotor speed ``speed`` [rad/s]: new rotation gains, so the poles stay put.

        The gains are re-designed only when the speed moved by more than ``speed_tolerance``
        since the last design; the packed constants are then updated in place.
        """
        if self._design_rotation(float(speed)):
            self.params[:] = self.pack()

    def pack(self):
        """Constants of the kernels, in the order ``_pair_forces`` reads them (by index)."""
        g = self.gains
        rig = self.plant.rig
        return pack(float(g.actuator == 'ideal'), g.supply_voltage, self.plant.D, rig.mass,
                    rig.jy, rig.gravity, self.k_translation, self.unmix, self.k_rotation,
                    self.PAIRS)

    def closed_loop_poles(self):
        """Discrete closed-loop poles of the translation and rotation subsystems."""
        f_t, g_t = zoh_discretize(np.array([[0.0, 1.0], [0.0, 0.0]]),
                                  np.array([[0.0], [1.0]]), self.dt)
        return (np.linalg.eigvals(f_t - g_t @ self.k_translation[None, :]),
                np.linalg.eigvals(self.f_rot - self.g_rot @ self.k_rotation))


@inline
def _pair_forces(p, q, qd, ref, forces):
    """
    Decoupled discrete state feedback (6)-(7): coil forces into ``forces`` (8,), pair forces.

    ``q``, ``qd`` (4 each, arrays or tuples) are the DOF positions and velocities. Each pair's
    force goes to its magnet on the side of the sign (the other gets 0). The constants are
    read by index (layout in ``DigitalInversion.pack``): a view made per sample costs a
    reference count.
    """
    mass, jy, grav = p[3], p[4], p[5]
    e0, e1, e2, e3 = q[0] - ref[0, 0], q[1] - ref[0, 1], q[2] - ref[0, 2], q[3] - ref[0, 3]
    d0, d1, d2, d3 = qd[0] - ref[1, 0], qd[1] - ref[1, 1], qd[2] - ref[1, 2], qd[3] - ref[1, 3]
    a_y = ref[2, 0] - (p[6] * e0 + p[7] * d0)                    # k_t = p[6:8]
    a_z = ref[2, 1] - (p[6] * e1 + p[7] * d1)
    a_theta = ref[2, 2] - (p[12] * e2 + p[13] * d2 + p[14] * e3 + p[15] * d3)  # k_rot[0]
    a_psi = ref[2, 3] - (p[16] * e2 + p[17] * d2 + p[18] * e3 + p[19] * d3)    # k_rot[1]
    # m z0'' = -(U1 + U2) - m g,  jy theta'' = l1 U1 - l2 U2 (+ gyroscopic, in the model)
    b0, b1 = -mass * (a_z + grav), jy * a_theta
    u1, u2 = p[8] * b0 + p[9] * b1, p[10] * b0 + p[11] * b1       # unmix = p[8:12]
    # m y0'' = U3 + U4,  jy psi'' = l1 U3 - l2 U4
    b0, b1 = mass * a_y, jy * a_psi
    u3, u4 = p[8] * b0 + p[9] * b1, p[10] * b0 + p[11] * b1
    forces[:] = 0.0
    for r, u in enumerate((u1, u2, u3, u4)):
        if u >= 0.0:
            forces[int(p[20 + 2 * r])] = abs(u)                     # pairs = p[20:28]
        else:
            forces[int(p[21 + 2 * r])] = abs(u)
    return u1, u2, u3, u4


@inline
def _shaft_dofs(pa, gaps, rates):
    """DOF positions ``J^+ (g - g0)`` and velocities ``J^+ gdot`` of the shaft, as tuples."""
    J_pinv, g0 = pa.J_pinv, pa.g0  # each field read is reference-counted: read once
    q0 = q1 = q2 = q3 = r0 = r1 = r2 = r3 = 0.0
    for c in range(gaps.size):
        dg, rc = gaps[c] - g0[c], rates[c]
        q0, r0 = q0 + J_pinv[0, c] * dg, r0 + J_pinv[0, c] * rc
        q1, r1 = q1 + J_pinv[1, c] * dg, r1 + J_pinv[1, c] * rc
        q2, r2 = q2 + J_pinv[2, c] * dg, r2 + J_pinv[2, c] * rc
        q3, r3 = q3 + J_pinv[3, c] * dg, r3 + J_pinv[3, c] * rc
    return (q0, q1, q2, q3), (r0, r1, r2, r3)


@njit
def digital_inversion_reset(pa, p, s, gaps, rates, currents, flux, ref, has_meas):
    """Nothing to reset: the law has no internal state."""


@inline
def digital_inversion_compute(pa, p, s, t, dt, gaps, rates, currents, flux, ref, out, info):
    """
    One sample: state feedback, then the chopper inversion (or the ideal-actuator forces).

    ``info[0]`` = U1 [N], ``info[1]`` = largest duty ratio (0 with ideal actuators).
    """
    q, qd = _shaft_dofs(pa, gaps, rates)
    u = _pair_forces(p, q, qd, ref, out)
    info[0] = u[0]
    if p[0] > 0.0:  # ideal actuators: the coil forces are the output
        info[1] = 0.0
        return
    supply, d_const = p[1], p[2]
    pairs, R = p[20:28], pa.R
    duty_max = -1.0
    for r in range(4):
        pos, neg = int(pairs[2 * r]), int(pairs[2 * r + 1])
        busy, idle = (pos, neg) if out[pos] > 0.0 else (neg, pos)
        f_busy, f_idle = out[busy], out[idle]
        # The idle magnet free-wheels (gamma = 0) and still pulls: the busy one adds it.
        c0, c1, c2, c3 = chopper_cubic(currents[idle], gaps[idle],
                                       coil_inductance(pa, idle, gaps[idle]), R[idle],
                                       supply, dt, d_const)
        residual = c0
        gamma_idle = duty_ratio(c0, c1, c2, c3, f_idle, 8)
        c0, c1, c2, c3 = chopper_cubic(currents[busy], gaps[busy],
                                       coil_inductance(pa, busy, gaps[busy]), R[busy],
                                       supply, dt, d_const)
        gamma_busy = duty_ratio(c0, c1, c2, c3, f_busy + residual, 8)
        out[idle], out[busy] = gamma_idle * supply, gamma_busy * supply
        for gamma in (gamma_idle, gamma_busy):
            if duty_max == duty_max and not gamma <= duty_max:
                duty_max = gamma  # a NaN sticks
    info[1] = duty_max
