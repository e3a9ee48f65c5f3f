"""
Bulk bag writing: vectorized CDR against the scalar codecs, bulk bags against per-message ones.

The recording is synthesized (a ``Recording`` of the beam, no simulator): law changes, a
shadow law on every sample and one on part of the samples, a field the topic does not carry,
NaN law state, stamps with nanoseconds across second boundaries, several mcap chunks.
"""

import sqlite3
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from amb_ros.core.bag import bulk as B
from amb_ros.core.bag import topics as T
from amb_ros.core.bag.cdr import JointStateCodec, WrenchStampedCodec
from amb_ros.core.bag.reader import read_bag
from amb_ros.core.bag.writer import joint_order, open_writer, write_recording
from amb_ros.core.recording import JointSeries, Recording
from amb_ros.core.simulation import state_names

STORE = get_typestore(Stores.ROS2_JAZZY)
STAMPS = np.array([0, 1, 999_999_999, 1_000_000_000, 1_234_567_891_234, 2**31 * 10**9 - 1],
                  np.int64)
PARTIAL = '/controller/shadow/lqr'


def default_laws(n):
    laws = ['pid'] * n
    laws[1:3] = ['lqr', 'lqr']
    laws[3] = 'pid'
    laws[1500:] = ['explicit_fl'] * (n - 1500)
    return laws


def make_recording(n=2600, rate_hz=1000.0, seed=1, laws=None):
    """
    Build a ``Recording`` of the beam as ``amb sim`` does, with random arrays.

    Parameters
    ----------
    n : int
        Samples (2600 at 1 kHz: three diagnostics, three mcap chunks).
    rate_hz : float
        Sample rate [Hz].
    seed : int
        Random seed.
    laws : list of str, optional
        The law driving each sample (default: pid, lqr, pid, explicit_fl).

    Returns
    -------
    Recording
        ``sensor_injection`` carries no field; ``controller/shadow/pid`` is on every
        sample, ``controller/shadow/lqr`` on about a third of them.

    """
    rng = np.random.default_rng(seed)
    laws = default_laws(n) if laws is None else laws
    stamps = 1_999_000_123 + np.arange(n, dtype=np.int64) * 1_000_000
    names = {'coils': ['A1', 'A2'], 'dofs': ['theta'], 'state': state_names('beam')}
    joints = {}
    for topic, (kind, fields) in T.JOINT_LAYOUT.items():
        width = len(names[kind]) if topic != T.SENSOR_INJECTION else 0
        arrays = [rng.standard_normal((n, width if f else 0)) for f in fields]
        joints[T.bag_topic(topic)] = JointSeries(list(names[kind]), stamps, stamps, *arrays,
                                                 frame_id='beam')
    joints['/sensors'].position[5] = [0.0, -0.0]
    joints['/controller/state'].position[::3, :3] = np.nan
    empty = np.zeros((n, 0))
    joints['/controller/shadow/pid'] = JointSeries(['A1', 'A2'], stamps, stamps, empty, empty,
                                                   rng.standard_normal((n, 2)), 'beam')
    kept = rng.random(n) < 0.3
    kept[:2] = [True, False]
    joints[PARTIAL] = JointSeries(['A1', 'A2'], stamps[kept], stamps[kept],
                                  empty[kept], empty[kept],
                                  rng.standard_normal((int(kept.sum()), 2)), 'beam')
    changes = [(int(stamps[k]), law) for k, law in enumerate(laws)
               if k == 0 or law != laws[k - 1]]
    samples = {'touchdown': np.arange(n) > n // 2, 'saturated': np.zeros(n, dtype=bool),
               'fallback': rng.random(n) < 0.01}
    custom = {'model': 'beam', 'scenario': 'synthetic', 'rate_hz': rate_hz,
              'law_output': 'voltage', 'source': 'amb sim', 'rig': {}}
    return Recording(joints=joints, wrenches={'/disturbance': (stamps,
                                                               rng.standard_normal((n, 6)))},
                     strings={'/controller/active_law': changes}, custom=custom,
                     samples=samples)


@pytest.fixture(scope='module')
def rec():
    return make_recording()


