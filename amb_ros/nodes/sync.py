"""
Which incoming samples a node accepts: stamp checks, bounded per-stamp stores, input bounds.

ROS-free, so it is tested without a graph. Every loop message is stamped with its sample; a
receiver judges a stamp against its own notion of the present sample, the largest stamp it
accepted or, where its clock is the stamps' timebase (wall time in realtime, ``/clock`` in
lockstep with sim time), its clock:

- a stamp more than ``ahead`` samples beyond the present is refused and counted
  (``stamp_ahead``): a bag played onto a live network, a wrong clock;
- a stamp older than the last one accepted is refused and counted (``stamp_backwards``),
  unless the sender's clock really restarted (``restarts``, see ``StampGate``);
- the stamp accepted last, seen again, is a resend (the lockstep plant repeats a sample whose
  answer it has not received).

Stores kept by stamp (fluxes waiting for their sensors, voltages, wrenches sent ahead) hold at
most a few samples; the one inserted first is dropped first and counted (``dropped``), so no
sequence of stamps can make them grow.
"""

from collections import OrderedDict

import numpy as np

NEW, REPEAT, RESTART, OLD, AHEAD = 'new', 'repeat', 'restart', 'old', 'ahead'
ACCEPTED = (NEW, RESTART)

#: Samples a stamp may lie beyond the present (the disturbance node sends one ahead).
AHEAD_SAMPLES = 4
#: Lockstep: how far a stamp may lie beyond the receiver's present [ns of rig time]. A node
#: off the critical path (the estimator under a law that needs no flux) lags the loop and its
#: shallow input queue drops samples, so its next sample may lie tens of samples ahead.
LOCKSTEP_SLACK_NS = 1_000_000_000
#: Copies of the same older stamp in a row after which its timeline is followed (a restart
#: of a lockstep sender, which resends its first sample until it is answered).
FOLLOW_SAMPLES = 3
#: Realtime: how far a stamp may lie ahead of the receiver's wall clock [ns] (clock offsets
#: between hosts, scheduling).
REALTIME_SLACK_NS = 100_000_000
#: Samples kept per stamp in a store.
STORE_SIZE = 16

#: Largest command any controller can send (the range of ``output_limit``) [V or N].
COMMAND_MAX = 1e7


class StampGate:
    """
    Accept or refuse the stamps of one input stream.

    A timeline is followed back (``RESTART``) only when the sender's clock really restarted,
    which the gate tells from a burst of old data (a bag played onto the live graph, a player
    sending every due message of its tick at once) as follows:

    - where the receiver's clock is the stamps' timebase (``now_ns``: wall time in realtime,
      ``/clock`` on sim time), a new timeline lies at the receiver's present: it is followed
      at once when that clock went back with it (beyond the window), and never when the stamp
      lies outside the window around the clock. A realtime sender's clock never goes back,
      so old data is refused for good;
    - otherwise (and for a restart shorter than the window), a restarted sender is a lockstep
      plant: it waits for the answer to its first sample and resends that same stamp until it
      gets one. ``follow`` copies of one older stamp in a row, with no sample of the present
      timeline between them, are that restart. Old data runs on (0, P, 2P, ... without waiting
      for an answer) and is refused sample by sample however long the burst, while the
      present timeline goes on being accepted.

    Parameters
    ----------
    period_ns : int
        Sample period [ns].
    ahead : int
        Samples a stamp may lie beyond the present.
    follow : int
        Copies of one older stamp in a row after which its timeline is followed.
    slack_ns : int
        Least window beyond the present [ns] (realtime clock offsets).

    """

    def __init__(self, period_ns, ahead=AHEAD_SAMPLES, follow=FOLLOW_SAMPLES, slack_ns=0):
        self.period_ns = int(period_ns)
        self.window_ns = max(int(ahead) * self.period_ns, int(slack_ns))
        self.follow = max(1, int(follow))
        self.last = None          # the stamp accepted last [ns]
        self.candidate = []       # stamps of a possible new timeline
        self.counts = {'stamp_ahead': 0, 'stamp_backwards': 0, 'restarts': 0}

    def present(self, now_ns=None):
        """
        Return the receiver's present sample [ns], or None before the first one.

        Parameters
        ----------
        now_ns : int, optional
            The receiver's clock [ns], when it is the stamps' timebase.

        """
        known = [v for v in (self.last, now_ns) if v is not None]
        return max(known) if known else None

    def check(self, stamp, now_ns=None):
        """
        Classify a stamp and take it as the present when accepted.

        Parameters
        ----------
        stamp : int
            The message's stamp [ns].
        now_ns : int, optional
            The receiver's clock [ns] when it is the stamps' timebase (None otherwise).

        Returns
        -------
        str
            ``NEW`` (newer than any accepted), ``REPEAT`` (the last one again), ``RESTART``
            (the first accepted sample of a new timeline), ``OLD`` or ``AHEAD`` (refused and
            counted).

        """
        stamp = int(stamp)
        present = self.present(now_ns)
        if present is not None and stamp > present + self.window_ns:
            self.counts['stamp_ahead'] += 1
            return AHEAD
        if self.last is None or stamp > self.last:
            self.last = stamp
            self.candidate.clear()
            return NEW
        if stamp == self.last:
            return REPEAT
        if self._restarted(stamp, now_ns):
            self.last = stamp
            self.candidate.clear()
            self.counts['restarts'] += 1
            return RESTART
        self.counts['stamp_backwards'] += 1
        return OLD

    def _restarted(self, stamp, now_ns):
        """Tell whether an older stamp starts a new timeline (see the class text)."""
        if now_ns is not None:
            if abs(stamp - now_ns) > self.window_ns:
                self.candidate.clear()
                return False  # a new timeline starts at the receiver's present
            if self.last - now_ns > self.window_ns:
                return True   # the receiver's own clock went back with the stamps
        c = self.candidate
        if c and stamp != c[-1]:
            c.clear()   # not a resend of the candidate's first sample: start over
        c.append(stamp)
        return len(c) >= self.follow

    def reset(self):
        """Forget the present (the next stamp is accepted as the first)."""
        self.last = None
        self.candidate.clear()


