"""
The rig composed in one process (``container``, in-process delivery) against the split one.

Each test starts real node processes in the session's own domains; waits are bounded, every
process is ended by its PID.
"""

import os
import signal
import subprocess
import sys

import pytest

from amb_ros.tools.launcher import COMPOSED
from rosnet import BASE_DOMAIN, Network, isolate, wait_for
from test_network import amb_param, LOCKSTEP_BEAM, Probe, run_equals_amb_sim
from test_shutdown import alive, children, end_run, graph_names, params_of

pytestmark = pytest.mark.network  # every test here starts ROS nodes

isolate()

#: The loop without its recorder: the recorder then runs in its own process, a reader outside.
LOOP = tuple(name for name in COMPOSED if name != 'recorder')


@pytest.mark.parametrize('composed', [COMPOSED, LOOP], ids=['rig', 'recorder_outside'])
def test_a_composed_lockstep_run_equals_amb_sim_with_its_recorder_inside_or_outside(
        tmp_path, composed):
    # bit for bit: the same bytes as over DDS. recorder_outside: every sample reaches a reader
    # in another process, over DDS (the plant waits for that recorder to report every loop
    # writer matched before the first sample)
    run_equals_amb_sim(tmp_path, domain=1, composed=composed, bit_for_bit=True)


@pytest.fixture(scope='module')
def composed(tmp_path_factory):
    """Start a composed lockstep rig that runs until stopped, and a probe in another process."""
    net = Network(tmp_path_factory.mktemp('composed'), 'beam_pid', LOCKSTEP_BEAM, domain=2,
                  composed=COMPOSED)
    try:
        probe = Probe(net.domain)
        try:
            yield net, probe
        finally:
            probe.close()
    finally:
        net.close()


def test_amb_param_switches_the_law_of_a_composed_controller(composed):
    net, probe = composed
    assert wait_for(lambda: len(probe.voltages) > 200, 60, spin=probe.spin), \
        net.log('plant')[-3000:]
    assert probe.laws[-1] == 'pid'
    out = amb_param(net, 'set', 'controller', 'law', 'fl_flux_sum')
    assert out.stdout.strip() == 'Set parameter successful', out
    assert wait_for(lambda: probe.laws[-1] == 'fl_flux_sum', 30, spin=probe.spin)
    assert amb_param(net, 'get', 'controller', 'law').stdout.strip() == \
        'String value is: fl_flux_sum'
    refused = amb_param(net, 'set', 'plant', 'rate_hz', '100.0')
    assert 'Setting parameter failed' in refused.stdout, refused
    names = {name for name in probe.node.get_node_names()}
    assert set(COMPOSED) <= names  # every composed node is its own node in the graph


def test_each_composed_node_reports_on_diagnostics(composed):
    net, probe = composed
    wanted = {f'/{name}' for name in COMPOSED}
    seen = probe.diagnostics

    def running():  # the latest status of each node, once the loop runs
        return (wanted <= set(seen) and int(seen['/plant']['sample']) > 0
                and int(seen['/controller']['samples']) > 0)

    assert wait_for(running, 30, spin=probe.spin), seen


def amb_run_composed(tmp_path, domain):
    """Start ``amb run --compose`` (realtime, long) in its own session."""
    return subprocess.Popen(
        [sys.executable, '-m', 'amb_ros.tools.cli', 'run', 'beam_pid', '--timing', 'realtime',
         '--duration', '60', '--compose', '--no-plot', '--json', '--bag', str(tmp_path / 'bag'),
         '--domain', str(domain)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)


def test_a_kill_9_of_the_composed_container_leaves_no_process_and_no_params_file(tmp_path):
    domain = BASE_DOMAIN + 3
    process = amb_run_composed(tmp_path, domain)
    pids = []
    try:
        assert wait_for(lambda: len(children(process.pid)) == 1, 150.0), process.poll()
        pids = children(process.pid)
        # in the graph: the container has run (before its exec, a child's command line is
        # still amb run's)
        assert set(COMPOSED) <= graph_names(domain, COMPOSED, 120.0)
        params = params_of(pids[0])
        assert params.is_file()
        os.kill(pids[0], signal.SIGKILL)
        out, err = process.communicate(timeout=60)
        assert not alive(pids[0])
        assert not params.exists()
        assert process.returncode != 0 and 'Traceback' not in err, err[-3000:]
        assert 'node(s) failed' in err, err[-3000:]
    finally:
        end_run(process, pids)
