"""
Common structure of every rig: rigid mechanics driven by electromagnets with flux states.

State layout of every plant, shape (2 ndof + ncoil,):
``[q (ndof), qdot (ndof), phi (ncoil)]`` with ``q`` the mechanical DOFs [m or rad] and ``phi``
the flux of each coil [Wb] (flux linkage / turns). Each coil obeys Faraday's law
``N dphi/dt = v - R i`` (Baloh et al. eq. (3); de Queiroz & Dawson eq. (3) written for the
flux linkage ``lambda = L(y) I``), its air gap is affine in the DOFs, ``g = g0 + J q``
(Mouille & Lottin eqs. (3)-(4)), and it pulls the rotor towards itself, so the generalized
magnetic force is ``Q = -J^T F`` (virtual work).
"""

from dataclasses import dataclass

import numpy as np

from . import kernels as K
from ..params import Params, param

MU0 = K.MU0  # permeability of free space [H/m]
#: Flux density no magnet iron carries [T] (the top of ``b_sat``'s range): the rig's capacities
#: (``Plant.force_capacity``, ``Plant.current_capacity``) are those of every coil at it.
B_CEILING = 5.0


def _coil_map(kernel, arrays, a, b):
    """Apply a vectorized coil kernel to two (ncoil,) arrays; returns a new array."""
    out = np.empty(arrays.g0.size)
    kernel(arrays, np.asarray(a, dtype=float).reshape(-1), np.asarray(b, dtype=float).reshape(-1),
           out)
    return out


@dataclass(frozen=True)
class PlantParams(Params):
    """Parameters of the plant node common to every rig (realism options off by default)."""

    initial_position: tuple = param((), 'm or rad', -1.0, 1.0,
                                    'initial DOF positions (one per DOF)')
    initial_velocity: tuple = param((), 'm/s or rad/s', -1e4, 1e4,
                                    'initial DOF velocities (one per DOF)')
    initial_flux: tuple = param((), 'Wb', -10.0, 10.0, 'initial coil fluxes (one per coil)')
    start_at_equilibrium: bool = param(False, '', description='start from the rig\'s nominal '
                                       'operating point (initial_* values still override)',
                                       read_only=True)
    substeps: int = param(1, '', 1, 100, 'RK4 sub-steps per control sample', read_only=True)
    seed: int = param(0, '', 0, 2**31 - 1, 'seed of the sensor noise', read_only=True)
    v_max: float = param(0.0, 'V', 0.0, 1e5, 'amplifier voltage limit (0 = unlimited); only '
                         'lowered at runtime', safety='upper0')
    amplifier: str = param('linear', '', description='coil drive: linear, chopper (PWM from '
                           'the supply v_max) or ideal_force (voltage field carries force)',
                           choices=('linear', 'chopper', 'ideal_force'), read_only=True)
    unidirectional: bool = param(False, '', description='amplifier passes no negative current')
    b_sat: float = param(0.0, 'T', 0.0, 5.0, 'core saturation flux density (0 = linear iron)')
    noise_position: float = param(0.0, 'm', 0.0, 1e-3, 'rms gap sensor noise')
    noise_velocity: float = param(0.0, 'm/s', 0.0, 1.0, 'rms gap-rate sensor noise')
    noise_current: float = param(0.0, 'A', 0.0, 10.0, 'rms current sensor noise')
    quant_position: float = param(0.0, 'm', 0.0, 1e-4, 'gap sensor resolution (0 = none)')
    quant_current: float = param(0.0, 'A', 0.0, 1.0, 'current sensor resolution (0 = none)')
    computation_delay: bool = param(False, '', description='apply voltage k during sample k+1')
    touchdown: bool = param(True, '', description='backup bearing stops the rotor at the '
                            'clearance (else the gap limit is ignored)')
    restitution: float = param(0.0, '', 0.0, 1.0, 'coefficient of restitution of a touchdown '
                               '(0 = plastic)')
    watchdog_ms: float = param(50.0, 'ms', 1.0, 1e4, 'time without a valid voltage before the '
                               'safe action (coils de-energized; at least two samples); only '
                               'shortened at runtime', safety='upper')


