"""
Fixed-step Runge-Kutta integration with the input held over the sample (zero-order hold).

The stepper is its own object over a pure ``rk4_step`` kernel (the split of scipy's ``_ivp``),
so the simulator and the plant node step the same way; ``solve_ivp`` is used only in tests.
"""

import numpy as np


def rk4_step(rhs, t, x, h):
    """
    Advance ``x`` by one classical fourth-order Runge-Kutta step.

    Parameters
    ----------
    rhs : callable
        ``rhs(t, x) -> xdot`` with the input already bound (held constant).
    t : float
        Time at the start of the step [s].
    x : ndarray, shape (n,)
        State at ``t``.
    h : float
        Step length [s].

    Returns
    -------
    ndarray, shape (n,)
        State at ``t + h``.

    """
    k1 = rhs(t, x)
    k2 = rhs(t + 0.5 * h, x + 0.5 * h * k1)
    k3 = rhs(t + 0.5 * h, x + 0.5 * h * k2)
    k4 = rhs(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class ZohStepper:
    """
    Integrate a plant over one control sample with its input held (ZOH), in sub-steps.

    Parameters
    ----------
    plant : Plant
        Model with ``rhs(t, x, v, d)`` and ``constrain(x)`` (touchdown).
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
        self.refresh()

    def refresh(self):
        """Recompute the sub-step count (after a change of the plant's saturation)."""
        stiff = int(np.ceil(self.dt * self.plant.electrical_rate() / 2.0))
        self.steps = max(self.substeps, stiff)

    def step(self, t, x, segments, d):
        """
        Integrate from ``t`` over one sample.

        Parameters
        ----------
        t : float
            Sample time [s].
        x : ndarray, shape (n,)
            Plant state at ``t``.
        segments : list of (float, ndarray)
            Piecewise-constant coil voltages over the sample as ``(fraction, v)`` pairs whose
            fractions add up to 1 (a chopper switches inside the sample; a linear amplifier
            gives one segment).
        d : ndarray, shape (ndof,)
            Generalized disturbance force held over the sample [N or N m].

        Returns
        -------
        ndarray, shape (n,)
            State at ``t + dt``.
        bool
            True when the rotor touched the backup bearing during the sample.

        """
        plant = self.plant
        touched = False
        t0 = t
        for fraction, v in segments:
            span = fraction * self.dt
            if span <= 0.0:
                continue
            n = max(1, int(round(self.steps * fraction)))
            h = span / n

            def rhs(tt, xx, v=v):
                return plant.rhs(tt, xx, v, d)

            for _ in range(n):
                x = rk4_step(rhs, t0, x, h)
                x, hit = plant.constrain(x)
                touched = touched or hit
                t0 += h
        return x, touched


def single_segment(v):
    """Return the segment list of a voltage held over the whole sample."""
    return [(1.0, np.asarray(v, dtype=float))]
