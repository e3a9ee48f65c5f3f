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

import yaml

from ..core.bag.reader import BagError, _metadata, bag_folder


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
    path = bag_folder(path)
    storage, custom = _metadata(path)
    info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    for key, value in (info.get('custom_data') or {}).items():
        if not key.startswith('amb_ros.'):
            custom[key] = value
    files = list(info.get('relative_file_paths') or [])
    size = sum((path / f).stat().st_size for f in files if (path / f).is_file())
    start = int((info.get('starting_time') or {}).get('nanoseconds_since_epoch', 0))
    duration = int((info.get('duration') or {}).get('nanoseconds', 0))
    topics = []
    for entry in info.get('topics_with_message_count') or []:
        meta = entry.get('topic_metadata') or {}
        topics.append({'name': meta.get('name'), 'type': meta.get('type'),
                       'count': int(entry.get('message_count', 0)),
                       'serialization_format': meta.get('serialization_format', '')})
    file_info = []
    for entry in info.get('files') or []:
        first = (entry.get('starting_time') or {}).get('nanoseconds_since_epoch', 0)
        length = (entry.get('duration') or {}).get('nanoseconds', 0)
        file_info.append({'path': entry.get('path'), 'start_ns': int(first),
                          'duration_s': int(length) * 1e-9,
                          'messages': int(entry.get('message_count', 0))})
    return {'bag': str(path), 'files': files, 'file_info': file_info, 'size_bytes': size,
            'storage': storage,
            'ros_distro': info.get('ros_distro', ''), 'duration_s': duration * 1e-9,
            'start_ns': start, 'end_ns': start + duration,
            'messages': int(info.get('message_count', 0)),
            'compression': info.get('compression_format') or '', 'topics': topics,
            'custom': custom}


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
    except (BagError, OSError, yaml.YAMLError) as err:
        print(f'amb info: error: {err}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(info))
    else:
        print_info(info)
    return 0
