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
"""

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .base import Law, LawError
from ..params import Params, param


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
    a = i0
    s = (supply - resistance * i0) * dt / inductance
    k = resistance * dt / inductance
    # (1 - gamma) (a + s gamma)^2 = p0 + p1 g + p2 g^2 + p3 g^3
    p0, p1, p2, p3 = a * a, 2.0 * a * s - a * a, s * s - 2.0 * a * s, -s * s
    # S = s0 + s1 g + s2 g^2
    s0, s1, s2 = 3.0 - 3.0 * k + k * k, 3.0 * k - 2.0 * k * k, k * k
    coeffs = np.stack((p0 * s0,
                       p0 * s1 + p1 * s0 + 3.0 * a * a,
                       p0 * s2 + p1 * s1 + p2 * s0 + 3.0 * a * s,
                       p1 * s2 + p2 * s1 + p3 * s0 + s * s), axis=1)
    return (d_const / (3.0 * gap ** 2))[:, None] * coeffs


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
    c0, c1, c2, c3 = coeffs.T
    f_min, f_max = c0, c0 + c1 + c2 + c3
    lo, hi = np.zeros_like(target), np.ones_like(target)
    gamma = np.clip((target - f_min) / np.maximum(f_max - f_min, 1e-300), 0.0, 1.0)
    for _ in range(iterations):
        value = c0 + gamma * (c1 + gamma * (c2 + gamma * c3)) - target
        lo = np.where(value < 0.0, gamma, lo)
        hi = np.where(value >= 0.0, gamma, hi)
        slope = c1 + gamma * (2.0 * c2 + 3.0 * gamma * c3)
        step = np.where(slope > 0.0, value / np.where(slope > 0.0, slope, 1.0), np.inf)
        newton = gamma - step
        inside = (newton > lo) & (newton < hi)
        gamma = np.where(inside, newton, 0.5 * (lo + hi))
    gamma = np.where(target >= f_max, 1.0, gamma)
    return np.where(target <= f_min, 0.0, gamma)


class DigitalInversion(Law):
    """Mouille & Lottin decoupled digital state feedback with chopper inversion."""

    NAME = 'digital_inversion'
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
        self.k_translation = self._place(f_t, g_t, g.translation_poles)[0]
        rig = self.plant.rig
        self.unmix = np.linalg.inv(np.array([[1.0, 1.0], [rig.l1, -rig.l2]]))
        self.speed = None
        self.update_speed(self.plant.rotor_speed)

    def _place(self, f, g, poles):
        from scipy.signal import place_poles  # heavy import (1 s): only where it is used
        try:
            return place_poles(f, g, np.exp(np.asarray(poles) * self.dt)).gain_matrix
        except ValueError as err:
            raise LawError(f'{self.NAME}: pole placement failed: {err}') from None

    def update_speed(self, speed):
        """Redesign the rotation gains for rotor speed ``speed`` [rad/s] when it changed."""
        if self.speed is not None and abs(speed - self.speed) <= self.gains.speed_tolerance:
            return
        rig = self.plant.rig
        self.omega = speed * rig.jx / rig.jy
        self.f_rot, self.g_rot = zoh_discretize(*rotation_model(self.omega), self.dt)
        self.k_rotation = self._place(self.f_rot, self.g_rot, self.gains.rotation_poles)
        self.speed = speed

    def closed_loop_poles(self):
        """Discrete closed-loop poles of the translation and rotation subsystems."""
        f_t, g_t = zoh_discretize(np.array([[0.0, 1.0], [0.0, 0.0]]),
                                  np.array([[0.0], [1.0]]), self.dt)
        return (np.linalg.eigvals(f_t - g_t @ self.k_translation[None, :]),
                np.linalg.eigvals(self.f_rot - self.g_rot @ self.k_rotation))

    def coil_forces(self, q, qd, ref):
        """Return the mean force required of every coil [N], shape (8,), and the pair forces U."""
        rig = self.plant.rig
        self.update_speed(self.plant.rotor_speed)
        e = q - ref.position
        ed = qd - ref.velocity
        k_t = self.k_translation
        a_y = ref.acceleration[0] - float(k_t @ [e[0], ed[0]])
        a_z = ref.acceleration[1] - float(k_t @ [e[1], ed[1]])
        a_rot = ref.acceleration[2:] - self.k_rotation @ np.array([e[2], ed[2], e[3], ed[3]])
        unmix = self.unmix
        # m z0'' = -(U1 + U2) - m g,  jy theta'' = l1 U1 - l2 U2 (+ gyroscopic, in the model)
        u12 = unmix @ np.array([-rig.mass * (a_z + rig.gravity), rig.jy * a_rot[0]])
        # m y0'' = U3 + U4,  jy psi'' = l1 U3 - l2 U4
        u34 = unmix @ np.array([rig.mass * a_y, rig.jy * a_rot[1]])
        pair_force = np.concatenate((u12, u34))
        forces = np.zeros(8)
        for u, (pos, neg) in zip(pair_force, self.PAIRS):
            forces[pos if u >= 0.0 else neg] = abs(u)
        return forces, pair_force

    def compute(self, t, meas, flux, ref):
        q, qd = self.dofs(meas)
        forces, pair_force = self.coil_forces(q, qd, ref)
        if self.OUTPUT == 'force':
            return forces, {'U1': pair_force[0]}
        plant = self.plant
        coeffs = mean_force_cubic(meas.currents, meas.gaps, plant.inductance(meas.gaps),
                                  plant.R, self.gains.supply_voltage, self.dt, plant.D)
        residual = coeffs[:, 0]  # mean force of each coil free-wheeling (gamma = 0)
        target = forces.copy()
        for pos, neg in self.PAIRS:
            idle, busy = (neg, pos) if forces[pos] > 0.0 else (pos, neg)
            target[busy] = forces[busy] + residual[idle]
        duty = solve_duty(coeffs, target)
        return duty * self.gains.supply_voltage, {'U1': pair_force[0],
                                                  'duty_max': float(duty.max())}