@pytest.fixture(scope='module', params=['mcap', 'sqlite3'])
def bags(request, rec, tmp_path_factory):
    """Write the recording with the bulk and the per-message writer (same bag name)."""
    storage = request.param
    root = tmp_path_factory.mktemp(f'bulk_{storage}')
    bulk = write_recording(rec, root / 'bulk' / 'bag', storage, {'v_max': 12.0})
    each = write_recording(rec, root / 'each' / 'bag', storage, {'v_max': 12.0}, bulk=False)
    return storage, bulk, each


def any_reader_messages(bag):
    with AnyReader([Path(bag)], default_typestore=STORE) as reader:
        return [(c.topic, c.msgtype, stamp, bytes(raw)) for c, stamp, raw in reader.messages()]


def mcap_messages(bag, log_time_order=True):
    """Messages as the mcap library reads them, with the decoded headers."""
    with open(next(Path(bag).glob('*.mcap')), 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out = []
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=log_time_order):
            stamp = decoded.header.stamp if hasattr(decoded, 'header') else None
            out.append((channel.topic, schema.name, message.log_time, message.publish_time,
                        bytes(message.data),
                        None if stamp is None else stamp.sec * 10**9 + stamp.nanosec))
        summary = reader.get_summary()
    return out, summary


def metadata(bag):
    return yaml.safe_load((Path(bag) / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']


def expected_order(rec):
    """
    Topics of the recording in writing order, built sample by sample.

    Per sample: the law change, the topics on every sample (the layout's, the full shadow,
    the wrench), the partial shadow where it has a message, the diagnostics once a second.
    """
    topics = [t for t in rec.joints if t != PARTIAL] + ['/disturbance']
    partial = set(rec.joints[PARTIAL].bag_ns.tolist())
    changes = dict(rec.strings['/controller/active_law'])
    out = []
    for k, stamp in enumerate(rec['stamp_ns'].tolist()):
        if stamp in changes:
            out.append(('/controller/active_law', stamp))
        out += [(t, stamp) for t in topics]
        if stamp in partial:
            out.append((PARTIAL, stamp))
        if k % int(rec.rate_hz) == 0:
            out.append(('/diagnostics', stamp))
    return out


@pytest.mark.parametrize('names,frame,widths', [
    (('A1', 'A2'), 'beam', (2, 0, 2)),
    (('x',), 'ab', (1, 1, 1)),
    (('l1', 'l2', 'l3'), 'shaft', (0, 0, 0)),
    (('abc', 'de'), '', (2, 2, 0)),
    (('y1', 'y2', 'x3', 'x4'), 'disk', (4, 4, 4)),
    (('theta',), 'beam', (0, 0, 1)),
])
def test_joint_state_encoder_is_byte_identical_to_the_codec(names, frame, widths):
    rng = np.random.default_rng(0)
    codec = JointStateCodec(names, frame)
    fields = [rng.standard_normal((len(STAMPS), w)) if w else None for w in widths]
    if fields[0] is not None:
        fields[0][1] = np.nan
    encoder = B.JointStateEncoder.for_arrays(codec, *fields)
    block = encoder.encode(STAMPS, *fields)
    empty = np.zeros(0)
    assert block.shape == (len(STAMPS), encoder.size) and block.dtype == np.uint8
    for k, stamp in enumerate(STAMPS.tolist()):
        want = codec.encode(stamp, *(empty if f is None else f[k] for f in fields))
        assert block[k].tobytes() == want
    wide = np.zeros((len(STAMPS), encoder.size + 13), np.uint8)
    encoder.fill(wide[:, 7:7 + encoder.size], STAMPS, *fields)
    assert np.array_equal(wide[:, 7:7 + encoder.size], block)
    assert not wide[:, :7].any() and not wide[:, 7 + encoder.size:].any()


@pytest.mark.parametrize('frame', ['', 'beam', 'abc', 'shaft_frame'])
def test_wrench_encoder_is_byte_identical_to_the_codec(frame):
    codec = WrenchStampedCodec(frame)
    wrench = np.random.default_rng(1).standard_normal((len(STAMPS), 6))
    wrench[0] = 0.0
    block = B.WrenchStampedEncoder(codec).encode(STAMPS, wrench)
    for k, stamp in enumerate(STAMPS.tolist()):
        assert block[k].tobytes() == codec.encode(stamp, wrench[k, :3], wrench[k, 3:])


def test_joint_order_is_the_layout_then_the_shadows(rec):
    order = [t for t, _ in joint_order(rec)]
    assert order == [T.bag_topic(t) for t in T.JOINT_LAYOUT] + [
        '/controller/shadow/pid', PARTIAL]
    assert all(series is rec.joints[t] for t, series in joint_order(rec))
    shuffled = Recording(joints=dict(reversed(list(rec.joints.items()))))
    assert [t for t, _ in joint_order(shuffled)] == order[:-2] + [PARTIAL,
                                                                  '/controller/shadow/pid']
    no_rotor = Recording(joints={t: s for t, s in rec.joints.items() if t != '/truth/rotor'})
    assert '/truth/rotor' not in [t for t, _ in joint_order(no_rotor)]


def test_bulk_bag_reads_like_the_per_message_bag(bags, rec):
    storage, bulk, each = bags
    ours, ref = any_reader_messages(bulk), any_reader_messages(each)
    assert len(ours) == len(ref) and ours == ref
    assert [(topic, stamp) for topic, _, stamp, _ in ours] == expected_order(rec)
    if storage == 'mcap':
        assert next(bulk.glob('*.mcap')).read_bytes() == next(each.glob('*.mcap')).read_bytes()
    else:
        query = 'SELECT id, topic_id, timestamp, data FROM messages ORDER BY id'
        rows = [sqlite3.connect(next(b.glob('*.db3'))).execute(query).fetchall()
                for b in (bulk, each)]
        assert rows[0] == rows[1]


def test_bulk_mcap_reads_with_the_mcap_library(bags, rec):
    storage, bulk, each = bags
    if storage != 'mcap':
        pytest.skip('mcap only')
    ours, summary = mcap_messages(bulk)
    ref, _ = mcap_messages(each)
    assert ours == ref
    in_file, _ = mcap_messages(bulk, log_time_order=False)
    assert [(m[0], m[2]) for m in in_file] == expected_order(rec)
    assert all(m[2] == m[3] for m in in_file)
    assert all(m[5] == m[2] for m in in_file if m[5] is not None)  # header stamp = bag time
    assert len(summary.chunk_indexes) >= 3
    assert summary.statistics.message_count == len(in_file)
    counts = {}
    for m in in_file:
        counts[m[0]] = counts.get(m[0], 0) + 1
    by_id = {c.id: c.topic for c in summary.channels.values()}
    assert {by_id[cid]: n for cid, n in summary.statistics.channel_message_counts.items()} \
        == counts


def test_bulk_metadata_equals_the_per_message_metadata(bags, rec):
    _, bulk, each = bags
    ours, ref = metadata(bulk), metadata(each)
    assert ours == ref
    assert ours['version'] == 9
    n = len(rec['stamp_ns'])
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in ours['topics_with_message_count']}
    laws = rec.laws
    changes = 1 + sum(a != b for a, b in zip(laws[1:], laws[:-1]))
    assert counts['/sensors'] == counts['/controller/shadow/pid'] == n
    assert counts[PARTIAL] == len(rec.joints[PARTIAL]) < n
    assert counts['/controller/active_law'] == changes
    assert counts['/diagnostics'] == -(-n // int(rec.rate_hz))
    assert ours['message_count'] == sum(counts.values())
    stamps = rec['stamp_ns']
    assert ours['starting_time']['nanoseconds_since_epoch'] == stamps[0]
    assert ours['duration']['nanoseconds'] == stamps[-1] - stamps[0]
    assert all(t['topic_metadata']['type_description_hash'].startswith('RIHS01_')
               for t in ours['topics_with_message_count'])
    assert ours['custom_data']['amb_ros.model'] == '"beam"'
    assert ours['custom_data']['amb_ros.v_max'] == '12.0'


def test_read_bag_of_a_bulk_bag_gives_the_recording_back(bags, rec):
    _, bulk, each = bags
    data, ref = read_bag(bulk), read_bag(each)
    assert isinstance(data, Recording)
    assert list(data.joints) == list(rec.joints)
    for topic, want in rec.joints.items():
        got = data.joints[topic]
        assert got.names == want.names and got.frame_id == want.frame_id == 'beam'
        for name in ('stamp_ns', 'bag_ns', 'position', 'velocity', 'effort'):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name),
                                          err_msg=f'{topic} {name}')
            assert getattr(got, name).shape == getattr(want, name).shape
    assert data.joint(T.VOLTAGE).velocity.shape == (len(rec['stamp_ns']), 0)
    assert data.joint(T.SENSOR_INJECTION).position.shape == (len(rec['stamp_ns']), 0)
    assert np.isnan(data['law_state'][::3, :3]).all()
    stamps, wrench = data.wrenches['/disturbance']
    assert np.array_equal(stamps, rec['stamp_ns']) and np.array_equal(wrench, rec['wrench'])
    assert data.strings['/controller/active_law'] == rec.strings['/controller/active_law']
    assert [s for _, s in data.strings['/controller/active_law']] == [
        'pid', 'lqr', 'pid', 'explicit_fl']
    assert data.laws == rec.laws
    assert data.custom == dict(rec.custom, v_max=12.0)
    assert data.counts == ref.counts and data.custom == ref.custom and not data.skipped


