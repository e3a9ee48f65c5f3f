"""
Plot reports of recorded runs (PNG, Agg): four pages per bag and a comparison page.

- ``overview.png``: positions per DOF with their reference, coil currents, flux density per
  coil (true solid, estimated dashed, one colour per coil), voltages with the supply limit,
  the flux plane of the first coil pair (Baloh et al. Fig. 4) and the loop-latency histogram
  of a realtime run (a lockstep or in-process bag, timed on the rig's clock, has no latency:
  its phase portrait).
- ``orbit.png``: the rotor orbit, x-y for the disk, y-z at each bearing plane for the shaft
  (no page for a one-DOF rig).
- ``psd.png``: power spectral density of the position error per DOF and of the coil currents
  after the settling (Welch, Hann window, 50 % overlap, log-log axes).

Position axes carry the units of the rig's DOFs (mm, mrad, or both for the shaft).

A time series is drawn as the page's pixels show it: per pixel column its first, smallest,
largest and last sample (``decimate``), so a 60 s run plots about as fast as a 1 s one, with
the same picture.
- ``effort.png``: control effort (currents, voltages) and the disturbance (the wrench and the
  sensor-side injection).
- ``comparison.png`` (several bags): positions, flux, currents and voltages side by side.
- ``compliance.png`` (``amb sensitivity --compliance --plot``): compliance, its phase and the
  dynamic stiffness per DOF with the analytic curve, and the coherence.

Every time axis carries markers at parameter changes (``/parameter_events`` and the scripted
changes of ``amb sim --at``), law switches (``controller/active_law``), watchdog trips and
touchdowns (``/diagnostics``, or the flags of a simulated run). A bag without a known rig
still gets every page; what needs the rig says so on the panel.
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core.bag import topics as T  # noqa: E402
from ..core.metrics import (answers, coil_groups, find_rig, reference_jump_index,  # noqa: E402
                            settling_time)
from .decimate import columns, pixels  # noqa: E402
from .psd import welch  # noqa: E402

UNITS = {'theta': 'rad', 'psi': 'rad'}
PAGE_INCHES = (13.0, 11.0)
DPI = 90
PAGE_PIXELS = (int(PAGE_INCHES[0] * DPI), int(PAGE_INCHES[1] * DPI))  # width, height
MARKERS = {'parameter': ('tab:purple', 'parameter change'), 'law': ('tab:green', 'law switch'),
           'watchdog': ('tab:red', 'watchdog trip'), 'touchdown': ('k', 'touchdown')}


def _time(series, t0):
    return (series.stamp_ns - t0) * 1e-9


def _line(ax, t, y, *args, **kwargs):
    """Plot a time series as the pixels of the page show it (``decimate.columns``)."""
    return ax.plot(*columns(t, y), *args, **kwargs)


def _legend(ax, **kwargs):
    """Draw the legend only when something is labelled (no empty-legend warning)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kwargs)


def _note(ax, text):
    ax.text(0.5, 0.5, text, ha='center', va='center', transform=ax.transAxes, wrap=True)


#: Fixed margins of every page (fractions of the page): a tight layout measured every label
#: of the page first, about as long as drawing it.
MARGINS = {'left': 0.075, 'right': 0.975, 'bottom': 0.06, 'top': 0.93, 'wspace': 0.24,
           'hspace': 0.42}


def _page(rows, cols, title):
    fig, axes = plt.subplots(rows, cols, figsize=PAGE_INCHES, squeeze=False)
    fig.subplots_adjust(**MARGINS)
    fig.suptitle(title)
    return fig, axes


def _save(fig, out_path):
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=DPI)
    plt.close(fig)
    return out_path


def _bag_clock(data):
    """Map bag times [ns] to the sensors' time axis [s] (stamps from the first sample)."""
    sensors = data.joint(T.SENSORS)
    t = _time(sensors, sensors.stamp_ns[0])
    bag = sensors.bag_ns
    if len(bag) > 1 and np.all(np.diff(bag) >= 0) and bag[-1] > bag[0]:
        return lambda ns: float(np.interp(ns, bag, t, left=t[0] - (bag[0] - ns) * 1e-9,
                                          right=t[-1] + (ns - bag[-1]) * 1e-9))
    return lambda ns: (ns - int(sensors.stamp_ns[0])) * 1e-9


