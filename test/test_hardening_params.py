"""Parameters: ranges, unknown names, safety limits only tightened, rig-aware refusals."""

import math
import os
import random
import re
import subprocess
import sys

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from rosnet import BASE_DOMAIN, isolate, wait_for
from amb_ros.core.controller_core import ControllerCore, ControllerParams
from amb_ros.core.params import ParameterError
from amb_ros.core.plant_runner import PlantRunner
from amb_ros.core.plants import PlantParams, make_plant
from amb_ros.core.scenario import NODE_PARAMS, PlantNodeParams, Scenario

isolate()


def runner(model='beam', rate=10000.0, **options):
    return PlantRunner(make_plant(model, {}, PlantParams(**options)), rate)


def limit_fields():
    """Every safety-limit field: (class, name, kind, low, high)."""
    out = []
    for cls in (PlantParams, ControllerParams, *NODE_PARAMS.values()):
        for name, _, meta in cls.specs():
            if meta.get('safety'):
                out.append((cls, name, meta['safety'], meta['low'], meta['high']))
    return out


def test_the_safety_limits_are_declared():
    names = {name for _, name, _, _, _ in limit_fields()}
    assert {'v_max', 'watchdog_ms', 'output_limit', 'voltage_bound'} <= names


@pytest.mark.parametrize('cls, name, kind, low, high', limit_fields(),
                         ids=lambda v: v if isinstance(v, str) else '')
def test_a_safety_limit_is_only_tightened_at_runtime(cls, name, kind, low, high):
    """Property: a runtime change is refused exactly when it raises the effective limit."""
    rng = random.Random(name)
    values = [low, high, 0.0 if kind == 'upper0' else low] + [
        rng.choice([low + (high - low) * rng.random() ** 3, float(rng.randint(1, 100))])
        for _ in range(40)]
    values = [v for v in values if low <= v <= high]
    effective = (lambda v: math.inf if v == 0 else v) if kind == 'upper0' else (lambda v: v)
    for _ in range(60):
        old, new = rng.choice(values), rng.choice(values)
        before, after = cls(**{name: old}), cls(**{name: new})
        if effective(new) > effective(old):
            with pytest.raises(ParameterError, match='only be tightened.*restart'):
                before.check_tightening(after)
        else:
            before.check_tightening(after)


def test_the_plant_runner_refuses_loosening_and_rig_invalid_changes():
    beam = runner(v_max=50.0, watchdog_ms=50.0)
    for change, reason in (({'v_max': 0.0}, 'tightened'), ({'v_max': 60.0}, 'tightened'),
                           ({'watchdog_ms': 80.0}, 'tightened'),
                           ({'watchdog_ms': 0.0}, 'below the minimum'),
                           ({'initial_position': [0.0] * 100_000}, 'at most'),
                           ({'initial_position': [0.0, 0.0, 0.0]}, 'expected 1 values'),
                           ({'v_max': float('nan')}, 'not finite')):
        with pytest.raises(ParameterError, match=reason):
            beam.prepare(change)
    beam.commit(beam.prepare({'v_max': 20.0, 'watchdog_ms': 10.0}))
    beam.apply_pending()
    assert (beam.options.v_max, beam.options.watchdog_ms) == (20.0, 10.0)
    chopper = runner(amplifier='chopper', v_max=24.0)
    with pytest.raises(ParameterError, match='chopper amplifier needs'):
        chopper.prepare({'v_max': 0.0})  # valid alone (0 = unlimited), not for this rig
    slow = runner(rate=500.0, watchdog_ms=50.0)
    with pytest.raises(ParameterError, match='shorter than two samples'):
        slow.prepare({'watchdog_ms': 3.0})
    with pytest.raises(ParameterError, match='shorter than two samples'):
        runner(rate=500.0, watchdog_ms=3.0)


def test_the_controller_core_refuses_a_looser_output_limit():
    plant = make_plant('beam', {})
    core = ControllerCore(plant, ControllerParams(output_limit=100.0), {}, 1e-4)
    with pytest.raises(ParameterError, match='output_limit.*tightened'):
        core.prepare({'output_limit': 1e3})
    core.commit(core.prepare({'output_limit': 50.0}))
    core.apply_pending()
    assert core.params.output_limit == 50.0
    for bad in ([''], ['pid', 'no_such_law'], ['pid'] * 100):
        with pytest.raises(ParameterError):
            core.prepare({'shadow_laws': bad})
    with pytest.raises(ParameterError, match='empty'):
        core.prepare({'law': ''})


