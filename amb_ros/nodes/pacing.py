"""
The realtime plant's clock: absolute deadlines, a late step counted, never made up by a burst.

ROS-free. Deadline k lies at ``start + k * period`` of the monotonic clock. A timer only wakes
the plant; ``Deadlines.due`` decides whether a step is due. A wake-up early by less than
``EARLY`` of a period (timer jitter) is the deadline; earlier, no step. A step taken after the
next deadline has already passed is late (``late``): the deadlines it passed are skipped
(``skipped``), not made up by a burst of steps, and the next step is due at the next deadline
after now. The rig takes one sample per step, so its time falls behind the wall clock by the
skipped deadlines: every sample is published, none is lost, and the achieved rate says how
far the loop fell behind.
"""

#: A wake-up this early (fraction of a period) still takes the step due.
EARLY = 0.1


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
        self.next_ns = self.start_ns + self.period_ns   # the next deadline
        self.early_ns = int(EARLY * self.period_ns)
        self.steps = 0      # steps taken
        self.late = 0       # steps taken after the following deadline had passed
        self.skipped = 0    # deadlines passed without a step of their own

    def due(self, now_ns):
        """
        Tell whether a step is due at ``now_ns`` [ns] (and take it).

        The next deadline moves past ``now_ns`` either way: a late step leaves no backlog.
        """
        now_ns = int(now_ns)
        if now_ns < self.next_ns - self.early_ns:
            return False
        passed = 1 + max(0, (now_ns - self.next_ns) // self.period_ns)
        self.next_ns += passed * self.period_ns
        self.steps += 1
        if passed > 1:
            self.late += 1
            self.skipped += passed - 1
        return True