def events(data, plant=None):
    """
    Events of a run to mark on the time axes.

    Touchdowns come from the true rotor position when the bag has it and the rig is known
    (a gap at its backup-bearing limit, every sample), else from ``/diagnostics`` (or the
    flags of a simulated run).

    Parameters
    ----------
    data : Recording
        The run.
    plant : Plant, optional
        The rig, for the touchdowns from ``truth/rotor``.

    Returns
    -------
    list of (float, str, str)
        ``(time [s] from the first sensor sample, kind, text)``; kind is a key of
        ``MARKERS``.

    """
    clock = _bag_clock(data)
    out = []
    for bag_ns, text in data.strings.get('/parameter_events', []):
        try:
            event = json.loads(text)
        except ValueError:
            continue
        for name, value in (event.get('changed') or {}).items():
            out.append((clock(bag_ns), 'parameter', f'{event.get("node")}: {name}={value}'))
    for when, assignment in data.custom.get('events') or []:
        out.append((float(when), 'parameter', str(assignment)))
    laws = sorted(data.strings.get(T.bag_topic(T.ACTIVE_LAW), []))
    for (_, before), (bag_ns, law) in zip(laws, laws[1:]):
        if law != before:
            out.append((clock(bag_ns), 'law', f'{before} -> {law}'))
    touchdowns = _contact_events(data, plant)
    diagnosed = _diagnostic_events(data, clock)
    if touchdowns is not None:
        diagnosed = [e for e in diagnosed if e[1] != 'touchdown'] + touchdowns
    return sorted(out + diagnosed)


def _contact_events(data, plant):
    """
    Touchdowns from ``truth/rotor``: the first sample of each stretch at a gap limit.

    A gap ``g0 + J q`` within 0.1 % of the clearance of ``gap_min`` or ``gap_max`` is at the
    backup bearing. None when the bag has no true positions or the rig is unknown.
    """
    rotor = data.joint(T.TRUTH_ROTOR)
    if plant is None or rotor is None or not len(rotor) or rotor.position.shape[1] != plant.ndof:
        return None
    gaps = plant.g0 + rotor.position @ plant.J.T
    tolerance = 1e-3 * np.min(plant.g0 - plant.gap_min)
    contact = np.any((gaps <= plant.gap_min + tolerance) | (gaps >= plant.gap_max - tolerance),
                     axis=1)
    starts = np.flatnonzero(contact & ~np.r_[False, contact[:-1]])
    t = _time(rotor, data.joint(T.SENSORS).stamp_ns[0])
    return [(float(t[k]), 'touchdown', 'backup bearing') for k in starts]


def _diagnostic_events(data, clock):
    """Watchdog trips and touchdowns: rising edges of the flags and counts of each status."""
    out, last = [], {}
    flags = {'watchdog': ('watchdog', 'watchdog_trips'),
             'touchdown': ('touchdown', 'touchdown_now', 'touchdowns')}
    for bag_ns, text in data.strings.get('/diagnostics', []):
        try:
            statuses = json.loads(text)
        except ValueError:
            continue
        for status in statuses:
            values = status.get('values') or {}
            node = values.get('node', status.get('name'))  # '/rig1/plant' of 'plant: loop'
            for kind, keys in flags.items():
                for key in keys:
                    if key not in values:
                        continue
                    value = _number(values[key])
                    previous = last.get((node, key), 0.0)
                    if value > previous:
                        out.append((clock(bag_ns), kind, f'{node}: {key}'))
                    last[(node, key)] = value
    if not data.strings.get('/diagnostics') and len(data.samples.get('touchdown', ())):
        flag = np.asarray(data.samples['touchdown'], bool)
        t = _time(data.joint(T.SENSORS), data.joint(T.SENSORS).stamp_ns[0])
        for k in np.flatnonzero(flag[1:] & ~flag[:-1]) + 1:
            out.append((float(t[k]), 'touchdown', 'touchdown'))
    return out


def _number(text):
    """Diagnostic value as a number: True/False as 1/0, counts as floats, others 0."""
    if str(text).lower() in ('true', 'false'):
        return float(str(text).lower() == 'true')
    try:
        return float(text)
    except ValueError:
        return 0.0