def test_diagnostics_carry_the_law_and_the_fallback_count(bags, rec):
    _, bulk, _ = bags
    with AnyReader([bulk], default_typestore=STORE) as reader:
        conns = [c for c in reader.connections if c.topic == '/diagnostics']
        statuses = [reader.deserialize(raw, c.msgtype).status[0]
                    for c, _, raw in reader.messages(connections=conns)]
    values = [{kv.key: kv.value for kv in status.values} for status in statuses]
    assert {(s.name, s.hardware_id) for s in statuses} == {('amb sim: loop', rec.custom['model'])}
    laws = rec.laws
    for i, k in enumerate(range(0, len(laws), int(rec.rate_hz))):
        assert values[i] == {'node': 'amb sim', 'active_law': laws[k],
                             'touchdown': str(bool(rec['touchdown'][k])),
                             'fallbacks': str(int(rec['fallback'][:k + 1].sum()))}


def test_unsorted_variable_messages_are_refused(tmp_path):
    writer = open_writer(tmp_path / 'bag', 'sqlite3')
    try:
        conn = writer.add_connection('/s', T.STRING, typestore=STORE)
        with pytest.raises(ValueError, match='sorted'):
            B.write_messages(writer, np.arange(3), [], [(2, conn, b'x'), (1, conn, b'y')])
    finally:
        writer.close()


