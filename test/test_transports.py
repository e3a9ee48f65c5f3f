"""
DDS transports of a run (``amb run --transport``): the Fast DDS profiles and their environment.

The default, UDP on loopback, is what the network tests run on; the realtime test checks that
no node maps shared memory and that a controller killed with kill -9 and started again resumes.
"""

import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest

from amb_ros.tools.transports import (DEFAULT_TRANSPORT, profile_path, profile_text, TRANSPORTS,
                                      transport_env)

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
    assert DEFAULT_TRANSPORT == 'udp'  # a crashed node's successor gets the next sample
    assert transport_env('fastdds') == {}  # rmw_fastrtps's own choice
    for name in set(TRANSPORTS) - {'fastdds'}:
        env = transport_env(name)
        # Under LOCALHOST rmw_fastrtps sets the transports itself (shared memory included)
        assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
        assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).read_text() == profile_text(name)
    with pytest.raises(ValueError, match='not one of udp, fastdds, shm'):
        transport_env('tcp')
    first = profile_path('udp', tmp_path)
    stamp = first.stat().st_mtime_ns
    assert profile_path('udp', tmp_path) == first and first.stat().st_mtime_ns == stamp
