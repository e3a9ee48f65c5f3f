"""
One point of a sweep, run where a Dask worker (or the bench's plain loop) runs it.

A point is ``amb sim SCENARIO --no-bag -p ...`` in process: the same simulator, the same
metrics (``cli.run_metrics``), so its row equals that command's ``--json`` output bit for bit.
The row adds the point's status (``ok``, ``unstable``, ``touchdown``, ``saturated`` or
``error``), the reason, the optional ISO 14839-3 sensitivity columns, the worker and the wall
time. A failing point is a row, never an exception out of the worker.
"""

from dataclasses import dataclass
from pathlib import Path
import time

import numpy as np

from ...core.bag import topics as T
from ...core.scenario import Scenario
from ...core.simulation import simulate
from ..cli import flatten, run_metrics, sim_metadata

STATUSES = ('ok', 'unstable', 'touchdown', 'saturated', 'error')
SENSITIVITY_LINES = 400  # log-spaced frequencies of the theory peak search
TAIL = 0.1          # share of a run at its end where the rotor must be held
SWING_LIMIT = 0.2   # largest peak-to-peak error there, share of the DOF's clearance


@dataclass(frozen=True)
class Job:
    """
    What every point of one sweep shares (sent to the workers once per batch).

    Attributes
    ----------
    scenario : str
        Scenario name.
    data : dict
        The scenario's params-file content, parsed once by the client (a worker needs no
        file).
    duration : float or None
        Run length [s] (None: the scenario's).
    saturation_limit : float
        Largest share of samples with a coil at the supply limit for ``ok``.
    sensitivity : str
        ``''`` (none), ``theory`` or ``measured``.
    bags : str
        Folder of the points' bags (``''``: no bags).

    """

    scenario: str
    data: dict
    duration: float = None
    saturation_limit: float = 0.2
    sensitivity: str = ''
    bags: str = ''


def _worker_address():
    try:
        from distributed import get_worker
        return get_worker().address
    except (ImportError, ValueError):
        return 'local'


def run_batch(job, batch):
    """Run ``[(index, overrides)]``; return their rows (see ``run_point``)."""
    worker = _worker_address()
    return [run_point(job, index, overrides, worker) for index, overrides in batch]


def run_point(job, index, overrides, worker='local'):
    """
    Run one point and return its row.

    Parameters
    ----------
    job : Job
        The sweep's shared settings.
    index : int
        Point number (the row's ``point``).
    overrides : list of str
        ``NODE.PARAM:=VALUE`` of the point (fixed ones first).
    worker : str
        Address of the worker that runs it.

    Returns
    -------
    dict
        Flat metrics of ``amb analyze --json``, ``status``, ``reason``, ``error``, the
        sensitivity columns when asked, ``worker``, ``wall_s``.

    """
    start = time.perf_counter()
    row = {'point': index}
    try:
        scenario = Scenario(job.scenario, job.data).override(overrides)
        run = simulate(scenario, job.duration)
        metadata = sim_metadata(scenario, overrides)
        metrics = run_metrics(run, metadata)
        row.update({k: v for k, v in flatten(metrics).items() if not isinstance(v, list)})
        row['status'], row['reason'] = classify(run, metrics, job.saturation_limit)
        row['error'] = None
        if job.sensitivity:
            row.update(sensitivity_columns(scenario, job.sensitivity == 'measured'))
        if job.bags:
            from ...core.bag.writer import write_run
            write_run(run, Path(job.bags) / f'point_{index:05d}', 'mcap', metadata)
    except Exception as err:  # a failing point is a row with its message; the sweep goes on
        row.update(status='error', reason=None, error=f'{type(err).__name__}: {err}')
    row['worker'] = worker
    row['wall_s'] = time.perf_counter() - start
    return row


