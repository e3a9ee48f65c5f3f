"""
Compliance of the running loop: disturbance force in, rotor displacement out.

The same plans and estimators as the sensitivity, with the excitation on the disturbance
node's force (or torque) channel that acts on the DOF alone, instead of the sensor summing
point: ``C = q / F`` [m/N or rad/(N m)], the response of the bearing to a force on the rotor,
and its inverse, the dynamic stiffness ``|F / q|``. The displacement is what the sensors
measure (``J^+ (g - g0)``), the force the generalized force the recorded wrench applies to
that DOF (``Plant.wrench_map``). Above the loop's bandwidth the controller no longer acts and
the compliance falls onto the rotor's mass line ``1 / (M w^2)``.
"""

import numpy as np

from . import estimation as est
from .excitation import make_plan
from .measurement import BASE_OVERRIDES, overridden, signals

# the injection_* parameters of a plan and the force-side parameters that replace them
_TO_FORCE = {'disturbance.injection_kind': 'disturbance.kind',
             'disturbance.injection_amplitude': 'disturbance.amplitude',
             'disturbance.injection_frequency': 'disturbance.frequency'}
CHANNELS = ('force.x', 'force.y', 'force.z', 'torque.x', 'torque.y', 'torque.z')


def force_channel(plant, dof_index):
    """
    Return the wrench channel that drives DOF ``dof_index`` alone, and its gain.

    Returns
    -------
    (str, float)
        Channel name (``force.x`` ... ``torque.z``) and the generalized force per unit of it.

    Raises
    ------
    ValueError
        No channel acts on that DOF alone.

    """
    w = plant.wrench_map()  # (ndof, 6)
    for c in np.argsort(-np.abs(w[dof_index])):
        column = w[:, c]
        others = np.delete(column, dof_index)
        if abs(column[dof_index]) > 0.0 and np.all(np.abs(others) <= 1e-12 * abs(
                column[dof_index])):
            return CHANNELS[c], float(column[dof_index])
    raise ValueError(f'no force or torque channel acts on {plant.DOFS[dof_index]} alone')


def force_plan(plan, channel):
    """Return the overrides and events of ``plan`` moved from the sensor injection to a force."""
    def move(text):
        name, value = text.split(':=', 1)
        return f'{_TO_FORCE.get(name, name)}:={value}'
    overrides = [move(o) for o in plan.overrides]
    overrides += ['disturbance.injection_kind:=none', f'disturbance.channel:={channel}']
    return overrides, [(when, move(change)) for when, change in plan.events]


def measure_compliance(scenario, dof_index, signal='stepped_sine', band=(1.0, 100.0),
                       amplitude=1.0, resolution=None, min_coherence=est.MIN_COHERENCE,
                       **options):
    """
    Measure the compliance of one DOF of a scenario in process.

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario (measured from its operating point, as the sensitivity).
    dof_index : int
        DOF to excite.
    signal : str
        ``stepped_sine`` or ``chirp``.
    band : (float, float)
        Band [Hz].
    amplitude : float
        Force amplitude on the channel [N or N m].
    resolution : float, optional
        Line spacing [Hz] (``excitation.make_plan``).
    min_coherence : float
        Lines below it are dropped (and listed).
    **options
        Passed to the plan.

    Returns
    -------
    dict
        ``dof, channel, frequency_hz, compliance_db`` (20 log10 of |C| in m/N or rad/(N m)),
        ``compliance_phase_deg, dynamic_stiffness`` (|F / q|), ``coherence,
        peak_compliance_db, peak_frequency_hz, dropped_hz``.

    """
    from ..plants import make_plant
    from ..simulation import simulate
    if signal not in ('stepped_sine', 'chirp'):
        raise ValueError(f'compliance: signal {signal!r} not supported (stepped_sine, chirp)')
    plant = make_plant(scenario.model(), scenario.rig('plant'))
    channel, gain = force_channel(plant, dof_index)
    plan = make_plan(signal, scenario.rate_hz(), band, amplitude, resolution, **options)
    overrides, events = force_plan(plan, channel)
    rec = simulate(overridden(scenario, list(BASE_OVERRIDES) + overrides), plan.duration,
                   events)
    force = rec['wrench'][:, CHANNELS.index(channel)] * gain  # generalized force on the DOF
    q = signals(rec, dof_index, plant)[1]
    if plan.signal == 'stepped_sine':
        lines = est.line_estimates(force, q, plan.windows)
        f, c, coherence = plan.frequencies, lines['vi'] / lines['e'], lines['coherence']
    else:
        f, (c,), (coherence,), s_ff = est.h1_estimates(force[plan.start:plan.samples],
                                                       [q[plan.start:plan.samples]],
                                                       plan.rate_hz, plan.nperseg)
        pick = s_ff > 1e-6 * np.max(s_ff)
        f, c, coherence = f[pick], c[pick], coherence[pick]
    inside = (f >= band[0] * (1 - 1e-9)) & (f <= band[1] * (1 + 1e-9))
    keep = inside & (coherence >= min_coherence) & np.isfinite(c)
    dropped = f[inside & ~keep]
    f, c, coherence = f[keep], c[keep], coherence[keep]
    db = 20.0 * np.log10(np.abs(c))
    peak = int(np.argmax(db)) if db.size else None
    return {'dof': plant.DOFS[dof_index], 'channel': channel,
            'frequency_hz': f.tolist(), 'compliance_db': db.tolist(),
            'compliance_phase_deg': np.degrees(np.angle(c)).tolist(),
            'dynamic_stiffness': (1.0 / np.abs(c)).tolist(), 'coherence': coherence.tolist(),
            'peak_compliance_db': float(db[peak]) if peak is not None else None,
            'peak_frequency_hz': float(f[peak]) if peak is not None else None,
            'dropped_hz': dropped.tolist(), 'signal': signal, 'amplitude': amplitude}
