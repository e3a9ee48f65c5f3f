"""
Fixed-step Runge-Kutta integration with the input held over the sample (zero-order hold).

The stepper is a thin object over compiled kernels (the split of scipy's ``_ivp``: a public
``step()`` over a pure ``rk4_step``), so the simulator and the plant node step the same way;
``solve_ivp`` is used only in tests. A sample is a list of piecewise-constant voltage segments
(one for a linear amplifier, up to ``nc + 1`` for a chopper); each is integrated in RK4
sub-steps, and after every sub-step the backup bearing is applied (``plants.kernels.constrain``).
A unidirectional coil whose flux reaches zero inside a sub-step makes the sub-step halve
(down to ``1/4096`` of it) until the zero crossing is resolved, so the force impulse of a coil
being emptied is that of the physical flux, not of the clamped RK4 stages.

A sub-step that is not sound, whose state is not finite or whose rotor went deeper than
``DEEP_FRACTION`` of the clearance beyond a backup-bearing stop (an input or a rate so large
that the contact falls between the sub-steps), is halved too (down to ``2**-MAX_RESCUES`` of
it) and the following sub-steps grow back by doubling; a sub-step still unsound at that length
takes the safe action (the state before it, coils emptied, rotor at rest on the bearing). A
normal run never meets either, so its samples are unchanged; ``zoh_step`` reports the rescue.

The work of a sample is bounded for every finite input: beyond one trial per sub-step, a
sample may spend ``RESCUE_BUDGET`` RK4 trials on halvings and rescues; once they are spent, a
sub-step that needs another takes the safe action for its rest. So a sample takes at most
``max_trials(steps, nseg)`` RK4 steps (an input of 1e308 N included, which before sub-stepped
for ever).
"""

import numpy as np

from .jit import inline, njit
from .plants.kernels import UNIDIRECTIONAL, clamp_flux, in_contact, rhs_of, touchdown

MAX_HALVINGS = 12  # a sub-step is halved at most this often at a flux zero crossing
MAX_RESCUES = 40   # ... and this often when it is not sound (non-finite, through a stop)
DEEP_FRACTION = 0.5  # a stop passed by more than this share of the clearance is unsound
TOUCHED, RESCUED = 1, 2  # codes of zoh_step: touchdown; a sub-step rescued (implies touched)
#: RK4 trials a sample may spend beyond its sub-steps (halvings, rescues, growing back): one
#: rescue down to the shortest sub-step and back, with its zero crossings. An impact needs a
#: few (a touchdown at 10 m/s in a 100 Hz sample: about ten halvings and as many doublings).
RESCUE_BUDGET = 2 * (MAX_RESCUES + MAX_HALVINGS)


def max_trials(steps, nseg=1):
    """
    Most RK4 steps ``zoh_step`` takes over one sample.

    Parameters
    ----------
    steps : int
        RK4 sub-steps of a whole sample.
    nseg : int
        Voltage segments of the sample (a segment takes at least one sub-step).

    """
    return int(steps) + int(nseg) + RESCUE_BUDGET