def _mark(ax, marks):
    """Draw the event markers on a time axis (one legend entry per kind)."""
    seen = set()
    for when, kind, _ in marks:
        colour, label = MARKERS[kind]
        ax.axvline(when, color=colour, ls='-.', lw=0.9, alpha=0.8,
                   label=None if kind in seen else label)
        seen.add(kind)


def position_unit(names, scale='m', power=''):
    """
    Return the unit of a panel of DOF positions, by the DOFs at hand (``theta``, ``psi``: rad).

    ``scale``: ``m`` for millimetres and milliradians, ``''`` for SI; ``power``: ``'^2/Hz'``
    for a PSD. A rig with both kinds names both (``mm, mrad``).
    """
    kinds = sorted({UNITS.get(n, 'm') for n in names}, key=('m', 'rad').index)
    return ', '.join(f'{scale}{k}{power}' for k in kinds) or f'{scale}m{power}'


def _positions(data, plant):
    """
    DOF positions of a run: the true ones, else from the gaps through the rig.

    Returns
    -------
    t : ndarray, shape (n,) or None
        [s] from the first sensor sample.
    q : ndarray, shape (n, ndof) or None
    names : list of str
    reference : ndarray, shape (n, ndof) or None

    """
    sensors = data.joint(T.SENSORS)
    t0 = sensors.stamp_ns[0]
    rotor, ref = data.joint(T.TRUTH_ROTOR), data.joint(T.REFERENCE)
    if rotor is not None and len(rotor) and rotor.position.size:
        stamps, q, names = rotor.stamp_ns, rotor.position, list(rotor.names)
    elif plant is not None and sensors.position.size:
        q = (sensors.position - plant.g0) @ plant.J_pinv.T  # dofs_from_gaps of every sample
        stamps, names = sensors.stamp_ns, list(plant.DOFS)
    else:
        return None, None, [], None
    reference = None
    if ref is not None and len(ref) and ref.position.shape[1] == q.shape[1]:
        common, ia, ib = np.intersect1d(stamps, ref.stamp_ns, return_indices=True)
        stamps, q, reference = stamps[ia], q[ia], ref.position[ib]
    return (stamps - t0) * 1e-9, q, names, reference


def _rig(data, model=None, rig=None):
    plant, _, _ = find_rig(data, model, rig)
    sensors = data.joint(T.SENSORS)
    if plant is not None and sensors.names and len(sensors.names) != plant.ncoil:
        return None
    return plant


