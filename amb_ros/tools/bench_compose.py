"""
``amb bench --only network``, composition: the rig in one process against the split network.

Lockstep (``beam_pid``): samples per second of wall time as the difference of two runs, so that
the start (kernels, discovery, the plant's settle) drops out::

    (LONG - SHORT seconds of rig time) x rate / (wall(LONG) - wall(SHORT))

``wall`` being the plant's own account of its loop (its first sample to its last). The rows:
composed (``amb run --compose``: one process, in-process delivery), composed with every
message through DDS (``AMB_INTRAPROCESS=off``), split (one process per node); beside each, the
same samples of ``amb sim`` (the same kernels in one process without ROS: the limit) and
whether the bag is complete (one message per sample on every loop topic). Realtime
(``beam_pid_1khz``): composed and split at 1, 2 and 5 kHz, the achieved rate, the stale
fraction and the loop latency from the bag.
"""

import re
import time
from pathlib import Path

from ..core.scenario import Scenario
from ..core.simulation import simulate

LOCKSTEP_WALL = re.compile(r'lockstep: (\d+) samples in ([0-9.]+) s of wall time')
#: Lockstep run lengths of rig time [s]: (short, long), and those of ``--quick``.
LENGTHS, QUICK_LENGTHS = (0.2, 2.0), (0.05, 0.5)
#: The lockstep rows: label -> (environment, composed).
ROWS = {
    'composed (--compose: in-process delivery)': ({}, True),
    'composed, every message through DDS': ({'AMB_INTRAPROCESS': 'off'}, True),
    'split (a process per node)': ({}, False),
}
#: Realtime rates measured, composed and split [Hz].
REALTIME_RATES = (1000, 2000, 5000)


def plant_wall(logs):
    """Return the plant's loop wall time [s] from its log (``plant.log`` or the container's)."""
    for name in ('plant.log', 'container.log'):
        path = Path(logs) / name
        found = LOCKSTEP_WALL.search(path.read_text()) if path.exists() else None
        if found:
            return float(found[2])
    return None


def lockstep_run(name, seconds, env, compose, network_run):
    """
    Run ``name`` in lockstep for ``seconds`` of rig time; return (wall [s], bag gaps text).

    ``network_run`` is the bench's network run (``bench._network_run``); wall is the plant's
    own account of its loop (None when it gave none), the gaps ``describe_missing``'s words
    ('' for a complete bag).
    """
    from ..core.bag.completeness import bag_completeness, describe_missing
    rate, _, data = network_run(name, 'lockstep', seconds, [], env, compose=compose)
    if data is None:
        return None, 'no bag'
    rate_hz = Scenario.load(name).rate_hz()
    samples = int(round(seconds * rate_hz))
    gaps = describe_missing(bag_completeness(data, samples, round(1e9 / rate_hz)))
    return (samples / rate if rate else None), gaps


def sim_wall(name, seconds):
    """Wall time of ``amb sim``'s loop for ``seconds`` of rig time, without a bag [s]."""
    scenario = Scenario.load(name)
    simulate(scenario, min(seconds, 0.01))  # kernels loaded
    start = time.perf_counter()
    simulate(scenario, seconds)
    return time.perf_counter() - start


def rate_of(lengths, walls, rate_hz):
    """Return the samples per wall second of the two runs (None if either wall is missing)."""
    (short, long), (w_short, w_long) = lengths, walls
    if w_short is None or w_long is None or w_long <= w_short:
        return None
    return (long - short) * rate_hz / (w_long - w_short)


def bench_lockstep(quick, env, environ, network_run):
    """Print the lockstep rows; return {label: samples/s}."""
    name = 'beam_pid'
    rate_hz = Scenario.load(name).rate_hz()
    lengths = QUICK_LENGTHS if quick else LENGTHS
    limit = rate_of(lengths, [sim_wall(name, s) for s in lengths], rate_hz)
    print(f'\n## network lockstep, composed and split ({name} at {rate_hz:g} Hz; samples/s = '
          f'({lengths[1]:g} s - {lengths[0]:g} s of rig time) x rate / difference of the walls)')
    print(f'amb sim, the same samples in one process without ROS (the limit): {limit:.0f}/s')
    rates = {}
    for label, (values, compose) in ROWS.items():
        with environ(**values):
            runs = [lockstep_run(name, s, env, compose, network_run) for s in lengths]
        rates[label] = rate = rate_of(lengths, [wall for wall, _ in runs], rate_hz)
        gaps = '; '.join(g for _, g in runs if g) or 'complete'
        shown = f'{rate:7.0f}/s ({rate / limit:.3f} of amb sim)' if rate else 'no rate'
        print(f'{label:44s}: {shown}; bags {gaps}')
    composed, split = rates[next(iter(ROWS))], rates['split (a process per node)']
    if composed and split:
        print(f'composed / split: {composed / split:.1f}x')
    return rates


def bench_realtime(quick, env, network_run, tags):
    """Print composed and split realtime rows at ``REALTIME_RATES`` for each scheduler tag."""
    seconds = 2.0 if quick else 5.0
    print(f'\n## network realtime, composed and split (beam_pid_1khz at each rate, {seconds:g} s '
          f'from the first sample)')
    for tag, priority in tags:
        for hz in REALTIME_RATES:
            for compose in (True, False):
                achieved, stats, _ = network_run('beam_pid_1khz', 'realtime', seconds,
                                                 [f'/**.rate_hz:={hz:.1f}'], env,
                                                 compose=compose, priority=priority)
                what = 'composed' if compose else 'split'
                if achieved is None or stats['stale_fraction'] is None:
                    print(f'{tag:7s} {hz:5d} Hz {what:8s}: no samples answered in the bag')
                    continue
                print(f'{tag:7s} {hz:5d} Hz {what:8s}: {achieved / hz:.3f} of the rate, stale '
                      f'{stats["stale_fraction"]:.4f}, latency p50 '
                      f'{stats["loop_latency_us_p50"]:.0f} us, p99 '
                      f'{stats["loop_latency_us_p99"]:.0f} us (half a period: '
                      f'{0.5e6 / hz:.0f} us)')
