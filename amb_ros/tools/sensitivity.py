"""
``amb sensitivity``: ISO 14839-3 sensitivity of a scenario's loop, or of a recorded injection.

``amb sensitivity SCENARIO`` excites each selected DOF in turn at the sensor summing point
(in process with ``amb sim``, or through the lockstep node network with ``--network``),
records each run in a bag under ``--out`` and estimates Gs, Go and Gc with the coherence, the
peak |Gs|, the zone and the margins; on a PID loop, and on a static law linearized at its
operating point (``core.sensitivity.linearized``), the analytic sensitivity of the linearized
sampled loop is computed beside it. ``--whirl`` measures a rotor's forward and backward
whirl in each bearing plane (``core.sensitivity.whirl``), ``--compliance`` the force to
displacement response. ``amb sensitivity BAG`` analyzes a recorded injection
(``sensor_injection`` and ``sensors``), from amb or any other tool.
"""

import argparse
import contextlib
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ..core.params import ParameterError
from ..core.sensitivity import estimation as est
from ..core.sensitivity.excitation import SIGNALS, Plan, make_plan
from ..core.sensitivity.measurement import (BASE_OVERRIDES, evaluate, measure, overridden,
                                            signals)

PLAN_KEY = 'sensitivity_plan'
AMPLITUDE = 0.01  # default excitation, share of the DOF's clearance
SETTLE_S = 0.3    # least settling time of a stepped-sine line [s]
SETTLE_MAX_S = 5.0  # largest automatic settling time [s]


def _fail(message):
    print(f'amb sensitivity: error: {message}', file=sys.stderr)
    return 2


def default_band(scenario):
    """
    Band of a scenario [Hz]: 1 Hz to ten times the loop's bandwidth, below 0.4 of the rate.

    The bandwidth is the PID's target natural frequency, else the fastest designed pole of
    the law (``poles`` gains), else 50 Hz.
    """
    params, gains = scenario.controller_params()
    law = params.law
    own = gains.get(law, {})
    if law == 'pid':
        from ..core.laws.pid import PidGains
        omega = float(own.get('omega', PidGains().omega))
    else:
        from ..core.laws import LAWS
        defaults = LAWS[law].Gains()
        poles = own.get('poles', getattr(defaults, 'poles', None)) or own.get(
            'translation_poles', getattr(defaults, 'translation_poles', None))
        omega = max(abs(float(p)) for p in poles) if poles else 2.0 * math.pi * 50.0
    top = min(10.0 * omega / (2.0 * math.pi), 0.4 * scenario.rate_hz())
    return 1.0, float(max(2.0, round(top)))


def _plan_dict(plan, dof_index, amplitude, band):
    return {'band': list(band), 'signal': plan.signal, 'rate_hz': plan.rate_hz,
            'samples': plan.samples,
            'windows': [list(map(int, w)) for w in plan.windows], 'start': plan.start,
            'nperseg': plan.nperseg, 'periodic': plan.periodic,
            'frequencies': (None if plan.frequencies is None
                            else [float(f) for f in plan.frequencies]),
            'dof_index': dof_index, 'amplitude': amplitude}


def _plan_from(d):
    return Plan(d['signal'], float(d['rate_hz']), int(d['samples']),
                windows=[tuple(w) for w in d['windows']], start=int(d['start']),
                nperseg=int(d['nperseg']), periodic=bool(d['periodic']),
                frequencies=None if d['frequencies'] is None else np.array(d['frequencies']))


