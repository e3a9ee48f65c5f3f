"""
Run a sensitivity measurement on a scenario in process, or evaluate a recording.

The scenario is measured from its operating point: the plant starts at equilibrium (the
scenario's initial state cleared); the scenario's own force disturbance and its scripted
reference (the setpoint step, the exponential approach) are off (each would be a second
input: a reference still moving while a line is measured lands in its bin); the law and its
setpoint stay the scenario's. Vi is what the controller sees, the DOF positions from the
measured gaps ``J^+ (g - g0)`` (the gaps carry the injection, the sensor noise and the
resolution); the excitation E is the ``sensor_injection`` record; ``V0 = Vi - E``.
"""

import copy

import numpy as np

from . import estimation as est
from .excitation import make_plan
from ..bag import topics as T

BASE_OVERRIDES = ('plant.start_at_equilibrium:=true', 'plant.initial_position:=[]',
                  'plant.initial_velocity:=[]', 'plant.initial_flux:=[]',
                  'disturbance.kind:=none', 'controller.setpoint_step:=[]',
                  'controller.decay_amplitude:=[]')


def overridden(scenario, overrides):
    """Return a copy of ``scenario`` with ``overrides`` applied (the original unchanged)."""
    return copy.deepcopy(scenario).override(list(overrides))


def signals(rec, dof_index, plant=None):
    """
    Excitation E and controller input Vi of one DOF from a recording.

    Parameters
    ----------
    rec : Recording
        Simulated or read from a bag (``sensor_injection`` and ``sensors``).
    dof_index : int or None
        DOF index (None: every DOF).
    plant : Plant, optional
        The rig (for ``J^+`` and ``g0``); the recording's by default.

    Returns
    -------
    (ndarray, ndarray)
        E and Vi, shape (n,) [m or rad] (shape (n, nd) for every DOF).

    """
    plant = plant or rec.plant
    inj = rec.joint(T.SENSOR_INJECTION)
    sensors = rec.joint(T.SENSORS)
    if inj is None or sensors is None:
        raise ValueError('the recording has no sensor_injection or no sensors topic')
    stamps = np.asarray(sensors.stamp_ns)
    # one injection per sensor sample, matched by header stamp (a node may publish a stamp
    # twice: the last one counts); a sample without one had no injection
    order = np.argsort(np.asarray(inj.stamp_ns), kind='stable')
    inj_stamps, inj_values = np.asarray(inj.stamp_ns)[order], inj.position[order]
    last = np.r_[inj_stamps[1:] != inj_stamps[:-1], True] if inj_stamps.size else order > 0
    inj_stamps, inj_values = inj_stamps[last], inj_values[last]
    which = range(plant.ndof) if dof_index is None else [dof_index]
    e = np.zeros((stamps.size, len(which)))
    if inj_stamps.size:
        where = np.minimum(np.searchsorted(inj_stamps, stamps), inj_stamps.size - 1)
        found = inj_stamps[where] == stamps
        for k, j in enumerate(which):
            column = inj.names.index(plant.DOFS[j]) if plant.DOFS[j] in inj.names else j
            e[found, k] = inj_values[where[found], column]
    gaps = sensors.position
    known = set(plant.COILS) <= set(sensors.names)
    cols = [sensors.names.index(c) for c in plant.COILS] if known else list(range(plant.ncoil))
    q = (gaps[:, cols] - plant.g0) @ plant.J_pinv.T
    if dof_index is None:
        return e, q
    return e[:, 0], q[:, dof_index]


