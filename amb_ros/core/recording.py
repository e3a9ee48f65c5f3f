"""
One recording type for everything the loop produced.

``amb sim`` fills it, the bag reader returns it, and the writer, the metrics, the plots and
the tests read it.

A ``Recording`` holds one ``JointSeries`` per JointState topic (arrays over the samples, laid
out as the topic's messages are: ``bag.topics.JOINT_LAYOUT`` says which quantity sits in
``position``, ``velocity`` and ``effort``), the wrench topics, the string topics and, from
``amb sim``, a few per-sample flags that the network reports on ``/diagnostics`` instead
(``touchdown``, ``saturated``, ``fallback``). ``recording['q']`` looks a quantity up by name
(python-control's ``TimeResponseData`` idea: one object, named views).
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .bag import topics as T


@dataclass
class JointSeries:
    """
    A JointState topic as arrays.

    Attributes
    ----------
    names : list of str
        Joint names (the coils, the DOFs, or the law state entries).
    stamp_ns, bag_ns : ndarray of int64, shape (n,)
        Header stamps and bag times [ns].
    position, velocity, effort : ndarray, shape (n, len(names)) or (n, 0)

    """

    names: list
    stamp_ns: np.ndarray
    bag_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    frame_id: str = ''

    def __len__(self):
        return len(self.stamp_ns)

    @classmethod
    def empty(cls, names, n, fields, frame_id=''):
        """
        Allocate a series of ``n`` samples with the fields in ``fields`` (others empty).

        Parameters
        ----------
        names : sequence of str
            Joint names.
        n : int
            Samples.
        fields : tuple of bool
            Which of position, velocity, effort the topic carries.
        frame_id : str
            ``header.frame_id`` of the topic (the model).

        """
        width = len(names)
        arrays = [np.zeros((n, width if on else 0)) for on in fields]
        stamps = np.zeros(n, dtype=np.int64)
        return cls(list(names), stamps, stamps, *arrays, frame_id=frame_id)


@dataclass
class Recording:
    """
    Everything recorded of one run, from ``amb sim`` or read from a bag.

    Attributes
    ----------
    path : Path or None
        The bag folder it was read from (None for a simulated run not yet written).
    joints : dict of str to JointSeries
        JointState topics by absolute name.
    wrenches : dict of str to (ndarray, ndarray)
        WrenchStamped topics: stamps [ns] (n,) and force/torque (n, 6).
    strings : dict of str to list of (int, str)
        String topics: ``(bag time [ns], text)``.
    counts : dict of str to int
        Messages per topic.
    custom : dict
        The run's custom data (model, scenario, rate, ...).
    samples : dict of str to ndarray
        Per-sample flags of a simulated run (``touchdown``, ``saturated``, ``fallback``).
    skipped, storage
        What could not be read, and the storage plugin.

    """

    path: Path = None
    joints: dict = field(default_factory=dict)
    wrenches: dict = field(default_factory=dict)
    strings: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    custom: dict = field(default_factory=dict)
    samples: dict = field(default_factory=dict)
    skipped: list = field(default_factory=list)
    storage: str = ''

    def joint(self, topic):
        """Return the JointSeries of ``topic`` (relative or absolute name) or None."""
        return self.joints.get(T.bag_topic(topic))

    def __getitem__(self, quantity):
        """
        Look a quantity up by name.

        ``stamp_ns``, ``wrench``, a per-sample flag, or one of the quantities of
        ``JOINT_LAYOUT`` (``gaps``, ``voltage``, ``q``, ``flux``, ...).
        """
        if quantity in self.samples:
            return self.samples[quantity]
        if quantity == 'stamp_ns':
            return self.joint(T.SENSORS).stamp_ns
        if quantity == 'wrench':
            return self.wrenches[T.bag_topic(T.DISTURBANCE)][1]
        topic, slot = T.QUANTITIES[quantity]
        return getattr(self.joint(topic), slot)

    @property
    def rate_hz(self):
        """Control rate of the run [Hz] (custom data)."""
        return float(self.custom['rate_hz'])

    @property
    def plant(self):
        """Build the rig of the run from the custom data (``model``, ``rig`` overrides)."""
        from .plants import make_plant
        return make_plant(self.custom['model'], self.custom.get('rig') or {})

    @property
    def laws(self):
        """Name of the law driving the coils at each sample (from ``controller/active_law``)."""
        changes = self.strings.get(T.bag_topic(T.ACTIVE_LAW), [])
        stamps = self['stamp_ns']
        names = np.empty(len(stamps), dtype=object)
        for bag_ns, name in changes:
            names[stamps >= bag_ns] = name
        return names.tolist()
