"""
Run metrics from recorded topics (definitions in docs/metrics.md).

Each metric is a small function over arrays so it can be checked on synthetic signals with a
known answer; ``analyze`` assembles them for one bag.
"""

import json

import numpy as np

from .bag import topics as T
from .params import ParameterError
from .plants import PLANTS, make_plant

SETTLING_BAND = 0.02
SETTLING_DWELL = 0.05

# Every metric of ``analyze``: unit and meaning (``amb analyze --help`` prints this table).
METRICS = {
    'model': ('', 'rig the metrics use, and model_source: where it was found'),
    'samples': ('', 'sensor samples read'),
    'duration_s': ('s', 'samples times the median sample period'),
    'missing_samples': ('', 'samples missing from the sensor stamps (gaps over 1.5 periods)'),
    'rms_error': ('m or rad', 'per DOF: rms of reference minus position'),
    'max_abs_error': ('m or rad', 'per DOF: largest |reference - position|'),
    'settling_time_s': ('s', 'slowest DOF: time until the error stays within 2 % of its '
                        'initial size to the end, for at least 5 % of the run (else null)'),
    'overshoot': ('', 'largest excursion past the reference over the initial error'),
    'current_rms_A': ('A', 'per coil: rms of the measured current'),
    'current_peak_A': ('A', 'per coil: largest |measured current|'),
    'gap_min_m': ('m', 'per coil: smallest measured gap'),
    'voltage_peak': ('V (N for an ideal actuator)', 'per coil: largest |command|'),
    'peak_flux_density_T': ('T', 'largest |B| of a coil (true flux, else estimated)'),
    'rms_net_flux_density_T': ('T', 'rms over time of the net flux density of opposed pairs'),
    'copper_loss_mean_W': ('W', 'mean of sum R i^2 over the coils'),
    'estimator_rms_error_rel': ('', 'rms of estimated minus true flux over rms of true flux'),
    'voltage_saturation_fraction': ('', 'fraction of samples with a coil at the supply limit'),
    'stale_steps': ('', 'samples whose voltage arrived after the next sensors (or never)'),
    'stale_fraction': ('', 'stale_steps over the samples'),
    'loop_latency_us_p50': ('us', 'median bag time from sensors k to voltage k'),
    'loop_latency_us_p99': ('us', '99th percentile of the same'),
    'recorder_dropped': ('', 'messages DDS lost before the recorder took them (its last '
                         'status in the bag; None without one)'),
    'achieved_rate_fraction': ('', 'realtime: sensor samples over the wall time from the first '
                               'to the last (bag receive times), over the set rate'),
    'shadow_rms_difference': ('V', 'per shadow law: rms of its command minus the applied one'),
}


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


