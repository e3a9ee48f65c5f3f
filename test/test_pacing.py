"""The realtime plant's clock (``nodes.pacing``) and its latency window; no graph."""

import pytest

from amb_ros.nodes import pacing
from amb_ros.nodes.pacing import Deadlines

MS = 1_000_000  # ns


def test_a_timer_on_time_takes_one_step_per_deadline_and_a_jittery_one_too():
    clock = Deadlines(MS, start_ns=0)
    wakes = [k * MS + jitter for k, jitter in zip(range(1, 1001), [30_000, -50_000, 0, 90_000]
                                                  * 250)]
    assert [clock.due(t) for t in wakes] == [1] * 1000
    assert (clock.steps, clock.late, clock.skipped) == (1000, 0, 0)


def test_an_early_wake_up_takes_no_step_and_loses_no_deadline():
    clock = Deadlines(MS, start_ns=0)
    assert clock.due(0.5 * MS) == 0      # half a period early: not yet
    assert clock.due(MS) == 1            # the deadline itself
    assert clock.due(1.2 * MS) == 0      # between two deadlines
    assert clock.due(2 * MS) == 1
    assert clock.steps == 2 and clock.late == 0


def test_a_late_step_integrates_the_periods_it_passed_and_sends_no_burst():
    clock = Deadlines(MS, start_ns=0)
    assert clock.due(1 * MS) == 1
    assert clock.due(4.3 * MS) == 3      # deadlines 2, 3 and 4 passed: one step over three
    assert (clock.late, clock.skipped) == (1, 2)
    assert clock.due(4.6 * MS) == 0      # no backlog: the next deadline is 5 ms
    assert clock.due(5 * MS) == 1
    assert clock.steps == 3


def test_a_stall_integrates_at_most_the_catch_up_and_leaves_no_backlog(monkeypatch):
    monkeypatch.setattr(pacing, 'CATCH_UP_S', 0.01)  # 10 periods at 1 kHz
    clock = Deadlines(MS, start_ns=0)
    assert clock.due(1000 * MS) == 10
    assert clock.skipped == 999 and clock.late == 1
    assert clock.due(1000.5 * MS) == 0 and clock.due(1001 * MS) == 1


@pytest.mark.parametrize('period_ns', [100_000, 500_000, 1_000_000])
def test_the_steps_over_any_wake_ups_integrate_exactly_the_deadlines_passed(period_ns):
    clock = Deadlines(period_ns, start_ns=0)
    integrated, t = 0, 0
    for k in range(1, 5000):
        t += (k * 7919) % (3 * period_ns)  # irregular wake-ups, late ones among them
        integrated += clock.due(t)
    assert integrated == clock.next_ns // period_ns - 1  # every deadline up to now, once
    assert clock.skipped == integrated - clock.steps


def test_the_latency_window_keeps_the_newest_and_gives_percentiles_in_us():
    from amb_ros.nodes.diagnostics import LatencyWindow
    window = LatencyWindow(size=100)
    assert window.percentiles(50, 99) == [None, None]
    for ns in range(1000, 201_000, 1000):  # 1 .. 200 us; only the last 100 are kept
        window.add(ns)
    p50, p99 = window.percentiles(50, 99)
    assert p50 == pytest.approx(150.5) and p99 == pytest.approx(199.0, abs=0.1)
