"""
The stamp gate, the bounded stores and the sample join of ``nodes/sync.py`` (no ROS).

A future stamp is refused and counted and the stream goes on; a backwards jump is refused
unless the sender's clock really restarted (the receiver's clock went back too, or the same
older stamp is resent a few times in a row, as a restarted lockstep plant does); a burst of old
data is refused however long it is; stores never grow past their size whatever the stamps.
"""

import numpy as np
import pytest

from amb_ros.core.plants import PlantParams, make_plant
from amb_ros.nodes.sync import (AHEAD, NEW, OLD, REPEAT, RESTART, SampleJoin, StampGate,
                                StampStore, check_wrench, clock_is_timebase, injection_bound,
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


def test_restart_without_a_clock_after_resends_of_its_first_sample():
    """
    A restarted lockstep plant waits for the answer to its first sample and resends it.

    Three copies of that one older stamp in a row are the restart; then its sequence is new.
    """
    gate = StampGate(P, follow=3)
    for k in range(1000):
        gate.check(k * P)
    assert gate.check(0) == OLD
    assert gate.check(0) == OLD                      # resent after 0.5 s
    assert gate.check(0) == RESTART
    assert gate.check(P) == NEW
    assert gate.counts['stamp_backwards'] == 2


@pytest.mark.parametrize('start, count', [(0, 3), (0, 10_000), (123 * P, 50), (999 * P, 4)])
def test_a_burst_of_old_data_never_takes_over_the_timeline(start, count):
    """
    A bag played onto the live graph: consecutive older stamps, then the live stream again.

    Before: the third consecutive older stamp was followed as a restart, and from then on
    every live sample was refused as ahead (lockstep: the loop stopped). Now each old sample
    is refused and counted and every live one is accepted.
    """
    gate = StampGate(P, follow=3)
    live = 500_000                                   # 50 s at 10 kHz
    for k in range(live - 1000, live):
        gate.check(k * P)
    assert [gate.check(start + k * P) for k in range(count)] == [OLD] * count
    assert [gate.check(k * P) for k in range(live, live + 100)] == [NEW] * 100
    assert gate.counts == {'stamp_ahead': 0, 'stamp_backwards': count, 'restarts': 0}


def test_a_realtime_burst_of_old_data_never_restarts_the_law():
    """
    Realtime: the receiver's clock is wall time; a bag's stamps lie far behind it.

    Before: ``new, old, old, restart`` over and over, each restart resetting the law by the
    bag's age. Old stamps never start a timeline away from the clock, however often resent.
    """
    gate = StampGate(P, slack_ns=100_000_000)
    now, bag = 50 * 10**9, 0
    verdicts = []
    for k in range(3000):
        now += P
        verdicts.append(gate.check(now, now))
        for j in range(3):                           # the player's tick: three due samples
            verdicts.append(gate.check(bag, now))
            bag += P if k % 2 else 0                 # ... running on, or one resent
    assert RESTART not in verdicts and verdicts.count(NEW) == 3000
    assert gate.counts['restarts'] == 0


def test_sim_time_restart_shorter_than_the_window_is_followed_by_its_resends():
    """/clock went back, but by less than the window: the resends still make the restart."""
    gate = StampGate(P, slack_ns=10**9)
    for k in range(100):                             # a 10 ms run of a lockstep plant
        assert gate.check(k * P, k * P) == NEW
    assert [gate.check(0, None) for _ in range(3)] == [OLD, OLD, RESTART]
    assert gate.check(P, P) == NEW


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
    plant = make_plant('shaft', None, PlantParams())
    bound = wrench_bound(plant)                      # a multiple of the force capacity
    assert bound.shape == (plant.ndof,) and np.all(bound > 0) and np.all(bound < 1e7)
    assert check_wrench(plant, np.zeros(6), bound) is None
    assert check_wrench(plant, np.array([0, 0, 0, 0, 1e308, 0]), bound) is not None
    nan = np.array([np.nan, 0, 0, 0, 0, 0])
    assert check_wrench(plant, nan, bound) == 'wrench is not finite'
    assert injection_bound() == 1e-2


# -- the sample join -------------------------------------------------------------------------
def pair_needs(stamp):
    return ('sensors', 'flux')


@pytest.mark.parametrize('seed', range(5))
def test_each_sample_completes_once_with_its_own_parts_in_any_arrival_order(seed):
    """Property: parts of samples 0..n arrive shuffled within a small window, resends too."""
    rng = np.random.default_rng(seed)
    join = SampleJoin({'sensors': 0, 'flux': 0})
    arrivals = [(name, k) for k in range(300) for name in ('sensors', 'flux')]
    arrivals += [arrivals[k] for k in rng.integers(0, len(arrivals), 60)]  # resends
    order = np.argsort([2 * k + rng.uniform(0, 3) for _, k in arrivals], kind='stable')
    done = []
    for index in order:
        name, k = arrivals[index]
        joined = join.put(name, k * P, (name, k), pair_needs)
        if joined is not None:
            stamp, parts = joined
            assert parts == {'sensors': ('sensors', k), 'flux': ('flux', k)}
            assert stamp == k * P
            done.append(k)
    assert done == sorted(set(done))                 # once each, in order
    assert done[-1] == 299 and len(done) > 250       # a late part may skip its sample, no more


def test_a_part_of_a_completed_or_older_sample_is_not_kept():
    join = SampleJoin({'sensors': 0, 'flux': 0})
    join.put('sensors', 5 * P, 's5', pair_needs)
    assert join.put('flux', 5 * P, 'f5', pair_needs) == (5 * P, {'sensors': 's5', 'flux': 'f5'})
    assert join.put('flux', 5 * P, 'again', pair_needs) is None
    assert join.put('sensors', 4 * P, 's4', pair_needs) is None
    assert join.get('sensors', 4 * P) is None


def test_a_part_of_the_previous_sample_serves_the_next():
    """The estimator: sample k waits for the voltage of k-1, but the first sample does not."""
    join = SampleJoin({'sensors': 0, 'voltage': -P})

    def needs(stamp):
        return ('sensors',) if stamp == 0 else ('sensors', 'voltage')

    assert join.put('sensors', 0, 'm0', needs) == (0, {'sensors': 'm0'})
    assert join.put('sensors', P, 'm1', needs) is None          # held: no voltage of 0 yet
    assert join.put('voltage', 0, 'v0', needs) == (P, {'sensors': 'm1', 'voltage': 'v0'})
    assert join.put('voltage', P, 'v1', needs) is None          # sample 2 not in yet
    assert join.put('sensors', 2 * P, 'm2', needs) == (2 * P, {'sensors': 'm2', 'voltage': 'v1'})


def test_the_join_stays_bounded_under_a_flood_of_future_parts():
    join = SampleJoin({'sensors': 0, 'flux': 0}, size=16)
    for k in range(40_000):
        join.put('flux', (k + 10) * P, k, pair_needs)
    assert len(join.stores['flux']) == 16 and join.dropped == 40_000 - 16
    join.put('sensors', 40_009 * P, 'm', pair_needs)
    assert join.done == 40_009 * P


def test_a_restart_clears_the_old_timeline_and_completes_the_new_one():
    join = SampleJoin({'sensors': 0, 'flux': 0})
    for k in range(100):
        join.put('sensors', k * P, ('old', k), pair_needs)
        join.put('flux', k * P, ('old', k), pair_needs)
    join.put('sensors', 100 * P, ('old', 100), pair_needs)     # never completed
    join.restart(0, 4 * P, clear=('sensors',))
    assert join.put('flux', 0, ('new', 0), pair_needs) is None  # old sensors are gone
    assert join.put('sensors', 0, ('new', 0), pair_needs) == (0, {'sensors': ('new', 0),
                                                                  'flux': ('new', 0)})