def settling_time(t, error, start=0, band=SETTLING_BAND, dwell=SETTLING_DWELL):
    """
    Time from ``t[start]`` until ``|error|`` stays within ``band`` of its initial size.

    The error must stay in the band to the end of the record, and for at least ``dwell`` of
    the record's length: an error that enters the band just before the end has not been seen
    to settle.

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
    dwell : float
        Least time in the band at the end, as a fraction of ``t[-1] - t[0]``.

    Returns
    -------
    float or None
        [s]; 0 if the error never leaves the band, None if it has not settled by the end (or
        stayed settled for less than the dwell) or the error is identically zero.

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
    if t[-1] - t[start + last + 1] < dwell * (t[-1] - t[0]):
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


def answers(sensor_stamps, voltage_stamps, voltage_bag):
    """
    Bag time of the voltage that answered each sensor sample (the last one of that stamp).

    Parameters
    ----------
    sensor_stamps : ndarray of int, shape (n,)
        Header stamps of the sensor samples [ns].
    voltage_stamps, voltage_bag : ndarray of int, shape (m,)
        Header stamps and bag times of the voltages [ns].

    Returns
    -------
    found : ndarray of bool, shape (n,)
        A voltage carries the sample's stamp.
    bag : ndarray of int64, shape (n,)
        Its bag time [ns] (0 where none).

    """
    sensor_stamps = np.asarray(sensor_stamps, np.int64)
    stamps = np.asarray(voltage_stamps, np.int64)[::-1]
    bag = np.asarray(voltage_bag, np.int64)[::-1]
    unique, first = np.unique(stamps, return_index=True)  # first of the reversed: the last
    at = np.clip(np.searchsorted(unique, sensor_stamps), 0, max(len(unique) - 1, 0))
    found = (unique[at] == sensor_stamps) if len(unique) else np.zeros(len(sensor_stamps), bool)
    got = np.where(found, bag[first[at]] if len(unique) else 0, 0).astype(np.int64)
    return found, got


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
    sensor_bag = np.asarray(sensor_bag, np.int64)
    found, got = answers(sensor_stamps[:n - 1], voltage_stamps, voltage_bag)
    stale = int(np.count_nonzero(~found | (got > sensor_bag[1:])))
    latency = (got[found] - sensor_bag[:n - 1][found]) * 1e-3
    out = {'stale_steps': stale, 'stale_fraction': stale / (n - 1)}
    if len(latency):
        out['loop_latency_us_p50'] = float(np.percentile(latency, 50))
        out['loop_latency_us_p99'] = float(np.percentile(latency, 99))
    else:
        out['loop_latency_us_p50'] = out['loop_latency_us_p99'] = None
    return out


def achieved_rate_fraction(data, sensors, missing):
    """
    Realtime: the sample rate achieved, from the bag's receive times, over the set rate.

    (samples - 1) / (receive time of the last - that of the first) / ``rate_hz`` of the bag's
    custom data; None (the reason in ``missing``) for a lockstep bag, whose bag times are the
    rig's, or one without the set rate.
    """
    rate = data.custom.get('rate_hz')
    if data.custom.get('timing') != 'realtime' or not rate or len(sensors) < 2:
        missing['achieved_rate_fraction'] = ('realtime runs only (the bag times of a lockstep '
                                             'run are rig time), with rate_hz in the custom data')
        return None
    span = (int(sensors.bag_ns[-1]) - int(sensors.bag_ns[0])) * 1e-9
    return (len(sensors) - 1) / span / float(rate) if span > 0 else None


def recorder_dropped(data, missing):
    """
    Messages DDS lost before the recorder took them: ``dropped`` of its last status in the bag.

    None (the reason in ``missing``) when the bag holds no status of a recorder.
    """
    for _, text in reversed(data.strings.get('/diagnostics', [])):
        for status in json.loads(text):
            values = status['values']
            if values.get('node', '').endswith('/recorder') and 'dropped' in values:
                return int(values['dropped'])
    missing['recorder_dropped'] = 'no status of the recorder in the bag\'s /diagnostics'
    return None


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


NO_RIG = ('the rig is unknown: no model in the custom data, frame_id or joint names '
          '(give --model)')


def find_model(data, model=None):
    """
    Name the rig of a recording and say where it was found.

    In order: ``model`` (the ``--model`` option), the custom data ``model``, the
    ``header.frame_id`` of a JointState topic, the joint names (the coils of ``sensors`` or
    the DOFs of ``truth/rotor`` equal to a rig's).

    Parameters
    ----------
    data : Recording
        The recording.
    model : str, optional
        Explicit choice; an unknown name raises.

    Returns
    -------
    name : str or None
        A key of ``PLANTS``, None when nothing names a rig.
    source : str or None
        ``--model``, ``metadata``, ``frame_id`` or ``joint names``.

    Raises
    ------
    ParameterError
        For an unknown explicit ``model``.

    """
    if model:
        if model not in PLANTS:
            raise ParameterError(f'unknown plant model {model!r}; valid: {", ".join(PLANTS)}')
        return model, '--model'
    if data.custom.get('model') in PLANTS:
        return data.custom['model'], 'metadata'
    sensors = data.joint(T.SENSORS)
    series = [sensors] + [s for _, s in sorted(data.joints.items()) if s is not sensors]
    for s in series:
        if s is not None and s.frame_id in PLANTS:
            return s.frame_id, 'frame_id'
    for s in series:
        for name, cls in PLANTS.items():
            if s is not None and s.names and tuple(s.names) in (cls.COILS, cls.DOFS):
                return name, 'joint names'
    return None, None


def find_rig(data, model=None, rig=None):
    """
    Build the rig of a recording (``find_model``) with its constants.

    Parameters
    ----------
    data : Recording
        The recording.
    model : str, optional
        ``--model``.
    rig : dict, optional
        Constants overriding the bag's (``-p rig.<name>:=value``).

    Returns
    -------
    plant : Plant or None
    name, source : str or None
        As ``find_model``.

    """
    name, source = find_model(data, model)
    if name is None:
        if rig:
            raise ParameterError('rig constants given but no model: add --model')
        return None, None, None
    constants = dict(data.custom.get('rig') or {}) if name == data.custom.get('model') else {}
    constants.update(rig or {})
    return make_plant(name, constants), name, source


def analyze(data, model=None, rig=None):
    """
    Metrics of one bag.

    Parameters
    ----------
    data : Recording
        From ``read_bag``.
    model : str, optional
        Rig to use instead of the one the bag names (``find_model``).
    rig : dict, optional
        Rig constants on top of the bag's.

    Returns
    -------
    dict
        The metrics of ``METRICS`` (None where the bag lacks the topics); ``unavailable``
        says for each metric that could not be computed why.

    """
    sensors = data.joint(T.SENSORS)
    out = {'bag': str(data.path), 'messages_per_topic': dict(sorted(data.counts.items())),
           'rate_per_topic_hz': topic_rates(data)}
    if data.skipped:
        out['skipped'] = list(data.skipped)
    if sensors is None or len(sensors) == 0:
        out['error'] = 'no sensors topic: nothing to analyze'
        return out
    plant, name, source = find_rig(data, model, rig)
    missing = {} if plant is not None else {'model': NO_RIG}
    if plant is not None and sensors.names and len(sensors.names) != plant.ncoil:
        raise ParameterError(f'rig {name} has {plant.ncoil} coils, the sensors topic '
                             f'{len(sensors.names)} ({", ".join(sensors.names)})')
    if not data.custom.get('scenario'):
        missing['scenario'] = 'not in the custom data (not a run of amb)'
    t = (sensors.stamp_ns - sensors.stamp_ns[0]) * 1e-9
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out.update(model=name, model_source=source, scenario=data.custom.get('scenario'),
               samples=len(sensors), duration_s=float(t[-1] + period),
               missing_samples=stamp_gaps(sensors.stamp_ns))
    out.update(_motion(data, plant, sensors, t, missing))
    out.update(_coils(data, sensors))
    out.update(_magnetics(data, plant, sensors, missing))
    voltage = data.joint(T.VOLTAGE)
    v_max = data.custom.get('v_max')
    if voltage is not None and len(voltage) and v_max:
        hit = np.any(np.abs(voltage.effort) >= v_max * (1.0 - 1e-9), axis=1)
        out['voltage_saturation_fraction'] = float(hit.mean())
    elif voltage is not None and v_max == 0:
        out['voltage_saturation_fraction'] = 0.0
    else:
        out['voltage_saturation_fraction'] = None
        missing['voltage_saturation_fraction'] = (
            'no voltage topic' if voltage is None or not len(voltage)
            else 'no supply limit (v_max) in the bag\'s custom data')
    out['achieved_rate_fraction'] = achieved_rate_fraction(data, sensors, missing)
    out['recorder_dropped'] = recorder_dropped(data, missing)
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
    else:
        for key in ('stale_steps', 'stale_fraction', 'loop_latency_us_p50',
                    'loop_latency_us_p99'):
            out[key] = None
            missing[key] = 'no voltage topic'
    for key in ('loop_latency_us_p50', 'loop_latency_us_p99'):
        if key in out and out[key] is None and key not in missing:
            missing[key] = 'no voltage stamped as a sensor sample'
    out['unavailable'] = missing
    return out


def _coils(data, sensors):
    """Per-coil current, gap and command extremes (no rig needed)."""
    out = {}
    names = sensors.names
    if sensors.effort.size:
        out['current_rms_A'] = dict(zip(names, np.sqrt(np.mean(sensors.effort ** 2, 0)).tolist()))
        out['current_peak_A'] = dict(zip(names, np.max(np.abs(sensors.effort), 0).tolist()))
    if sensors.position.size:
        out['gap_min_m'] = dict(zip(names, np.min(sensors.position, 0).tolist()))
    voltage = data.joint(T.VOLTAGE)
    if voltage is not None and len(voltage) and voltage.effort.size:
        out['voltage_peak'] = dict(zip(voltage.names,
                                       np.max(np.abs(voltage.effort), 0).tolist()))
    return out


def _motion(data, plant, sensors, t, missing):
    rotor = data.joint(T.TRUTH_ROTOR)
    reference = data.joint(T.REFERENCE)
    if rotor is not None and len(rotor):
        ia, ib = _match(sensors.stamp_ns, rotor.stamp_ns)
        q = rotor.position[ib]
        t = t[ia]
        names = rotor.names
    elif plant is not None and sensors.position.size:  # a real rig: from the measured gaps
        q = (sensors.position - plant.g0) @ plant.J_pinv.T  # dofs_from_gaps of each sample
        names = plant.DOFS
    else:
        why = NO_RIG if plant is None else 'no gaps in the sensors topic'
        keys = ('rms_error', 'max_abs_error', 'settling_time_s', 'overshoot')
        missing.update(dict.fromkeys(keys, f'positions from gaps: {why}'))
        return dict.fromkeys(keys)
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
    for j, name in enumerate(names):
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


def _magnetics(data, plant, sensors, missing):
    out = {}
    coils = data.joint(T.TRUTH_COILS)
    flux = data.joint(T.FLUX)
    source = coils if coils is not None and len(coils) else flux
    if source is not None and len(source) and plant is not None:
        b = source.position / plant.area
        pairs, singles = coil_groups(plant)
        out['peak_flux_density_T'] = float(np.max(np.abs(b)))
        out['rms_net_flux_density_T'] = rms(net_flux_density(b, pairs, singles))
    else:
        out['peak_flux_density_T'] = out['rms_net_flux_density_T'] = None
        why = ('no flux topic (truth/coils or flux)' if source is None or not len(source)
               else 'flux density needs the pole areas: ' + NO_RIG)
        missing['peak_flux_density_T'] = missing['rms_net_flux_density_T'] = why
    current = sensors.effort
    if current.size and plant is not None:
        out['copper_loss_mean_W'] = float(np.mean(np.sum(plant.R * current ** 2, axis=1)))
    else:
        out['copper_loss_mean_W'] = None
        missing['copper_loss_mean_W'] = ('no currents in the sensors topic' if not current.size
                                         else 'needs the coil resistances: ' + NO_RIG)
    if coils is not None and flux is not None and len(coils) and len(flux):
        ia, ib = _match(flux.stamp_ns, coils.stamp_ns)
        true = coils.position[ib]
        scale = rms(true)
        out['estimator_rms_error_rel'] = (rms(flux.position[ia] - true) / scale
                                          if scale else None)
        if not scale:
            missing['estimator_rms_error_rel'] = 'true flux identically zero'
    else:
        out['estimator_rms_error_rel'] = None
        missing['estimator_rms_error_rel'] = 'needs the flux and truth/coils topics'
    return out
