"""
Player and recorder: round trip, timing fidelity, and bags written by another tool.

Real processes on this session's own ROS domains (localhost discovery); bounded waits; every
process ended by its PID.
"""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from amb_ros.core.bag.reader import read_bag
from amb_ros.core.bag.writer import write_recording
from amb_ros.core.metrics import analyze
from amb_ros.nodes.recorder import header_ns
from amb_ros.tools.launcher import executable, stop
from rosnet import BASE_DOMAIN, isolate

isolate()


def env_for(offset):
    """Environment of processes on this session's domain ``BASE_DOMAIN + offset``."""
    return dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + offset),
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


def raw_messages(bag, topic):
    """Return the serialized messages of one topic, in bag order."""
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [bytes(data) for _, _, data in reader.messages(connections=conns)]


def play_into_recorder(bag, out, env, extra=()):
    """Record what the player plays of ``bag`` into ``out``; return when playback ended."""
    recorder = subprocess.Popen(executable('recorder') + ['--ros-args', '-p', f'path:={out}'],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        player = subprocess.Popen(executable('player') + [
            '--ros-args', '-p', f'bag:={bag}', '-p', 'wait_for_subscribers:=1', *extra],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        try:
            assert player.wait(120) == 0
        finally:
            stop(player)
    finally:
        stop(recorder)


@pytest.mark.network
def test_round_trip_keeps_every_message_and_its_bytes(run_scenario, tmp_path):
    run = run_scenario('baloh_beam_product_sine', 0.3, '/**.rate_hz:=1000.0')
    original = write_recording(run, tmp_path / 'original')
    copy = tmp_path / 'copy'
    play_into_recorder(original, copy, env_for(4))
    a, b = read_bag(original), read_bag(copy)
    for topic in ('/sensors', '/voltage', '/flux', '/truth/rotor', '/truth/coils'):
        ja, jb = a.joints[topic], b.joints[topic]
        assert len(jb) == len(ja), topic                        # nothing dropped
        assert np.array_equal(jb.stamp_ns, ja.stamp_ns), topic  # nor reordered
        assert np.array_equal(jb.position, ja.position) and np.array_equal(jb.effort, ja.effort)
    assert raw_messages(copy, '/sensors') == raw_messages(original, '/sensors')  # the bytes
    # the pacing at rate 1.0 (recorded intervals against the original ones) is shown, not
    # asserted: a wall-clock figure of a loaded machine
    err = np.abs(np.diff(b.joints['/sensors'].bag_ns) - np.diff(a.joints['/sensors'].bag_ns))
    p50, p99 = np.percentile(err, [50, 99]) * 1e-3
    print(f'player timing error: p50 {p50:.0f} us, p99 {p99:.0f} us')


@pytest.mark.network
def test_a_bag_written_by_another_tool_plays_and_analyzes(tmp_path):
    store = get_typestore(Stores.ROS2_JAZZY)
    ty = store.types
    foreign = tmp_path / 'foreign'
    writer = Writer(foreign, version=8, storage_plugin=StoragePlugin.SQLITE3)
    writer.open()
    conn = writer.add_connection('/sensors', 'sensor_msgs/msg/JointState', typestore=store)
    for k in range(200):
        stamp = 1_000_000_000 + k * 1_000_000
        msg = ty['sensor_msgs/msg/JointState'](
            header=ty['std_msgs/msg/Header'](
                stamp=ty['builtin_interfaces/msg/Time'](sec=stamp // 10**9,
                                                        nanosec=stamp % 10**9),
                frame_id='beam'),
            name=['A1', 'A2'], position=np.array([5e-4, 5e-4]),
            velocity=np.array([0.0, 0.0]), effort=np.array([1.0, 2.0]))
        writer.write(conn, stamp, store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
    writer.close()
    metrics = analyze(read_bag(foreign))
    assert metrics['model'] == 'beam' and metrics['samples'] == 200
    assert metrics['copper_loss_mean_W'] == np.float64(1.0 * (1.0 + 4.0))
    copy = tmp_path / 'copy'
    play_into_recorder(foreign, copy, env_for(3))
    assert read_bag(copy).counts['/sensors'] == 200


@pytest.mark.network
def test_recorder_splits_by_size_into_one_bag_of_several_files(run_scenario, tmp_path):
    run = run_scenario('baloh_beam_product_sine', 0.3, '/**.rate_hz:=1000.0')
    original = write_recording(run, tmp_path / 'original')
    recorder_out = tmp_path / 'parts'
    env = env_for(2)
    recorder = subprocess.Popen(executable('recorder') + [
        '--ros-args', '-p', f'path:={recorder_out}', '-p', 'max_bag_size:=20000',
        '-p', 'topics:=[/sensors]'], env=env, stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT)
    try:
        player = subprocess.Popen(executable('player') + [
            '--ros-args', '-p', f'bag:={original}', '-p', 'wait_for_subscribers:=1',
            '-p', 'topics:=[/sensors]'], env=env, stdout=subprocess.DEVNULL,
            stderr=subprocess.STDOUT)
        assert player.wait(120) == 0
    finally:
        stop(recorder)
    assert sorted(p.name for p in tmp_path.glob('parts*')) == ['parts']  # no sibling bags
    files = sorted(recorder_out.glob('*.mcap'))
    assert len(files) > 1 and {f.name for f in files} == {
        f'parts_{k}.mcap' for k in range(len(files))}
    assert read_bag(recorder_out).counts['/sensors'] == 300  # the files read as one bag
    assert raw_messages(recorder_out, '/sensors') == raw_messages(original, '/sensors')


class LatestSensors:
    """An in-process reader of ``sensors`` that remembers the newest stamp it received."""

    def __init__(self, domain):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('latest_sensors', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.latest = None
        self.node.create_subscription(JointState, 'sensors', self.on_sensors, 1000, raw=True)

    def on_sensors(self, data):
        self.latest = header_ns(data)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.node.destroy_node()
        self.context.try_shutdown()


@pytest.mark.network
def test_a_recorder_killed_while_it_records_loses_at_most_a_second_after_recover(
        run_scenario, tmp_path):
    """Kill -9 the recorder during a real-time replay: ``amb recover`` keeps all but <= 1 s."""
    run = run_scenario('baloh_beam_product_sine', 6.0, '/**.rate_hz:=1000.0')
    original = write_recording(run, tmp_path / 'original')
    env = env_for(1)
    killed = tmp_path / 'killed'
    watch = LatestSensors(BASE_DOMAIN + 1)
    recorder = subprocess.Popen(executable('recorder') + ['--ros-args', '-p', f'path:={killed}'],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    player = subprocess.Popen(executable('player') + [
        '--ros-args', '-p', f'bag:={original}', '-p', 'wait_for_subscribers:=1'],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while (watch.latest is None or watch.latest < 3 * 10**9) and time.monotonic() < deadline:
            watch.spin(0.05)  # kill it 3 s into the run, while messages flow
        assert watch.latest is not None and player.poll() is None, player.poll()
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(10)
        killed_at = watch.latest  # the newest sample sent before the kill [ns]
    finally:
        watch.close()
        stop(recorder)
        stop(player)
    assert not (killed / 'metadata.yaml').exists()
    analyze_out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'analyze',
                                  str(killed)], capture_output=True, text=True)
    assert analyze_out.returncode == 2 and 'amb recover' in analyze_out.stderr
    out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'recover', str(killed)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    recovered = raw_messages(tmp_path / 'killed_recovered', '/sensors')
    expected = raw_messages(original, '/sensors')
    assert 0 < len(recovered) <= len(expected)
    assert recovered == expected[:len(recovered)]  # everything up to the last flushed chunk
    lost_s = (killed_at - header_ns(recovered[-1])) * 1e-9
    print(f'kill -9 at rig time {killed_at * 1e-9:.3f} s: {lost_s:.3f} s of the tail lost')
    assert lost_s <= 1.0