def test_bench_reports_both_rates():
    out = B.bench_bag_write(0.01, 1000.0, ('mcap',))
    assert out['messages'] == 10 * 10 + 2
    assert out['mcap_bulk_msg_s'] > 0 and out['mcap_rosbags_msg_s'] > 0
    assert out['mcap_ratio'] == pytest.approx(out['mcap_bulk_msg_s'] / out['mcap_rosbags_msg_s'])


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bulk_path_writes_no_message_through_writer_write(rec, tmp_path, monkeypatch, storage):
    from rosbags.rosbag2 import Writer

    def refuse(*_):
        raise AssertionError('Writer.write called')

    writer = open_writer(tmp_path / 'probe', storage)
    assert B.supported(writer)
    writer.close()
    monkeypatch.setattr(Writer, 'write', refuse)
    bag = write_recording(rec, tmp_path / 'bag', storage)
    assert metadata(bag)['message_count'] == len(expected_order(rec))
    with pytest.raises(AssertionError, match='Writer.write called'):
        write_recording(rec, tmp_path / 'each', storage, bulk=False)


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_dense_variable_messages_give_the_same_bag(tmp_path, storage):
    laws = [('pid', 'lqr', 'pid', 'explicit_fl')[(k // 7) % 4] for k in range(3100)]
    laws[40:44] = ['a', 'b', 'c', 'd']
    rec = make_recording(n=3100, rate_hz=10.0, seed=2, laws=laws)  # diagnostics every 10
    bulk = write_recording(rec, tmp_path / 'bulk' / 'bag', storage)
    each = write_recording(rec, tmp_path / 'each' / 'bag', storage, bulk=False)
    ours = any_reader_messages(bulk)
    assert ours == any_reader_messages(each)
    assert [(topic, stamp) for topic, _, stamp, _ in ours] == expected_order(rec)
    assert metadata(bulk) == metadata(each)
    if storage == 'mcap':
        assert next(bulk.glob('*.mcap')).read_bytes() == next(each.glob('*.mcap')).read_bytes()
        in_file, summary = mcap_messages(bulk, log_time_order=False)
        assert [(m[0], m[2]) for m in in_file] == expected_order(rec)
        assert len(summary.chunk_indexes) >= 4