@pytest.mark.parametrize('name, value', [
    ('voltage_bound', float('nan')), ('voltage_bound', float('inf')), ('voltage_bound', -1.0),
    ('lockstep_timeout_s', float('nan')), ('lockstep_timeout_s', -5.0),
    ('lockstep_timeout_s', 0.0), ('run_steps', -1), ('expected_subscribers', -1)])
def test_node_only_values_out_of_range_are_refused(name, value):
    with pytest.raises(ParameterError):
        PlantNodeParams(**{name: value})
    with pytest.raises(ParameterError):
        Scenario.load('beam_pid').override([f'plant.{name}:={value!r}']).validate()


def test_scenarios_refuse_unknown_node_parameters_and_sim_time_in_realtime():
    with pytest.raises(ParameterError, match='unknown parameter.*run_steps'):
        Scenario.load('beam_pid').override(['controller.run_steps:=5']).validate()
    with pytest.raises(ParameterError, match='use_sim_time'):
        Scenario.load('beam_pid').override(['/**.timing:=realtime',
                                            'plant.use_sim_time:=true']).validate()
    Scenario.load('beam_pid').override(['plant.run_steps:=0',
                                        'plant.voltage_bound:=0.0']).validate()


def node(*params):
    """Start a plant node with ``-p`` parameters; return the process."""
    args = [sys.executable, '-m', 'amb_ros.nodes.plant', '--ros-args']
    for p in params:
        args += ['-p', p]
    env = dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + 3))
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


@pytest.mark.network
@pytest.mark.parametrize('param', ['run_steps:=-1', 'lockstep_timeout_s:=-5.0',
                                   'voltage_bound:=.nan', 'watchdog_ms:=0.0', 'no_such:=1',
                                   'use_sim_time:=true'])
def test_a_plant_started_with_a_bad_parameter_says_why_in_one_line(param):
    process = node('model:=beam', 'rate_hz:=1000.0', 'timing:=realtime', param)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('plant: error:'), err
    assert lines[0].startswith(f'plant: error: parameter {param.split(":=")[0]}: '), err


@pytest.mark.network
def test_a_running_plant_refuses_bad_and_loosening_sets_over_the_parameter_service():
    process = node('model:=beam', 'rate_hz:=1000.0', 'timing:=realtime', 'v_max:=50.0')
    context = Context()
    rclpy.init(context=context, domain_id=BASE_DOMAIN + 3)
    try:
        client_node = rclpy.create_node('hardening_client', context=context)
        client = AsyncParameterClient(client_node, 'plant')
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(client_node)
        assert client.wait_for_services(timeout_sec=120.0), process.poll()

        def set_one(name, value):
            future = client.set_parameters([Parameter(name, value=value)])
            assert wait_for(future.done, 10.0,
                            spin=lambda: executor.spin_once(timeout_sec=0.05))
            return future.result().results[0]

        for name, value, reason in (('v_max', 0.0, 'tightened'), ('v_max', 60.0, 'tightened'),
                                    ('voltage_bound', float('nan'), 'not finite'),
                                    ('voltage_bound', 2e4, 'tightened'),
                                    ('watchdog_ms', 0.0, 'below the minimum|out of range'),
                                    ('watchdog_ms', 60.0, 'tightened'),
                                    ('run_steps', -1, 'below the minimum'),
                                    ('lockstep_timeout_s', -5.0, 'below the minimum'),
                                    ('initial_position', [0.0] * 1000, 'at most'),
                                    ('use_sim_time', True, 'use_sim_time')):
            result = set_one(name, value)
            refused = not result.successful and re.search(reason, result.reason)
            assert refused, (name, result.reason)
        for name, value in (('v_max', 20.0), ('voltage_bound', 100.0), ('watchdog_ms', 20.0)):
            result = set_one(name, value)
            assert result.successful, (name, result.reason)
        assert process.poll() is None
        client_node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        process.send_signal(2)
        out, err = process.communicate(timeout=60)
    assert process.returncode == 0, err[-2000:]