def overview(data, out_path, title=None, plant=None):
    """
    Write the overview page of one bag.

    Parameters
    ----------
    data : Recording
        From ``read_bag``.
    out_path : Path
        PNG file to write.
    title : str, optional
        Page title (default: the bag folder name).
    plant : Plant, optional
        The rig (default: the one the bag names, ``find_rig``).

    Returns
    -------
    Path

    """
    sensors = data.joint(T.SENSORS)
    plant = plant if plant is not None else _rig(data)
    t0 = sensors.stamp_ns[0]
    marks = events(data, plant)
    fig, axes = _page(3, 2, title or Path(data.path).name)
    ax = axes[0, 0]
    t, q, names, ref = _positions(data, plant)
    if q is not None:
        for j, name in enumerate(names):
            unit = UNITS.get(name, 'm')
            line, = _line(ax, t, q[:, j] * 1e3, label=f'{name} [m{unit}]')
            if ref is not None:
                _line(ax, t, ref[:, j] * 1e3, '--', color=line.get_color(), lw=0.8)
        ax.set(ylabel=f'position [{position_unit(names)}]')
    elif sensors.position.size:
        for c, name in enumerate(sensors.names):
            _line(ax, _time(sensors, t0), sensors.position[:, c] * 1e3, lw=0.8, label=name)
        ax.set(ylabel='gap [mm]')
    ax.set(title='Position per DOF (dashed: reference)' if q is not None
           else 'Measured gaps (no rig: no DOF positions)', xlabel='time [s]')
    _mark(ax, marks)
    _legend(ax, fontsize=8)
    ax = axes[0, 1]
    for c, name in enumerate(sensors.names if sensors.effort.size else ()):
        _line(ax, _time(sensors, t0), sensors.effort[:, c], label=name, lw=0.8)
    ax.set(title='Coil currents (measured)', xlabel='time [s]', ylabel='current [A]')
    _mark(ax, marks)
    _legend(ax, fontsize=7, ncol=2)
    _flux_panel(axes[1, 0], data, plant, t0, marks)
    ax = axes[1, 1]
    voltage = data.joint(T.VOLTAGE)
    if voltage is not None and len(voltage) and voltage.effort.size:
        for c, name in enumerate(voltage.names):
            _line(ax, _time(voltage, t0), voltage.effort[:, c], lw=0.8, label=name)
        v_max = data.custom.get('v_max')
        if v_max:
            for sign in (1, -1):
                ax.axhline(sign * v_max, color='k', ls=':', lw=1)
    force = data.custom.get('law_output') == 'force'
    ax.set(title='Coil forces (ideal actuator)' if force else 'Coil voltages (dotted: supply)',
           xlabel='time [s]', ylabel='force [N]' if force else 'voltage [V]')
    _mark(ax, marks)
    _legend(ax, fontsize=7, ncol=2)
    ax = axes[2, 0]
    coils, flux = data.joint(T.TRUTH_COILS), data.joint(T.FLUX)
    source = coils if coils is not None and len(coils) else flux
    pairs = coil_groups(plant)[0] if plant is not None else []
    if pairs and source is not None and len(source):
        a, b = pairs[0]
        ax.plot(*pixels(source.position[:, a] / plant.area[a],
                        source.position[:, b] / plant.area[b]))
        ax.set(xlabel=f'B {source.names[a]} [T]', ylabel=f'B {source.names[b]} [T]')
    else:
        _note(ax, 'needs the rig (coil pairs, pole areas) and a flux topic')
    ax.set_title('Flux plane of the first coil pair (Baloh et al. Fig. 4)')
    _latency_panel(axes[2, 1], data, sensors, voltage, plant)
    span = _time(sensors, t0)
    for ax in axes[:2].flat:
        ax.set_xlim(span[0], max(span[-1], span[0] + 1e-9))
    return _save(fig, out_path)


def _flux_panel(ax, data, plant, t0, marks):
    """Flux density per coil: true solid, estimated dashed, the same colour for one coil."""
    flux, coils = data.joint(T.FLUX), data.joint(T.TRUTH_COILS)
    colours = {}
    drawn = False
    for series, style, label in ((coils, '-', 'true'), (flux, '--', 'estimated')):
        if series is None or not len(series) or not series.position.size:
            continue
        for c, name in enumerate(series.names):
            scale = 1.0 / plant.area[c] if plant is not None else 1.0
            line, = _line(ax, _time(series, t0), series.position[:, c] * scale, style, lw=0.8,
                          color=colours.get(name), label=f'{name} {label}')
            colours[name] = line.get_color()
            drawn = True
    if not drawn:
        _note(ax, 'no flux topic (truth/coils or flux)')
    unit = 'B [T]' if plant is not None else 'flux [Wb] (no rig: no pole area)'
    ax.set(title='Flux per coil (solid: true, dashed: estimated)', xlabel='time [s]',
           ylabel=unit)
    _mark(ax, marks)
    _legend(ax, fontsize=7, ncol=4 if len(colours) > 4 else 2)


def _latency_panel(ax, data, sensors, voltage, plant):
    """
    Draw the loop latency in bag time, or for a run with none the phase portrait.

    A realtime network's bag times are the recorder's receive times, so they hold the loop's
    latency. A lockstep bag is timed on the rig's clock and ``amb sim`` stamps its bag with
    the samples' own times: such a run shows each DOF's position against its velocity
    instead, as shares of the DOF's clearance.
    """
    lat = np.zeros(0)
    if voltage is not None and len(voltage):
        found, got = answers(sensors.stamp_ns, voltage.stamp_ns, voltage.bag_ns)
        lat = (got[found] - np.asarray(sensors.bag_ns, np.int64)[found]) * 1e-3
    if len(lat) and np.ptp(lat) > 0:
        ax.hist(lat, bins=60)
        ax.set(title='Loop latency sensors -> voltage (bag time)', xlabel='latency [us]',
               ylabel='samples')
        return
    rotor = data.joint(T.TRUTH_ROTOR)
    if plant is None or rotor is None or not len(rotor) or not rotor.velocity.size:
        _note(ax, 'no latency in bag time (lockstep or amb sim) and no truth/rotor:\n'
                  'nothing to draw')
        ax.set_title('Loop latency / phase portrait')
        return
    clearance = np.atleast_1d(plant.clearance_box())
    for j, name in enumerate(rotor.names):
        ax.plot(*pixels(rotor.position[:, j] / clearance[j], rotor.velocity[:, j]
                        / clearance[j]), lw=0.7, label=name)
    ax.set(title='Phase portrait (no loop latency in bag time: lockstep or amb sim)',
           xlabel='position / clearance', ylabel='velocity / clearance [1/s]')
    _legend(ax, fontsize=7)