class StampStore:
    """
    Items kept by stamp, at most ``size``; the one inserted first is dropped first.

    Parameters
    ----------
    size : int
        Most items kept.

    """

    def __init__(self, size=STORE_SIZE):
        self.size = max(1, int(size))
        self.items = OrderedDict()
        self.dropped = 0

    def put(self, stamp, item):
        """Keep ``item`` under ``stamp`` [ns] (replacing an item of that stamp)."""
        self.items.pop(stamp, None)
        self.items[stamp] = item
        while len(self.items) > self.size:
            self.items.popitem(last=False)
            self.dropped += 1

    def get(self, stamp, default=None):
        """Return the item of ``stamp`` or ``default``."""
        return self.items.get(stamp, default)

    def pop(self, stamp, default=None):
        """Remove and return the item of ``stamp`` (``default`` if absent)."""
        return self.items.pop(stamp, default)

    def latest(self):
        """Return the item inserted last, or None."""
        return next(reversed(self.items.values())) if self.items else None

    def discard(self, predicate):
        """Drop every item whose stamp satisfies ``predicate(stamp)``."""
        for stamp in [s for s in self.items if predicate(s)]:
            del self.items[stamp]

    def clear(self):
        """Drop every item (not counted)."""
        self.items.clear()

    def __contains__(self, stamp):
        return stamp in self.items

    def __len__(self):
        return len(self.items)


class SampleJoin:
    """
    The inputs of one sample joined by stamp: sample k is complete when each part it needs is in.

    A part may belong to the sample itself (offset 0: the ``flux`` of k for the controller) or to
    an earlier one (the estimator propagates sample k with the ``voltage`` of k-1: offset
    ``-period``). Each part is kept in a bounded ``StampStore``; a sample completes at most once,
    and once it has, parts of it and of older samples are refused (a resend, a late repeat).

    Parameters
    ----------
    offsets : dict of str to int
        Part name -> stamp of the part minus stamp of the sample it serves [ns].
    size : int
        Items kept per part.

    """

    def __init__(self, offsets, size=STORE_SIZE):
        self.offsets = dict(offsets)
        self.stores = {name: StampStore(size) for name in self.offsets}
        self.done = None  # the stamp of the sample completed last [ns]

    def put(self, name, stamp, item, needs):
        """
        Keep part ``name`` of ``stamp`` [ns]; return the sample it completes, if any.

        Parameters
        ----------
        name : str
            Part name.
        stamp : int
            The part's stamp [ns].
        item : object
            The part.
        needs : callable
            ``needs(sample_stamp)`` -> the part names that sample must have.

        Returns
        -------
        tuple of (int, dict) or None
            ``(sample stamp, {part: item})`` when the sample is complete, else None.

        """
        sample = stamp - self.offsets[name]
        if self.done is not None and sample <= self.done:
            return None
        self.stores[name].put(stamp, item)
        return self.complete(sample, needs(sample))

    def complete(self, sample, names):
        """Return ``(sample, parts)`` if every part in ``names`` of ``sample`` is in, else None."""
        if self.done is not None and sample <= self.done:
            return None
        parts = {}
        for name in names:
            item = self.stores[name].get(sample + self.offsets[name])
            if item is None:
                return None
            parts[name] = item
        self.done = sample
        for name, store in self.stores.items():  # what only older samples could use
            oldest = sample + self.offsets[name]
            store.discard(lambda s: s < oldest)
        return sample, parts

    def get(self, name, stamp, default=None):
        """Return part ``name`` stamped ``stamp`` [ns] (``default`` if absent)."""
        return self.stores[name].get(stamp, default)

    def restart(self, sample, window_ns, clear=()):
        """
        Follow a new timeline starting at ``sample`` [ns].

        The parts named in ``clear`` are dropped; of the others, those ahead of ``sample`` by
        more than ``window_ns`` (the old timeline's; the new one's may have come first). The
        new timeline's first sample may then complete.
        """
        self.done = None
        for name, store in self.stores.items():
            if name in clear:
                store.clear()
            else:
                store.discard(lambda s: s > sample + window_ns)

    @property
    def dropped(self):
        """Parts dropped from the full stores, over all parts."""
        return sum(store.dropped for store in self.stores.values())


