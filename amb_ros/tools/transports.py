"""
DDS transports of a run: UDP on loopback (the default), Fast DDS's own, or shared memory only.

Fast DDS sends between processes of one host over shared memory and UDP. With
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps sets the participant's transports
itself (UDP on 127.0.0.1 and shared memory), so neither ``FASTDDS_BUILTIN_TRANSPORTS`` nor a
participant profile can take shared memory away there. A transport other than the default is
therefore chosen by a Fast DDS participant profile (``FASTRTPS_DEFAULT_PROFILES_FILE``) with
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, the profile itself keeping the traffic on the host:

- ``udp`` (the default): UDPv4 on the loopback interface only (``interfaceWhiteList``
  127.0.0.1). A node that crashes (kill -9) leaves nothing behind, and a node started in its
  place gets the next sample.
- ``fastdds``: what rmw_fastrtps chooses, shared memory + UDP under localhost discovery (no
  profile). Cheaper per message, but Fast DDS 2.14's shared memory does not recover a process
  that crashed: the new process opens the dead one's port (the same participant number), finds
  it abandoned and recreates it, while its peers still push into the segment they had mapped.
  A controller started again after a kill -9 beside a 500 Hz plant got no sample for 0.3-2.8 s
  at a time, or every sample 450 ms late (the 512 descriptors of the old port's queue), in 4
  of 10 restarts; on UDP in none. A peer can also block 1 s on a lock the dead process held.
- ``shm``: shared memory only, discovery included (the same caveat).
"""

import os
import tempfile
from pathlib import Path

#: Transport choices of ``amb run --transport`` (and of ``amb bench``'s rows).
TRANSPORTS = ('udp', 'fastdds', 'shm')
#: The transport of ``amb run`` and of every network the tools start.
DEFAULT_TRANSPORT = 'udp'

PROFILES = {
    'udp': """<transport_descriptor><transport_id>amb_udp</transport_id><type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>""",
    'shm': """<transport_descriptor><transport_id>amb_shm</transport_id><type>SHM</type>
    </transport_descriptor>""",
}

TEMPLATE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- amb_ros: DDS transport "{name}" of amb run -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    {descriptor}
  </transport_descriptors>
  <participant profile_name="amb_{name}" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>amb_{name}</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


def profile_text(name):
    """Fast DDS XML profile of transport ``name`` (``udp`` or ``shm``)."""
    return TEMPLATE.format(name=name, descriptor=PROFILES[name])


def profile_path(name, folder=None):
    """
    Write the profile of transport ``name`` once; return its path.

    Parameters
    ----------
    name : str
        ``udp`` or ``shm``.
    folder : Path, optional
        Where to keep it (default ``<tmp>/amb_ros_transports``); the file is rewritten only
        when its text differs, so runs side by side share it.

    """
    folder = Path(folder or Path(tempfile.gettempdir()) / 'amb_ros_transports')
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f'fastdds_{name}.xml'
    text = profile_text(name)
    if not path.exists() or path.read_text() != text:
        partial = path.with_suffix(f'.{os.getpid()}.tmp')
        partial.write_text(text)
        partial.replace(path)  # atomic: a node starting meanwhile reads a whole file
    return path


def transport_env(name):
    """
    Environment entries that select transport ``name`` for every node of a run.

    Raises
    ------
    ValueError
        ``name`` is not one of ``TRANSPORTS``.

    """
    if name not in TRANSPORTS:
        raise ValueError(f'transport {name!r} is not one of {", ".join(TRANSPORTS)}')
    if name == 'fastdds':
        return {}
    return {'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile_path(name)),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
