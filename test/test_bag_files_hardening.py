"""
Bad bag files: one error line and exit 2, nothing read outside the bag, nothing left behind.

A bag's files must be regular files inside its folder (a device, a FIFO, a link or a path
out of the folder is refused before it is opened); a damaged ``metadata.yaml`` is one
``BagError``; ``amb recover`` on a truncated or nested record fails in one line and leaves
no ``<bag>_recovered``; a scenario nested thousands deep is one ``ParameterError``.
"""

import os
import resource
import shutil
import struct
import subprocess
import sys

import pytest
import yaml

from amb_ros.core.bag.bulk import synthetic_recording
from amb_ros.core.bag.errors import BagError
from amb_ros.core.bag.reader import read_bag
from amb_ros.core.bag.recover import recover
from amb_ros.core.bag.writer import write_recording
from amb_ros.core.params import ParameterError
from amb_ros.core.scenario import Scenario
from amb_ros.tools import cli
from amb_ros.tools.info import bag_info

MEMORY_LIMIT = 2 * 2**30  # address space of a command that must not read a device [bytes]


def small_bag(path):
    """Write a valid amb bag of 10 samples; return its folder."""
    write_recording(synthetic_recording(0.01, 1000.0), path)
    return path


def edit_metadata(bag, **fields):
    """Set fields of ``rosbag2_bagfile_information`` in the bag's metadata.yaml."""
    meta = bag / 'metadata.yaml'
    data = yaml.safe_load(meta.read_text())
    data['rosbag2_bagfile_information'].update(fields)
    meta.write_text(yaml.safe_dump(data))