def orbit_planes(plant):
    """
    Return the planes in which the rotor orbit is drawn, as rows over the DOFs.

    For the disk its x-y plane; for the shaft the y-z plane at each bearing, from the gap
    rows of Mouille & Lottin eqs. (3)-(4): ``y = y0 + l1 psi``, ``z = z0 - l1 theta`` at the
    left bearing and ``y = y0 - l2 psi``, ``z = z0 + l2 theta`` at the right one.

    Returns
    -------
    list of (str, str, str, ndarray, ndarray)
        ``(title, horizontal label, vertical label, row h, row v)``; the displacements are
        ``q @ row`` [m]. Empty for a one-DOF rig.

    """
    if plant is None:
        return []
    if plant.NAME == 'shaft':
        return [('left bearing plane', 'y', 'z', plant.J[3], plant.J[0]),
                ('right bearing plane', 'y', 'z', plant.J[7], plant.J[4])]
    dofs = list(plant.DOFS)
    if 'x' in dofs and 'y' in dofs:
        h, v = np.zeros(len(dofs)), np.zeros(len(dofs))
        h[dofs.index('x')] = v[dofs.index('y')] = 1.0
        return [(f'{plant.NAME} x-y plane', 'x', 'y', h, v)]
    return []


def orbit_page(data, out_path, title=None, plant=None):
    """
    Write the orbit page: displacement in each bearing plane [um], equal axes.

    Parameters
    ----------
    data : Recording
        The run.
    out_path : Path
        PNG file.
    title : str, optional
        Page title.
    plant : Plant, optional
        The rig (default ``find_rig``).

    Returns
    -------
    Path

    """
    plant = plant if plant is not None else _rig(data)
    t, q, names, _ = _positions(data, plant)
    planes = orbit_planes(plant)
    fig, axes = _page(1, max(1, len(planes)), f'{title or Path(data.path).name}: orbit')
    if not planes or q is None:
        why = ('no rig: the bearing planes are unknown' if plant is None
               else f'the {plant.NAME} rig has no orbit plane (one DOF)' if not planes
               else 'no positions (no truth/rotor, no gaps)')
        _note(axes[0, 0], why)
    for ax, (name, hl, vl, h, v) in zip(axes[0], planes if q is not None else ()):
        x, y = q @ h * 1e6, q @ v * 1e6
        ax.plot(*pixels(x, y), lw=0.7)
        ax.plot(x[:1], y[:1], 'o', color='tab:green', label='start')
        ax.plot(x[-1:], y[-1:], 's', color='tab:red', label='end')
        clearance = getattr(plant.rig, 'clearance', None)
        if clearance:
            ax.add_patch(plt.Circle((0.0, 0.0), clearance * 1e6, fill=False, ls=':',
                                    color='k', label='backup clearance'))
        ax.set(title=name, xlabel=f'{hl} [um]', ylabel=f'{vl} [um]')
        ax.set_aspect('equal', adjustable='datalim')
        _legend(ax, fontsize=8)
    return _save(fig, out_path)


def _psd(x, rate):
    return welch(x, rate, min(len(x), 4096))


