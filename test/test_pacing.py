"""The realtime plant's clock (``nodes.pacing``) and its latency window; no graph."""

import pytest

from amb_ros.nodes.pacing import Deadlines

MS = 1_000_000  # ns


def test_a_timer_on_time_takes_one_step_per_deadline_and_a_jittery_one_too():
    clock = Deadlines(MS, start_ns=0)
    jitters = [30_000, -50_000, 0, 90_000] * 250
    assert all(clock.due(k * MS + j) for k, j in zip(range(1, 1001), jitters))
    assert (clock.steps, clock.late, clock.skipped) == (1000, 0, 0)


def test_an_early_wake_up_takes_no_step_and_loses_no_deadline():
    clock = Deadlines(MS, start_ns=0)
    assert not clock.due(0.5 * MS)       # half a period early: not yet
    assert clock.due(MS)                 # the deadline itself
    assert not clock.due(1.2 * MS)       # between two deadlines
    assert clock.due(2 * MS)
    assert clock.steps == 2 and clock.late == 0


def test_a_late_step_skips_the_deadlines_it_passed_and_makes_up_none():
    clock = Deadlines(MS, start_ns=0)
    assert clock.due(1 * MS)
    assert clock.due(4.3 * MS)           # deadlines 2, 3 and 4 passed: one step for them
    assert (clock.late, clock.skipped) == (1, 2)
    assert not clock.due(4.6 * MS)       # no backlog, no burst: the next deadline is 5 ms
    assert clock.due(5 * MS)
    assert clock.steps == 3


@pytest.mark.parametrize('period_ns', [100_000, 500_000, 1_000_000])
def test_over_any_wake_ups_every_deadline_is_a_step_or_skipped_once(period_ns):
    clock = Deadlines(period_ns, start_ns=0)
    t = 0
    for k in range(1, 5000):
        t += (k * 7919) % (3 * period_ns)  # irregular wake-ups, late ones among them
        clock.due(t)
        assert clock.next_ns > t - clock.early_ns  # never a deadline left behind
    assert clock.steps + clock.skipped == clock.next_ns // period_ns - 1


def test_the_latency_window_keeps_the_newest_and_gives_percentiles_in_us():
    from amb_ros.nodes.diagnostics import LatencyWindow
    window = LatencyWindow(size=100)
    assert window.percentiles(50, 99) == [None, None]
    for ns in range(1000, 201_000, 1000):  # 1 .. 200 us; only the last 100 are kept
        window.add(ns)
    p50, p99 = window.percentiles(50, 99)
    assert p50 == pytest.approx(150.5) and p99 == pytest.approx(199.0, abs=0.1)
