"""
Bare rclpy chains: the baselines of ``amb bench`` for the lockstep network.

Echo chain: ``python -m amb_ros.tools.echo_chain head N M`` publishes a JointState of the
beam's size (CDR bytes) on ``echo0`` and waits for it to come back on ``echo<M>`` before
sending the next, N times; ``... relay I`` copies ``echo<I>`` to ``echo<I+1>``.

Critical path of the loop, three processes: ``... loop_plant N`` publishes ``loop_sensors``
stamped k and waits for ``loop_voltage`` stamped k; ``... loop_estimator`` answers each
``loop_sensors`` with ``loop_flux``; ``... loop_controller`` answers the ``loop_sensors`` and
``loop_flux`` of one stamp with ``loop_voltage`` (sensors -> estimator -> controller -> plant,
the controller also reading the sensors, as in the network). Same message type, CDR bytes from
the same codecs, raw subscriptions, QoS and executor as the nodes, no physics and no checks:
the limit of the machine for that path.
"""

import sys
import time

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from sensor_msgs.msg import JointState

from ..core.bag import topics as T
from ..core.wire import JointWire, stamp_of
from ..nodes.lifecycle import make_executor
from ..nodes.messages import LOOP_QOS

PERIOD_NS = 100_000  # the stamps of the loop chain: 10 kHz samples [ns]


def relay(index):
    """Copy ``echo<index>`` to ``echo<index+1>`` until shut down."""
    def setup(node):
        pub = node.create_publisher(JointState, f'echo{index + 1}', LOOP_QOS)
        node.create_subscription(JointState, f'echo{index}', pub.publish, LOOP_QOS, raw=True)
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


def _wires():
    """Return the beam's codecs of the three loop topics (two coils)."""
    coils = ('A1', 'A2')
    return (JointWire(T.SENSORS, coils, 'beam'), JointWire(T.FLUX, coils, 'beam'),
            JointWire(T.VOLTAGE, coils, 'beam'))


def loop_estimator():
    """Answer every ``loop_sensors`` with a ``loop_flux`` of the same stamp."""
    def setup(node):
        pub = node.create_publisher(JointState, 'loop_flux', LOOP_QOS)
        flux = _wires()[1]
        values = np.array([1e-4, 2e-4])
        node.create_subscription(JointState, 'loop_sensors',
                                 lambda data: pub.publish(flux.encode(stamp_of(data), values,
                                                                      values)),
                                 LOOP_QOS, raw=True)
    _spin('loop_estimator', setup)


def loop_controller():
    """Answer the ``loop_sensors`` and ``loop_flux`` of a stamp with ``loop_voltage``."""
    def setup(node):
        pub = node.create_publisher(JointState, 'loop_voltage', LOOP_QOS)
        voltage = _wires()[2]
        values = np.array([1.0, -1.0])
        seen = set()

        def take(data):
            stamp = stamp_of(data)
            if stamp not in seen:
                seen.add(stamp)
                return
            seen.discard(stamp)
            pub.publish(voltage.encode(stamp, values))
        node.create_subscription(JointState, 'loop_sensors', take, LOOP_QOS, raw=True)
        node.create_subscription(JointState, 'loop_flux', take, LOOP_QOS, raw=True)
    _spin('loop_controller', setup)


def loop_plant(count):
    """Run ``count`` samples around the critical path; print the steps/s."""
    rclpy.init()
    node = rclpy.create_node('loop_plant')
    pub = node.create_publisher(JointState, 'loop_sensors', LOOP_QOS)
    sensors = _wires()[0]
    gaps, rates, currents = np.array([1e-4, 2e-4]), np.zeros(2), np.ones(2)
    state = {'k': 0}

    def send():
        pub.publish(sensors.encode(state['k'] * PERIOD_NS, gaps, rates, currents))

    def answer(data):
        if stamp_of(data) == state['k'] * PERIOD_NS:
            state['k'] += 1
            if state['k'] < count:
                send()

    node.create_subscription(JointState, 'loop_voltage', answer, LOOP_QOS, raw=True)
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
    message = _wires()[0].encode(0, np.array([1e-4, 2e-4]), np.zeros(2), np.ones(2))
    state = {'n': 0}

    def answer(data):
        state['n'] += 1
        if state['n'] < count:
            send()

    def send():
        pub.publish(message)

    node.create_subscription(JointState, f'echo{hops}', answer, LOOP_QOS, raw=True)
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
