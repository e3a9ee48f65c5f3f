"""
Plot reports of recorded runs: one overview page per bag and a comparison page (PNG, Agg).

Overview: positions per DOF with their reference, coil currents, fluxes (estimated against
true), voltages with the supply limit, the flux plane of the first coil pair (Baloh et al.
Fig. 4) and the loop-latency histogram.
"""

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core.bag import topics as T  # noqa: E402
from ..core.metrics import coil_groups  # noqa: E402
from ..core.plants import make_plant  # noqa: E402

UNITS = {'theta': 'rad', 'psi': 'rad'}


def _time(series, t0):
    return (series.stamp_ns - t0) * 1e-9


def overview(data, out_path, title=None):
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

    Returns
    -------
    Path

    """
    sensors = data.joint(T.SENSORS)
    model = data.custom.get('model') or sensors.frame_id
    plant = make_plant(model, data.custom.get('rig') or {})
    t0 = sensors.stamp_ns[0]
    fig, axes = plt.subplots(3, 2, figsize=(13, 11))
    fig.suptitle(title or Path(data.path).name)
    rotor, ref = data.joint(T.TRUTH_ROTOR), data.joint(T.REFERENCE)
    ax = axes[0, 0]
    if rotor is not None and len(rotor):
        for j, name in enumerate(rotor.names):
            unit = UNITS.get(name, 'm')
            scale = 1e3 if unit == 'm' else 1e3
            line, = ax.plot(_time(rotor, t0), rotor.position[:, j] * scale,
                            label=f'{name} [m{unit}]')
            if ref is not None and len(ref):
                ax.plot(_time(ref, t0), ref.position[:, j] * scale, '--',
                        color=line.get_color(), lw=0.8)
    ax.set(title='Position per DOF (dashed: reference)', xlabel='time [s]',
           ylabel='position [mm or mrad]')
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for c, name in enumerate(sensors.names):
        ax.plot(_time(sensors, t0), sensors.effort[:, c], label=name, lw=0.8)
    ax.set(title='Coil currents (measured)', xlabel='time [s]', ylabel='current [A]')
    ax.legend(fontsize=7, ncol=2)
    ax = axes[1, 0]
    flux, coils = data.joint(T.FLUX), data.joint(T.TRUTH_COILS)
    for series, style, label in ((coils, '-', 'true'), (flux, '--', 'estimated')):
        if series is not None and len(series):
            for c, name in enumerate(series.names):
                ax.plot(_time(series, t0), series.position[:, c] / plant.area[c], style,
                        lw=0.8, label=f'{name} {label}')
    ax.set(title='Flux density per coil', xlabel='time [s]', ylabel='B [T]')
    ax.legend(fontsize=7, ncol=2)
    ax = axes[1, 1]
    voltage = data.joint(T.VOLTAGE)
    if voltage is not None and len(voltage):
        for c, name in enumerate(voltage.names):
            ax.plot(_time(voltage, t0), voltage.effort[:, c], lw=0.8, label=name)
        v_max = data.custom.get('v_max')
        if v_max:
            for sign in (1, -1):
                ax.axhline(sign * v_max, color='k', ls=':', lw=1)
    force = data.custom.get('law_output') == 'force'
    ax.set(title='Coil forces (ideal actuator)' if force else 'Coil voltages (dotted: supply)',
           xlabel='time [s]', ylabel='force [N]' if force else 'voltage [V]')
    ax.legend(fontsize=7, ncol=2)
    ax = axes[2, 0]
    pairs, _ = coil_groups(plant)
    source = coils if coils is not None and len(coils) else flux
    if pairs and source is not None and len(source):
        a, b = pairs[0]
        ax.plot(source.position[:, a] / plant.area[a], source.position[:, b] / plant.area[b])
        ax.set(xlabel=f'B {source.names[a]} [T]', ylabel=f'B {source.names[b]} [T]')
    ax.set_title('Flux plane of the first coil pair (Baloh et al. Fig. 4)')
    ax = axes[2, 1]
    if voltage is not None and len(voltage):
        answer = dict(zip(voltage.stamp_ns.tolist(), voltage.bag_ns.tolist()))
        pairs = zip(sensors.stamp_ns.tolist(), sensors.bag_ns.tolist())
        lat = [(answer[s] - b) * 1e-3 for s, b in pairs if s in answer]
        if lat and np.ptp(lat) > 0:
            ax.hist(lat, bins=60)
        else:
            ax.text(0.5, 0.5, 'lockstep / in-process run:\nno latency in bag time',
                    ha='center', va='center', transform=ax.transAxes)
    ax.set(title='Loop latency sensors -> voltage', xlabel='latency [us]', ylabel='samples')
    fig.tight_layout()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=90)
    plt.close(fig)
    return out_path


def comparison(datasets, out_path):
    """Positions per DOF of several bags on one page (PNG)."""
    fig, ax = plt.subplots(figsize=(11, 5))
    for data in datasets:
        rotor = data.joint(T.TRUTH_ROTOR)
        if rotor is None or not len(rotor):
            continue
        t = (rotor.stamp_ns - rotor.stamp_ns[0]) * 1e-9
        for j, name in enumerate(rotor.names):
            ax.plot(t, rotor.position[:, j] * 1e3, lw=0.9, label=f'{Path(data.path).name}: {name}')
    ax.set(title='Comparison: position per DOF', xlabel='time [s]',
           ylabel='position [mm or mrad]')
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_path, dpi=90)
    plt.close(fig)
    return Path(out_path)