def evaluate(plan, e, vi, dof, band=None, limits=est.ZONE_LIMITS,
             min_coherence=est.MIN_COHERENCE):
    """
    Estimate Gs of one DOF from E and Vi by the plan's method; ``estimation.summarize``.

    Parameters
    ----------
    plan : Plan
        What was injected and which samples to evaluate.
    e, vi : ndarray, shape (n,)
        Excitation and controller input.
    dof : str
        DOF name.
    band : (float, float), optional
        Reported band [Hz] (all lines by default).
    limits : tuple of float
        Zone boundaries.
    min_coherence : float
        Coherence threshold of a retained line.

    Returns
    -------
    dict

    """
    if plan.signal == 'stepped_sine':
        lines = est.line_estimates(e, vi, plan.windows)
        f, gs, coh = plan.frequencies, lines['vi'] / lines['e'], lines['coherence']
        distortion = lines['distortion']
    else:
        f, (h,), (coh,), s_ee = est.h1_estimates(e[plan.start:plan.samples],
                                                 [vi[plan.start:plan.samples]], plan.rate_hz,
                                                 plan.nperseg, plan.periodic)
        gs = h
        if plan.periodic:  # only the excited lines
            pick = np.isin(np.round(f / (plan.rate_hz / plan.nperseg)),
                           np.round(plan.frequencies / (plan.rate_hz / plan.nperseg)))
        else:
            pick = s_ee > 1e-6 * np.max(s_ee)
        f, gs, coh = f[pick], gs[pick], coh[pick]
        distortion = None
    if band is not None:
        inside = (f >= band[0] * (1 - 1e-9)) & (f <= band[1] * (1 + 1e-9))
        f, gs, coh = f[inside], gs[inside], coh[inside]
        if distortion is not None:
            distortion = distortion[inside]
    keep = coh >= min_coherence
    extra = {'distortion_max': (float(np.max(distortion[keep])) if distortion is not None
                                and keep.any() else None)}
    return est.summarize(dof, f, gs, coh, limits, min_coherence, extra)


def run_plan(scenario, plan, dof_index, extra=()):
    """
    Simulate one plan on one DOF of a scenario in process.

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario (its overrides applied).
    plan : Plan
        Excitation.
    dof_index : int
        Excited DOF.
    extra : sequence of str
        More overrides.

    Returns
    -------
    Recording

    """
    from ..simulation import simulate
    sc = overridden(scenario, list(BASE_OVERRIDES) + list(plan.overrides)
                    + [f'disturbance.injection_dof:={dof_index}'] + list(extra))
    return simulate(sc, plan.duration, plan.events)


def measure(scenario, dof_index, signal='stepped_sine', band=(1.0, 100.0), amplitude=1e-6,
            resolution=None, limits=est.ZONE_LIMITS, check_linearity=True, recording=False,
            **options):
    """
    Measure the sensitivity of one DOF of a scenario in process.

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario.
    dof_index : int
        DOF to excite.
    signal : str
        ``stepped_sine``, ``multisine`` or ``chirp``.
    band : (float, float)
        Band [Hz].
    amplitude : float
        Excitation amplitude [m or rad].
    resolution : float, optional
        Line spacing [Hz] (``excitation.make_plan``).
    limits : tuple of float
        Zone boundaries.
    check_linearity : bool
        Repeat at half the amplitude and report the largest |Gs| difference [dB] over the
        lines retained in both (``linearity_db``).
    recording : bool
        Return the recording of the measurement too.
    **options
        Passed to the plan (e.g. ``lines``, ``periods``).

    Returns
    -------
    dict
        ``estimation.summarize`` of the DOF, plus ``linearity_db``, ``amplitude``, ``signal``
        (and the Recording, with ``recording``).

    """
    from ..plants import make_plant
    plant = make_plant(scenario.model(), scenario.rig('plant'))
    dof = plant.DOFS[dof_index]
    plan = make_plan(signal, scenario.rate_hz(), band, amplitude, resolution, **options)
    rec = run_plan(scenario, plan, dof_index)
    e, vi = signals(rec, dof_index, plant)
    result = evaluate(plan, e, vi, dof, band, limits)
    result.update(signal=signal, amplitude=amplitude, linearity_db=None)
    if check_linearity:
        half = make_plan(signal, scenario.rate_hz(), band, 0.5 * amplitude, resolution,
                         **options)
        e2, vi2 = signals(run_plan(scenario, half, dof_index), dof_index, plant)
        other = evaluate(half, e2, vi2, dof, band, limits)
        common, a, b = np.intersect1d(np.round(result['frequency_hz'], 9),
                                      np.round(other['frequency_hz'], 9),
                                      return_indices=True)
        if common.size:
            diff = (np.array(result['sensitivity_db'])[a]
                    - np.array(other['sensitivity_db'])[b])
            result['linearity_db'] = float(np.max(np.abs(diff)))
    return (result, rec) if recording else result