def settled_index(t, error, reference=None, least=256):
    """
    Return the first sample after every DOF's error has settled (``metrics.settling_time``).

    0 for a short run; a DOF that never settles leaves the second half of the run; the
    spectrum keeps at least ``least`` samples.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time [s].
    error : ndarray, shape (n, ndof)
        Reference minus position [m or rad].
    reference : ndarray, shape (n, ndof), optional
        The reference (its last jump starts a DOF's settling, as in the metrics).
    least : int
        Fewest samples kept.

    Returns
    -------
    int

    """
    if t is None or len(t) <= least:
        return 0
    latest = 0.0
    for j in range(error.shape[1]):
        start = reference_jump_index(reference[:, j], t) if reference is not None else 0
        settled = settling_time(t, error[:, j], start)
        latest = max(latest, t[start] + settled if settled is not None else t[len(t) // 2])
    return int(min(np.searchsorted(t, latest), len(t) - least))


def psd_page(data, out_path, title=None, plant=None):
    """
    Write the spectrum page: PSD of the position error per DOF and of the coil currents.

    The error is reference minus position (the gaps' deviation from their mean without a
    rig), after the settling (``settled_index``: the lift-off transient is not the loop's
    spectrum); one-sided Welch estimate, Hann window of up to 4096 samples, 50 % overlap, on
    log-log axes.

    Parameters
    ----------
    data : Recording
        The run.
    out_path : Path
        PNG file.
    title : str, optional
        Page title.
    plant : Plant, optional
        The rig (default ``find_rig``).

    Returns
    -------
    Path

    """
    plant = plant if plant is not None else _rig(data)
    sensors = data.joint(T.SENSORS)
    fig, axes = _page(2, 1, f'{title or Path(data.path).name}: spectra')
    n = len(sensors)
    rate = 1e9 / float(np.median(np.diff(sensors.stamp_ns))) if n > 1 else 0.0
    t, q, names, ref = _positions(data, plant)
    ax = axes[0, 0]
    start = 0
    if q is not None:
        error = (ref if ref is not None else np.zeros_like(q)) - q
        start = settled_index(t, error, ref)
        error = error[start:]
        unit = position_unit(names, '', '^2/Hz')
        label = 'Position error (reference - position)'
    elif sensors.position.size:
        error, names = sensors.position - sensors.position.mean(axis=0), list(sensors.names)
        unit, label = 'm^2/Hz', 'Gap deviation from its mean (no rig: no DOFs)'
    else:
        error = None
    since = f', from {t[start]:.3g} s (settled)' if start else ''
    drawn = False
    if error is not None and len(error) > 8 and rate > 0:
        f, p = _psd(error, rate)
        for j, name in enumerate(names):
            keep = (f > 0) & (p[:, j] > 0)
            if np.any(keep):
                ax.loglog(f[keep], p[keep, j], lw=0.8, label=name)
                drawn = True
        ax.set(title=f'PSD: {label}{since}', xlabel='frequency [Hz]', ylabel=f'PSD [{unit}]')
    if not drawn:
        _note(ax, 'no position error to analyze (too short or identically zero)')
    _legend(ax, fontsize=8)
    ax = axes[1, 0]
    drawn = False
    if sensors.effort.size and n - start > 8 and rate > 0:
        f, p = _psd(sensors.effort[start:], rate)
        for c, name in enumerate(sensors.names):
            keep = (f > 0) & (p[:, c] > 0)
            if np.any(keep):
                ax.loglog(f[keep], p[keep, c], lw=0.8, label=name)
                drawn = True
    if not drawn:
        _note(ax, 'no currents to analyze')
    ax.set(title=f'PSD: coil currents (control effort){since}', xlabel='frequency [Hz]',
           ylabel='PSD [A^2/Hz]')
    _legend(ax, fontsize=7, ncol=2)
    return _save(fig, out_path)


def effort_page(data, out_path, title=None, plant=None):
    """
    Write the effort page: currents, commands, the disturbance wrench and sensor injection.

    Parameters
    ----------
    data : Recording
        The run.
    out_path : Path
        PNG file.
    title : str, optional
        Page title.
    plant : Plant, optional
        The rig, for the touchdown markers (default ``find_rig``).

    Returns
    -------
    Path

    """
    sensors = data.joint(T.SENSORS)
    t0 = sensors.stamp_ns[0]
    marks = events(data, plant if plant is not None else _rig(data))
    fig, axes = _page(2, 2, f'{title or Path(data.path).name}: control effort and disturbance')
    ax = axes[0, 0]
    for c, name in enumerate(sensors.names if sensors.effort.size else ()):
        _line(ax, _time(sensors, t0), sensors.effort[:, c], lw=0.8, label=name)
    ax.set(title='Control effort: coil currents', xlabel='time [s]', ylabel='current [A]')
    ax = axes[0, 1]
    voltage = data.joint(T.VOLTAGE)
    if voltage is not None and len(voltage) and voltage.effort.size:
        for c, name in enumerate(voltage.names):
            _line(ax, _time(voltage, t0), voltage.effort[:, c], lw=0.8, label=name)
    else:
        _note(ax, 'no voltage topic')
    force = data.custom.get('law_output') == 'force'
    ax.set(title='Control effort: commands', xlabel='time [s]',
           ylabel='force [N]' if force else 'voltage [V]')
    ax = axes[1, 0]
    wrench = data.wrenches.get(T.bag_topic(T.DISTURBANCE))
    if wrench is not None and len(wrench[0]):
        stamps, values = wrench
        tw = (stamps - t0) * 1e-9
        for k, name in enumerate(('Fx [N]', 'Fy [N]', 'Fz [N]', 'Tx [N m]', 'Ty [N m]',
                                  'Tz [N m]')):
            if np.any(values[:, k]):
                _line(ax, tw, values[:, k], lw=0.8, label=name)
        if not np.any(values):
            _note(ax, 'disturbance identically zero')
    else:
        _note(ax, 'no disturbance topic')
    ax.set(title='Disturbance wrench', xlabel='time [s]', ylabel='force [N], torque [N m]')
    ax = axes[1, 1]
    injection = data.joint(T.SENSOR_INJECTION)
    if injection is not None and len(injection) and np.any(injection.position):
        for j, name in enumerate(injection.names):
            _line(ax, _time(injection, t0), injection.position[:, j] * 1e6, lw=0.8, label=name)
    else:
        _note(ax, 'no sensor-side injection')
    ax.set(title='Disturbance: sensor-side injection', xlabel='time [s]',
           ylabel='injection [um or urad]')
    span = _time(sensors, t0)
    for ax in axes.flat:
        _mark(ax, marks)
        ax.set_xlim(span[0], max(span[-1], span[0] + 1e-9))
        _legend(ax, fontsize=7, ncol=2)
    return _save(fig, out_path)


def report_pages(data, folder, title=None, model=None, rig=None):
    """
    Write every page of one bag into ``folder``.

    Parameters
    ----------
    data : Recording
        The run.
    folder : Path
        Output folder.
    title : str, optional
        Page title.
    model : str, optional
        Rig instead of the one the bag names.
    rig : dict, optional
        Rig constants on top of the bag's.

    Returns
    -------
    list of Path
        ``overview.png``, ``orbit.png`` (a rig with an orbit plane only), ``psd.png``,
        ``effort.png``.

    """
    plant = _rig(data, model, rig)
    folder = Path(folder)
    pages = [('overview.png', overview), ('orbit.png', orbit_page), ('psd.png', psd_page),
             ('effort.png', effort_page)]
    if not orbit_planes(plant):  # a one-DOF rig, or no rig: no orbit to draw
        pages.pop(1)
    return [page(data, folder / name, title, plant) for name, page in pages]


def comparison(datasets, out_path):
    """Write the comparison page of several bags (``comparison_pages`` into the folder)."""
    return comparison_pages(datasets, Path(out_path).parent, Path(out_path).name)


def comparison_pages(datasets, folder, name='comparison.png'):
    """
    Write positions, flux, currents and voltages of several bags on one page.

    Parameters
    ----------
    datasets : list of Recording
        The runs.
    folder : Path
        Output folder.
    name : str
        File name.

    Returns
    -------
    Path

    """
    fig, axes = _page(2, 2, 'Comparison')
    styles = ['-', '--', ':', '-.']
    for d, data in enumerate(datasets):
        label = Path(data.path).name
        style = styles[d % len(styles)]
        plant = _rig(data)
        sensors = data.joint(T.SENSORS)
        t0 = sensors.stamp_ns[0]
        t, q, names, _ = _positions(data, plant)
        if q is not None:
            for j, dof in enumerate(names):
                _line(axes[0, 0], t, q[:, j] * 1e3, style, lw=0.9, label=f'{label}: {dof}')
        flux = data.joint(T.TRUTH_COILS)
        flux = flux if flux is not None and len(flux) else data.joint(T.FLUX)
        if flux is not None and len(flux) and flux.position.size:
            for c, coil in enumerate(flux.names):
                scale = 1.0 / plant.area[c] if plant is not None else 1.0
                _line(axes[0, 1], _time(flux, t0), flux.position[:, c] * scale, style, lw=0.8,
                      label=f'{label}: {coil}')
        for c, coil in enumerate(sensors.names if sensors.effort.size else ()):
            _line(axes[1, 0], _time(sensors, t0), sensors.effort[:, c], style, lw=0.8,
                  label=f'{label}: {coil}')
        voltage = data.joint(T.VOLTAGE)
        if voltage is not None and len(voltage) and voltage.effort.size:
            for c, coil in enumerate(voltage.names):
                _line(axes[1, 1], _time(voltage, t0), voltage.effort[:, c], style, lw=0.8,
                      label=f'{label}: {coil}')
    dofs = set()
    for data in datasets:
        rotor = data.joint(T.TRUTH_ROTOR)
        dofs |= set(rotor.names if rotor is not None else ())
    for ax, (heading, unit) in zip(axes.flat, (
            ('position per DOF', f'position [{position_unit(dofs)}]'),
            ('flux per coil (true, else estimated)', 'B [T] (Wb without a rig)'),
            ('coil currents', 'current [A]'), ('coil commands', 'voltage [V] (force [N])'))):
        ax.set(title=f'Comparison: {heading}', xlabel='time [s]', ylabel=unit)
        if not ax.lines:
            _note(ax, 'no bag has this topic')
        _legend(ax, fontsize=6, ncol=2)
    return _save(fig, Path(folder) / name)


def compliance_page(results, out_path, title=''):
    """
    Write the compliance Bode page of ``amb sensitivity --compliance --plot``.

    Panels: |C| = |q / F| [dB re 1 m/N or rad/(N m)] and its phase, the dynamic stiffness
    ``|F / q|`` [N/m or N m/rad] on a log axis, and the coherence per line; measured lines as
    dots, the analytic curve of the linearized loop (a PID's) dashed where the results carry
    it (``theory_db``, ``theory_phase_deg``).

    Parameters
    ----------
    results : list of dict
        ``compliance.measure_compliance`` results (one per DOF).
    out_path : Path
        PNG file.
    title : str
        Scenario name for the page title.

    Returns
    -------
    Path

    """
    fig, axes = _page(2, 2, f'Compliance and dynamic stiffness {title}'.strip())
    (a_mag, a_k), (a_ph, a_coh) = axes
    for k, r in enumerate(results):
        color = f'C{k % 10}'
        f = np.array(r['frequency_hz'])
        if f.size == 0:
            continue
        label = f'{r["dof"]} ({r["channel"]})'
        a_mag.semilogx(f, r['compliance_db'], '.', color=color, label=f'{label} measured')
        a_ph.semilogx(f, r['compliance_phase_deg'], '.', color=color)
        a_k.loglog(f, r['dynamic_stiffness'], '.', color=color, label=f'{label} measured')
        a_coh.semilogx(f, r['coherence'], '.', color=color, label=label)
        if r.get('theory_db'):
            theory = np.array(r['theory_db'])
            a_mag.semilogx(f, theory, '--', color=color, label=f'{label} analytic')
            a_k.loglog(f, 10.0 ** (-theory / 20.0), '--', color=color,
                       label=f'{label} analytic')
        if r.get('theory_phase_deg'):
            a_ph.semilogx(f, r['theory_phase_deg'], '--', color=color)
    for ax, (heading, unit) in zip((a_mag, a_k, a_ph, a_coh), (
            ('compliance |q / F|', '|C| [dB re 1 m/N or rad/(N m)]'),
            ('dynamic stiffness |F / q|', '[N/m or N m/rad]'),
            ('compliance phase', 'phase [deg]'), ('coherence', 'coherence'))):
        ax.set(title=heading, xlabel='frequency [Hz]', ylabel=unit)
        ax.grid(True, which='both', alpha=0.3)
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        if not ax.lines:
            _note(ax, 'no line retained')
        _legend(ax, fontsize=7)
    return _save(fig, out_path)
