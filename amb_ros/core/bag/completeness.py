"""
Whether a recording holds every sample: one message per sample on every per-sample loop topic.

A lockstep run of N samples stamps sample k with ``k * period`` (from 0); each topic of
``topics.PER_SAMPLE_TOPICS`` carries sample 0 .. N-1, the disturbance node's two (wrench and
sensor injection) also the ``DISTURBANCE_LEAD`` samples after them. ``SampleTracker`` follows
that while a recorder writes (a flag per sample and topic, so a resend or a duplicate is
counted once); ``bag_completeness`` says the same of a recording read back. A sample that DDS
could not deliver (the unread samples of a killed writer) is then named, never lost silently.
"""

import numpy as np

from . import topics as T


def expected_samples(topic, samples):
    """Return the samples ``topic`` carries in a run of ``samples`` (the lead topics more)."""
    return samples + (T.DISTURBANCE_LEAD if topic in T.LEAD_TOPICS else 0)


class SampleTracker:
    """
    The samples of a lockstep run a recorder has, per topic.

    Parameters
    ----------
    samples : int
        Samples N of the run.
    period_ns : int
        Sample period [ns].
    topics : dict of str to str
        Recorded topic name (resolved, e.g. ``/rig1/voltage``) -> its ``PER_SAMPLE_TOPICS``
        name (``voltage``).

    """

    def __init__(self, samples, period_ns, topics):
        self.samples = int(samples)
        self.period_ns = int(period_ns)
        self.topics = dict(topics)
        self.seen = {name: np.zeros(expected_samples(loop, self.samples), dtype=bool)
                     for name, loop in self.topics.items()}

    def note(self, topic, stamp_ns):
        """
        Note a message of ``topic`` stamped ``stamp_ns`` [ns]; return True if it is a new sample.

        Stamps off the sample grid or outside the run are not samples of it (ignored).
        """
        flags = self.seen.get(topic)
        if flags is None or stamp_ns is None or stamp_ns < 0 or stamp_ns % self.period_ns:
            return False
        k = stamp_ns // self.period_ns
        if k >= len(flags) or flags[k]:
            return False
        flags[k] = True
        return True

    def counts(self):
        """Return ``{topic: (samples held, samples expected)}``."""
        return {topic: (int(flags.sum()), len(flags)) for topic, flags in self.seen.items()}

    def missing(self):
        """Return ``[(topic, held, expected)]`` of the topics not complete."""
        return [(t, held, want) for t, (held, want) in self.counts().items() if held < want]

    def last_sample_seen(self, topic):
        """Tell whether the run's last sample (N - 1) of ``topic`` is in."""
        flags = self.seen.get(topic)
        return flags is not None and self.samples > 0 and bool(flags[self.samples - 1])


def bag_completeness(data, samples, period_ns):
    """
    Count the samples of each per-sample loop topic in a recording.

    Parameters
    ----------
    data : Recording
        Read from a bag (``read_bag``; a rig namespace already stripped).
    samples : int
        Samples N of the lockstep run.
    period_ns : int
        Sample period [ns].

    Returns
    -------
    dict of str to (int, int)
        ``{topic: (distinct samples held, samples expected)}`` for ``PER_SAMPLE_TOPICS``.

    """
    tracker = SampleTracker(samples, period_ns, {t: t for t in T.PER_SAMPLE_TOPICS})
    for topic in T.PER_SAMPLE_TOPICS:
        if topic == T.DISTURBANCE:
            stamps = data.wrenches.get(T.bag_topic(topic), (np.zeros(0, np.int64),))[0]
        else:
            series = data.joint(topic)
            stamps = np.zeros(0, np.int64) if series is None else series.stamp_ns
        for stamp in np.unique(np.asarray(stamps, dtype=np.int64)):
            tracker.note(topic, int(stamp))
    return tracker.counts()


def describe_missing(counts):
    """Word the incomplete topics of ``{topic: (held, expected)}``: ``'voltage 242 of 300'``."""
    return ', '.join(f'{t} {held} of {want}' for t, (held, want) in counts.items()
                     if held < want)
