"""
The stamp gate and the bounded stores of ``nodes/sync.py`` (no ROS).

A future stamp is refused and counted and the stream goes on; a backwards jump is refused
unless it is a restart (followed when the receiver's clock went back too, or after a few
consistent samples with no sample of the old timeline between them); stores never grow past
their size whatever the stamps.
"""

import numpy as np
import pytest

from amb_ros.nodes.sync import (AHEAD, NEW, OLD, REPEAT, RESTART, StampGate, StampStore,
                                check_wrench, clock_is_timebase, injection_bound,
                                window_gate, wrench_bound)

P = 100_000  # 10 kHz [ns]


def test_future_stamp_is_refused_and_the_stream_goes_on():
    gate = StampGate(P)
    assert [gate.check(k * P) for k in range(10)] == [NEW] * 10
    assert gate.check(10**18) == AHEAD
    assert gate.check(9 * P) == REPEAT
    assert [gate.check(k * P) for k in range(10, 20)] == [NEW] * 10
    assert gate.counts == {'stamp_ahead': 1, 'stamp_backwards': 0, 'restarts': 0}


def test_future_stamp_against_the_clock():
    """The first sample of a stream is judged against the receiver's clock."""
    gate = StampGate(P, slack_ns=10 * P)
    now = 5_000 * P
    assert gate.check(now + 10**12, now) == AHEAD
    assert gate.check(now - 3 * P, now) == NEW
    assert gate.check(now + 9 * P, now) == NEW      # within the slack
    assert gate.check(now + 100 * P, now) == AHEAD


def test_lockstep_restart_follows_the_clock_at_once():
    gate = StampGate(P)
    for k in range(1000):
        assert gate.check(k * P, k * P) == NEW
    assert gate.check(0, 0) == RESTART               # /clock went back to 0 as well
    assert gate.check(P, P) == NEW
    assert gate.counts['restarts'] == 1


def test_restart_without_a_clock_after_consistent_samples():
    """Resends of the restarted plant's first sample, then its sequence, are followed."""
    gate = StampGate(P, follow=3)
    for k in range(1000):
        gate.check(k * P)
    assert gate.check(0) == OLD
    assert gate.check(0) == OLD                      # resent after 0.5 s
    assert gate.check(0) == RESTART
    assert gate.check(P) == NEW
    assert gate.counts['stamp_backwards'] == 2


def test_interleaved_old_stream_is_never_followed():
    """A bag of an older run played onto a live network: every one of its samples refused."""
    gate = StampGate(P, follow=3)
    live, old = 1000, 0
    gate.check(live * P)
    for _ in range(200):
        live += 1
        assert gate.check(live * P) == NEW
        assert gate.check(old * P) == OLD
        old += 1
    assert gate.counts['restarts'] == 0
    assert gate.counts['stamp_backwards'] == 200


@pytest.mark.parametrize('seed', range(5))
def test_accepted_stamps_rise_and_stay_near_the_present(seed):
    """Property: random hostile stamps never make the gate accept a stamp far ahead."""
    rng = np.random.default_rng(seed)
    gate = StampGate(P)
    live = 0
    previous = -1
    for _ in range(3000):
        if rng.random() < 0.5:
            stamp = live * P
            live += 1
        else:
            stamp = int(rng.integers(-10**12, 10**15))
        before = gate.present()
        verdict = gate.check(stamp)
        if verdict == NEW:
            assert stamp > previous
            assert before is None or stamp <= before + gate.window_ns
            previous = stamp
        elif verdict == RESTART:
            previous = stamp
    assert gate.last >= (live - 1) * P - gate.window_ns or gate.counts['restarts'] > 0


def test_store_is_bounded_and_counts_what_it_drops():
    store = StampStore(8)
    for k in range(40_000):
        store.put(10**15 + k * P, k)
    assert len(store) == 8
    assert store.dropped == 40_000 - 8
    assert store.latest() == 39_999
    store.put(0, 'live')                             # the newest is kept, the first dropped
    assert 0 in store and store.get(0) == 'live'
    store.discard(lambda s: s > 10**14)
    assert len(store) == 1 and store.pop(0) == 'live' and len(store) == 0


def test_window_and_clock_choice():
    assert window_gate('lockstep', P).window_ns == 10**9
    assert window_gate('realtime', P).window_ns >= 100_000_000
    assert clock_is_timebase('realtime', False) and clock_is_timebase('lockstep', True)
    assert not clock_is_timebase('realtime', True)
    assert not clock_is_timebase('lockstep', False)


def test_input_bounds():
    bound = wrench_bound(10_000.0)
    assert bound == 1e5 * 1e4                        # an impulse of 1e5 N s within a sample
    assert check_wrench(np.zeros(6), bound) is None
    assert check_wrench(np.array([0, 0, 0, 0, 0, 1e308]), bound) is not None
    assert check_wrench(np.array([np.nan, 0, 0, 0, 0, 0]), bound) == 'wrench is not finite'
    assert injection_bound() == 1e-2