@inline
def rk4_step(J, Minv, gravity, gyro, coil, model, speed, frozen, x, v, d, h, k1, k2, k3, k4, tmp,
             work):
    """
    One classical fourth-order Runge-Kutta step of length ``h`` [s] in place on ``x``.

    ``J`` ... ``model`` are the rig's arrays (see ``kernels.rhs_of``); ``k1..k4``, ``tmp``
    (nx,) and ``work`` (>= nd,) are preallocated stages (as scipy's ``rk.py`` keeps ``K``).
    Returns True when a unidirectional coil's flux, positive at the start, went below zero at a
    stage or at the end (a zero crossing inside the step).
    """
    n = x.size
    nd = d.size
    one_way = model[UNIDIRECTIONAL] > 0.0
    rhs_of(J, Minv, gravity, gyro, coil, model, speed, frozen, x, v, d, k1, work)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * h * k1[i]
    crossed = one_way and _crossed(x, tmp, nd)
    rhs_of(J, Minv, gravity, gyro, coil, model, speed, frozen, tmp, v, d, k2,
           work)
    for i in range(n):
        tmp[i] = x[i] + 0.5 * h * k2[i]
    crossed = crossed or (one_way and _crossed(x, tmp, nd))
    rhs_of(J, Minv, gravity, gyro, coil, model, speed, frozen, tmp, v, d, k3,
           work)
    for i in range(n):
        tmp[i] = x[i] + h * k3[i]
    crossed = crossed or (one_way and _crossed(x, tmp, nd))
    rhs_of(J, Minv, gravity, gyro, coil, model, speed, frozen, tmp, v, d, k4,
           work)
    for i in range(n):
        x[i] += (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return crossed or (one_way and _crossed(tmp, x, nd))


@inline
def _crossed(x0, x1, nd):
    """Tell whether a coil's flux is positive in ``x0`` and negative in ``x1``."""
    for c in range(x0.size - 2 * nd):
        if x0[2 * nd + c] > 0.0 and x1[2 * nd + c] < 0.0:
            return True
    return False


WORK_ROWS = 8  # rows of the stepper's scratch: k1..k4, stage, trial, rhs scratch, command


def work_buffer(nx, ncoil):
    """Scratch array of the stepper and ``plant_runner.advance``, shape (WORK_ROWS, n)."""
    return np.zeros((WORK_ROWS, max(nx, ncoil)))


@inline
def zoh_step(pa, speed, frozen, x, volts, fractions, d, dt, steps, work):
    """
    Integrate ``x`` in place over one sample of ``dt`` [s] with the inputs held.

    Parameters
    ----------
    pa : PlantArrays
        The rig.
    speed : float
        Rotor speed [rad/s].
    frozen : bool
        Ideal-force actuator (fluxes held).
    x : ndarray, shape (nx,)
        State, advanced in place.
    volts : ndarray, shape (nseg, nc)
        Voltages of each segment [V], in time order.
    fractions : ndarray, shape (nseg,)
        Fraction of the sample each segment lasts (adding up to 1).
    d : ndarray, shape (nd,)
        Generalized disturbance [N or N m].
    dt : float
        Sample period [s].
    steps : int
        RK4 sub-steps of a whole sample (a segment takes its share, at least one).
    work : ndarray, shape (WORK_ROWS, >= nx)
        Scratch (``work_buffer``), so a sample allocates nothing.

    Returns
    -------
    code : int
        0; ``TOUCHED`` when the rotor touched the backup bearing during the sample;
        ``RESCUED`` when a sub-step was not sound (see the module text) and was sub-stepped
        or replaced by the safe action, or the sample spent its ``RESCUE_BUDGET``.
    trials : int
        RK4 steps taken (at most ``max_trials(steps, nseg)``).

    """
    n = x.size
    k1, k2, k3, k4 = work[0, :n], work[1, :n], work[2, :n], work[3, :n]
    tmp, trial, scratch = work[4, :n], work[5, :n], work[6, :d.size]
    J, Minv, gravity, gyro, coil, model = pa.J, pa.Minv, pa.gravity, pa.gyro, pa.coil, pa.model
    contact_a, contact_lim = pa.contact_a, pa.contact_lim
    one_way, stops = pa.unidirectional, pa.touchdown
    touched = 0
    trials = 0
    spare = RESCUE_BUDGET  # trials left beyond the sub-steps themselves
    for s in range(fractions.size):
        span = fractions[s] * dt
        if span <= 0.0:
            continue
        count = max(1, int(np.round(steps * fractions[s])))
        h = span / count
        v = volts[s]
        for _ in range(count):
            remaining = h
            sub = h
            halvings = 0
            rescues = 0
            first = True  # the sub-step's own trial is not charged to the budget
            while remaining > 0.0:
                if not first:
                    if spare <= 0:  # the budget is spent: the safe action for the rest
                        _safe_state(x, d.size)
                        touched = RESCUED
                        break
                    spare -= 1
                first = False
                sub = min(sub, remaining)
                trials += 1
                trial[:] = x
                crossed = rk4_step(J, Minv, gravity, gyro, coil, model, speed, frozen, trial,
                                   v, d, sub, k1, k2, k3, k4, tmp, scratch)
                unsound = _unsound(contact_a, contact_lim, stops, trial)
                if unsound and rescues < MAX_RESCUES:
                    sub *= 0.5
                    rescues += 1
                    touched = RESCUED
                    continue
                if crossed and halvings < MAX_HALVINGS:
                    sub *= 0.5
                    halvings += 1
                    continue
                if unsound:  # still unsound at the shortest sub-step: the safe action
                    _safe_state(x, d.size)
                    trial[:] = x
                x[:] = trial
                if one_way:
                    clamp_flux(x, d.size)
                if stops and in_contact(contact_a, contact_lim, x):  # rare: the impact
                    touchdown(pa, x)
                    touched = max(touched, TOUCHED)
                remaining -= sub
                if remaining <= 1e-12 * h:
                    break
                # after a rescue the sub-steps grow back by doubling, else the rest at once
                sub = min(2.0 * sub, remaining) if rescues else remaining
                halvings = 0
                rescues = 0
    return touched, trials


@inline
def _unsound(contact_a, contact_lim, stops, x):
    """
    Tell whether a sub-step's end state ``x`` is not sound.

    Not finite anywhere, or (with the backup bearing) a stop ``a . q >= lim`` passed by more
    than ``DEEP_FRACTION`` of its clearance ``|lim|``.
    """
    for i in range(x.size):
        if not np.isfinite(x[i]):
            return True
    if stops:
        for i in range(contact_a.shape[0]):
            s = 0.0
            for j in range(contact_a.shape[1]):
                s += contact_a[i, j] * x[j]
            if s - contact_lim[i] < -DEEP_FRACTION * abs(contact_lim[i]):
                return True
    return False


@inline
def _safe_state(x, nd):
    """Take the safe action on ``x`` in place: velocities and fluxes zero, positions kept."""
    for i in range(nd, x.size):
        x[i] = 0.0


@njit
def chopper_segments(v_mean, supply, volts, fractions):
    """
    Segments of a one-quadrant chopper cycle giving ``v_mean`` on average (Mouille & Lottin).

    The coil sees the supply U for ``gamma Te`` and 0 V (free-wheeling) for the rest, with the
    duty ratio ``gamma = clip(v_mean / U, 0, 1)``; the segments run between the sorted duty
    ratios. Fills ``volts`` (nc + 1, nc) and ``fractions`` (nc + 1,) (unused ones get 0) and
    returns the duty ratios (nc,).
    """
    nc = v_mean.size
    duty = np.empty(nc)
    for c in range(nc):
        duty[c] = min(max(v_mean[c] / supply, 0.0), 1.0)
    edges = np.sort(duty)
    start = 0.0
    for s in range(nc + 1):
        end = edges[s] if s < nc else 1.0
        fractions[s] = end - start
        mid = 0.5 * (start + end)
        for c in range(nc):
            volts[s, c] = supply if duty[c] > mid else 0.0
        start = end
    return duty


class ZohStepper:
    """
    Integrate a plant over one control sample with its input held (ZOH), in sub-steps.

    Parameters
    ----------
    plant : Plant
        Model (its compiled ``arrays``).
    dt : float
        Sample period [s].
    substeps : int
        Least RK4 steps per sample; more are taken when the coil dynamics are stiff
        (``dt R / L_min > 2``, see ``Plant.electrical_rate``), since explicit RK4 is stable
        only up to ``h |lambda| ~ 2.8``.

    """

    def __init__(self, plant, dt, substeps=1):
        self.plant = plant
        self.dt = float(dt)
        self.substeps = max(1, int(substeps))
        self.steps = max(self.substeps, int(np.ceil(self.dt * plant.electrical_rate() / 2.0)))

    def step(self, t, x, segments, d, speed=None, frozen=False):
        """
        Integrate from ``t`` over one sample.

        Parameters
        ----------
        t : float
            Sample time [s] (the rigs are time invariant).
        x : ndarray, shape (n,)
            Plant state at ``t`` (not changed).
        segments : list of (float, ndarray)
            Piecewise-constant coil voltages over the sample as ``(fraction, v)`` pairs whose
            fractions add up to 1.
        d : ndarray, shape (ndof,)
            Generalized disturbance force held over the sample [N or N m].
        speed : float, optional
            Rotor speed [rad/s]; the rig's nominal speed by default.
        frozen : bool
            Ideal-force actuator: the fluxes are held.

        Returns
        -------
        ndarray, shape (n,)
            State at ``t + dt``.
        bool
            True when the rotor touched the backup bearing during the sample.

        """
        plant = self.plant
        x = np.array(x, dtype=float)
        fractions = np.array([f for f, _ in segments], dtype=float)
        volts = np.array([np.asarray(v, dtype=float) for _, v in segments]).reshape(
            len(segments), plant.ncoil)
        speed = plant.rotor_speed if speed is None else float(speed)
        touched, _trials = zoh_step(plant.arrays, speed, bool(frozen), x, volts, fractions,
                                    np.asarray(d, dtype=float), self.dt, self.steps,
                                    work_buffer(plant.nx, plant.ncoil))
        return x, bool(touched)


def single_segment(v):
    """Return the segment list of a voltage held over the whole sample."""
    return [(1.0, np.asarray(v, dtype=float))]
