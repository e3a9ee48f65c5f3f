"""
The realtime plant's clock: absolute deadlines, a late step counted, never made up by a burst.

ROS-free. Sample k is due at ``start + k * period`` of the monotonic clock. A timer only wakes
the plant; ``Deadlines.due`` decides whether a step is due. A wake-up early by less than
``EARLY`` of a period (timer jitter) is the deadline; earlier, no step. A step taken after the
next deadline has already passed is late (``late``): the periods it passed are not published
one after another to catch up (no burst of samples); the rig, which does not wait for a late
computer, is integrated over them in that one step (``skipped`` counts the samples that were
never published), at most ``CATCH_UP_S`` of rig time per step.
"""

#: A wake-up this early (fraction of a period) still takes the step due.
EARLY = 0.1
#: Longest rig time one late step integrates [s]; beyond, the rig's time falls behind.
CATCH_UP_S = 1.0


class Deadlines:
    """
    Absolute deadlines of a realtime loop.

    Parameters
    ----------
    period_ns : int
        Sample period [ns].
    start_ns : int
        Monotonic time of sample 0 [ns]; sample 1 is due one period later.

    """

    def __init__(self, period_ns, start_ns):
        self.period_ns = int(period_ns)
        self.start_ns = int(start_ns)
        self.next_ns = int(start_ns) + self.period_ns   # the next deadline
        self.early_ns = int(EARLY * self.period_ns)
        self.most = max(1, int(CATCH_UP_S * 1e9) // self.period_ns)
        self.steps = 0      # steps taken
        self.late = 0       # steps taken after the following deadline had passed
        self.skipped = 0    # samples integrated but never published (late steps)

    def due(self, now_ns):
        """
        Return the periods to integrate at ``now_ns`` [ns]: 0 (not yet), 1, more when late.

        The next deadline moves past ``now_ns`` either way: a late step leaves no backlog.
        """
        now_ns = int(now_ns)
        if now_ns < self.next_ns - self.early_ns:
            return 0
        passed = 1 + max(0, (now_ns - self.next_ns) // self.period_ns)
        self.next_ns += passed * self.period_ns
        self.steps += 1
        if passed > 1:
            self.late += 1
            self.skipped += passed - 1
        return min(passed, self.most)
