"""
``amb bench --only worst``: the plant step under the worst finite input, against the normal one.

For each rig at 500 Hz and 10 kHz, the compiled ``PlantRunner.advance`` is timed holding the
equilibrium voltages (the normal step), under the worst input the plant node accepts (the
wrench at ``sync.WRENCH_MARGIN`` times the force capacity on every DOF, every coil at the
default ``voltage_bound`` of +-1e4 V on an unlimited amplifier), and under any finite input
(wrenches up to 1e308 N: every sub-step rescued until the budget is spent). The table gives
the RK4 steps of the worst sample against ``integrator.max_trials`` and the times as ratios to
the normal step, and the worst to the sample period.
"""

import time

import numpy as np

from ..core.integrator import max_trials
from ..core.plant_runner import PlantRunner
from ..core.plants import PLANTS, PlantParams, make_plant
from ..nodes.sync import wrench_bound

#: Wrench magnitudes [N] and [N m] of the worst samples.
WRENCHES = (1e5, 1e9, 1e12, 1e100, 1e308)
RATES = (500.0, 10_000.0)


def _per_sample(runner, command, wrench, samples, x0):
    """Best time of one ``advance`` over ``samples`` tries from state ``x0`` [s]."""
    best = float('inf')
    for _ in range(samples):
        runner.x[:] = x0
        start = time.perf_counter()
        runner.advance(command, wrench)
        best = min(best, time.perf_counter() - start)
    return best


def worst_case(model, rate, samples):
    """
    Time the normal and the worst samples of ``model`` at ``rate`` [Hz].

    Returns
    -------
    dict
        ``steps``, ``bound`` (``max_trials``), ``trials`` (the most of any worst sample),
        ``normal_us``, ``accepted_us`` (the worst the node accepts) and ``worst_us`` (the
        slowest of any finite input), each the best of ``samples`` tries [us], and
        ``period_us`` [us].

    """
    plant = make_plant(model, None, PlantParams())
    runner = PlantRunner(plant, rate)
    x, v = plant.equilibrium()
    normal = _per_sample(runner, np.asarray(v, dtype=float), None, samples, x)
    largest = np.linalg.pinv(plant.wrench_map()) @ wrench_bound(plant)  # accepted, just
    accepted = worst = 0.0
    trials = 0
    for sign in (1.0, -1.0):
        w = 0.999 * sign * largest
        accepted = max(accepted, _per_sample(runner, np.full(plant.ncoil, sign * 1e4),
                                             (w[:3], w[3:]), samples, x))
        trials = max(trials, runner.trials)
        for size in WRENCHES:
            wrench = (np.full(3, sign * size), np.full(3, -sign * size))
            worst = max(worst, _per_sample(runner, np.full(plant.ncoil, sign * 1e4), wrench,
                                           samples, x))
            trials = max(trials, runner.trials)
    return {'steps': runner.steps, 'bound': max_trials(runner.steps), 'trials': trials,
            'normal_us': normal * 1e6, 'accepted_us': accepted * 1e6, 'worst_us': worst * 1e6,
            'period_us': 1e6 / rate}


def bench_worst(samples):
    """Print the worst plant step of every rig as a ratio to its normal step."""
    print(f'\n## plant step under the worst finite input (best of {samples} each; '
          'wrenches to 1e308 N, +-1e4 V)')
    print(f'{"rig":10s} {"rate":>6s} {"RK4 steps":>10s} {"bound":>6s} {"normal us":>10s} '
          f'{"accepted":>9s} {"/ normal":>9s} {"any":>9s} {"/ normal":>9s} {"/ period":>9s}')
    for model in sorted(PLANTS):
        for rate in RATES:
            r = worst_case(model, rate, samples)
            n = r['normal_us']
            print(f'{model:10s} {rate:6.0f} {r["trials"]:10d} {r["bound"]:6d} {n:10.1f} '
                  f'{r["accepted_us"]:9.1f} {r["accepted_us"] / n:9.1f} '
                  f'{r["worst_us"]:9.1f} {r["worst_us"] / n:9.1f} '
                  f'{r["worst_us"] / r["period_us"]:9.2f}')