class Plant:
    """
    Base class of a rig: mechanics, coils, gaps and outputs over named DOFs and coils.

    Subclasses set ``DOFS``, ``COILS``, ``Rig`` (a Params subclass of physical constants) and
    implement ``_build()`` to fill ``J``, ``g0``, ``M``, ``R``, ``N``, ``area``, ``g_iron``,
    ``gap_min``, ``gap_max`` and ``gravity``; coils follow the reluctance model unless the
    subclass overrides ``current``/``force``/``flux_from_current``.

    Parameters
    ----------
    rig : dict or Params, optional
        Overrides of the rig constants.
    options : PlantParams, optional
        Realism options (saturation, unidirectional amplifier, touchdown).

    """

    NAME = ''
    COIL_MODEL = K.RELUCTANCE
    DOFS = ()
    COILS = ()
    Rig = Params
    DESCRIPTION = ''

    def __init__(self, rig=None, options=None):
        self.rig = rig if isinstance(rig, Params) else self.Rig.from_dict(rig or {})
        self.options = options or PlantParams()
        self.ndof = len(self.DOFS)
        self.ncoil = len(self.COILS)
        self.nx = 2 * self.ndof + self.ncoil
        self.gravity = np.zeros(self.ndof)
        self.g_iron = np.zeros(self.ncoil)
        self.rotor_speed = 0.0  # nominal rotor speed [rad/s]; at runtime it is passed in
        self._build()
        self.Minv = np.linalg.inv(self.M)
        self.J_pinv = np.linalg.pinv(self.J)
        self.b_sat = float(self.options.b_sat)
        self.sat_gap = 20.0 * np.abs(self.g0)  # saturated iron as an air gap [m]
        self.gap_stop = np.minimum(self.gap_min, self.gap_max)  # smallest reachable gap [m]
        self._plant_arrays = None

    @property
    def arrays(self):
        """
        Return the immutable ``PlantArrays`` the compiled kernels take, built on first use.

        A user of the rig's constants alone (the metrics of a bag) starts no compiled code.
        """
        if self._plant_arrays is None:
            self._plant_arrays = self._arrays()
        return self._plant_arrays

    def _arrays(self):
        """Build the immutable ``PlantArrays`` the compiled kernels take."""
        a, lim = K.contact_rows(self.J, self.g0, self.gap_min, self.gap_max)
        f = np.ascontiguousarray
        ball = getattr(self, 'ball_constants', (0.0, 0.0))
        coil = np.array([self.g0, self.gap_stop, self.R, self.N, 1.0 / self.N, self.area,
                         1.0 / self.area, 1.0 / (MU0 * self.N), 1.0 / (MU0 * self.area),
                         self.g_iron, self.sat_gap], dtype=float)
        model = np.array([self.COIL_MODEL, self.b_sat, ball[0], ball[1],
                          float(self.options.unidirectional)])
        return K.PlantArrays(
            coil=coil, model=model, J=f(self.J, dtype=float), J_pinv=f(self.J_pinv),
            g0=f(self.g0, dtype=float), M=f(self.M, dtype=float), Minv=f(self.Minv),
            gravity=f(self.gravity, dtype=float),
            gyro=f(self.gyroscopic_matrix(), dtype=float), R=f(self.R, dtype=float),
            contact_a=a, contact_lim=lim, unidirectional=bool(self.options.unidirectional),
            touchdown=bool(self.options.touchdown),
            restitution=float(self.options.restitution))

    # -- names -----------------------------------------------------------------------------
    @property
    def state_names(self):
        """Names of the state entries in layout order."""
        return (list(self.DOFS) + [d + '_dot' for d in self.DOFS]
                + ['phi_' + c for c in self.COILS])

    def split(self, x):
        """Return views ``(q, qdot, phi)`` of a state vector."""
        n = self.ndof
        return x[:n], x[n:2 * n], x[2 * n:]

    # -- coils (compiled maps of ``kernels``, vectorized over the coils) ---------------------
    def current(self, g, phi):
        """
        Coil currents [A] from gaps [m] and fluxes [Wb], shape (ncoil,).

        Ampere's law ``i = R(g) phi / N`` (Baloh et al. Sec. 2) with soft core saturation
        when ``b_sat`` is set (see ``kernels.coil_current``); the ball's ``N phi / L(x)``.
        """
        return _coil_map(K.currents, self.arrays, g, phi)

    def flux_from_current(self, g, i):
        """Coil fluxes [Wb] from gaps [m] and currents [A], unsaturated (Baloh et al. (24))."""
        return _coil_map(K.fluxes, self.arrays, g, i)

    def force(self, g, phi):
        """Attractive coil forces [N] (>= 0), ``phi^2 / (mu0 A)`` (Baloh et al. (5))."""
        return _coil_map(K.forces, self.arrays, g, phi)

    def inductance(self, g):
        """Small-signal coil inductances [H], ``N^2 / R(g)`` (ball: ``L + 2C/x``)."""
        return _coil_map(K.inductances, self.arrays, g, np.zeros(self.ncoil))

    def electrical_rate(self):
        """
        Bound on the coil dynamics' rate ``R / L_min`` [1/s] (largest gap, saturated iron).

        The stepper takes enough RK4 sub-steps to stay stable against it.
        """
        g = np.maximum(self.gap_max, self.gap_min)
        inductance = self.inductance(g)
        if self.b_sat > 0.0:
            inductance = inductance * (2.0 * g + self.g_iron) / (
                2.0 * g + self.g_iron + self.sat_gap)
        return float(np.max(self.R / inductance))

    # -- capacities: the physical bounds of what the rig's magnets can do --------------------
    def flux_capacity(self):
        """Flux of each coil at ``B_CEILING`` over its pole area [Wb], shape (ncoil,)."""
        return B_CEILING * np.asarray(self.area, dtype=float)

    def force_capacity(self):
        """
        Return the largest magnetic force on each DOF [N or N m], shape (ndof,).

        Every coil at ``B_CEILING`` pulling (``phi^2 / (mu0 A)``, Baloh et al. (5)), mapped
        onto the DOFs through the gap Jacobian: ``|J|^T F``.
        """
        phi = self.flux_capacity()
        return np.abs(self.J).T @ (phi * phi / (MU0 * np.asarray(self.area, dtype=float)))

    def current_capacity(self):
        """
        Return the current of each coil at ``B_CEILING`` across its widest gap [A], (ncoil,).

        No coil of the rig carries more while its iron can still make flux; the rig's own
        current map (saturation included when ``b_sat`` is set).
        """
        widest = np.maximum(self.gap_max, self.gap_min)
        return np.abs(self.current(widest, self.flux_capacity()))

    # -- mechanics -------------------------------------------------------------------------
    def gaps(self, q):
        """Air gap of each coil [m], ``g = g0 + J q``, shape (ncoil,)."""
        return self.g0 + self.J @ q

    def gap_rates(self, qdot):
        """Rate of each air gap [m/s], shape (ncoil,)."""
        return self.J @ qdot

    def dofs_from_gaps(self, g):
        """Least-squares DOF positions from measured gaps, shape (ndof,)."""
        return self.J_pinv @ (np.asarray(g) - self.g0)

    def generalized_force(self, f):
        """Generalized magnetic force ``-J^T F`` on the DOFs [N or N m], shape (ndof,)."""
        return -self.J.T @ f

    def gyroscopic_matrix(self):
        """Gyroscopic matrix per unit rotor speed [kg m^2], shape (ndof, ndof); zero here."""
        return np.zeros((self.ndof, self.ndof))

    def wrench_to_generalized(self, force, torque):
        """
        Map an external wrench in the rig frame to generalized forces on the DOFs.

        Parameters
        ----------
        force : array_like, shape (3,)
            Force [N] along x, y, z.
        torque : array_like, shape (3,)
            Torque [N m] about x, y, z.

        Returns
        -------
        ndarray, shape (ndof,)

        """
        raise NotImplementedError

    def wrench_map(self):
        """
        Return the linear map of ``wrench_to_generalized``, shape (ndof, 6).

        Columns: force x, y, z [N], torque x, y, z [N m]; for a table of wrenches at once.
        """
        unit = np.eye(6)
        return np.array([self.wrench_to_generalized(w[:3], w[3:]) for w in unit]).T

    def rhs(self, t, x, v, d, speed=None, frozen=False):
        """
        State derivative ``f(t, x, v, d)`` (the compiled ``kernels.rhs``).

        Parameters
        ----------
        t : float
            Time [s] (the rigs are time invariant).
        x : ndarray, shape (nx,)
            State.
        v : ndarray, shape (ncoil,)
            Coil voltages [V].
        d : ndarray, shape (ndof,)
            Generalized disturbance [N or N m].
        speed : float, optional
            Rotor speed [rad/s] (operating point; the rig's nominal speed by default).
        frozen : bool
            Ideal-force actuator: the fluxes are held.

        Returns
        -------
        ndarray, shape (nx,)

        """
        out = np.empty(self.nx)
        K.rhs(self.arrays, self.rotor_speed if speed is None else float(speed), bool(frozen),
              np.asarray(x, dtype=float), np.asarray(v, dtype=float),
              np.asarray(d, dtype=float), out, np.empty(self.ndof))
        return out

    def constrain(self, x):
        """
        Apply the backup bearing (an impact in the mass-matrix metric, ``kernels.constrain``).

        Returns
        -------
        ndarray, shape (nx,)
            The constrained state (a copy).
        bool
            True when a limit was active.

        """
        x = np.array(x, dtype=float)
        return x, bool(K.constrain(self.arrays, x))

    # -- operating point -------------------------------------------------------------------
    def equilibrium(self):
        """
        Nominal operating point.

        Returns
        -------
        x : ndarray, shape (nx,)
            Equilibrium state.
        v : ndarray, shape (ncoil,)
            Coil voltages that hold it.

        """
        raise NotImplementedError

    def holding_voltage(self, x):
        """Voltages that keep every flux constant at state ``x``, ``v = R i`` [V]."""
        q, _, phi = self.split(x)
        return self.R * self.current(self.gaps(q), phi)

    def linearize(self, x, v, eps=1e-7):
        """
        Jacobians of ``rhs`` by central differences.

        Returns
        -------
        A : ndarray, shape (nx, nx)
        B : ndarray, shape (nx, ncoil)

        """
        d = np.zeros(self.ndof)
        A = np.zeros((self.nx, self.nx))
        B = np.zeros((self.nx, self.ncoil))
        scale_x = np.maximum(np.abs(x), self.state_scale())
        for k in range(self.nx):
            h = eps * scale_x[k]
            e = np.zeros(self.nx)
            e[k] = h
            A[:, k] = (self.rhs(0.0, x + e, v, d) - self.rhs(0.0, x - e, v, d)) / (2 * h)
        scale_v = np.maximum(np.abs(v), 1.0)
        for k in range(self.ncoil):
            h = eps * scale_v[k]
            e = np.zeros(self.ncoil)
            e[k] = h
            B[:, k] = (self.rhs(0.0, x, v + e, d) - self.rhs(0.0, x, v - e, d)) / (2 * h)
        return A, B

    def state_scale(self):
        """Typical magnitude of each state entry, for finite differences and test grids."""
        clearance = float(np.min(self.g0 - self.gap_min))
        lever = np.max(np.abs(self.J), axis=0)
        pos = clearance / lever
        phi = self.area * 0.3 * np.ones(self.ncoil)
        return np.concatenate((pos, pos * 100.0, phi))

    def initial_state(self, options=None):
        """
        State at rest (or as ``options`` say), shape (nx,).

        Parameters
        ----------
        options : PlantParams, optional
            ``initial_position``, ``initial_velocity`` and ``initial_flux`` (empty = zero, or
            the equilibrium with ``start_at_equilibrium``).

        """
        options = options or self.options
        x = self.equilibrium()[0] if options.start_at_equilibrium else np.zeros(self.nx)
        for name, k, count in (('initial_position', 0, self.ndof),
                               ('initial_velocity', self.ndof, self.ndof),
                               ('initial_flux', 2 * self.ndof, self.ncoil)):
            values = getattr(options, name)
            if values:
                if len(values) != count:
                    raise ValueError(f'{name}: expected {count} values (one per '
                                     f'{"coil" if name == "initial_flux" else "DOF"}), got '
                                     f'{len(values)}')
                x[k:k + count] = values
        return x

    def clearance_box(self):
        """Per-DOF half range that keeps every gap within its limits [m or rad]."""
        lever = np.max(np.abs(self.J), axis=0)
        return float(np.min(self.g0 - self.gap_min)) / lever
