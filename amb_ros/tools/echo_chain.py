"""
Bare rclpy chains: the baselines of ``amb bench`` for the lockstep network.

Echo chain: ``python -m amb_ros.tools.echo_chain head N M`` publishes a JointState of the
beam's size on ``echo0`` and waits for it to come back on ``echo<M>`` before sending the next,
N times; ``... relay I`` copies ``echo<I>`` to ``echo<I+1>``.

Critical path of the loop, three processes: ``... loop_plant N`` publishes ``loop_sensors``
stamped k and waits for ``loop_voltage`` stamped k; ``... loop_estimator`` answers each
``loop_sensors`` with ``loop_flux``; ``... loop_controller`` answers the ``loop_sensors`` and
``loop_flux`` of one stamp with ``loop_voltage`` (sensors -> estimator -> controller -> plant,
the controller also reading the sensors, as in the network). Same message type, QoS and
executor as the nodes, no physics: the limit of the machine for that path.
"""

import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState

from ..nodes.lifecycle import make_executor
from ..nodes.messages import LOOP_QOS


def relay(index):
    """Copy ``echo<index>`` to ``echo<index+1>`` until shut down."""
    def setup(node):
        pub = node.create_publisher(JointState, f'echo{index + 1}', LOOP_QOS)
        node.create_subscription(JointState, f'echo{index}', pub.publish, LOOP_QOS)
    _spin(f'echo_relay_{index}', setup)


def _spin(name, setup):
    """Run node ``name``, built by ``setup(node)``, until shut down."""
    rclpy.init()
    node = rclpy.create_node(name)
    setup(node)
    executor = make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


def loop_estimator():
    """Answer every ``loop_sensors`` with a ``loop_flux`` of the same stamp."""
    def setup(node):
        pub = node.create_publisher(JointState, 'loop_flux', LOOP_QOS)

        def answer(msg):
            out = JointState(header=msg.header, name=msg.name)
            out.position, out.effort = list(msg.position), list(msg.effort)
            pub.publish(out)
        node.create_subscription(JointState, 'loop_sensors', answer, LOOP_QOS)
    _spin('loop_estimator', setup)


def loop_controller():
    """Answer the ``loop_sensors`` and ``loop_flux`` of a stamp with ``loop_voltage``."""
    def setup(node):
        pub = node.create_publisher(JointState, 'loop_voltage', LOOP_QOS)
        seen = {}

        def take(msg):
            key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            if seen.pop(key, None) is None:
                seen[key] = msg
                return
            out = JointState(header=msg.header, name=msg.name)
            out.effort = list(msg.effort)
            pub.publish(out)
        node.create_subscription(JointState, 'loop_sensors', take, LOOP_QOS)
        node.create_subscription(JointState, 'loop_flux', take, LOOP_QOS)
    _spin('loop_controller', setup)


def loop_plant(count):
    """Run ``count`` samples around the critical path; print the steps/s."""
    rclpy.init()
    node = rclpy.create_node('loop_plant')
    pub = node.create_publisher(JointState, 'loop_sensors', LOOP_QOS)
    state = {'k': 0}

    def send():
        msg = JointState(name=['A1', 'A2'], position=[1e-4, 2e-4], velocity=[0.0, 0.0],
                         effort=[1.0, 1.0])
        msg.header.stamp.sec = state['k']
        pub.publish(msg)

    def answer(msg):
        if msg.header.stamp.sec == state['k']:
            state['k'] += 1
            if state['k'] < count:
                send()

    node.create_subscription(JointState, 'loop_voltage', answer, LOOP_QOS)
    return _run_head(node, pub, 'loop_voltage', count, state, send, 'k')


def _run_head(node, pub, back, count, state, send, key):
    executor = make_executor()
    executor.add_node(node)
    deadline = time.monotonic() + 30.0
    while node.count_subscribers(pub.topic_name) < 1 or node.count_publishers(back) < 1:
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            print('echo chain: peers not found', flush=True)
            return 1
    time.sleep(1.0)
    start = time.monotonic()
    send()
    while state[key] < count and time.monotonic() - start < 120.0:
        executor.spin_once(timeout_sec=0.05)
    elapsed = time.monotonic() - start
    print(f'{state[key] / elapsed:.1f}', flush=True)
    rclpy.try_shutdown()
    return 0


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
    return _run_head(node, pub, f'echo{hops}', count, state, send, 'n')


if __name__ == '__main__':
    role = sys.argv[1]
    if role == 'relay':
        relay(int(sys.argv[2]))
    elif role == 'loop_estimator':
        loop_estimator()
    elif role == 'loop_controller':
        loop_controller()
    elif role == 'loop_plant':
        sys.exit(loop_plant(int(sys.argv[2])))
    else:
        sys.exit(head(int(sys.argv[2]), int(sys.argv[3])))
