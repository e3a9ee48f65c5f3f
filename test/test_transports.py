"""
DDS transports of a run (``amb run --transport``): the Fast DDS profiles, and a rig on UDP.

A node killed with kill -9 on shared memory can leave a port's lock held, and every peer that
sends to that port then blocks for Fast DDS's lock timeout (1 s) each time; on UDP nothing of
a killed node is left behind. The network test kills the controller of a realtime rig on UDP
and starts it again.
"""

import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest

from amb_ros.core.bag.reader import read_bag
from amb_ros.tools.transports import profile_path, profile_text, TRANSPORTS, transport_env
from rosnet import Network, isolate, wait_for
from test_network import kill_and_restart_controller, Probe, REALTIME_BEAM

NS = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


@pytest.mark.parametrize('name, kind', [('udp', 'UDPv4'), ('shm', 'SHM')])
def test_a_profile_gives_the_participant_one_transport_and_no_builtin_one(name, kind):
    root = ElementTree.fromstring(profile_text(name))
    descriptors = root.findall('f:transport_descriptors/f:transport_descriptor', NS)
    assert [d.findtext('f:type', namespaces=NS) for d in descriptors] == [kind]
    participant = root.find('f:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    rtps = participant.find('f:rtps', NS)
    assert rtps.findtext('f:useBuiltinTransports', namespaces=NS) == 'false'
    used = [t.text for t in rtps.findall('f:userTransports/f:transport_id', NS)]
    assert used == [descriptors[0].findtext('f:transport_id', namespaces=NS)]
    if kind == 'UDPv4':  # the traffic stays on this host
        addresses = descriptors[0].findall('f:interfaceWhiteList/f:address', NS)
        assert [a.text for a in addresses] == ['127.0.0.1']


def test_transport_env_selects_the_profile_outside_localhost_discovery(tmp_path):
    assert transport_env('default') == {}
    for name in set(TRANSPORTS) - {'default'}:
        env = transport_env(name)
        # Under LOCALHOST rmw_fastrtps sets the transports itself (shared memory included)
        assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
        assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).read_text() == profile_text(name)
    with pytest.raises(ValueError, match='not one of default, udp, shm'):
        transport_env('tcp')
    first = profile_path('udp', tmp_path)
    stamp = first.stat().st_mtime_ns
    assert profile_path('udp', tmp_path) == first and first.stat().st_mtime_ns == stamp


def shared_memory_maps(pid):
    """Fast DDS shared-memory segments that process ``pid`` has mapped."""
    maps = Path(f'/proc/{pid}/maps').read_text().splitlines()
    return {line.split()[-1] for line in maps if '/dev/shm/fastrtps' in line}


@pytest.mark.network
def test_a_rig_on_udp_maps_no_shared_memory_and_resumes_after_a_controller_kill(tmp_path):
    isolate()
    net = Network(tmp_path, 'beam_pid', REALTIME_BEAM, 'realtime', domain=4, transport='udp')
    probe = Probe(net.domain)  # localhost discovery (UDP + shared memory) meets the rig on UDP
    try:
        assert wait_for(lambda: probe.diagnostics.get('/controller', {}).get('samples', '0')
                        > '0', 60, spin=probe.spin)
        for name, process in net.processes.items():
            assert not shared_memory_maps(process.pid), name
        probe.spin(2.0)
        kill_and_restart_controller(net, probe, 0.0, 60)
        probe.spin(2.0)
    finally:
        probe.close()
        net.close()
    data = read_bag(net.bag)
    assert np.all(np.diff(data.joint('sensors').stamp_ns) == int(1e9 / 500))  # nothing lost
    voltage = data.joint('voltage').stamp_ns
    gap = int(np.argmax(np.diff(voltage)))
    assert voltage[-1] - voltage[gap + 1] > 1.5e9  # voltages again: the last 2 s of spin