# -- files: corrupt scenario YAML, a bag type that is not installed ---------------------------
CORRUPT = ['/**:\n  ros__parameters:\n    model: beam\n    rate_hz: [1.0\nplant:\n  x\n',
           '/**:\n  ros__parameters:\n\tmodel: beam\n', '- just\n- a list\n',
           'plant: 3\n', 'plant:\n  ros__parameters: [1, 2]\n', '\x00\x01 binary: {']


@pytest.mark.network
@pytest.mark.parametrize('text', CORRUPT, ids=range(len(CORRUPT)))
def test_a_corrupt_scenario_is_one_line_and_exit_2_in_sim_run_and_a_node(tmp_path, text):
    path = tmp_path / 'corrupt.yaml'
    path.write_text(text)
    amb = [sys.executable, '-m', 'amb_ros.tools.cli']
    env = dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + 3))
    for command, prefix in ((amb + ['sim', str(path), '--no-bag'], 'amb sim: error:'),
                            (amb + ['run', str(path), '--no-plot', '--bag',
                                    str(tmp_path / 'bag')], 'amb run: error:'),
                            ([sys.executable, '-m', 'amb_ros.nodes.recorder', '--ros-args',
                              '--params-file', str(path)], 'recorder: error:')):
        out = subprocess.run(command, capture_output=True, text=True, env=env, timeout=120)
        lines = out.stderr.strip().splitlines()
        assert out.returncode == 2, (command, out.stderr)
        assert len(lines) == 1 and lines[0].startswith(prefix), (command, out.stderr)
        assert 'Traceback' not in out.stdout + out.stderr


@pytest.mark.network
def test_the_player_skips_a_type_that_is_not_installed_and_plays_the_rest(tmp_path):
    from rosbags.rosbag2 import Reader, Writer
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    from amb_ros.tools.launcher import executable, stop
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('float64 x', 'not_installed_msgs/msg/Odd'))
    bag = tmp_path / 'mixed'
    writer = Writer(bag, version=9)
    writer.open()
    odd = writer.add_connection('/odd', 'not_installed_msgs/msg/Odd', typestore=store)
    chatter = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=store)
    for k in range(20):
        stamp = 1_000_000_000 + k * 10_000_000
        writer.write(odd, stamp, store.serialize_cdr(
            store.types['not_installed_msgs/msg/Odd'](x=float(k)), 'not_installed_msgs/msg/Odd'))
        writer.write(chatter, stamp, store.serialize_cdr(
            store.types['std_msgs/msg/String'](data=f'm{k}'), 'std_msgs/msg/String'))
    writer.close()
    env = dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + 2))
    copy = tmp_path / 'copy'
    recorder = subprocess.Popen(executable('recorder') + [
        '--ros-args', '-p', f'path:={copy}', '-p', 'topics:=[/chatter]'], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        player = subprocess.run(executable('player') + [
            '--ros-args', '-p', f'bag:={bag}', '-p', 'wait_for_subscribers:=1'],
            env=env, capture_output=True, text=True, timeout=120)
    finally:
        stop(recorder)
    assert player.returncode == 0, player.stderr
    lines = [line for line in player.stderr.splitlines() if 'skipped' in line]
    assert len(lines) == 1 and '/odd' in lines[0] and 'not_installed_msgs/msg/Odd' in lines[0]
    assert 'Traceback' not in player.stderr + player.stdout
    with Reader(copy) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts.get('/chatter') == 20, counts


@pytest.mark.network
@pytest.mark.parametrize('param', ['max_bag_duration:=.nan', 'max_bag_size:=-1', "path:=''",
                                   'storage:=zip'])
def test_a_recorder_started_with_a_bad_parameter_says_why_in_one_line(tmp_path, param):
    from amb_ros.tools.launcher import executable
    env = dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + 3))
    args = executable('recorder') + ['--ros-args', '-p', param]
    if not param.startswith('path'):
        args += ['-p', f'path:={tmp_path / "bag"}']
    out = subprocess.run(args, env=env, capture_output=True, text=True, timeout=60)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert len(lines) == 1 and lines[0].startswith('recorder: error:'), out.stderr
    assert lines[0].startswith(f'recorder: error: parameter {param.split(":=")[0]}: '), out.stderr
    assert not (tmp_path / 'bag').exists()