def window_gate(timing, period_ns):
    """
    Return the ``StampGate`` of a node's loop input for ``timing`` (``realtime``/``lockstep``).

    Parameters
    ----------
    timing : str
        Timing mode.
    period_ns : int
        Sample period [ns].

    """
    slack = REALTIME_SLACK_NS if timing == 'realtime' else LOCKSTEP_SLACK_NS
    return StampGate(period_ns, slack_ns=slack)


def clock_is_timebase(timing, use_sim_time):
    """
    Tell whether a node's clock is the timebase of the loop's stamps.

    Realtime stamps are wall time (the node's clock without sim time); lockstep stamps are
    the plant's ``/clock`` (the node's clock with sim time).
    """
    return (timing == 'realtime') != bool(use_sim_time)


#: A wrench is refused when it pushes a DOF harder than this multiple of the rig's own force
#: capacity (``Plant.force_capacity``: every magnet at the flux no iron carries).
WRENCH_MARGIN = 10.0


def wrench_bound(plant):
    """
    Largest generalized disturbance accepted per DOF [N or N m], shape (ndof,).

    ``WRENCH_MARGIN`` times what the rig's magnets can push at most: a wrench beyond it is no
    physical load of this rig, and the integrator's work grows with it.
    """
    return WRENCH_MARGIN * np.asarray(plant.force_capacity(), dtype=float)


def injection_bound():
    """Largest |sensor injection| accepted [m or rad] (the range of ``injection_amplitude``)."""
    return float(_spec_high('injection_amplitude'))


def _spec_high(name):
    from ..core.disturbances import DisturbanceParams
    for field, _default, meta in DisturbanceParams.specs():
        if field == name:
            return max(abs(meta['low']), abs(meta['high']))
    raise KeyError(name)


def check_wrench(plant, values, bound):
    """
    Return the reason a wrench ``[fx, fy, fz, tx, ty, tz]`` is refused, or None.

    Parameters
    ----------
    plant : Plant
        The rig (its map of a wrench onto the DOFs).
    values : ndarray, shape (6,)
        Force [N] and torque [N m] in the rig frame.
    bound : ndarray, shape (ndof,)
        Largest generalized disturbance per DOF (``wrench_bound``) [N or N m].

    """
    values = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(values)):
        return 'wrench is not finite'
    with np.errstate(all='ignore'):
        d = np.abs(plant.wrench_to_generalized(values[:3], values[3:]))
    over = ~(d <= bound)  # NaN (inf - inf in the map) is over as well
    if over.any():
        j = int(np.argmax(over))
        return (f'wrench pushes {plant.DOFS[j]} with {d[j]:g}, beyond {bound[j]:g} '
                f'({WRENCH_MARGIN:g} times the rig\'s force capacity)')
    return None


class HeldInput:
    """
    The latest value of an input the plant holds between samples, for at most ``timeout_s``.

    As a voltage has its watchdog: a wrench or a sensor injection that is not renewed within
    ``timeout_s`` (the plant's ``watchdog_ms``) expires, and the plant goes on without it; each
    expiry is counted. The clock is the caller's (wall time in realtime, rig time in lockstep).

    Parameters
    ----------
    timeout_s : float
        Longest hold [s].

    """

    def __init__(self, timeout_s):
        self.timeout_s = float(timeout_s)
        self.value = None
        self.since = None
        self.expired = 0

    def put(self, value, now_s):
        """Hold ``value`` from ``now_s`` [s] on."""
        self.value, self.since = value, float(now_s)

    def get(self, now_s):
        """Return the value held at ``now_s`` [s], or None once it expired (counted)."""
        if self.value is not None and now_s - self.since > self.timeout_s:
            self.value = None
            self.expired += 1
        return self.value
