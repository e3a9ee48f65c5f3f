"""
Coil drives between the commanded voltage and the coil: linear, chopper, ideal force.

- ``linear``: the voltage is held over the sample, clipped to ``+/- v_max`` when set.
- ``chopper``: a one-quadrant chopper switching at the sample rate, Mouille & Lottin Fig. 4:
  the command is the mean voltage ``gamma U``; the coil sees the supply U for ``gamma Te`` and
  0 V (free-wheeling) for the rest of the sample.
- ``ideal_force``: the paper's perfect actuator; the command is the coil force [N] and the
  force is held exactly over the sample.
"""

import numpy as np


def clip_voltage(v, v_max):
    """Clip ``v`` to the supply ``+/- v_max`` (no limit when ``v_max`` is 0); return (v, hit)."""
    if v_max <= 0.0:
        return v, False
    clipped = np.clip(v, -v_max, v_max)
    return clipped, bool(np.any(clipped != v))


def chopper_segments(v_mean, supply):
    """
    Piecewise-constant coil voltages of a chopper cycle that gives ``v_mean`` on average.

    Parameters
    ----------
    v_mean : ndarray, shape (ncoil,)
        Commanded mean voltages [V]; the duty ratio is ``clip(v_mean / supply, 0, 1)``.
    supply : float
        Supply voltage U [V].

    Returns
    -------
    list of (float, ndarray)
        ``(fraction of the sample, voltages)`` segments in time order.
    ndarray, shape (ncoil,)
        Duty ratios.

    """
    duty = np.clip(np.asarray(v_mean, dtype=float) / supply, 0.0, 1.0)
    edges = np.unique(np.concatenate(([0.0, 1.0], duty)))
    segments = []
    for a, b in zip(edges[:-1], edges[1:]):
        on = duty > 0.5 * (a + b)
        segments.append((b - a, np.where(on, supply, 0.0)))
    return segments, duty
