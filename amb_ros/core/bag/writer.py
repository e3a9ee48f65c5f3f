"""
Write a simulated run into a rosbag2 bag (mcap or sqlite3) with the loop's topics.

Every message carries the sample stamp; the bag time of a message is its sample time, so a bag
of ``amb sim`` replays with the loop's timing. Metadata of the run (model, scenario, rate,
supply limit) goes into the bag's custom data for ``amb analyze``. The fixed-layout topics are
encoded as arrays and written in bulk (``bulk``); the bag is the same as written message by
message.
"""

import json
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from . import topics as T
from .cdr import JointStateCodec, WrenchStampedCodec

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
BAG_VERSION = 9  # rosbag2 metadata version of Jazzy


def typestore():
    """Return the Jazzy store of message types (``Stores.LATEST`` is a newer distribution)."""
    return get_typestore(Stores.ROS2_JAZZY)


def open_writer(path, storage='mcap'):
    """
    Open a rosbags Writer on a new bag folder.

    Raises
    ------
    ValueError
        On an unknown storage or an existing path.

    """
    if storage not in STORAGES:
        raise ValueError(f'unknown storage {storage!r}; valid: {", ".join(STORAGES)}')
    path = Path(path)
    if path.exists():
        raise ValueError(f'bag {path} already exists')
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = Writer(path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
    writer.open()
    return writer


def string_message(store, text):
    """CDR bytes of a ``std_msgs/String``."""
    cls = store.types[T.STRING]
    return store.serialize_cdr(cls(data=text), T.STRING)


def wrench_message(store, stamp_ns, frame_id, force, torque):
    """CDR bytes of a ``geometry_msgs/WrenchStamped``."""
    ty = store.types
    msg = ty[T.WRENCH](
        header=ty['std_msgs/msg/Header'](
            stamp=ty['builtin_interfaces/msg/Time'](sec=int(stamp_ns // 10**9),
                                                    nanosec=int(stamp_ns % 10**9)),
            frame_id=frame_id),
        wrench=ty['geometry_msgs/msg/Wrench'](
            force=ty['geometry_msgs/msg/Vector3'](x=float(force[0]), y=float(force[1]),
                                                  z=float(force[2])),
            torque=ty['geometry_msgs/msg/Vector3'](x=float(torque[0]), y=float(torque[1]),
                                                   z=float(torque[2]))))
    return store.serialize_cdr(msg, T.WRENCH)


def diagnostics_message(store, stamp_ns, statuses):
    """
    CDR bytes of a ``diagnostic_msgs/DiagnosticArray``.

    Parameters
    ----------
    store : Typestore
        The Jazzy type store.
    stamp_ns : int
        Header stamp [ns].
    statuses : list of (str, int, str, dict)
        ``(name, level, message, values)`` per node.

    """
    ty = store.types
    status = [ty['diagnostic_msgs/msg/DiagnosticStatus'](
        level=int(level), name=name, message=message, hardware_id='amb_ros',
        values=[ty['diagnostic_msgs/msg/KeyValue'](key=k, value=str(v))
                for k, v in values.items()]) for name, level, message, values in statuses]
    msg = ty[T.DIAGNOSTICS](
        header=ty['std_msgs/msg/Header'](
            stamp=ty['builtin_interfaces/msg/Time'](sec=int(stamp_ns // 10**9),
                                                    nanosec=int(stamp_ns % 10**9)),
            frame_id=''), status=status)
    return store.serialize_cdr(msg, T.DIAGNOSTICS)


# The JointState topics of a run: (topic, names, (position, velocity, effort)). ``names`` is
# the attribute of the Run that names the joints ('coils' or 'dofs'); each field is a key of
# ``run.arrays`` (or of ``run.shadow``) holding an (n, len(names)) array, or None. A key that
# the run does not have leaves its field empty, so the table may name arrays that only some
# runs have; a topic whose names attribute the run lacks is left out. ``joint_topics``
# appends one topic per shadow law of the controller.
JOINT_TOPICS = (
    (T.SENSORS, 'coils', ('gaps', 'gap_rates', 'currents')),
    (T.FLUX, 'coils', ('flux_est', None, 'force_est')),
    (T.VOLTAGE, 'coils', (None, None, 'voltage')),
    (T.TRUTH_ROTOR, 'dofs', ('q', 'qd', 'Q')),
    (T.TRUTH_COILS, 'coils', ('flux', None, 'force')),
    (T.SENSOR_INJECTION, 'dofs', ('injection', None, None)),
    (T.REFERENCE, 'dofs', ('reference', None, None)),
)


def joint_topics(run):
    """
    List the JointState topics of a run in bag order, with the arrays of their fields.

    Parameters
    ----------
    run : simulation.Run
        The simulated run (``arrays``, ``shadow``, ``coils``, ``dofs``).

    Returns
    -------
    list of (str, tuple of str, tuple)
        ``(topic, names, (position, velocity, effort))`` per topic: ``JOINT_TOPICS``, then one
        ``controller/shadow/<law>`` per shadow law (effort = the law's output). Each field is
        an ndarray of shape (n, width) or None (empty field, also for a key the run lacks).
        Topics whose names attribute the run lacks (or is None) are left out.

    """
    arrays = dict(run.arrays, **run.shadow)
    n = len(run.arrays['stamp_ns'])
    table = [(topic, getattr(run, names), keys) for topic, names, keys in JOINT_TOPICS
             if getattr(run, names, None) is not None]  # a run without such joints: no topic
    table += [(T.SHADOW_PREFIX + name, run.coils, (None, None, name)) for name in run.shadow]

    def field(key):
        values = arrays.get(key) if key else None
        return None if values is None else np.asarray(values, np.float64).reshape(n, -1)

    return [(topic, tuple(names), tuple(field(k) for k in keys)) for topic, names, keys in table]


def _law_changes(laws):
    """Return the samples where the active law changes (the first sample included)."""
    laws = np.asarray(laws)
    if not len(laws):
        return []
    return np.concatenate(([0], np.flatnonzero(laws[1:] != laws[:-1]) + 1)).tolist()


def _diagnostics(store, run, k, fallbacks):
    a = run.arrays
    touchdown = a.get('touchdown')
    return diagnostics_message(store, int(a['stamp_ns'][k]), [('amb sim', 0, 'ok', {
        'active_law': run.laws[k],
        'touchdown': bool(touchdown[k]) if touchdown is not None else False,
        'fallbacks': int(fallbacks)})])


def write_run(run, path, storage='mcap', metadata=None, bulk=True):
    """
    Write a ``Run`` of the in-process simulator into a bag.

    Per sample k (bag time = header stamp = ``stamp_ns[k]``): ``controller/active_law`` if
    the law changed, each topic of ``joint_topics`` in order, ``disturbance``, and
    ``/diagnostics`` every ``rate_hz`` samples (once per second).

    Parameters
    ----------
    run : simulation.Run
        The simulated run.
    path : str or Path
        New bag folder.
    storage : str
        ``mcap`` (default) or ``sqlite3``.
    metadata : dict, optional
        Extra custom data (JSON-serializable values).
    bulk : bool
        Encode the fixed-layout topics as arrays and write them without a call per message
        (``bulk.write_messages``; the same bag, byte for byte in mcap, and many times
        faster). False writes message by message through rosbags' ``Writer.write``.

    Returns
    -------
    Path

    """
    from . import bulk as B
    store = typestore()
    writer = open_writer(path, storage)
    a = run.arrays
    model = run.model
    joint = joint_topics(run)
    try:
        conns = {topic: writer.add_connection(T.bag_topic(topic), T.JOINT_STATE,
                                              typestore=store) for topic, _, _ in joint}
        for topic, msgtype in ((T.DISTURBANCE, T.WRENCH), (T.ACTIVE_LAW, T.STRING),
                               ('/diagnostics', T.DIAGNOSTICS)):
            conns[topic] = writer.add_connection(T.bag_topic(topic), msgtype, typestore=store)
        stamps = np.asarray(a['stamp_ns'], np.int64)
        wrench = np.asarray(a['wrench'], np.float64).reshape(len(stamps), 6)
        per_second = max(1, int(round(run.rate_hz)))
        fallback = a.get('fallback')
        fallbacks = (np.zeros(len(stamps), np.int64) if fallback is None
                     else np.cumsum(np.asarray(fallback, np.int64)))
        if bulk and B.supported(writer):
            fixed = [B.FixedTopic(conns[topic], B.JointStateEncoder.for_arrays(
                JointStateCodec(names, model), *fields), fields)
                for topic, names, fields in joint]
            fixed.append(B.FixedTopic(conns[T.DISTURBANCE],
                                      B.WrenchStampedEncoder(WrenchStampedCodec(model)),
                                      (wrench,)))
            before = [(k, conns[T.ACTIVE_LAW], string_message(store, run.laws[k]))
                      for k in _law_changes(run.laws)]
            after = [(k, conns['/diagnostics'], _diagnostics(store, run, k, fallbacks[k]))
                     for k in range(0, len(stamps), per_second)]
            B.write_messages(writer, stamps, fixed, before, after)
        else:
            _write_each(writer, store, run, conns, joint, stamps, wrench, per_second,
                        fallbacks)
        custom = {'model': model, 'scenario': run.scenario, 'rate_hz': run.rate_hz,
                  'law_output': run.law_output, 'source': 'amb sim'}
        custom.update(metadata or {})
        for key, value in custom.items():
            writer.set_custom_data(f'amb_ros.{key}', json.dumps(value))
    finally:
        writer.close()
    return Path(path)


def _write_each(writer, store, run, conns, joint, stamps, wrench, per_second, fallbacks):
    """Write message by message through ``Writer.write`` (the reference of the bulk path)."""
    model = run.model
    codecs = {topic: JointStateCodec(names, model) for topic, names, _ in joint}
    wrench_codec = WrenchStampedCodec(model)
    empty = np.zeros(0)
    last_law = None
    for k, stamp in enumerate(stamps.tolist()):
        if run.laws[k] != last_law:
            last_law = run.laws[k]
            writer.write(conns[T.ACTIVE_LAW], stamp, string_message(store, last_law))
        for topic, _, fields in joint:
            pos, vel, eff = (empty if f is None else f[k] for f in fields)
            writer.write(conns[topic], stamp, codecs[topic].encode(stamp, pos, vel, eff))
        writer.write(conns[T.DISTURBANCE], stamp,
                     wrench_codec.encode(stamp, wrench[k, :3], wrench[k, 3:]))
        if k % per_second == 0:
            writer.write(conns['/diagnostics'], stamp,
                         _diagnostics(store, run, k, fallbacks[k]))
