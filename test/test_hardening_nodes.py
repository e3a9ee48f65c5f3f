"""
Input that used to end a node: a negative clock, a type not installed, a name on PATH.

Nodes in this process meet a negative ``/clock``, a discovered type that is not installed here,
and ``amb run`` a program of a node's name earlier on PATH.

Each node runs on this session's own ROS domain (``rosnet``) with bounded waits.
"""

import os
import stat
import struct
import sys

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from amb_ros.tools.launcher import executable
from rosnet import BASE_DOMAIN, wait_for

CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)


@pytest.fixture
def ros(tmp_path):
    """Start the default context on this session's domain (sim time, a bag path, ``-p ...``)."""
    executors = []

    def start(*params):
        args = ['--ros-args', '-p', 'use_sim_time:=true', '-p', f'path:={tmp_path}/bag']
        for param in params:
            args += ['-p', param]
        rclpy.init(args=args, domain_id=BASE_DOMAIN + 2)
        executors.append(SingleThreadedExecutor())
        return executors[-1]

    try:
        yield start
    finally:
        for executor in executors:
            executor.shutdown()
        rclpy.try_shutdown()


def clock_bytes(sec, nsec=0):
    """Serialize a ``rosgraph_msgs/Clock`` (little-endian CDR), any ``sec`` an int32 holds."""
    return b'\x00\x01\x00\x00' + struct.pack('<iI', sec, nsec)


@pytest.mark.network
def test_a_negative_clock_is_refused_and_counted_and_every_sim_time_node_goes_on(ros):
    """Before: rclpy's time source raised ValueError on it (a node died), the recorder exited 2."""
    from amb_ros.nodes.base import AmbNode
    from amb_ros.nodes.recorder import RecorderNode
    executor = ros()
    loop_node, recorder = AmbNode('sim_time_node'), RecorderNode()
    talker = rclpy.create_node('clock_talker', use_global_arguments=False)  # wall time
    for node in (loop_node, recorder, talker):
        executor.add_node(node)
    pub = talker.create_publisher(Clock, '/clock', CLOCK_QOS)

    def spin():
        executor.spin_once(timeout_sec=0.01)

    try:
        assert wait_for(lambda: pub.get_subscription_count() >= 2, 30, spin=spin)
        for k, sec in enumerate((-1, -2**31), start=1):  # each taken before the next is sent
            pub.publish(clock_bytes(sec))
            assert wait_for(lambda: loop_node.counts['rejected'] == recorder.counts['rejected']
                            == k, 10, spin=spin), (sec, loop_node.counts, recorder.counts)
        pub.publish(clock_bytes(5))
        assert wait_for(lambda: all(n.get_clock().now().nanoseconds == 5 * 10**9
                                    for n in (loop_node, recorder)), 10, spin=spin)
        assert recorder.messages['/clock'] == 3  # recorded as sent; only the clock refused it
    finally:
        recorder.close()
        for node in (loop_node, recorder, talker):
            node.destroy_node()


@pytest.mark.network
def test_a_recorder_of_every_topic_skips_a_type_that_is_not_installed(ros):
    """Before: ``topics:=['*']`` and a ``/tf`` publisher: ModuleNotFoundError, a traceback."""
    from amb_ros.nodes.recorder import RecorderNode
    ros("topics:=['*']")
    recorder = RecorderNode()
    graph = [('/tf', ['tf2_msgs/msg/TFMessage']), ('/chatter', ['std_msgs/msg/String'])]
    recorder.get_topic_names_and_types = lambda: graph  # as a /tf publisher would show it
    try:
        for _ in range(3):  # discovered again and again: skipped, said once
            recorder.discover()
        assert '/tf' in recorder.skipped and '/tf' not in recorder.types
        assert recorder.types.get('/chatter') == 'std_msgs/msg/String'
    finally:
        recorder.close()
        recorder.destroy_node()


def test_a_program_of_a_node_name_on_path_is_never_started(tmp_path, monkeypatch):
    """Before: ``amb run`` found ``container`` and ``recorder`` through PATH."""
    for name in ('container', 'recorder', 'plant'):
        fake = tmp_path / name
        fake.write_text('#!/bin/sh\necho hijacked\n')
        fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv('PATH', f'{tmp_path}{os.pathsep}{os.environ["PATH"]}')
    for name in ('container', 'recorder', 'plant'):  # beside the interpreter: its own script
        assert executable(name) == [os.path.join(os.path.dirname(sys.executable), name)]
    # an interpreter with no scripts beside it (a system python): the module, not PATH
    monkeypatch.setattr(sys, 'executable', str(tmp_path / 'python' / 'bin' / 'python3'))
    for name in ('container', 'recorder', 'plant'):
        assert executable(name) == [sys.executable, '-m', f'amb_ros.nodes.{name}']
    with pytest.raises(ValueError, match='not an amb_ros executable'):
        executable('ls')
