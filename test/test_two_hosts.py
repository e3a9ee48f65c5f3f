"""
The loop split over two hosts: two network namespaces joined by a veth pair, DDS over UDP only.

Host A runs the plant and the recorder, host B the controller, the flux estimator and the
disturbance node; discovery is unicast to the static peer on the other side (no shared memory,
no multicast, no localhost shortcut). The lockstep samples must equal ``amb sim`` exactly.
Skipped with the reason where network namespaces cannot be created (not root, no ``ip``).
"""

import os
import shutil
import subprocess
import uuid

import numpy as np
import pytest

from amb_ros.core.bag.reader import read_bag
from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import simulate
from amb_ros.tools.launcher import executable, params_file, stop
from amb_ros.tools.plan import STOP_ORDER

from rosnet import BASE_DOMAIN

pytestmark = pytest.mark.network  # every test here starts ROS nodes

# Addresses from the benchmarking range 198.18.0.0/15 (RFC 2544): never a real network.
HOSTS = {'a': ('198.18.0.1', ('recorder', 'plant')),
         'b': ('198.18.0.2', ('controller', 'flux_estimator', 'disturbance'))}
OVERRIDES = ['disturbance.start_time:=0.01', 'plant.lockstep_timeout_s:=60.0']


def _ip(*args):
    return subprocess.run(['ip', *args], capture_output=True, text=True, timeout=10)


@pytest.fixture
def two_hosts():
    """Create the namespaces and the veth pair; remove them afterwards."""
    if shutil.which('ip') is None:
        pytest.skip('no ip command: network namespaces cannot be created')
    tag = uuid.uuid4().hex[:6]
    names = {h: f'amb{h}{tag}' for h in HOSTS}
    made = []
    try:
        for host, ns in names.items():
            result = _ip('netns', 'add', ns)
            if result.returncode != 0:
                pytest.skip(f'network namespaces cannot be created here: {result.stderr.strip()}')
            made.append(ns)
        veth = {h: f'v{h}{tag}' for h in HOSTS}
        steps = [('link', 'add', veth['a'], 'type', 'veth', 'peer', 'name', veth['b'])]
        for host, ns in names.items():
            address = HOSTS[host][0]
            steps += [('link', 'set', veth[host], 'netns', ns),
                      ('-n', ns, 'addr', 'add', f'{address}/24', 'dev', veth[host]),
                      ('-n', ns, 'link', 'set', veth[host], 'up'),
                      ('-n', ns, 'link', 'set', 'lo', 'up')]
        for step in steps:
            result = _ip(*step)
            if result.returncode != 0:
                pytest.skip(f'cannot build the two-host network: ip {" ".join(step)}: '
                            f'{result.stderr.strip()}')
        yield names
    finally:
        for ns in made:
            _ip('netns', 'del', ns)


def test_lockstep_split_over_two_hosts_equals_amb_sim(tmp_path, two_hosts):
    scenario = Scenario.load('beam_pid').override(OVERRIDES).validate()
    bag = tmp_path / 'bag'
    params = params_file(scenario, 'lockstep', 0.03, bag, 'mcap')
    processes = {}
    try:
        for host, (address, nodes) in HOSTS.items():
            peer = next(a for h, (a, _) in HOSTS.items() if h != host)
            env = dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + 3),
                       FASTDDS_BUILTIN_TRANSPORTS='UDPv4',
                       ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', ROS_STATIC_PEERS=peer)
            for node in nodes:  # ip netns exec execs the node: its PID is the node's
                log = open(tmp_path / f'{node}.log', 'w')
                processes[node] = subprocess.Popen(
                    ['ip', 'netns', 'exec', two_hosts[host]] + executable(node)
                    + ['--ros-args', '--params-file', str(params)],
                    stdout=log, stderr=subprocess.STDOUT, env=env)
        try:  # the recorder ends the run once it has every sample
            code = processes['recorder'].wait(120)
        except subprocess.TimeoutExpired:
            code = None
        assert code == 0, [(tmp_path / f'{n}.log').read_text()[-1500:]
                           for n in ('plant', 'recorder')]
    finally:
        for node in STOP_ORDER:
            if node in processes:
                stop(processes[node])
        params.unlink(missing_ok=True)
    data = read_bag(bag)
    run = simulate(Scenario.load('beam_pid').override(OVERRIDES), 0.03)
    sensors = data.joint('sensors')
    assert np.array_equal(sensors.stamp_ns, run['stamp_ns'])
    for got, want in ((sensors.position, run['gaps']), (sensors.velocity, run['gap_rates']),
                      (sensors.effort, run['currents']),
                      (data.joint('voltage').effort, run['voltage'])):
        assert np.array_equal(got, want)