def detect_plan(e, rate_hz, resolution):
    """
    Plan the evaluation of a recorded excitation of unknown origin.

    A periodic excitation (it repeats to 1e-9 of its peak after its start) is evaluated one
    period per segment with a rectangular window, skipping the first period; else Welch
    with a Hann window of ``1 / resolution`` s.

    Parameters
    ----------
    e : ndarray, shape (n,)
        Excitation.
    rate_hz : float
        Sample rate [Hz].
    resolution : float
        Welch resolution of a non-periodic excitation [Hz].

    Returns
    -------
    Plan

    """
    n = e.size
    active = np.flatnonzero(np.abs(e) > 0.0)
    if active.size == 0:
        raise ValueError('the excitation is zero throughout')
    start = int(active[0])
    rest = e[start:]
    tol = 1e-9 * float(np.max(np.abs(rest)))
    head = min(8, rest.size // 3)
    candidates = np.flatnonzero(np.abs(rest[1:rest.size // 3 + 1] - rest[0]) <= tol) + 1
    for period in candidates:  # the shortest lag at which the whole record repeats
        period = int(period)
        if np.max(np.abs(rest[period:period + head] - rest[:head])) > tol:
            continue
        if np.max(np.abs(rest[period:] - rest[:-period])) <= tol:
            count = (rest.size - period) // period
            if count < 2:
                break
            first = start + period
            f = np.fft.rfftfreq(period, 1.0 / rate_hz)
            lines = np.abs(np.fft.rfft(rest[:period]))
            excited = f[(lines > 1e-6 * lines.max()) & (f > 0.0)]
            return Plan('multisine', rate_hz, first + count * period, start=first,
                        nperseg=period, periodic=True, frequencies=excited)
    nperseg = min(n - start, int(round(rate_hz / resolution)))
    return Plan('chirp', rate_hz, n, start=start, nperseg=nperseg, periodic=False)


def progress(text):
    """Print one progress line on stderr (a measurement takes seconds to minutes per DOF)."""
    print(f'amb sensitivity: measuring {text}', file=sys.stderr, flush=True)


def _loop_model(scenario):
    """Return the stable linearized loop (PID or static law), or None and the reason."""
    from ..core.sensitivity.linearized import loop_model
    try:
        model, loop = loop_model(scenario)
    except ValueError as err:
        return None, str(err)
    radius = float(np.max(np.abs(np.linalg.eigvals(model[0]))))
    if radius >= 1.0:  # e.g. a zero-bias law: no linear gain at zero current
        return None, f'the linearized loop is not stable (pole radius {radius:.6f})'
    return (model, loop), None


def _with_theory(result, scenario, dof_index, model=None):
    """Add the analytic Gs of the linearized loop at the retained lines (and the largest gap)."""
    from ..core.sensitivity.theory import frequency_response
    f = np.array(result['frequency_hz'])
    model = model or _loop_model(scenario)[0]
    if f.size == 0 or model is None:
        return result
    (A, B, C, D), loop = model
    th = frequency_response((A, B, C, D), f, loop.rate_hz)[:, dof_index, dof_index]
    theory_db = est.db(th)
    result['theory_db'] = theory_db.tolist()
    result['theory_difference_db_max'] = float(np.max(np.abs(
        np.array(result['sensitivity_db']) - theory_db)))
    result['theory_pole_radius'] = float(np.max(np.abs(np.linalg.eigvals(A))))
    return result


def _settle(args, model, signal):
    """Settling time per stepped-sine line [s]: --settle, else 5 time constants of the loop."""
    if signal != 'stepped_sine':
        return None
    if args.settle is not None:
        return args.settle
    if model is None:
        return SETTLE_S
    from ..core.sensitivity.linearized import settle_time
    (A, B, C, D), loop = model
    return settle_time((A, B, C, D), loop.rate_hz, floor=SETTLE_S, cap=SETTLE_MAX_S)


def _network_run(name, overrides, duration, bag):
    """Run the lockstep node network of a scenario into ``bag``; return the Recording."""
    from ..core.bag.reader import read_bag
    from .launcher import run_network
    args = argparse.Namespace(scenario=name, param=list(overrides), timing='lockstep',
                              duration=duration, bag=str(bag), storage='mcap', domain=None,
                              json=True, no_plot=True)
    with contextlib.redirect_stdout(sys.stderr):
        code = run_network(args)
    if code:
        raise ValueError(f'the network run of {name} failed (exit {code})')
    return read_bag(bag)


def measure_scenario(args, scenario, out):
    """Measure every selected DOF of a scenario; return the results per DOF."""
    from ..core.bag.writer import write_recording
    from ..core.plants import make_plant
    plant = make_plant(scenario.model(), scenario.rig('plant'))
    dofs = args.dof or list(plant.DOFS)
    unknown = [d for d in dofs if d not in plant.DOFS]
    if unknown:
        raise ValueError(f'unknown DOF(s) {", ".join(unknown)}; {scenario.model()} has '
                         f'{", ".join(plant.DOFS)}')
    band = tuple(args.band) if args.band else default_band(scenario)
    signal = args.signal or ('multisine' if args.network else 'stepped_sine')
    if args.network and signal == 'stepped_sine':
        raise ValueError('--network needs a multisine or chirp (a stepped sine is a series '
                         'of timed parameter changes the network cannot take exactly)')
    model, _ = _loop_model(scenario)
    settle = _settle(args, model, signal)
    options = {} if settle is None else {'settle': settle}
    results = []
    for count, name in enumerate(dofs, 1):
        j = plant.DOFS.index(name)
        amplitude = (args.amplitude if args.amplitude is not None
                     else AMPLITUDE * float(np.atleast_1d(plant.clearance_box())[j]))
        plan = make_plan(signal, scenario.rate_hz(), band, amplitude, args.resolution,
                         **options)
        bag = out / name
        if bag.exists():
            raise ValueError(f'bag {bag} already exists')
        progress(f'{name} ({count} of {len(dofs)}): {signal}, '
                 f'{plan.duration:.3g} s of rig time' + (' through the network'
                                                         if args.network else ''))
        meta = {PLAN_KEY: _plan_dict(plan, j, amplitude, band)}
        if args.network:
            overrides = (list(args.param) + list(BASE_OVERRIDES) + list(plan.overrides)
                         + [f'disturbance.injection_dof:={j}'])
            rec = _network_run(scenario.name, overrides, plan.duration, bag)
            e, vi = signals(rec, j, plant)
            result = evaluate(plan, e, vi, name, band, tuple(args.zones), args.min_coherence)
            result.update(signal=signal, amplitude=amplitude, linearity_db=None)
        else:
            result, rec = measure(scenario, j, signal, band, amplitude, args.resolution,
                                  tuple(args.zones), check_linearity=not args.no_linearity,
                                  recording=True, **options)
            out.mkdir(parents=True, exist_ok=True)
            write_recording(rec, bag, 'mcap', meta)
        result['bag'] = str(bag)
        result['source'] = 'network' if args.network else 'amb sim'
        result['settle_s'] = settle
        _with_theory(result, scenario, j, model)
        results.append(result)
    return results


def measure_whirl_of(args, scenario, out):
    """Measure forward and/or backward whirl in every selected bearing plane; the results."""
    from ..core.bag.writer import write_recording
    from ..core.plants import make_plant
    from ..core.sensitivity import whirl as W
    plant = make_plant(scenario.model(), scenario.rig('plant'))
    planes = W.bearing_planes(plant)
    if not planes:
        raise ValueError(f'--whirl: {scenario.model()} has no bearing plane (y-z) to whirl in')
    chosen = args.plane or list(planes)
    unknown = [p for p in chosen if p not in planes]
    if unknown:
        raise ValueError(f'unknown plane(s) {", ".join(unknown)}; {scenario.model()} has '
                         f'{", ".join(planes)}')
    band = tuple(args.band) if args.band else default_band(scenario)
    whirls = W.WHIRLS if args.whirl == 'both' else (args.whirl,)
    model, _ = _loop_model(scenario)
    settle = _settle(args, model, 'stepped_sine')
    amplitude = (args.amplitude if args.amplitude is not None
                 else AMPLITUDE * float(np.min(np.atleast_1d(plant.clearance_box())[:2])))
    results = []
    for plane in chosen:
        for whirl in whirls:
            bag = out / f'{plane}_{whirl}'
            if bag.exists():
                raise ValueError(f'bag {bag} already exists')
            progress(f'the {whirl} whirl in the {plane} plane')
            result, rec, plan, sense = W.measure_whirl(
                scenario, plane, whirl, band, amplitude, args.resolution, tuple(args.zones),
                args.min_coherence, recording=True, settle=settle)
            out.mkdir(parents=True, exist_ok=True)
            meta = {**_plan_dict(plan, -1, amplitude, band), 'plane': plane, 'whirl': whirl,
                    'sense': sense, 'rotor_speed': result['rotor_speed']}
            write_recording(rec, bag, 'mcap', {PLAN_KEY: meta})
            result.update(bag=str(bag), source='amb sim', settle_s=settle)
            f = np.array(result['frequency_hz'])
            if model is not None and f.size:
                th, radius = W.theory(scenario, f, plane, whirl)
                result['theory_db'] = est.db(th).tolist()
                result['theory_difference_db_max'] = float(np.max(np.abs(
                    np.array(result['sensitivity_db']) - est.db(th))))
                result['theory_pole_radius'] = radius
            results.append(result)
    return results


def analyze_bag(args, path):
    """Evaluate a recorded injection; return the results per excited DOF."""
    from ..core.bag.reader import read_bag
    from ..core.plants import make_plant
    rec = read_bag(path)
    model = rec.custom.get('model')
    sensors = rec.joint('sensors')
    if not model and sensors is not None:
        model = sensors.frame_id
    if not model:
        raise ValueError(f'{path}: no rig in the metadata or frame_id (J and g0 are needed '
                         'to turn the gaps into DOF positions)')
    plant = make_plant(model, rec.custom.get('rig') or {})
    inj = rec.joint('sensor_injection')
    if inj is None or sensors is None:
        raise ValueError(f'{path}: needs the sensor_injection and sensors topics')
    rate = float(rec.custom.get('rate_hz') or 1e9 / np.median(np.diff(sensors.stamp_ns)))
    stored = rec.custom.get(PLAN_KEY)
    if stored and stored.get('whirl') and not args.dof:  # a rotating injection of --whirl
        from ..core.sensitivity.whirl import evaluate_whirl
        band = tuple(args.band) if args.band else tuple(stored['band'])
        result = evaluate_whirl(rec, plant, _plan_from(stored), stored['plane'],
                                stored['whirl'], float(stored['sense']), band,
                                tuple(args.zones), args.min_coherence)
        result.update(rotor_speed=stored.get('rotor_speed'), bag=str(path), source='bag')
        return [result]
    if args.dof:
        unknown = [d for d in args.dof if d not in plant.DOFS]
        if unknown:
            raise ValueError(f'unknown DOF(s) {", ".join(unknown)}; {model} has '
                             f'{", ".join(plant.DOFS)}')
        dofs = [plant.DOFS.index(d) for d in args.dof]
    elif stored:
        dofs = [int(stored['dof_index'])]
    else:
        dofs = [j for j in range(plant.ndof) if np.any(inj.position[:, j] != 0.0)]
    if not dofs:
        raise ValueError(f'{path}: the sensor injection is zero on every DOF')
    results = []
    for j in dofs:
        e, vi = signals(rec, j, plant)
        plan = (_plan_from(stored) if stored and int(stored['dof_index']) == j
                else detect_plan(e, rate, args.resolution or 1.0))
        band = tuple(args.band) if args.band else (
            tuple(stored['band']) if stored and stored.get('band') else None)
        result = evaluate(plan, e, vi, plant.DOFS[j], band, tuple(args.zones),
                          args.min_coherence)
        result.update(signal=plan.signal, bag=str(path), source='bag')
        results.append(result)
    return results


def _print_text(results, out=sys.stdout):
    for r in results:
        peak = r['peak_sensitivity_db']
        name = r['dof'] + (f' {r["whirl"]}' if r.get('whirl') else '')
        text = (f'{name:6s} peak |Gs| {peak:.2f} dB at {r["peak_frequency_hz"]:.4g} Hz, '
                f'zone {r["zone"]}' if peak is not None else f'{name:6s} no line retained')
        gm, pm = r['gain_margin_db'], r['phase_margin_deg']
        text += ', gain margin ' + ('-' if gm is None else f'{gm:.2f} dB')
        text += ', phase margin ' + ('-' if pm is None else f'{pm:.1f} deg')
        print(text, file=out)
        notes = [f'{len(r["frequency_hz"])} lines ({r.get("signal")})']
        if r['dropped_hz']:
            shown = ', '.join(f'{f:.4g}' for f in r['dropped_hz'][:8])
            more = ' ...' if len(r['dropped_hz']) > 8 else ''
            notes.append(f'dropped (coherence < {r.get("min_coherence", 0.9)}): {shown}{more} Hz')
        if r.get('linearity_db') is not None:
            notes.append(f'amplitude halving changes |Gs| by {r["linearity_db"]:.3f} dB at most')
        if r.get('distortion_max') is not None:
            notes.append(f'distortion (THD of Vi) {100 * r["distortion_max"]:.2g} % at most')
        if r.get('theory_difference_db_max') is not None:
            notes.append(f'analytic |Gs| within {r["theory_difference_db_max"]:.3f} dB')
        for note in notes:
            print(f'       {note}', file=out)


def plot(results, path, title='', limits=est.ZONE_LIMITS):
    """
    Write the Bode page of the results: |Gs|, |Go|, |Gc| and phases, coherence.

    Parameters
    ----------
    results : list of dict
        ``estimation.summarize`` results (one per DOF).
    path : Path
        PNG file.
    title : str
        Page title.
    limits : tuple of float
        Zone boundaries drawn on the |Gs| panel.

    Returns
    -------
    Path

    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 2, figsize=(13.0, 10.0), sharex=True)
    (a_gs, a_go), (p_gs, p_go), (a_coh, a_gc) = axes
    for k, r in enumerate(results):
        color = f'C{k % 10}'
        f = np.array(r['frequency_hz'])
        if f.size == 0:
            continue
        label = r['dof'] + (f' {r["whirl"]}' if r.get('whirl') else '')
        a_gs.semilogx(f, r['sensitivity_db'], '.-', color=color, label=f'{label} measured')
        if r.get('theory_db'):
            a_gs.semilogx(f, r['theory_db'], '--', color=color, label=f'{label} analytic')
        p_gs.semilogx(f, r['sensitivity_phase_deg'], '.-', color=color)
        a_go.semilogx(f, r['open_loop_db'], '.-', color=color, label=label)
        p_go.semilogx(f, r['open_loop_phase_deg'], '.-', color=color)
        a_gc.semilogx(f, r['closed_loop_db'], '.-', color=color, label=label)
        a_coh.semilogx(f, r['coherence'], '.', color=color, label=label)
    for limit, name in zip(limits, ('A/B', 'B/C', 'C/D')):
        a_gs.axhline(20.0 * math.log10(limit), color='0.4', lw=0.8, ls=':')
        a_gs.text(0.99, 20.0 * math.log10(limit), f'zone {name} |Gs| = {limit:g} ',
                  color='0.3', va='bottom', ha='right', fontsize=7,
                  transform=a_gs.get_yaxis_transform())
    a_go.axhline(0.0, color='0.4', lw=0.8, ls=':')
    p_go.axhline(-180.0, color='0.4', lw=0.8, ls=':')
    p_go.axhline(180.0, color='0.4', lw=0.8, ls=':')
    a_coh.axhline(est.MIN_COHERENCE, color='0.4', lw=0.8, ls=':')
    for ax, text in ((a_gs, '|Gs| = |Vi / E| [dB]'), (p_gs, 'phase Gs [deg]'),
                     (a_go, '|Go| = |-V0 / Vi| [dB]'), (p_go, 'phase Go [deg]'),
                     (a_coh, 'coherence'), (a_gc, '|Gc| = |V0 / E| [dB]')):
        ax.set_ylabel(text)
        ax.grid(True, which='both', alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('frequency [Hz]')
    handles, labels = a_gs.get_legend_handles_labels()
    if handles:
        a_gs.legend(fontsize=8, loc='lower right')
    fig.suptitle(f'ISO 14839-3 sensitivity {title}')
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def measure_compliance_of(args, scenario):
    """Measure the compliance of every selected DOF of a scenario; return the results."""
    from ..core.plants import make_plant
    from ..core.sensitivity.compliance import force_channel, measure_compliance
    plant = make_plant(scenario.model(), scenario.rig('plant'))
    dofs = args.dof or [d for j, d in enumerate(plant.DOFS) if _has_channel(plant, j)]
    band = tuple(args.band) if args.band else default_band(scenario)
    results = []
    for count, name in enumerate(dofs, 1):
        if name not in plant.DOFS:
            raise ValueError(f'unknown DOF {name}; {scenario.model()} has '
                             f'{", ".join(plant.DOFS)}')
        j = plant.DOFS.index(name)
        force_channel(plant, j)  # refused with the reason when no channel acts on it alone
        # default: a force that moves the DOF by ~1 % of its clearance at the loop bandwidth
        omega = 2.0 * np.pi * band[1] / 10.0
        amplitude = (args.amplitude if args.amplitude is not None else AMPLITUDE * float(
            np.atleast_1d(plant.clearance_box())[j]) * plant.M[j, j] * omega ** 2)
        progress(f'the compliance of {name} ({count} of {len(dofs)})')
        result = measure_compliance(scenario, j, args.signal or 'stepped_sine', band,
                                    amplitude, args.resolution, args.min_coherence)
        result['source'] = 'amb sim'
        _with_compliance_theory(result, scenario, j)
        results.append(result)
    return results


def _with_compliance_theory(result, scenario, dof_index):
    """Add the analytic compliance of a PID loop at the retained lines (dB, deg, gap)."""
    from ..core.sensitivity.theory import compliance
    f = np.array(result['frequency_hz'])
    if f.size == 0 or scenario.controller_params()[0].law != 'pid':
        return result
    th = compliance(scenario, f, dof_index)
    result['theory_db'] = est.db(th).tolist()
    result['theory_phase_deg'] = np.angle(th, deg=True).tolist()
    result['theory_difference_db_max'] = float(np.max(np.abs(
        np.array(result['compliance_db']) - est.db(th))))
    return result


def _has_channel(plant, j):
    from ..core.sensitivity.compliance import force_channel
    try:
        force_channel(plant, j)
        return True
    except ValueError:
        return False


def _print_compliance(results, out=sys.stdout):
    for r in results:
        print(f'{r["dof"]} ({r["channel"]}, {r["signal"]}, amplitude {r["amplitude"]:.3g}): '
              f'peak compliance {r["peak_compliance_db"]:.2f} dB re 1 m/N or rad/(N m) at '
              f'{r["peak_frequency_hz"]:.4g} Hz, dynamic stiffness '
              f'{min(r["dynamic_stiffness"]):.4g} .. {max(r["dynamic_stiffness"]):.4g}; '
              f'{len(r["frequency_hz"])} lines, {len(r["dropped_hz"])} dropped', file=out)


def compliance_main(args):
    """Run ``amb sensitivity SCENARIO --compliance``; return the exit code."""
    from ..core.scenario import Scenario
    try:
        if (Path(args.source) / 'metadata.yaml').exists() or args.network or args.whirl:
            raise ValueError('--compliance measures a scenario in process (no bag, '
                             '--network or --whirl)')
        if args.signal not in (None, 'stepped_sine', 'chirp'):
            raise ValueError('--compliance takes a stepped_sine or a chirp')
        if args.amplitude is not None and not (0.0 < args.amplitude <= 1e5):
            raise ValueError(f'--amplitude {args.amplitude:g} N must be in (0, 1e5]')
        scenario = overridden(Scenario.load(args.source), args.param)
        scenario.validate()
        results = measure_compliance_of(args, scenario)
    except (ParameterError, ValueError, KeyError) as err:
        return _fail(err)
    if args.json:
        for r in results:
            print(json.dumps(r))
    else:
        _print_compliance(results)
    out = Path(args.out) if args.out else Path('runs') / (
        f'{scenario.name}_compliance_{time.strftime("%Y%m%d-%H%M%S")}')
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'compliance.json', 'w') as handle:
        for r in results:
            handle.write(json.dumps(r) + '\n')
    if args.plot:
        from .report import compliance_page
        page = compliance_page(results, out / 'compliance.png', scenario.name)
        print(f'plot: {page}', file=sys.stderr)
    print(f'results: {out / "compliance.json"}', file=sys.stderr)
    return 0


def main(args):
    """Run ``amb sensitivity`` (see ``add_parser``); return the exit code."""
    from ..core.bag.reader import BagError
    if args.compliance:
        return compliance_main(args)
    source = Path(args.source)
    try:
        if args.amplitude is not None and not (0.0 < args.amplitude <= 1e-2):
            raise ValueError(f'--amplitude {args.amplitude:g} must be in (0, 0.01]')
        if args.resolution is not None and args.resolution <= 0.0:
            raise ValueError(f'--resolution {args.resolution:g} must be > 0')
        if len(args.zones) != 3 or not (0.0 < args.zones[0] < args.zones[1] < args.zones[2]):
            raise ValueError('--zones needs three increasing limits > 0')
        if args.settle is not None and not (0.0 <= args.settle <= 60.0):
            raise ValueError(f'--settle {args.settle:g} s must be in [0, 60]')
        if args.plane and not args.whirl:
            raise ValueError('--plane selects a bearing plane of --whirl')
        if args.whirl and (args.network or args.signal not in (None, 'stepped_sine')
                           or (source / 'metadata.yaml').exists()):
            raise ValueError('--whirl measures a scenario in process with a stepped sine '
                             '(the node network\'s generator excites one DOF)')
        if (source / 'metadata.yaml').exists():
            if args.network:
                raise ValueError('--network measures a scenario, not a bag')
            results = analyze_bag(args, source)
            out = Path(args.out) if args.out else Path(f'{source}_sensitivity')
            title = source.name
        else:
            from ..core.scenario import Scenario
            scenario = Scenario.load(args.source)
            scenario = overridden(scenario, args.param)
            scenario.validate()
            out = Path(args.out) if args.out else Path('runs') / (
                f'{scenario.name}_sensitivity_{time.strftime("%Y%m%d-%H%M%S")}')
            if args.whirl:
                results = measure_whirl_of(args, scenario, out)
                speed = results[0]['rotor_speed'] if results else 0.0
                title = f'{scenario.name} whirl at {speed:g} rad/s'
            else:
                results = measure_scenario(args, scenario, out)
                title = scenario.name + (' (network)' if args.network else '')
    except (ParameterError, ValueError, BagError, KeyError) as err:
        return _fail(err)
    for r in results:
        r['min_coherence'] = args.min_coherence
    if args.json:
        for r in results:
            print(json.dumps(r))
    else:
        _print_text(results)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / 'sensitivity.json', 'w') as handle:
        for r in results:
            handle.write(json.dumps(r) + '\n')
    if args.plot:
        page = plot(results, out / 'sensitivity.png', title, tuple(args.zones))
        print(f'plot: {page}', file=sys.stderr)
    print(f'results: {out / "sensitivity.json"}', file=sys.stderr)
    return 0


def add_parser(sub):
    """Register ``amb sensitivity`` on the subcommand parsers ``sub``."""
    p = sub.add_parser('sensitivity', help='ISO 14839-3 sensitivity (Gs, Go, Gc, zone, '
                       'margins) of a scenario\'s loop or of a recorded injection',
                       description=__doc__.strip().splitlines()[0])
    p.add_argument('source', help='scenario name or file (measured), or a bag folder '
                   '(analyzed: sensor_injection and sensors)')
    p.add_argument('--dof', action='append', default=[], metavar='NAME',
                   help='DOF to excite (repeatable; default every DOF, or for a bag the '
                        'excited ones)')
    p.add_argument('--signal', choices=SIGNALS,
                   help='excitation (default stepped_sine in process, multisine with '
                        '--network)')
    p.add_argument('--band', nargs=2, type=float, metavar=('F1', 'F2'),
                   help='frequency band [Hz] (default 1 Hz to ten times the loop bandwidth, '
                        'below 0.4 of the rate)')
    p.add_argument('--amplitude', type=float,
                   help='excitation amplitude [m or rad] (default 1 %% of the DOF\'s '
                        'clearance; a multisine: sqrt(2) times its rms)')
    p.add_argument('--resolution', type=float,
                   help='line spacing [Hz] (default: 30 log-spaced lines per decade for '
                        'the stepped sine, 1 Hz for multisine and chirp)')
    p.add_argument('--zones', nargs=3, type=float, default=list(est.ZONE_LIMITS),
                   metavar=('AB', 'BC', 'CD'),
                   help='peak |Gs| zone boundaries, linear (default 3 4 5)')
    p.add_argument('--min-coherence', type=float, default=est.MIN_COHERENCE,
                   help='lines below this coherence are dropped and listed (default 0.9)')
    p.add_argument('--no-linearity', action='store_true',
                   help='skip the amplitude-halving repeat (in process)')
    p.add_argument('--settle', type=float, metavar='S',
                   help='settling time of each stepped-sine line [s] (default five time '
                        'constants of the slowest pole of the linearized loop, 0.3 .. 5 s; '
                        '0.3 s without a linearization)')
    p.add_argument('--whirl', choices=('forward', 'backward', 'both'),
                   help='directional sensitivity of a rotor in each bearing plane: a '
                        'rotating excitation (y + j z) with the spin (forward) or against it '
                        '(backward); in process, stepped sine; --amplitude is its radius')
    p.add_argument('--plane', action='append', default=[], metavar='NAME',
                   help='bearing plane of --whirl (repeatable; default every plane: left, '
                        'right for the shaft, xy for the disk)')
    p.add_argument('--compliance', action='store_true',
                   help='measure the compliance instead (force or torque on the DOF through '
                        'the disturbance channel that acts on it alone -> displacement; '
                        '--amplitude in N or N m; stepped_sine or chirp; writes '
                        'compliance.json, with --plot compliance.png)')
    p.add_argument('--network', action='store_true',
                   help='measure through the lockstep node network (amb run) instead of '
                        'amb sim; keep it short (lockstep runs ~300 samples/s)')
    p.add_argument('-p', dest='param', action='append', default=[],
                   metavar='NODE.PARAM:=VALUE', help='scenario parameter override')
    p.add_argument('--json', action='store_true', help='one JSON object per DOF and line')
    p.add_argument('--plot', action='store_true',
                   help='Bode page (|Gs| with the zone boundaries, Go, Gc, coherence; with '
                        '--compliance the compliance and dynamic stiffness page)')
    p.add_argument('--out', metavar='DIR',
                   help='folder of the bags (one per DOF), sensitivity.json and the plot '
                        '(default runs/<scenario>_sensitivity_<time>, or <bag>_sensitivity)')
    p.set_defaults(func=main)
    return p


__all__ = ['add_parser', 'analyze_bag', 'default_band', 'detect_plan', 'main',
           'measure_scenario', 'measure_whirl_of', 'plot']
