"""
Write a simulated run into a rosbag2 bag (mcap or sqlite3) with the loop's topics.

Every message carries the sample stamp; the bag time of a message is its sample time, so a bag
of ``amb sim`` replays with the loop's timing. Metadata of the run (model, scenario, rate,
supply limit) goes into the bag's custom data for ``amb analyze``.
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


def write_run(run, path, storage='mcap', metadata=None):
    """
    Write a ``Run`` of the in-process simulator into a bag.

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

    Returns
    -------
    Path

    """
    store = typestore()
    writer = open_writer(path, storage)
    a = run.arrays
    model = run.model
    coils, dofs = run.coils, run.dofs
    joint = [(T.SENSORS, coils, ('gaps', 'gap_rates', 'currents')),
             (T.FLUX, coils, ('flux_est', None, 'force_est')),
             (T.VOLTAGE, coils, (None, None, 'voltage')),
             (T.TRUTH_ROTOR, dofs, ('q', 'qd', 'Q')),
             (T.TRUTH_COILS, coils, ('flux', None, 'force')),
             (T.SENSOR_INJECTION, dofs, ('injection', None, None)),
             (T.REFERENCE, dofs, ('reference', None, None))]
    joint += [(T.SHADOW_PREFIX + name, coils, (None, None, name)) for name in run.shadow]
    arrays = dict(a, **run.shadow)
    try:
        conns = {topic: writer.add_connection(T.bag_topic(topic), T.JOINT_STATE,
                                              typestore=store) for topic, _, _ in joint}
        for topic, msgtype in ((T.DISTURBANCE, T.WRENCH), (T.ACTIVE_LAW, T.STRING),
                               ('/diagnostics', T.DIAGNOSTICS)):
            conns[topic] = writer.add_connection(T.bag_topic(topic), msgtype, typestore=store)
        codecs = {topic: JointStateCodec(names, model) for topic, names, _ in joint}
        fields = {topic: [arrays[f] if f else None for f in keys] for topic, _, keys in joint}
        wrench_codec = WrenchStampedCodec(model)
        empty = np.zeros(0)
        stamps = a['stamp_ns']
        wrench = a['wrench']
        last_law = None
        per_second = int(round(run.rate_hz))
        for k, stamp in enumerate(stamps.tolist()):
            if run.laws[k] != last_law:
                last_law = run.laws[k]
                writer.write(conns[T.ACTIVE_LAW], stamp, string_message(store, last_law))
            for topic, _, _ in joint:
                pos, vel, eff = (empty if f is None else f[k] for f in fields[topic])
                writer.write(conns[topic], stamp, codecs[topic].encode(stamp, pos, vel, eff))
            writer.write(conns[T.DISTURBANCE], stamp,
                         wrench_codec.encode(stamp, wrench[k, :3], wrench[k, 3:]))
            if k % per_second == 0:
                writer.write(conns['/diagnostics'], stamp, diagnostics_message(
                    store, stamp, [('amb sim', 0, 'ok', {
                        'active_law': run.laws[k], 'touchdown': bool(a['touchdown'][k]),
                        'fallbacks': int(a['fallback'][:k + 1].sum())})]))
        custom = {'model': model, 'scenario': run.scenario, 'rate_hz': run.rate_hz,
                  'law_output': run.law_output, 'source': 'amb sim'}
        custom.update(metadata or {})
        for key, value in custom.items():
            writer.set_custom_data(f'amb_ros.{key}', json.dumps(value))
    finally:
        writer.close()
    return Path(path)
