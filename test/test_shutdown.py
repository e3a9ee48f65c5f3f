"""Clean shutdown: every node exits 0 without a traceback on SIGINT/SIGTERM, every time."""

import os
import random
import signal
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.context import Context

from rosnet import BASE_DOMAIN, Network, isolate, wait_for
from amb_ros.tools.launcher import START_ORDER, STOP_ORDER

ROUNDS = int(os.environ.get('AMB_SHUTDOWN_ROUNDS', '10'))
BAD = ('Traceback', '[FATAL]', 'Exception in', 'RuntimeError')

isolate()


def graph_names(domain, expected, timeout):
    """Wait until every ``expected`` node name is in the graph of ``domain``; return them."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node('shutdown_probe', context=context)
        names = set()

        def seen():
            names.update(n for n, _ in node.get_node_names_and_namespaces())
            return set(expected) <= names

        wait_for(seen, timeout, step=0.1)
        node.destroy_node()
        return names
    finally:
        rclpy.try_shutdown(context=context)


def test_every_node_exits_0_without_a_traceback_on_sigint_and_sigterm(tmp_path):
    rng = random.Random(8)
    problems = []
    for r in range(ROUNDS):
        folder = tmp_path / f'round{r}'
        folder.mkdir()
        sig = (signal.SIGINT, signal.SIGTERM)[r % 2]
        net = Network(folder, 'beam_pid', timing='realtime', domain=r % 5)
        try:
            names = graph_names(net.domain, START_ORDER, 150.0)
            assert set(START_ORDER) <= names, f'round {r}: nodes up: {sorted(names)}'
            time.sleep(rng.uniform(0.0, 1.5))  # a signal at a random point of the loop
            codes = {}
            for name in STOP_ORDER:
                process = net.processes[name]
                process.send_signal(sig)
                try:
                    codes[name] = process.wait(10.0)
                except subprocess.TimeoutExpired:
                    codes[name] = 'hung'
        finally:
            net.close()
        for name in STOP_ORDER:
            log = net.log(name)
            bad = [line for line in log.splitlines() if any(b in line for b in BAD)]
            if codes[name] != 0 or bad:
                problems.append(f'round {r} {signal.Signals(sig).name} {name}: rc '
                                f'{codes[name]} {bad[:2]}')
    assert not problems, '\n'.join(problems)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_node_stopped_while_it_starts_exits_cleanly(tmp_path, sig):
    """A signal during the node's construction (kernels loaded, not yet spinning)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + 4))
    for delay in (1.2, 1.6, 2.0):
        process = subprocess.Popen([sys.executable, '-m', 'amb_ros.nodes.controller',
                                    '--ros-args', '-p', 'model:=beam', '-p', 'rate_hz:=1000.0'],
                                   env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True)
        time.sleep(delay)
        process.send_signal(sig)
        out, _ = process.communicate(timeout=20)
        assert process.returncode == 0, (delay, out[-2000:])
        assert not any(b in out for b in BAD), (delay, out[-2000:])
