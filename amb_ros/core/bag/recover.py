"""
Recover an mcap bag whose recorder was killed (``kill -9``): no footer, no metadata.yaml.

rosbags' mcap writer collects messages in chunks of 1 MiB and writes each chunk whole, with
the schemas and channels in the chunk open when they were added. After a kill the file holds
the header and every chunk completed so far; this module reads those records in order until
the file ends (a torn chunk is dropped) and writes them into a complete bag. So a killed mcap
recording loses at most its last 1 MiB. A split recording (``<bag>_0.mcap``,
``<bag>_1.mcap``, ...: the files before the last one complete) is recovered file after file
into one bag; each topic keeps its recorded ``offered_qos_profiles``. (rosbags' sqlite3
writer commits only at close: a killed sqlite3 recording loses everything; use mcap for long
runs.) A damaged record before the torn tail (a channel or message record too short for its
fields, a chunk inside a chunk) or a ``.mcap`` that is not a regular file inside the folder is
a ``ValueError`` with one line, raised before the new bag is created; nothing is left behind.
"""

import shutil
from pathlib import Path

from .errors import BagError
from .files import read_file
from .mcap_chunks import McapError, read_mcap
from .writer import open_writer, typestore

__all__ = ['recover']


def _index(path):
    """Order of a storage file in its bag: the ``_<n>`` of ``<bag>_<n>.mcap`` (else -1)."""
    tail = path.stem.rpartition('_')[2]
    return (int(tail) if tail.isdigit() else -1, path.name)


def recover(bag, out=None):
    """
    Rebuild a complete bag from the mcap file(s) of a killed recording.

    Every file is read and checked before the new bag is created, and a failure while it is
    written removes it: either the whole bag is there, or nothing.

    Parameters
    ----------
    bag : str or Path
        The bag folder (with its ``.mcap`` files and no metadata).
    out : str or Path, optional
        New bag folder (default ``<bag>_recovered``).

    Returns
    -------
    Path
        The recovered bag.
    int
        Messages recovered.

    Raises
    ------
    ValueError
        No mcap file, a file that is not a regular file inside the folder, a damaged
        record, an existing ``out``.

    """
    from rosbags.rosbag2.metadata import parse_qos
    bag = Path(bag)
    if not bag.is_dir():
        raise ValueError(f'{bag}: not a folder')
    files = sorted(bag.glob('*.mcap'), key=_index)
    if not files:
        raise ValueError(f'{bag}: no mcap file to recover')
    out = Path(out) if out else bag.parent / f'{bag.name}_recovered'
    try:
        tables = [(path, read_mcap(read_file(bag, path.name))) for path in files]
    except (McapError, BagError) as err:
        raise ValueError(f'{bag}: {err}' if isinstance(err, McapError) else str(err)) from None
    store = typestore()
    writer = open_writer(out)
    count = 0
    try:
        conns = {}  # (topic, type) -> connection of the new bag
        for path, table in tables:
            ours = {}
            for cid, (topic, msgtype) in table.channels.items():
                if msgtype not in store.types:
                    continue
                if (topic, msgtype) not in conns:
                    try:
                        qos = parse_qos(table.metadata.get(cid, {}).get(
                            'offered_qos_profiles', ''))
                    except Exception:  # noqa: B902 - a damaged QoS text: record none
                        qos = []
                    conns[topic, msgtype] = writer.add_connection(
                        topic, msgtype, typestore=store, offered_qos_profiles=qos)
                ours[cid] = conns[topic, msgtype]
            view = memoryview(table.data)
            for cid, stamp, start, size in zip(table.channel.tolist(), table.log_time.tolist(),
                                               table.start.tolist(), table.size.tolist()):
                if cid in ours:
                    writer.write(ours[cid], stamp, view[start:start + size])
                    count += 1
        writer.close()
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)
        raise
    return out, count
