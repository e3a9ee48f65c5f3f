"""
``amb info BAG``: what ``ros2 bag info`` prints, plus the run's custom data.

Read from the bag's ``metadata.yaml`` (as ``ros2 bag info`` does): files, size, storage,
distribution, duration, start and end, message count, and per topic its type, count and
serialization format; then the custom data, the ``amb_ros.*`` entries decoded from JSON. A
split bag (one folder, several storage files) is one bag: its files are listed, their sizes
summed, and ``--json`` gives each file's start, duration and message count (``file_info``).
"""

import json
import sys
import time

from ..core.bag.errors import BagError
from ..core.bag.files import read_metadata


def _size(n):
    """Format a byte count as ``ros2 bag info`` does (B, KiB, MiB, GiB)."""
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024.0 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024.0
    return f'{n} B'


def _stamp(ns):
    """Wall time of a bag time [ns] as ``ros2 bag info`` prints it, seconds in brackets."""
    seconds = ns / 1e9
    text = time.strftime('%b %e %Y %H:%M:%S', time.gmtime(int(seconds)))
    return f'{text}.{(ns // 1_000_000) % 1000:03d} ({seconds:.9f})'


def bag_info(path):
    """
    Describe a bag from its metadata.

    Parameters
    ----------
    path : str or Path
        Bag folder.

    Returns
    -------
    dict
        ``files``, ``size_bytes``, ``storage``, ``ros_distro``, ``duration_s``,
        ``start_ns``, ``end_ns``, ``messages``, ``compression``, ``topics`` (list of
        ``{name, type, count, serialization_format}``), ``file_info`` (list of ``{path,
        start_ns, duration_s, messages}`` per storage file, from the metadata's ``files``) and
        ``custom`` (the custom data, the ``amb_ros.`` prefix dropped and JSON decoded).

    Raises
    ------
    BagError
        When the path is not a readable bag.

    """
    meta = read_metadata(path)
    info, count, mapping = meta.info, meta.count, meta.mapping
    custom = dict(meta.custom)
    custom.update(meta.foreign)
    files = meta.files
    size = sum((meta.folder / f).stat().st_size for f in files)
    start = count(mapping(info.get('starting_time'), 'starting_time').get(
        'nanoseconds_since_epoch', 0), 'starting_time')
    duration = count(mapping(info.get('duration'), 'duration').get('nanoseconds', 0),
                     'duration')
    topics = []
    for entry in _entries(meta, 'topics_with_message_count'):
        topic = mapping(entry.get('topic_metadata'), 'topic_metadata')
        topics.append({'name': _text(meta, topic.get('name'), 'topic name'),
                       'type': _text(meta, topic.get('type'), 'topic type'),
                       'count': count(entry.get('message_count', 0), 'message_count'),
                       'serialization_format': _text(
                           meta, topic.get('serialization_format', ''), 'serialization_format')})
    file_info = []
    for entry in _entries(meta, 'files'):
        first = mapping(entry.get('starting_time'), 'starting_time').get(
            'nanoseconds_since_epoch', 0)
        length = mapping(entry.get('duration'), 'duration').get('nanoseconds', 0)
        file_info.append({'path': _text(meta, entry.get('path'), 'file path'),
                          'start_ns': count(first, 'starting_time'),
                          'duration_s': count(length, 'duration') * 1e-9,
                          'messages': count(entry.get('message_count', 0), 'message_count')})
    return {'bag': str(meta.folder), 'files': files, 'file_info': file_info, 'size_bytes': size,
            'storage': meta.storage,
            'ros_distro': _text(meta, info.get('ros_distro', ''), 'ros_distro'),
            'duration_s': duration * 1e-9, 'start_ns': start, 'end_ns': start + duration,
            'messages': meta.message_count or 0, 'compression': meta.compression,
            'topics': topics, 'custom': custom}


def _entries(meta, key):
    """Return the list ``key`` of the metadata, each entry a mapping."""
    entries = meta.info.get(key) or []
    if not isinstance(entries, list):
        raise BagError(f'{meta.folder}: metadata.yaml: {key} is not a list')
    return [meta.mapping(entry, key) for entry in entries]


def _text(meta, value, what):
    """Check a text field of the metadata (None stays None)."""
    if value is not None and not isinstance(value, str):
        raise BagError(f'{meta.folder}: metadata.yaml: {what} is {value!r}, not a text')
    return value


def print_info(info, out=sys.stdout):
    """Print ``bag_info`` in the layout of ``ros2 bag info``, custom data after it."""
    label = 19
    rows = [('Files:', '\n'.join(info['files']) or '-'),
            ('Bag size:', _size(info['size_bytes'])),
            ('Storage id:', info['storage']),
            ('ROS Distro:', info['ros_distro'] or '-'),
            ('Duration:', f'{info["duration_s"]:.9f}s'),
            ('Start:', _stamp(info['start_ns'])),
            ('End:', _stamp(info['end_ns'])),
            ('Messages:', str(info['messages']))]
    if info['compression']:
        rows.append(('Compression:', info['compression']))
    for name, value in rows:
        lines = value.splitlines() or ['']
        print(name.ljust(label) + lines[0], file=out)
        for line in lines[1:]:
            print(''.ljust(label) + line, file=out)
    topics = [f'Topic: {t["name"]} | Type: {t["type"]} | Count: {t["count"]} | '
              f'Serialization Format: {t["serialization_format"]}' for t in info['topics']]
    print('Topic information:'.ljust(label) + (topics[0] if topics else '-'), file=out)
    for line in topics[1:]:
        print(''.ljust(label) + line, file=out)
    custom = info['custom']
    print('Custom data:'.ljust(label) + ('' if custom else '-'), file=out)
    for key, value in custom.items():
        text = value if isinstance(value, str) else json.dumps(value)
        print(f'  {key}: {text}', file=out)


def main(args):
    """Entry of ``amb info``."""
    try:
        info = bag_info(args.bag)
    except (BagError, OSError) as err:
        print(f'amb info: error: {err}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(info))
    else:
        print_info(info)
    return 0