def run_cli(*words, timeout=60):
    """Run ``amb`` in a process with bounded memory and time; (exit code, stderr)."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    try:
        out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', *words],
                             capture_output=True, text=True, timeout=timeout, preexec_fn=limit)
    except subprocess.TimeoutExpired:
        pytest.fail(f'amb {" ".join(words)} did not return within {timeout} s')
    return out.returncode, out.stderr


def one_line(code, stderr, command):
    assert code == 2, stderr
    assert 'Traceback' not in stderr
    assert len(stderr.strip().splitlines()) == 1 and f'amb {command}: error' in stderr, stderr


def in_process(capsys, *words):
    code = cli.main(list(words))
    return code, capsys.readouterr().err


@pytest.fixture
def bag(tmp_path):
    return small_bag(tmp_path / 'bag')


def test_a_device_listed_as_storage_file_is_refused(bag):
    edit_metadata(bag, relative_file_paths=['/dev/zero'])
    for command in ('analyze', 'info'):  # first in a process of bounded memory
        one_line(*run_cli(command, str(bag)), command)
    with pytest.raises(BagError, match='plain file name'):
        read_bag(bag)


def test_a_fifo_in_the_bag_folder_is_refused_without_blocking(bag):
    name = next(bag.glob('*.mcap')).name
    (bag / name).unlink()
    os.mkfifo(bag / name)
    one_line(*run_cli('analyze', str(bag)), 'analyze')
    with pytest.raises(BagError, match='not a regular file'):
        bag_info(bag)


@pytest.mark.parametrize('how', ['dotdot', 'absolute', 'link'])
def test_a_storage_file_outside_the_bag_folder_is_not_read(tmp_path, how, capsys):
    outside = small_bag(tmp_path / 'other')
    target = next(outside.glob('*.mcap'))
    bag = small_bag(tmp_path / 'bag')
    for old in bag.glob('*.mcap'):
        old.unlink()
    if how == 'link':
        (bag / 'bag_0.mcap').symlink_to(target)
        names = ['bag_0.mcap']
    else:
        names = [f'../other/{target.name}' if how == 'dotdot' else str(target)]
    edit_metadata(bag, relative_file_paths=names)
    with pytest.raises(BagError, match='outside the bag folder|plain file name'):
        read_bag(bag)
    one_line(*in_process(capsys, 'info', str(bag)), 'info')
    one_line(*in_process(capsys, 'analyze', str(bag)), 'analyze')


@pytest.mark.parametrize('fields, why', [
    ({'rosbag2_bagfile_information': [1]}, 'not a mapping'),
    ({'message_count': 'x'}, 'not a count'),
    ({'message_count': -3}, 'not a count'),
    ({'relative_file_paths': 'bag_0.mcap'}, 'not a list'),
    ({'custom_data': ['x']}, 'not a mapping'),
    ({'topics_with_message_count': [{'message_count': 'many'}]}, 'not a count'),
])
def test_bad_metadata_fields_are_one_line(bag, fields, why, capsys):
    meta = bag / 'metadata.yaml'
    if 'rosbag2_bagfile_information' in fields:
        meta.write_text(yaml.safe_dump(fields))
    else:
        edit_metadata(bag, **fields)
    if 'topics_with_message_count' not in fields:
        with pytest.raises(BagError, match=why):
            read_bag(bag)
        one_line(*in_process(capsys, 'analyze', str(bag)), 'analyze')
    with pytest.raises(BagError, match=why):
        bag_info(bag)
    one_line(*in_process(capsys, 'info', str(bag)), 'info')


# -- mcap records written by hand ------------------------------------------------------------
MAGIC = b'\x89MCAP0\r\n'


def record(opcode, body):
    return struct.pack('<BQ', opcode, len(body)) + body


def text(value):
    data = value.encode()
    return struct.pack('<I', len(data)) + data


def schema(sid=1, name='std_msgs/msg/String'):
    return record(0x03, struct.pack('<H', sid) + text(name) + text('ros2msg')
                  + text('string data'))


def channel(cid=1, sid=1, topic='/chatter'):
    return record(0x04, struct.pack('<HH', cid, sid) + text(topic) + text('cdr')
                  + struct.pack('<I', 0))


def message(cid=1, stamp=1, data=b'\x00\x01\x00\x00\x03\x00\x00\x00hi\x00'):
    return record(0x05, struct.pack('<HIQQ', cid, 0, stamp, stamp) + data)


def chunk(records):
    return record(0x06, struct.pack('<QQQI', 0, 0, len(records), 0) + text('')
                  + struct.pack('<Q', len(records)) + records)


def header():
    return record(0x01, text('ros2') + text('test'))


def killed(tmp_path, body):
    """Make a folder with one mcap file: magic, header, then ``body``; no metadata."""
    folder = tmp_path / 'killed'
    folder.mkdir()
    (folder / 'killed_0.mcap').write_bytes(MAGIC + header() + body)
    return folder


def nested(depth):
    inner = schema() + channel() + message()
    for _ in range(depth):
        inner = chunk(inner)
    return inner


@pytest.mark.parametrize('case', ['channel', 'message', 'nested', 'deeply nested'])
def test_recover_of_a_damaged_record_is_one_line_and_leaves_nothing(tmp_path, case, capsys):
    good = schema() + channel() + message()
    body = {'channel': chunk(schema() + channel()[:-12] + message()),
            'message': chunk(schema() + channel() + record(0x05, b'\x01\x00\x02')),
            'nested': chunk(good) + nested(2),
            'deeply nested': nested(3000)}[case]
    if case == 'channel':  # the record's own length still covers what it holds
        fields = channel()[9:-12]
        body = chunk(schema() + record(0x04, fields) + message())
    folder = killed(tmp_path, body)
    with pytest.raises(ValueError):
        recover(folder)
    assert not (tmp_path / 'killed_recovered').exists()
    one_line(*in_process(capsys, 'recover', str(folder)), 'recover')
    assert not (tmp_path / 'killed_recovered').exists()


def test_recover_still_keeps_every_whole_chunk_before_a_torn_tail(tmp_path):
    body = chunk(schema() + channel() + message(stamp=1)) + chunk(message(stamp=2))
    folder = killed(tmp_path, body + chunk(message(stamp=3))[:-5])
    out, count = recover(folder)
    assert count == 2 and read_bag(out).counts == {'/chatter': 2}


def test_recover_refuses_a_fifo_and_a_device(tmp_path):
    folder = tmp_path / 'killed'
    folder.mkdir()
    os.mkfifo(folder / 'killed_0.mcap')
    one_line(*run_cli('recover', str(folder)), 'recover')
    (folder / 'killed_0.mcap').unlink()
    (folder / 'killed_0.mcap').symlink_to('/dev/zero')
    one_line(*run_cli('recover', str(folder)), 'recover')
    assert not (tmp_path / 'killed_recovered').exists()
    shutil.rmtree(folder)


@pytest.mark.parametrize('style', ['flow', 'block'])
def test_a_scenario_nested_thousands_deep_is_one_parameter_error(tmp_path, style, capsys):
    if style == 'flow':
        value = '[' * 3000 + ']' * 3000
        content = f'controller:\n  ros__parameters:\n    x: {value}\n'
    else:
        content = 'controller:\n  ros__parameters:\n' + ''.join(
            '  ' * (k + 2) + f'k{k}:\n' for k in range(3000)) + '  ' * 3002 + 'v: 1\n'
    path = tmp_path / 'deep.yaml'
    path.write_text(content)
    with pytest.raises(ParameterError, match='nested deeper'):
        Scenario.load(str(path))
    one_line(*in_process(capsys, 'sim', str(path), '--no-bag', '--duration', '0.01'), 'sim')
