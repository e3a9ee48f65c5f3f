"""
Bare rclpy echo chain: the baseline of ``amb bench`` for the lockstep network.

``python -m amb_ros.tools.echo_chain head N`` publishes a JointState of the beam's size on
``echo0`` and waits for it to come back on ``echo<M>`` before sending the next, N times;
``... relay I`` copies ``echo<I>`` to ``echo<I+1>``. Same message type, QoS and executor as the
nodes, no physics: the limit of the machine for that many processes.
"""

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState

from ..nodes.common import LOOP_QOS, make_executor


def relay(index):
    """Copy ``echo<index>`` to ``echo<index+1>`` until shut down."""
    rclpy.init()
    node = rclpy.create_node(f'echo_relay_{index}')
    pub = node.create_publisher(JointState, f'echo{index + 1}', LOOP_QOS)
    node.create_subscription(JointState, f'echo{index}', pub.publish, LOOP_QOS)
    executor = make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


def head(count, hops):
    """Send ``count`` round trips through ``hops`` relays; print the steps/s."""
    rclpy.init()
    node = rclpy.create_node('echo_head')
    pub = node.create_publisher(JointState, 'echo0', LOOP_QOS)
    state = {'n': 0}

    def answer(msg):
        state['n'] += 1
        if state['n'] < count:
            send()

    def send():
        msg = JointState()
        msg.name = ['A1', 'A2']
        msg.position = [1e-4, 2e-4]
        msg.velocity = [0.0, 0.0]
        msg.effort = [1.0, 1.0]
        pub.publish(msg)

    node.create_subscription(JointState, f'echo{hops}', answer, LOOP_QOS)
    executor = make_executor()
    executor.add_node(node)
    deadline = time.monotonic() + 30.0
    while node.count_subscribers('echo0') < 1 or node.count_publishers(f'echo{hops}') < 1:
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            print('echo chain: relays not found', flush=True)
            return 1
    time.sleep(1.0)
    start = time.monotonic()
    send()
    while state['n'] < count and time.monotonic() - start < 120.0:
        executor.spin_once(timeout_sec=0.05)
    elapsed = time.monotonic() - start
    print(f'{state["n"] / elapsed:.1f}', flush=True)
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    role = sys.argv[1]
    if role == 'relay':
        relay(int(sys.argv[2]))
    else:
        sys.exit(head(int(sys.argv[2]), int(sys.argv[3])))
