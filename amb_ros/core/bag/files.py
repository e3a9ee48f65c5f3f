"""
A bag folder's ``metadata.yaml`` and storage files, checked before a byte of them is read.

A bag is a folder. Everything read of it is a regular file inside that folder: the metadata
and each storage file that ``relative_file_paths`` lists, which must be a plain file name
(no folder part, no ``..``, not absolute; rosbags and rosbag2 Jazzy write it so). A symbolic
link is followed only to a regular file inside the folder. A device (``/dev/zero``), a FIFO or
a file outside the folder is refused with one line, never opened for reading: a FIFO would
block, a device would be read until memory runs out. Every metadata field that is read is
checked for its type, so a damaged ``metadata.yaml`` is one ``BagError``, not a traceback.
"""

import json
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

from .errors import BagError

METADATA_LIMIT = 64 * 2**20  # largest metadata.yaml read [bytes]


def bag_folder(path):
    """Return ``path`` as a Path; raise ``BagError`` unless it is an existing folder."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such file or folder')
    if not path.is_dir():
        raise BagError(f'{path}: not a bag folder')
    return path


def inside(folder, name):
    """
    Resolve a file of a bag folder, refusing anything but a regular file inside it.

    Parameters
    ----------
    folder : Path
        The bag folder.
    name : str
        A plain file name (no folder part).

    Returns
    -------
    Path
        The resolved path of the file.

    Raises
    ------
    BagError
        For a name with a folder part, a missing file, a file that resolves outside the
        folder (a link), or one that is not a regular file (a device, a FIFO, a folder).

    """
    if not isinstance(name, str) or not name or Path(name).name != name or name in ('.', '..'):
        raise BagError(f'{folder}: storage file {name!r} is not a plain file name in the bag '
                       'folder')
    try:
        resolved = (folder / name).resolve(strict=True)
        home = folder.resolve(strict=True)
        mode = os.stat(resolved).st_mode
    except FileNotFoundError:
        raise BagError(f'{folder}: storage file {name} is missing') from None
    except (OSError, RuntimeError) as err:  # RuntimeError: a symbolic link loop
        raise BagError(f'{folder}: storage file {name}: {err}') from None
    if resolved.parent != home:
        raise BagError(f'{folder}: storage file {name} points outside the bag folder')
    if not stat.S_ISREG(mode):
        raise BagError(f'{folder}: storage file {name} is not a regular file')
    return resolved


def read_file(folder, name, limit=None):
    """
    Read a regular file of a bag folder whole (``inside`` checks it first).

    The file is opened without following a link and without blocking, and checked again on
    the open descriptor, so a file swapped for a FIFO or a device in between is refused too.

    Parameters
    ----------
    folder : Path
        The bag folder.
    name : str
        Plain file name.
    limit : int, optional
        Largest size read [bytes]; a larger file is refused.

    Returns
    -------
    bytes

    """
    path = inside(folder, name)
    flags = os.O_RDONLY | getattr(os, 'O_NOFOLLOW', 0) | getattr(os, 'O_NONBLOCK', 0)
    try:
        fd = os.open(path, flags)
    except OSError as err:
        raise BagError(f'{folder}: cannot open {name} ({err.strerror})') from None
    with os.fdopen(fd, 'rb') as handle:
        info = os.fstat(handle.fileno())
        if not stat.S_ISREG(info.st_mode):
            raise BagError(f'{folder}: storage file {name} is not a regular file')
        if limit is not None and info.st_size > limit:
            raise BagError(f'{folder}: {name} is larger than {limit} bytes')
        return handle.read()


def _count(value, what, folder):
    """Check a count of the metadata: an int >= 0 (None stays None)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise BagError(f'{folder}: metadata.yaml: {what} is {value!r}, not a count')
    return value


def _mapping(value, what, folder):
    """Check a mapping of the metadata (None or absent: empty)."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise BagError(f'{folder}: metadata.yaml: {what} is not a mapping')
    return value


@dataclass
class BagMetadata:
    """
    The checked content of a bag's ``metadata.yaml``.

    Attributes
    ----------
    folder : Path
        The bag folder.
    info : dict
        ``rosbag2_bagfile_information`` as read.
    storage : str
        ``mcap`` or ``sqlite3``.
    files : list of str
        The storage file names (each a regular file inside the folder).
    message_count : int or None
        The messages the metadata promises.
    compression : str
        ``compression_format`` ('' for none).
    custom : dict
        The ``amb_ros.*`` custom data, the prefix dropped, JSON decoded where it is JSON.
    foreign : dict
        The other custom data entries, as text.

    """

    folder: Path
    info: dict
    storage: str
    files: list
    message_count: int = None
    compression: str = ''
    custom: dict = field(default_factory=dict)
    foreign: dict = field(default_factory=dict)

    def count(self, value, what):
        """Check one count of the metadata (``_count``) in this bag's words."""
        return _count(value, what, self.folder)

    def mapping(self, value, what):
        """Check one mapping of the metadata (``_mapping``) in this bag's words."""
        return _mapping(value, what, self.folder)


def read_metadata(path):
    """
    Read and check a bag's ``metadata.yaml``.

    Parameters
    ----------
    path : str or Path
        Bag folder.

    Returns
    -------
    BagMetadata

    Raises
    ------
    BagError
        Not a bag folder, no metadata (a killed mcap recording: names ``amb recover``),
        metadata that is not rosbag2's or has a field of the wrong type, unknown storage,
        a storage file that is not a regular file inside the folder.

    """
    import yaml
    folder = bag_folder(path)
    if not (folder / 'metadata.yaml').exists():
        if any(folder.glob('*.mcap')):
            raise BagError(f'{folder}: no metadata.yaml (a killed recording?); '
                           f'"amb recover {folder}" rebuilds it from the mcap file')
        raise BagError(f'{folder}: not a rosbag2 bag (no metadata.yaml)')
    text = read_file(folder, 'metadata.yaml', METADATA_LIMIT)
    try:
        info = yaml.safe_load(text)['rosbag2_bagfile_information']
    except (yaml.YAMLError, KeyError, TypeError, RecursionError, UnicodeDecodeError) as err:
        why = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise BagError(f'{folder}: metadata.yaml is not rosbag2 metadata ({why})') from None
    info = _mapping(info, 'rosbag2_bagfile_information', folder)
    storage = info.get('storage_identifier', '')
    if storage not in ('mcap', 'sqlite3'):
        raise BagError(f'{folder}: unknown storage {storage!r} (mcap and sqlite3 are read)')
    names = info.get('relative_file_paths') or []
    if not isinstance(names, list):
        raise BagError(f'{folder}: metadata.yaml: relative_file_paths is not a list')
    for name in names:
        inside(folder, name)
    compression = info.get('compression_format') or ''
    if not isinstance(compression, str):
        raise BagError(f'{folder}: metadata.yaml: compression_format is not a text')
    meta = BagMetadata(folder, info, storage, list(names),
                       _count(info.get('message_count'), 'message_count', folder), compression)
    for key, value in _mapping(info.get('custom_data'), 'custom_data', folder).items():
        if not isinstance(key, str):
            raise BagError(f'{folder}: metadata.yaml: custom_data key {key!r} is not a text')
        if not key.startswith('amb_ros.'):
            meta.foreign[key] = value
            continue
        try:
            meta.custom[key[8:]] = json.loads(value)
        except (TypeError, ValueError, RecursionError):
            meta.custom[key[8:]] = value
    return meta
