"""
A recording's completeness: every sample of every per-sample loop topic, named when one lacks.

The tracker the recorder runs while it writes and the count of a bag read back agree, and a
resend, a duplicate or a stamp off the run's grid never counts as a sample.
"""

import copy
import dataclasses

import numpy as np
import pytest

from amb_ros.core.bag import topics as T
from amb_ros.core.bag.completeness import (SampleTracker, bag_completeness, describe_missing,
                                           expected_samples)
from amb_ros.core.bag.reader import read_bag
from amb_ros.core.bag.writer import write_recording

PERIOD = 100_000  # [ns] 10 kHz


def test_the_tracker_counts_each_sample_once_and_only_samples_of_the_run():
    tracker = SampleTracker(10, PERIOD, {'/rig/voltage': T.VOLTAGE,
                                         '/rig/disturbance': T.DISTURBANCE})
    rng = np.random.default_rng(3)
    stamps = rng.permutation(np.repeat(np.arange(10) * PERIOD, 3))  # every sample 3 times
    new = [tracker.note('/rig/voltage', int(s)) for s in stamps]
    assert sum(new) == 10                                  # duplicates are not new
    for odd in (-PERIOD, 10 * PERIOD, PERIOD // 2, None):  # outside the run, off the grid
        assert not tracker.note('/rig/voltage', odd)
    assert not tracker.note('/other', 0)                   # not a tracked topic
    assert tracker.last_sample_seen('/rig/voltage')
    assert tracker.counts() == {'/rig/voltage': (10, 10),
                                '/rig/disturbance': (0, 10 + T.DISTURBANCE_LEAD)}
    assert tracker.missing() == [('/rig/disturbance', 0, 12)]


@pytest.mark.parametrize('drop', [[], [0], [5, 6, 7], [29]])
def test_a_bag_lacking_samples_is_counted_as_the_tracker_counts_it(run_scenario, tmp_path, drop):
    run = copy.deepcopy(run_scenario('beam_pid', 0.003))  # the cached run stays whole
    n = len(run['stamp_ns'])
    assert n == 30
    topic = T.bag_topic(T.VOLTAGE)
    keep = np.setdiff1d(np.arange(n), drop)
    voltage = run.joints[topic]
    run.joints[topic] = dataclasses.replace(voltage, **{
        name: getattr(voltage, name)[keep]
        for name in ('stamp_ns', 'bag_ns', 'position', 'velocity', 'effort')})
    data = read_bag(write_recording(run, tmp_path / 'bag'))
    counts = bag_completeness(data, n, PERIOD)
    assert counts[T.VOLTAGE] == (n - len(drop), n)
    complete = {t: c for t, c in counts.items() if t != T.VOLTAGE}
    assert all(held == want == expected_samples(t, n) for t, (held, want) in complete.items()
               if t not in T.LEAD_TOPICS)
    words = describe_missing(counts)
    assert (f'voltage {n - len(drop)} of {n}' in words) == bool(drop)
