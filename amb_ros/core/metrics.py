"""
Run metrics from recorded topics (definitions in the README, section "Metrics").

Each metric is a small function over arrays so it can be checked on synthetic signals with a
known answer; ``analyze`` assembles them for one bag.
"""

import numpy as np

from .bag import topics as T
from .plants import make_plant

SETTLING_BAND = 0.02


def reference_jump_index(ref, t):
    """
    Index of the last discontinuous jump of a reference, 0 if there is none.

    A jump is a one-sample change larger than 100 times the median absolute change and larger
    than 1e-12 (so a smooth exponential reference has none).
    """
    if len(ref) < 2:
        return 0
    steps = np.abs(np.diff(ref))
    typical = np.median(steps)
    jumps = np.nonzero((steps > 100.0 * typical) & (steps > 1e-12))[0]
    return int(jumps[-1] + 1) if jumps.size else 0


def settling_time(t, error, start=0, band=SETTLING_BAND):
    """
    Time from ``t[start]`` until ``|error|`` stays within ``band`` of its initial size.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time [s].
    error : ndarray, shape (n,)
        Reference minus response.
    start : int
        Index of the step (or 0 for a start from an initial offset).
    band : float
        Relative band (0.02 = 2 %) of ``|error[start]|`` (of ``max |error|`` if that is 0).

    Returns
    -------
    float or None
        [s]; 0 if the error never leaves the band, None if it has not settled by the end or the
        error is identically zero.

    """
    e = np.abs(error[start:])
    if e.size == 0:
        return None
    size = e[0] if e[0] > 0.0 else e.max()
    if size <= 0.0:
        return None
    outside = np.nonzero(e > band * size)[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == e.size - 1:
        return None
    return float(t[start + last + 1] - t[start])


def overshoot(error, start=0):
    """
    Largest excursion past the reference, relative to the initial error (0 = none).

    Returns
    -------
    float or None
        ``max(0, max(-sign(e0) e)) / |e0|``; None when ``e0`` is 0.

    """
    e = error[start:]
    if e.size == 0 or e[0] == 0.0:
        return None
    return float(max(0.0, np.max(-np.sign(e[0]) * e)) / abs(e[0]))


def rms(x):
    """Root mean square of an array (None when empty)."""
    return float(np.sqrt(np.mean(np.square(x)))) if np.size(x) else None


def net_flux_density(b, pairs, singles):
    """
    Net flux density per sample [T], shape (n,): mean over opposed pairs of ``|B_a| + |B_b|``.

    A coil without an opposite counts alone. For the beam this is ``|B1| + |B2|``, the
    quantity Baloh et al. quote (0.8 T for the 0.4 T bias).
    """
    groups = [np.abs(b[:, a]) + np.abs(b[:, c]) for a, c in pairs]
    groups += [np.abs(b[:, c]) for c in singles]
    return np.mean(groups, axis=0)


def coil_groups(plant):
    """Opposed coil pairs (rows of J negatives of each other) and unpaired coils."""
    pairs, singles, used = [], [], set()
    for a in range(plant.ncoil):
        if a in used:
            continue
        match = [c for c in range(a + 1, plant.ncoil)
                 if c not in used and np.allclose(plant.J[c], -plant.J[a])]
        if match:
            pairs.append((a, match[0]))
            used.update((a, match[0]))
        else:
            singles.append(a)
            used.add(a)
    return pairs, singles


def loop_timing(sensor_stamps, sensor_bag, voltage_stamps, voltage_bag):
    """
    Stale steps and latency from stamps and bag (receive) times.

    Sample k is stale when no voltage stamped k was received before the sensors of sample
    k + 1 were; the latency of k is the bag time of voltage k minus that of sensors k.

    Returns
    -------
    dict
        ``stale_steps``, ``stale_fraction``, ``loop_latency_us_p50``, ``loop_latency_us_p99``.

    """
    n = len(sensor_stamps)
    if n < 2:
        return {'stale_steps': 0, 'stale_fraction': 0.0, 'loop_latency_us_p50': None,
                'loop_latency_us_p99': None}
    answer = dict(zip(voltage_stamps.tolist(), voltage_bag.tolist()))
    stale = 0
    latency = []
    for k in range(n - 1):
        got = answer.get(int(sensor_stamps[k]))
        if got is None or got > sensor_bag[k + 1]:
            stale += 1
        if got is not None:
            latency.append((got - sensor_bag[k]) * 1e-3)
    out = {'stale_steps': stale, 'stale_fraction': stale / (n - 1)}
    if latency:
        out['loop_latency_us_p50'] = float(np.percentile(latency, 50))
        out['loop_latency_us_p99'] = float(np.percentile(latency, 99))
    else:
        out['loop_latency_us_p50'] = out['loop_latency_us_p99'] = None
    return out


def topic_rates(data):
    """Mean message rate of every JointState topic from its stamps [Hz]."""
    rates = {}
    for topic, series in sorted(data.joints.items()):
        if len(series) > 1 and series.stamp_ns[-1] > series.stamp_ns[0]:
            span = (series.stamp_ns[-1] - series.stamp_ns[0]) * 1e-9
            rates[topic] = (len(series) - 1) / span
    return rates


def stamp_gaps(stamps):
    """Count the samples missing from a stamp sequence (gaps over 1.5 median periods)."""
    if len(stamps) < 3:
        return 0
    steps = np.diff(stamps)
    period = np.median(steps)
    return int(np.sum(np.round(steps[steps > 1.5 * period] / period) - 1))


def _match(stamps_a, stamps_b):
    """Return the indices into a and b of the common stamps."""
    common, ia, ib = np.intersect1d(stamps_a, stamps_b, return_indices=True)
    return ia, ib


def analyze(data):
    """
    Metrics of one bag.

    Parameters
    ----------
    data : Recording
        From ``read_bag``.

    Returns
    -------
    dict
        The metrics of the README's table (None where the bag lacks the topics).

    """
    sensors = data.joint(T.SENSORS)
    out = {'bag': str(data.path), 'messages_per_topic': dict(sorted(data.counts.items())),
           'rate_per_topic_hz': topic_rates(data)}
    if data.skipped:
        out['skipped'] = list(data.skipped)
    if sensors is None or len(sensors) == 0:
        out['error'] = 'no sensors topic: nothing to analyze'
        return out
    model = data.custom.get('model') or sensors.frame_id
    plant = make_plant(model, data.custom.get('rig') or {})
    t = (sensors.stamp_ns - sensors.stamp_ns[0]) * 1e-9
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out.update(model=model, scenario=data.custom.get('scenario'),
               samples=len(sensors), duration_s=float(t[-1] + period),
               missing_samples=stamp_gaps(sensors.stamp_ns))
    out.update(_motion(data, plant, sensors, t))
    out.update(_magnetics(data, plant, sensors))
    voltage = data.joint(T.VOLTAGE)
    v_max = data.custom.get('v_max')
    if voltage is not None and len(voltage) and v_max:
        hit = np.any(np.abs(voltage.effort) >= v_max * (1.0 - 1e-9), axis=1)
        out['voltage_saturation_fraction'] = float(hit.mean())
    else:
        out['voltage_saturation_fraction'] = 0.0 if voltage is not None and v_max == 0 else None
    if voltage is not None and len(voltage):
        out.update(loop_timing(sensors.stamp_ns, sensors.bag_ns, voltage.stamp_ns,
                               voltage.bag_ns))
        if data.custom.get('timing') == 'lockstep':
            # The plant waited for every answer; the recorder's receive order across
            # publishers is not the loop's order, so no step was stale.
            out['stale_steps'], out['stale_fraction'] = 0, 0.0
        shadows = {topic.rsplit('/', 1)[-1]: series for topic, series in data.joints.items()
                   if topic.startswith('/' + T.SHADOW_PREFIX)}
        if shadows:  # what another law would have commanded, against what was commanded
            out['shadow_rms_difference'] = {}
            for law, series in sorted(shadows.items()):
                ia, ib = _match(series.stamp_ns, voltage.stamp_ns)
                out['shadow_rms_difference'][law] = rms(series.effort[ia] - voltage.effort[ib])
    return out


def _motion(data, plant, sensors, t):
    rotor = data.joint(T.TRUTH_ROTOR)
    reference = data.joint(T.REFERENCE)
    if rotor is not None and len(rotor):
        ia, ib = _match(sensors.stamp_ns, rotor.stamp_ns)
        q = rotor.position[ib]
        t = t[ia]
    else:  # a real rig: positions from the measured gaps
        q = np.array([plant.dofs_from_gaps(g) for g in sensors.position])
    if reference is not None and len(reference):
        ref = reference.position[_match(sensors.stamp_ns[:len(q)], reference.stamp_ns)[1]]
        ref = ref[:len(q)]
        q = q[:len(ref)]
        t = t[:len(ref)]
    else:
        ref = np.zeros_like(q)
    err = ref - q
    out = {'rms_error': {}, 'max_abs_error': {}, 'settling_time_per_dof_s': {},
           'overshoot_per_dof': {}}
    settle, over = [], []
    for j, name in enumerate(plant.DOFS):
        start = reference_jump_index(ref[:, j], t)
        s = settling_time(t, err[:, j], start)
        o = overshoot(err[:, j], start)
        out['rms_error'][name] = rms(err[:, j])
        out['max_abs_error'][name] = float(np.max(np.abs(err[:, j])))
        out['settling_time_per_dof_s'][name] = s
        out['overshoot_per_dof'][name] = o
        if np.max(np.abs(err[:, j])) > 0.0:
            settle.append(s)
            over.append(o)
    out['settling_time_s'] = (None if not settle or any(s is None for s in settle)
                              else max(settle))
    over = [o for o in over if o is not None]
    out['overshoot'] = max(over) if over else None
    return out


def _magnetics(data, plant, sensors):
    out = {}
    coils = data.joint(T.TRUTH_COILS)
    flux = data.joint(T.FLUX)
    source = coils if coils is not None and len(coils) else flux
    if source is not None and len(source):
        b = source.position / plant.area
        pairs, singles = coil_groups(plant)
        out['peak_flux_density_T'] = float(np.max(np.abs(b)))
        out['rms_net_flux_density_T'] = rms(net_flux_density(b, pairs, singles))
    else:
        out['peak_flux_density_T'] = out['rms_net_flux_density_T'] = None
    current = sensors.effort
    out['copper_loss_mean_W'] = (float(np.mean(np.sum(plant.R * current ** 2, axis=1)))
                                 if current.size else None)
    if coils is not None and flux is not None and len(coils) and len(flux):
        ia, ib = _match(flux.stamp_ns, coils.stamp_ns)
        true = coils.position[ib]
        scale = rms(true)
        out['estimator_rms_error_rel'] = (rms(flux.position[ia] - true) / scale
                                          if scale else None)
    else:
        out['estimator_rms_error_rel'] = None
    return out
