"""
Realtime integration tests (run after ``test_network.py`` has stopped its lockstep network).

Each test has its own ROS domain with localhost discovery; waits are bounded; every process
is ended by its PID.
"""

import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from amb_ros.core.bag.reader import read_bag
from amb_ros.tools.launcher import executable
from rosnet import Network, isolate, wait_for
from test_network import kill_and_restart_controller, Probe, REALTIME_BEAM

pytestmark = pytest.mark.network  # every test here starts ROS nodes

isolate()


def shared_memory_maps(pid):
    """Fast DDS shared-memory segments that process ``pid`` has mapped."""
    maps = Path(f'/proc/{pid}/maps').read_text().splitlines()
    return {line.split()[-1] for line in maps if '/dev/shm/fastrtps' in line}


def test_realtime_500hz_levitates_loses_nothing_and_survives_a_controller_kill(tmp_path):
    # on the default transport (UDP on loopback): a crashed node leaves no shared memory behind
    net = Network(tmp_path, 'beam_pid', REALTIME_BEAM, 'realtime', domain=3)
    probe = Probe(net.domain)
    try:
        assert wait_for(lambda: probe.diagnostics.get('/controller', {}).get('samples', '0')
                        > '0', 60, spin=probe.spin)
        for name, process in net.processes.items():
            assert not shared_memory_maps(process.pid), name
        probe.spin(5.0)
        # started again, the controller meets the plant and gets its next sample within 30 s
        # (before: a reliable reader walked the plant's history first, 2-17 s after matching)
        killed_at, restarted_at = kill_and_restart_controller(net, probe, 1.0, 30)
        probe.spin(5.0)
    finally:
        probe.close()
        net.close()
    data = read_bag(net.bag)
    sensors = data.joint('sensors')
    period = int(1e9 / 500)
    assert np.all(np.diff(sensors.stamp_ns) == period)  # zero messages lost
    theta = data.joint('truth/rotor').position[:, 0]
    # The outage as the bag shows it (the recorder may have matched the plant some samples
    # after its start, so the plant's sample counts are not bag indices): the longest gap
    # between two voltages.
    voltage = data.joint('voltage').stamp_ns
    gap = int(np.argmax(np.diff(voltage)))
    killed = int(np.searchsorted(sensors.stamp_ns, voltage[gap]))
    back = int(np.searchsorted(sensors.stamp_ns, voltage[gap + 1]))
    assert back - killed >= (restarted_at - killed_at) // 2  # that gap is the outage
    levitated = 1e-3  # an eighth of the 8 mrad clearance: well clear of the backup bearing
    before = theta[killed - 300:killed]
    assert np.all(np.abs(before) < levitated)                   # levitated before the kill
    currents = data.joint('sensors').effort[killed:back]
    assert np.min(np.max(np.abs(currents), axis=1)) < 0.02       # safe action: coils off
    assert np.all(np.abs(theta[-250:]) < levitated)             # and was lifted again
    # The stale fraction depends on the machine's load: amb bench reports it, a test does not.


def test_every_node_exits_within_a_second_on_sigint_and_sigterm(tmp_path, run_scenario):
    from amb_ros.core.bag.writer import write_recording
    bag = write_recording(run_scenario('baloh_beam_product_sine', 0.01), tmp_path / 'play')
    names = ['plant', 'flux_estimator', 'controller', 'disturbance', 'recorder', 'player']
    for sig in (signal.SIGINT, signal.SIGTERM):
        procs = {}
        for name in names:
            extra = {'recorder': ['-p', f'path:={tmp_path}/rec_{sig}'],
                     'player': ['-p', f'bag:={bag}', '-p', 'loop:=true']}.get(name, [])
            procs[name] = subprocess.Popen(executable(name) + ['--ros-args'] + extra,
                                           stdout=open(tmp_path / f'{name}_{int(sig)}.log', 'w'),
                                           stderr=subprocess.STDOUT)
        probe = Probe()
        try:
            up = wait_for(lambda: set(names) <= set(probe.node.get_node_names()), 60,
                          spin=probe.spin)
            seen = probe.node.get_node_names()
            probe.close()
            assert up, seen
            time.sleep(0.5)
            for name, proc in procs.items():
                assert proc.poll() is None, name
            took = {}
            for name, proc in procs.items():
                start = time.monotonic()
                proc.send_signal(sig)
                try:
                    proc.wait(3.0)
                except subprocess.TimeoutExpired:
                    pass
                took[name] = time.monotonic() - start
            slow = {n: t for n, t in took.items() if t >= 1.0}
            logs = {n: (tmp_path / f'{n}_{int(sig)}.log').read_text()[-600:] for n in slow}
            times = ', '.join(f'{n} {t:.3f} s' for n, t in took.items())
            tails = ''.join(f'\n--- {n} log tail:\n{text}' for n, text in logs.items())
            assert not slow, f'{sig.name}: {times}{tails}'
        finally:
            for proc in procs.values():
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
    assert (tmp_path / f'rec_{signal.SIGTERM}' / 'metadata.yaml').exists()