def classify(run, metrics, saturation_limit, swing_limit=SWING_LIMIT):
    """
    Status of a finished run and why.

    ``unstable``: a state that is not finite, a rotor that never lifted off the backup
    bearing, or one not held at the end (over the last ``TAIL`` of the run the peak-to-peak
    of some DOF's reference minus position exceeds ``swing_limit`` of its clearance:
    diverging, in a limit cycle or still settling; a steady offset under a load is held);
    ``touchdown``: contact with the backup bearing after lift-off;
    ``saturated``: a coil at the supply limit on more than ``saturation_limit`` of the
    samples; else ``ok``.

    Returns
    -------
    (str, str or None)

    """
    rotor = run.joint(T.TRUTH_ROTOR)
    t = np.arange(len(rotor)) / run.rate_hz
    finite = np.isfinite(rotor.position).all(axis=1) & np.isfinite(rotor.velocity).all(axis=1)
    if not finite.all():
        return 'unstable', f'the state diverged (not finite at {t[np.argmin(finite)]:.4g} s)'
    contact = run.samples.get('touchdown')
    if contact is not None and len(contact):
        free = np.flatnonzero(~contact)
        if free.size == 0:
            return 'unstable', 'never lifted off the backup bearing'
        again = np.flatnonzero(contact[free[0]:])
        if again.size:
            return 'touchdown', f'backup bearing contact at {t[free[0] + again[0]]:.4g} s'
    share, dof = tail_swing(run, rotor)
    if share > swing_limit:
        return 'unstable', (f'not held at the end: the error of {dof} swings over {share:.3g} '
                            f'of its clearance in the last {TAIL:.0%} of the run')
    share = metrics.get('voltage_saturation_fraction')
    if share is not None and share > saturation_limit:
        return 'saturated', f'a coil at the supply limit on {share:.3g} of the samples'
    return 'ok', None


def tail_swing(run, rotor):
    """Largest peak-to-peak error over the last ``TAIL`` of a run (share of the clearance)."""
    n = len(rotor)
    tail = slice(n - max(1, int(n * TAIL)), n)
    reference = run.joint(T.REFERENCE)
    ref = reference.position[tail] if reference is not None and len(reference) else 0.0
    error = ref - rotor.position[tail]
    share = np.ptp(error, axis=0) / np.atleast_1d(run.plant.clearance_box())
    j = int(np.argmax(share))
    return float(share[j]), rotor.names[j]


def sensitivity_columns(scenario, measured=False):
    """
    ISO 14839-3 peak sensitivity per DOF: ``sensitivity.<dof>.peak_db``, ``.peak_hz``, ``.zone``.

    Theory: the peak |Gs| of the linearized sampled loop over the scenario's default band
    (``amb sensitivity``'s), on ``SENSITIVITY_LINES`` log-spaced lines. Measured: the stepped
    sine of ``amb sensitivity`` in process, one DOF after another.
    """
    from ...core.plants import make_plant
    from ...core.sensitivity import estimation as est
    from ..sensitivity import _loop_model, default_band
    plant = make_plant(scenario.model(), scenario.rig('plant'))
    band = default_band(scenario)
    out = {}
    if measured:
        from ...core.sensitivity.measurement import measure
        from ..sensitivity import AMPLITUDE
        for j, dof in enumerate(plant.DOFS):
            amplitude = AMPLITUDE * float(np.atleast_1d(plant.clearance_box())[j])
            result = measure(scenario, j, 'stepped_sine', band, amplitude,
                             check_linearity=False)
            out.update({f'sensitivity.{dof}.peak_db': result['peak_sensitivity_db'],
                        f'sensitivity.{dof}.peak_hz': result['peak_frequency_hz'],
                        f'sensitivity.{dof}.zone': result['zone']})
        return out
    from ...core.sensitivity.theory import frequency_response
    model, why = _loop_model(scenario)
    f = np.geomspace(band[0], band[1], SENSITIVITY_LINES)
    for j, dof in enumerate(plant.DOFS):
        if model is None:
            out.update({f'sensitivity.{dof}.peak_db': None, f'sensitivity.{dof}.peak_hz': None,
                        f'sensitivity.{dof}.zone': None})
            out['sensitivity.reason'] = why
            continue
        (A, B, C, D), loop = model
        gs = np.abs(frequency_response((A, B, C, D), f, loop.rate_hz)[:, j, j])
        k = int(np.argmax(gs))
        out.update({f'sensitivity.{dof}.peak_db': float(est.db(gs[k])),
                    f'sensitivity.{dof}.peak_hz': float(f[k]),
                    f'sensitivity.{dof}.zone': est.zone(float(gs[k]))})
    return out
