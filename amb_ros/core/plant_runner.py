"""
The plant side of the loop, shared by the plant node and the in-process simulator.

One sample: ``sample()`` reads the sensors and the truth at step k; ``advance(command,
wrench)`` integrates to k+1 with the command held (after the amplifier: limit, chopper or
ideal force; optionally one sample late) and the disturbance held. Both are thin wrappers of
the compiled ``plant_outputs`` and ``advance`` kernels, which ``amb sim``'s compiled loop calls
too. Parameter changes (realism options, the rotor speed) are prepared, then applied at the top
of the next sample; the plant object itself stays immutable (a new option set builds new
arrays), and the rotor speed is passed to the kernels as the operating point.
"""

import numpy as np

from .changes import Staged
from .integrator import RESCUED, WORK_ROWS, chopper_segments, work_buffer, zoh_step
from .jit import inline
from .params import ParameterError
from .plants.base import PlantParams
from .plants.kernels import G0, GAP_STOP, INV_MU0_AREA, force_of
from .sensors import SensorModel

AMPLIFIERS = ('linear', 'chopper', 'ideal_force')  # codes 0, 1, 2 of the kernels
#: Largest voltage a linear amplifier applies when ``v_max`` is 0 ("unlimited") [V]: the
#: largest amplifier limit the parameters admit (the range of ``v_max``).
V_PHYSICAL = 1e5
#: Largest coil force the ideal-force actuator applies [N] (the range of ``output_limit``).
F_PHYSICAL = 1e7


@inline
def plant_outputs(pa, x, force, q_force):
    """Truth of state ``x``: coil forces [N] (nc,) and net magnetic generalized force (nd,)."""
    nd = q_force.size
    J, coil, model = pa.J, pa.coil, pa.model
    for j in range(nd):
        q_force[j] = 0.0
    for c in range(force.size):
        g = coil[G0, c]
        for j in range(nd):
            g += J[c, j] * x[j]
        force[c] = force_of(coil, model, c, max(g, coil[GAP_STOP, c]), x[2 * nd + c])
        for j in range(nd):
            q_force[j] -= J[c, j] * force[c]  # -J^T F


@inline
def advance(pa, speed, amplifier, v_max, delay, x, command, pending, d, dt, steps, volts,
            fractions, work):
    """
    Integrate ``x`` in place over one sample behind the amplifier.

    Parameters
    ----------
    pa : PlantArrays
        The rig.
    speed : float
        Rotor speed [rad/s].
    amplifier : int
        0 linear (clipped to ``+/- v_max`` when > 0), 1 chopper fed by ``v_max`` (Mouille &
        Lottin Fig. 4), 2 ideal force (the command is the coil force [N], held exactly).
    v_max : float
        Amplifier limit / chopper supply [V].
    delay : bool
        Computation delay: apply the command of the previous sample (``pending``, swapped).
    x : ndarray, shape (nx,)
        State, advanced in place.
    command : ndarray, shape (nc,)
        Commanded voltages [V] (forces [N] for the ideal actuator).
    pending : ndarray, shape (nc,)
        The delayed command (updated when ``delay``).
    d : ndarray, shape (nd,)
        Generalized disturbance [N or N m].
    dt : float
        Sample period [s].
    steps : int
        RK4 sub-steps per sample.
    volts, fractions : ndarray, shape (nc + 1, nc), (nc + 1,)
        Segment buffers.
    work : ndarray, shape (WORK_ROWS, >= max(nx, nc))
        Scratch (``integrator.work_buffer``).

    Returns
    -------
    touched : int
        0; ``integrator.TOUCHED``: the rotor touched the backup bearing;
        ``integrator.RESCUED``: a sub-step was not sound and was sub-stepped or replaced by
        the safe action (see ``integrator``).
    saturated : bool
        The amplifier limited the command (``v_max``, or ``V_PHYSICAL`` / ``F_PHYSICAL``
        when unlimited), or the command was not finite (then 0 is applied).
    trials : int
        RK4 steps taken (bounded: ``integrator.max_trials``).

    """
    nc = command.size
    nd = d.size
    applied = work[WORK_ROWS - 1, :nc]
    applied[:] = command
    if delay:
        for c in range(nc):
            applied[c], pending[c] = pending[c], command[c]
    saturated = False
    for c in range(nc):
        if not np.isfinite(applied[c]):  # never integrate a non-finite input: 0 V / 0 N
            applied[c] = 0.0
            saturated = True
    frozen = amplifier == 2
    if frozen:
        coil = pa.coil
        for c in range(nc):  # the flux that gives the force: F = phi^2 / (mu0 A), Baloh (5)
            f = applied[c]
            if f > F_PHYSICAL:
                f = F_PHYSICAL
                saturated = True
            x[2 * nd + c] = np.sqrt(max(f, 0.0) / coil[INV_MU0_AREA, c])
        volts[0, :] = 0.0
        fractions[0] = 1.0
        fractions[1:] = 0.0
    elif amplifier == 1:
        duty = chopper_segments(applied, v_max, volts, fractions)
        for c in range(nc):
            if duty[c] >= 1.0 and applied[c] > v_max:
                saturated = True
    else:
        limit = v_max if v_max > 0.0 else V_PHYSICAL
        for c in range(nc):
            v = applied[c]
            if abs(v) > limit:
                v = limit if v > 0.0 else -limit
                saturated = True
            volts[0, c] = v
        fractions[0] = 1.0
        fractions[1:] = 0.0
    touched, trials = zoh_step(pa, speed, frozen, x, volts, fractions, d, dt, steps, work)
    return touched, saturated, trials


