"""
Every way to a recording gives the same one.

- ``write_run`` (the recording as written, what ``amb sim`` analyzes and plots) against
  ``read_bag`` of the bag it wrote;
- the chunk decoder of ``read_bag`` against rosbags' Reader on the same bag;
- a chunk walked record by record (its message indexes removed or broken) against the
  same chunk read from its indexes;
- what ``amb sim --json`` prints against ``amb analyze --json`` of its bag.

Each is checked field by field on runs with law switches, shadow laws and split files, and
the metrics of both sides must be equal.
"""

import json
import struct

import numpy as np
import pytest

from amb_ros.core.bag import reader as R
from amb_ros.core.bag.bulk import synthetic_recording
from amb_ros.core.bag.mcap_chunks import read_mcap
from amb_ros.core.bag.reader import read_bag
from amb_ros.core.bag.writer import write_run
from amb_ros.core.metrics import analyze
from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import simulate
from amb_ros.tools import cli

SWITCH = [(0.05, 'controller.law:=fl_flux_sum')]


def same_recording(a, b):
    """Assert two recordings hold the same topics, arrays, texts, counts and custom data."""
    assert sorted(a.joints) == sorted(b.joints)
    for topic in a.joints:
        sa, sb = a.joints[topic], b.joints[topic]
        assert list(sa.names) == list(sb.names) and sa.frame_id == sb.frame_id, topic
        for name in ('stamp_ns', 'bag_ns', 'position', 'velocity', 'effort'):
            x, y = np.asarray(getattr(sa, name)), np.asarray(getattr(sb, name))
            assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), (topic, name)
    assert sorted(a.wrenches) == sorted(b.wrenches)
    for topic, (stamps, values) in a.wrenches.items():
        assert np.array_equal(stamps, b.wrenches[topic][0])
        assert np.array_equal(values, b.wrenches[topic][1])
    assert a.strings == b.strings
    assert a.counts == b.counts
    assert a.custom == b.custom
    assert a.skipped == b.skipped and str(a.path) == str(b.path)


@pytest.fixture(scope='module')
def runs():
    """Simulate runs with a law switch, a shadow law, and the disk (four coils, two DOFs)."""
    return {
        'switch': simulate(Scenario.load('beam_pid'), 0.15, SWITCH),
        'shadow': simulate(Scenario.load('baloh_beam_product_sine').override(
            ['controller.shadow_laws:=[pid]']), 0.1),
        'disk': simulate(Scenario.load('queiroz_disk_backstepping'), 0.1),
    }


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('name', ['switch', 'shadow', 'disk'])
def test_the_recording_as_written_is_the_bag_read_back(runs, name, storage, tmp_path):
    metadata = {'v_max': 12.0, 'overrides': ['x:=1'], 'events': [[0.05, 'a:=b']]}
    written = write_run(runs[name], tmp_path / 'bag', storage, metadata)
    back = read_bag(tmp_path / 'bag')
    same_recording(written, back)
    assert analyze(written) == analyze(back)


def test_a_topic_without_messages_reads_as_written(tmp_path):
    rec = synthetic_recording(0.01, 1000.0, shadows=('pid', 'fl_flux_sum'))
    series = rec.joints['/controller/shadow/fl_flux_sum']
    for name in ('stamp_ns', 'bag_ns', 'position', 'velocity', 'effort'):
        setattr(series, name, getattr(series, name)[:0])
    written = write_run(rec, tmp_path / 'bag')
    same_recording(written, read_bag(tmp_path / 'bag'))


def rosbags_read(path, monkeypatch):
    """Read a bag through rosbags' Reader instead of the chunk decoder."""
    with monkeypatch.context() as patch:
        patch.setattr(R, '_read_storage', lambda meta: R._read_rosbags(meta.folder))
        return read_bag(path)


@pytest.mark.parametrize('name', ['switch', 'shadow'])
def test_the_chunk_decoder_reads_what_rosbags_reads(runs, name, tmp_path, monkeypatch):
    path = tmp_path / 'bag'
    write_run(runs[name], path)
    fast = read_bag(path)
    same_recording(fast, rosbags_read(path, monkeypatch))
    assert analyze(fast) == analyze(rosbags_read(path, monkeypatch))


@pytest.mark.parametrize('seed', range(4))
def test_foreign_layouts_read_as_rosbags_reads_them(seed, tmp_path, monkeypatch):
    """Random sizes, damaged and foreign messages, several chunks: the same either way."""
    from test_analyze_any_bag import foreign_bag
    rng = np.random.default_rng(seed)
    n = int(rng.integers(50, 3000))
    foreign_bag(tmp_path / 'bag', n=n, seed=seed,
                foreign_at=set(rng.integers(0, n, 3).tolist()),
                damaged_at=set(rng.integers(0, n, 2).tolist()))
    same_recording(read_bag(tmp_path / 'bag'), rosbags_read(tmp_path / 'bag', monkeypatch))


HEAD = struct.Struct('<BQ')


def records(data):
    """Top-level ``(opcode, start, end)`` of the records of an mcap file."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        opcode, length = HEAD.unpack_from(data, pos)
        out.append((opcode, pos, pos + 9 + length))
        pos += 9 + length
    return out


def without_indexes(data):
    """Drop the Message Index records of a file (its chunks must be walked)."""
    kept = [data[a:b] for opcode, a, b in records(data) if opcode != 0x07]
    return data[:8] + b''.join(kept) + data[records(data)[-1][2]:]


def broken_index(data, rng):
    """Point one Message Index entry of a file into the middle of a message."""
    data = bytearray(data)
    index = [(a, b) for opcode, a, b in records(data) if opcode == 0x07 and b - a > 40]
    a, _ = index[int(rng.integers(len(index)))]
    entry = a + 9 + 6 + 16 * int(rng.integers(2)) + 8
    data[entry:entry + 8] = struct.pack('<Q', struct.unpack_from('<Q', data, entry)[0] + 3)
    return bytes(data)


def table_tuple(table):
    return (table.channels, table.channel.tolist(), table.log_time.tolist(),
            table.start.tolist(), table.size.tolist())


@pytest.mark.parametrize('seed', range(3))
def test_a_chunk_walked_record_by_record_gives_the_indexed_table(seed, tmp_path):
    rng = np.random.default_rng(seed)
    rec = synthetic_recording(float(rng.uniform(0.05, 0.3)), 10000.0, seed=seed)
    write_run(rec, tmp_path / 'bag')
    data = next((tmp_path / 'bag').glob('*.mcap')).read_bytes()
    indexed = table_tuple(read_mcap(data))
    walked = read_mcap(without_indexes(data))
    assert (walked.channels, walked.channel.tolist(), walked.log_time.tolist(),
            walked.size.tolist()) == (indexed[0], indexed[1], indexed[2], indexed[4])
    assert table_tuple(read_mcap(broken_index(data, rng))) == indexed


def test_amb_sim_prints_what_amb_analyze_prints_of_its_bag(tmp_path, capsys):
    bag = str(tmp_path / 'run')
    assert cli.main(['sim', 'beam_pid', '--duration', '0.1', '--bag', bag, '--json',
                     '--no-plot', '--at', '0.05', 'controller.law:=fl_flux_sum',
                     '-p', 'plant.v_max:=9.0']) == 0
    from_memory = json.loads(capsys.readouterr().out)
    assert cli.main(['analyze', bag, '--json']) == 0
    assert json.loads(capsys.readouterr().out) == from_memory
