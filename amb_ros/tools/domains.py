"""
ROS domains whose DDS ports cannot collide with the kernel's ephemeral ports, and reserving one.

Fast DDS (the RTPS default port mapping) listens on ``7400 + 250 d`` plus small offsets for
domain ``d``: the discovery and user multicast ports ``+0`` and ``+1``, and per participant
``p`` the unicast ports ``+10 + 2 p`` and ``+11 + 2 p``. The kernel hands out the ports of
``/proc/sys/net/ipv4/ip_local_port_range`` (32768-60999 by default) to any outgoing socket of
the machine; a domain whose ports fall in there finds one held now and then, and its
participants then take other ports or fail to discover each other, with nothing said. A domain
is safe when the ports of ``PARTICIPANTS`` participants lie below that range: 0..101 by
default, as the ROS 2 documentation advises on Linux.

Reservations: a run (``amb run``) or a test session that takes a domain holds an advisory lock
on ``<tmp>/amb_ros_domains/<d>.lock`` while it lives, so two of them on one machine never pick
the same domain, whatever their timing; the kernel drops the lock when the process ends,
kill -9 included. Nodes of other software are seen by the launcher's probe instead.
"""

import fcntl
import os
import tempfile
from pathlib import Path

PORT_BASE = 7400        # PB of the RTPS port mapping
DOMAIN_GAIN = 250       # DG
PARTICIPANT_GAIN = 2    # PG
UNICAST_OFFSET = 11     # d3, the highest of the offsets d0..d3
#: Participants a safe domain has room for (ROS 2: 54 processes on domain 101 by default).
PARTICIPANTS = 54
PORT_RANGE_FILE = '/proc/sys/net/ipv4/ip_local_port_range'
DEFAULT_EPHEMERAL = (32768, 60999)
LOCK_DIR = Path(tempfile.gettempdir()) / 'amb_ros_domains'


def ephemeral_range(path=PORT_RANGE_FILE):
    """
    Return the kernel's ephemeral port range ``(low, high)``.

    Parameters
    ----------
    path : str
        The sysctl file (Linux); where it cannot be read, the Linux default.

    """
    try:
        low, high = (int(v) for v in Path(path).read_text().split()[:2])
    except (OSError, ValueError):
        return DEFAULT_EPHEMERAL
    return low, high


def domain_ports(domain, participants=PARTICIPANTS):
    """Return the lowest and highest port ``(low, high)`` of ``domain``'s participants."""
    base = PORT_BASE + DOMAIN_GAIN * int(domain)
    return base, base + UNICAST_OFFSET + PARTICIPANT_GAIN * (participants - 1)


def max_safe_domain(ephemeral=None):
    """
    Return the highest domain whose ports all lie below the ephemeral range.

    Parameters
    ----------
    ephemeral : tuple of int, optional
        ``(low, high)`` ports (default: ``ephemeral_range()``).

    """
    low = (ephemeral or ephemeral_range())[0]
    top = low - 1 - PORT_BASE - UNICAST_OFFSET - PARTICIPANT_GAIN * (PARTICIPANTS - 1)
    return min(232, max(-1, top // DOMAIN_GAIN))


def unsafe_reason(domain, ephemeral=None):
    """
    Say why ``domain`` cannot be used, or return None when it can.

    Parameters
    ----------
    domain : int
        A ROS_DOMAIN_ID.
    ephemeral : tuple of int, optional
        ``(low, high)`` ports (default: ``ephemeral_range()``).

    """
    ephemeral = ephemeral or ephemeral_range()
    top = max_safe_domain(ephemeral)
    if not 0 <= int(domain) <= 232:
        return f'ROS_DOMAIN_ID {domain} is outside 0..232'
    if int(domain) > top:
        low, high = domain_ports(domain)
        return (f'ROS_DOMAIN_ID {domain}: its DDS ports {low}-{high} reach the ephemeral port '
                f'range {ephemeral[0]}-{ephemeral[1]} ({PORT_RANGE_FILE}), where other sockets '
                f'of this machine may hold them; use 0..{top}')
    return None


class Reservation:
    """
    Advisory locks on domains, held until ``release`` or the end of the process.

    Parameters
    ----------
    folder : Path
        Where the lock files live (``LOCK_DIR``).

    """

    def __init__(self, folder=LOCK_DIR):
        self.folder = Path(folder)
        self.handles = {}

    def take(self, domains):
        """
        Lock every domain of ``domains``, all or none.

        Returns
        -------
        bool
            True when all were free (and are now held), False when one was held elsewhere.

        """
        self.folder.mkdir(parents=True, exist_ok=True)
        taken = {}
        for domain in domains:
            handle = os.open(self.folder / f'{int(domain)}.lock', os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(handle)
                for other in taken.values():
                    os.close(other)
                return False
            taken[int(domain)] = handle
        self.handles.update(taken)
        return True

    def release(self, domains=None):
        """Drop the locks of ``domains`` (default: every lock held)."""
        for domain in list(self.handles if domains is None else map(int, domains)):
            handle = self.handles.pop(domain, None)
            if handle is not None:
                os.close(handle)


def reserve_block(size, start=0, folder=LOCK_DIR):
    """
    Reserve ``size`` consecutive safe domains (1 .. ``max_safe_domain``), searching from ``start``.

    Domain 0, everyone's default, is never taken.

    Returns
    -------
    tuple of (int, Reservation)
        The first domain of the block and the held reservation.

    Raises
    ------
    RuntimeError
        Every block is held.

    """
    blocks = max_safe_domain() // size
    for k in range(blocks):
        first = 1 + ((start + k) % blocks) * size
        reservation = Reservation(folder)
        if reservation.take(range(first, first + size)):
            return first, reservation
    raise RuntimeError(f'every block of {size} ROS domains in 1..{max_safe_domain()} is held')
