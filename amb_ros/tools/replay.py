"""
``amb replay BAG --law LAW``: what another law would have commanded on these measurements.

The recorded ``sensors`` run open loop through the flux estimator and the chosen law (gains
and estimator settings from the bag's scenario with the overrides the run was made with, which
``amb sim`` and ``amb run`` store in the bag, and ``-p`` overrides on top; the scripted changes
of ``--at`` are not replayed); the new bag holds the
recorded topics and the replayed command on ``controller/shadow/<law>`` next to the recorded
``voltage``, so ``amb analyze`` compares the two (``shadow_rms_difference``).
"""

import json
import sys
from pathlib import Path

import numpy as np

from ..core.bag import topics as T
from ..core.bag.cdr import JointStateCodec
from ..core.bag.reader import BagError, read_bag
from ..core.bag.writer import open_writer, typestore
from ..core.controller_core import ControllerCore
from ..core.estimators import EstimatorParams, FluxEstimator
from ..core.metrics import find_model
from ..core.plants import make_plant
from ..core.scenario import Scenario
from ..core.signals import Measurement


def replay(data, law, overrides=()):
    """
    Run a bag's sensor samples through the estimator and ``law``.

    Parameters
    ----------
    data : Recording
        A bag with ``sensors`` and ``voltage``.
    law : str
        Law to replay.
    overrides : sequence of str
        ``node.param:=value`` on top of the bag's scenario and of the overrides the run was
        made with (the custom data ``overrides``).

    Returns
    -------
    stamps : ndarray of int64, shape (n,)
    commands : ndarray, shape (n, ncoil)
        What the law would have commanded.
    flux : ndarray, shape (n, ncoil)
        The replayed flux estimate.

    """
    sensors, voltage = data.joint(T.SENSORS), data.joint(T.VOLTAGE)
    if sensors is None or voltage is None or not len(sensors):
        raise BagError(f'{data.path}: replay needs the sensors and voltage topics')
    model, _ = find_model(data)
    if model is None:
        raise BagError(f'{data.path}: no rig in the custom data, frame_id or joint names')
    name = data.custom.get('scenario')
    scenario = Scenario.load(name) if name else Scenario('bag', {'/**': {'ros__parameters': {
        'model': model}}})
    scenario.override([*(data.custom.get('overrides') or ()), f'controller.law:={law}',
                       'controller.shadow_laws:=[]', *overrides])
    period = int(np.median(np.diff(sensors.stamp_ns))) if len(sensors) > 1 else 10**6
    plant = make_plant(model, data.custom.get('rig') or scenario.rig('controller'))
    params, gains = scenario.controller_params()
    core = ControllerCore(plant, params, gains, period * 1e-9)
    est_values = scenario.core_params('flux_estimator')
    estimator = FluxEstimator(make_plant(model, data.custom.get('rig') or {}),
                              EstimatorParams.from_dict(est_values), period * 1e-9)
    applied = dict(zip(voltage.stamp_ns.tolist(), voltage.effort))
    t0 = int(sensors.stamp_ns[0])
    commands = np.zeros_like(sensors.effort)
    flux = np.zeros_like(sensors.effort)
    for k, stamp in enumerate(sensors.stamp_ns.tolist()):
        meas = Measurement(stamp - t0, sensors.position[k], sensors.velocity[k],
                           sensors.effort[k])
        estimate = estimator.update(meas, applied.get(stamp - period))
        out, _, _ = core.compute(meas, estimate)
        commands[k] = out
        flux[k] = estimate.flux
    return sensors.stamp_ns, commands, flux


def write_replay(data, law, out_path, stamps, commands, flux):
    """Write the recorded loop topics and the replayed command into a new bag."""
    store = typestore()
    writer = open_writer(out_path)
    try:
        sensors = data.joint(T.SENSORS)
        names, frame = sensors.names, sensors.frame_id
        topics = {}
        for topic, series in data.joints.items():
            if topic.startswith('/' + T.SHADOW_PREFIX) or topic == '/flux':
                continue
            topics[topic] = series
        conns = {topic: writer.add_connection(topic, T.JOINT_STATE, typestore=store)
                 for topic in list(topics) + ['/flux', '/' + T.SHADOW_PREFIX + law]}
        for topic, series in topics.items():
            codec = JointStateCodec(series.names, series.frame_id)
            for k in range(len(series)):
                writer.write(conns[topic], int(series.bag_ns[k]),
                             codec.encode(int(series.stamp_ns[k]), series.position[k],
                                          series.velocity[k], series.effort[k]))
        codec = JointStateCodec(names, frame)
        empty = np.zeros(0)
        for k, stamp in enumerate(stamps.tolist()):
            bag_ns = int(sensors.bag_ns[k])
            writer.write(conns['/flux'], bag_ns, codec.encode(stamp, flux[k], empty, empty))
            writer.write(conns['/' + T.SHADOW_PREFIX + law], bag_ns,
                         codec.encode(stamp, empty, empty, commands[k]))
        for key, value in dict(data.custom, replayed_law=law,
                               source=f'amb replay of {data.path}').items():
            writer.set_custom_data(f'amb_ros.{key}', json.dumps(value))
    finally:
        writer.close()
    return Path(out_path)


def main(args):
    """Entry of ``amb replay``."""
    try:
        data = read_bag(args.bag)
        stamps, commands, flux = replay(data, args.law, args.param)
        out = Path(args.out) if args.out else Path(f'{args.bag.rstrip("/")}_replay_{args.law}')
        write_replay(data, args.law, out, stamps, commands, flux)
    except (BagError, ValueError) as err:
        print(f'amb replay: error: {err}', file=sys.stderr)
        return 2
    recorded = data.joint(T.VOLTAGE)
    common, ia, ib = np.intersect1d(stamps, recorded.stamp_ns, return_indices=True)
    diff = commands[ia] - recorded.effort[ib]
    print(f'replayed {len(stamps)} samples through {args.law}: rms difference to the recorded '
          f'command {np.sqrt(np.mean(diff ** 2)):.4g} V; bag: {out}')
    return 0