class PlantRunner(Staged):
    """
    Integrate one rig sample by sample.

    Parameters
    ----------
    plant : Plant
        The rig (its ``options`` are the plant parameters).
    rate_hz : float
        Control rate [Hz]; the stamp period is ``round(1e9 / rate_hz)`` ns.

    """

    def __init__(self, plant, rate_hz):
        super().__init__()
        self.period_ns = int(round(1e9 / rate_hz))
        self.dt = self.period_ns * 1e-9
        self.speed = float(plant.rotor_speed)  # operating point [rad/s]
        self.x = plant.initial_state()
        self.k = 0
        self.pending_command = np.zeros(plant.ncoil)
        self.touchdown = False
        self.saturated = False
        self.rescued = False      # the last sample needed a rescued sub-step (integrator)
        self.rescues = 0
        self.trials = 0           # RK4 steps of the last sample (integrator.max_trials)
        self.injection = np.zeros(plant.ndof)
        self.sensors = SensorModel(plant, plant.options)
        self._use(plant)
        nc = plant.ncoil
        self.volts, self.fractions = np.zeros((nc + 1, nc)), np.zeros(nc + 1)
        self.work = work_buffer(plant.nx, nc)

    def _check(self, plant):
        """Refuse options that the rig at this rate cannot run with (ParameterError)."""
        o = plant.options
        if o.amplifier == 'chopper' and o.v_max <= 0.0:
            raise ParameterError('the chopper amplifier needs the supply voltage v_max > 0')
        if o.watchdog_ms * 1e-3 < 2.0 * self.dt:
            raise ParameterError(f'watchdog_ms {o.watchdog_ms:g} ms is shorter than two samples '
                                 f'({2e3 * self.dt:g} ms at this rate)')
        try:
            plant.initial_state(o)
        except ValueError as err:
            raise ParameterError(f'initial_position/velocity/flux: {err}') from None

    def _use(self, plant):
        self._check(plant)
        o = plant.options
        self.plant = plant
        self.options = o
        self.steps = max(int(o.substeps), int(np.ceil(self.dt * plant.electrical_rate() / 2.0)))
        self.amplifier = AMPLIFIERS.index(o.amplifier)
        self.sensors.configure(o)

    # -- runtime changes -------------------------------------------------------------------
    def _prepare(self, changes):
        """Validate realism options and ``rig.rotor_speed`` (other rig constants are fixed)."""
        speed = changes.pop('rig.rotor_speed', None)
        rig = [k for k in changes if k.startswith('rig.')]
        if rig:
            raise ParameterError(f'rig constants are read-only (only rig.rotor_speed): '
                                 f'{", ".join(rig)}')
        unknown = [k for k in changes if k not in PlantParams.__dataclass_fields__]
        if unknown:
            raise ParameterError(f'unknown plant parameter(s) {", ".join(unknown)}')
        plant = None
        if changes:
            options = self.options.replace(**changes)
            plant = type(self.plant)(self.plant.rig, options)
            self._check(plant)  # valid alone, but for this rig and rate?
            self.options.check_tightening(options)
        if speed is not None:
            self.plant.Rig.from_dict({**self.plant.rig.as_dict(), 'rotor_speed': speed})
            speed = float(speed)
        return plant, speed

    def _apply(self, prepared):
        plant, speed = prepared
        if plant is not None:
            self._use(plant)
        if speed is not None:
            self.speed = speed

    # -- one sample ------------------------------------------------------------------------
    @property
    def stamp_ns(self):
        """Stamp of the present sample k [ns]."""
        return self.k * self.period_ns

    def sample(self):
        """
        Sensor sample and truth at step k (pending changes are applied first).

        Returns
        -------
        Measurement
        dict
            ``q``, ``qd``, ``Q`` (net magnetic generalized force) per DOF, ``flux`` and
            ``force`` per coil.

        """
        self.apply_pending()
        plant = self.plant
        meas = self.sensors.measure(self.stamp_ns, self.x, self.injection)
        n = plant.ndof
        force, q_force = np.empty(plant.ncoil), np.empty(n)
        plant_outputs(plant.arrays, self.x, force, q_force)
        truth = {'q': self.x[:n].copy(), 'qd': self.x[n:2 * n].copy(), 'Q': q_force,
                 'flux': self.x[2 * n:].copy(), 'force': force}
        return meas, truth

    def advance(self, command, wrench=None):
        """
        Integrate from sample k to k+1.

        Parameters
        ----------
        command : ndarray, shape (ncoil,) or None
            Coil voltages [V] (coil forces [N] for ``ideal_force``); None applies the safe
            action (amplifiers off: 0 V, the coils free-wheel through R).
        wrench : tuple of ndarray, optional
            External ``(force, torque)`` in the rig frame [N], [N m].

        """
        plant = self.plant
        command = (np.zeros(plant.ncoil) if command is None
                   else np.asarray(command, dtype=float))
        d = (plant.wrench_to_generalized(*wrench) if wrench is not None
             else np.zeros(plant.ndof))
        o = self.options
        code, self.saturated, self.trials = advance(
            plant.arrays, self.speed, self.amplifier, float(o.v_max),
            bool(o.computation_delay), self.x, command, self.pending_command,
            np.asarray(d, dtype=float), self.dt, self.steps, self.volts, self.fractions,
            self.work)
        self.touchdown = code > 0
        self.rescued = code >= RESCUED
        self.rescues += int(self.rescued)
        self.k += 1
