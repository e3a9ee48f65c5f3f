"""Bags: the CDR codec against rosbags, ``amb sim`` bags read by rosbags, bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from amb_ros.core.bag import topics as T
from amb_ros.core.bag.cdr import JointStateCodec, WrenchStampedCodec, decode_joint_state
from amb_ros.core.bag.reader import BagError, read_bag
from amb_ros.core.bag.writer import wrench_message, write_recording
from amb_ros.core.recording import Recording
from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import simulate

STORE = get_typestore(Stores.ROS2_JAZZY)


def rosbags_joint_state(stamp_ns, frame, names, pos, vel, eff):
    ty = STORE.types
    msg = ty[T.JOINT_STATE](
        header=ty['std_msgs/msg/Header'](
            stamp=ty['builtin_interfaces/msg/Time'](sec=stamp_ns // 10**9,
                                                    nanosec=stamp_ns % 10**9),
            frame_id=frame),
        name=list(names), position=np.array(pos, float), velocity=np.array(vel, float),
        effort=np.array(eff, float))
    return bytes(STORE.serialize_cdr(msg, T.JOINT_STATE))


@pytest.mark.parametrize('names,frame,arrays', [
    (('A1', 'A2'), 'beam', ([1.0, 2.0], [], [3.0, 4.0])),
    (('x',), 'ab', ([1.0], [2.0], [3.0])),
    (('l1', 'l2', 'l3'), 'shaft', ([], [], [])),
    (('abc', 'de'), '', ([1.0, 2.0], [5.0, 6.0], [])),
    (('y1', 'y2', 'x3', 'x4'), 'disk', ([1e-3] * 4, [-2.0] * 4, [0.5] * 4)),
])
def test_joint_state_codec_is_byte_identical_to_rosbags(names, frame, arrays):
    stamp = 1_234_567_890_123
    ours = JointStateCodec(names, frame).encode(stamp, *(np.array(a, float) for a in arrays))
    assert ours == rosbags_joint_state(stamp, frame, names, *arrays)
    decoded = decode_joint_state(ours)
    assert decoded[0] == stamp and decoded[1] == frame and decoded[2] == list(names)
    for got, want in zip(decoded[3:], arrays):
        assert np.array_equal(got, want)


def test_wrench_codec_is_byte_identical_to_rosbags():
    ours = WrenchStampedCodec('beam').encode(5_000_000_123, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0])
    assert ours == bytes(wrench_message(STORE, 5_000_000_123, 'beam', [1, 2, 3], [4, 5, 6]))


def test_truncated_message_is_a_value_error():
    data = JointStateCodec(('a', 'b'), 'x').encode(1, np.ones(2), np.ones(2), np.ones(2))
    with pytest.raises(ValueError):
        decode_joint_state(data[:-9])


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sim_bag_has_every_topic_and_reads_back(run_scenario, tmp_path, storage):
    run = run_scenario('baloh_beam_product_sine', 0.05)
    bag = write_recording(run, tmp_path / 'bag', storage, {'v_max': 0.0})
    with AnyReader([bag], default_typestore=STORE) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        counts = {}
        for conn, _, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == '/sensors' and counts[conn.topic] == 1:
                msg = reader.deserialize(raw, conn.msgtype)
                assert list(msg.name) == ['A1', 'A2']
    for topic, msgtype in T.LOOP_TOPICS.items():
        assert topics[T.bag_topic(topic)] == msgtype
    n = len(run['stamp_ns'])
    for topic in ('/sensors', '/flux', '/voltage', '/truth/rotor', '/truth/coils',
                  '/disturbance', '/reference'):
        assert counts[topic] == n
    data = read_bag(bag)
    assert isinstance(data, Recording)
    assert np.array_equal(data.joint('sensors').position, run['gaps'])
    assert np.array_equal(data.joint('voltage').effort, run['voltage'])
    assert data.custom['model'] == 'beam'


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_simulated_recording_reads_back_the_same(tmp_path, storage):
    rec = simulate(Scenario.load('beam_pid'), 0.02)
    data = read_bag(write_recording(rec, tmp_path / 'bag', storage))
    assert isinstance(data, Recording) and data.path == tmp_path / 'bag'
    assert data.storage == storage and not data.skipped
    for quantity in ('gaps', 'voltage', 'reference_velocity'):
        assert data[quantity].shape == rec[quantity].shape
        assert np.array_equal(data[quantity], rec[quantity])
    state, want = data.joint('controller/state'), rec.joint('controller/state')
    assert state.names == want.names and np.isnan(want.position).any()
    assert np.array_equal(state.position, want.position, equal_nan=True)
    assert np.array_equal(data['stamp_ns'], rec['stamp_ns'])
    assert data.laws == rec.laws
    assert data.custom['model'] == rec.custom['model'] == 'beam'
    assert data.rate_hz == rec.rate_hz
    assert data.counts['/sensors'] == len(rec['stamp_ns'])


def test_bad_bags_raise_one_line_errors(tmp_path):
    with pytest.raises(BagError, match='no such file'):
        read_bag(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='not a rosbag2 bag'):
        read_bag(tmp_path / 'empty')
    bad = tmp_path / 'bad'
    bad.mkdir()
    (bad / 'metadata.yaml').write_text('rosbag2_bagfile_information:\n  storage_identifier: x\n')
    with pytest.raises(BagError, match='unknown storage'):
        read_bag(bad)


def test_corrupt_bag_gives_a_one_line_cli_error(run_scenario, tmp_path):
    run = run_scenario('baloh_beam_product_sine', 0.02)
    bag = write_recording(run, tmp_path / 'bag')
    data_file = next(bag.glob('*.mcap'))
    data_file.write_bytes(data_file.read_bytes()[:300])
    out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'analyze', str(bag)],
                         capture_output=True, text=True)
    assert out.returncode == 2
    assert 'Traceback' not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and 'amb analyze: error' in out.stderr


def test_amb_sim_prints_metrics_and_writes_bag_and_report(tmp_path):
    bag = tmp_path / 'run'
    out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'sim', 'tandon_ball_fl_step',
                          '--duration', '0.2', '--bag', str(bag), '--json',
                          '-p', 'controller.setpoint_step:=[1e-3]'],
                         capture_output=True, text=True, check=True)
    metrics = json.loads(out.stdout)
    assert metrics['samples'] == 2000 and metrics['model'] == 'ball'
    assert metrics['max_abs_error']['x'] == pytest.approx(1e-3, rel=0.05)
    assert (tmp_path / 'run_report' / 'overview.png').stat().st_size > 10000


def test_replay_through_the_same_law_reproduces_and_another_law_differs(tmp_path):
    def cli(*words):
        return subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', *words],
                              capture_output=True, text=True)

    bag = tmp_path / 'run'
    assert cli('sim', 'tandon_ball_fl_step', '--duration', '0.1', '--bag', str(bag),
               '--no-plot').returncode == 0
    assert cli('replay', str(bag), '--law', 'explicit_fl', '--out',
               str(tmp_path / 'same')).returncode == 0
    assert cli('replay', str(bag), '--law', 'pid', '--out', str(tmp_path / 'pid')).returncode == 0
    out = cli('analyze', str(tmp_path / 'same'), str(tmp_path / 'pid'), '--json')
    same, other = (json.loads(line) for line in out.stdout.splitlines())
    assert same['shadow_rms_difference']['explicit_fl'] == 0.0
    recorded = read_bag(bag).joint('voltage').effort
    replayed = read_bag(tmp_path / 'pid').joint('controller/shadow/pid').effort
    assert np.all(np.isfinite(replayed)) and np.abs(replayed).max() < 1e4
    assert other['shadow_rms_difference']['pid'] > 0.01 * np.sqrt(np.mean(recorded ** 2))
    assert cli('replay', str(tmp_path / 'nothing'), '--law', 'pid').returncode == 2


def test_csv_has_one_column_per_named_channel(run_scenario, tmp_path):
    from amb_ros.tools.export import export_csv
    bag = write_recording(run_scenario('baloh_beam_product_sine', 0.01), tmp_path / 'bag')
    files = {p.name: p for p in export_csv(read_bag(bag), tmp_path / 'csv')}
    header = files['sensors.csv'].read_text().splitlines()[0].split(',')
    assert header == ['stamp [s]', 'bag_time [s]', 'sensors/A1.gap [m]', 'sensors/A2.gap [m]',
                      'sensors/A1.gap_rate [m/s]', 'sensors/A2.gap_rate [m/s]',
                      'sensors/A1.current [A]', 'sensors/A2.current [A]']
    flux = files['flux.csv'].read_text().splitlines()[0].split(',')
    assert 'flux/A1.flux [Wb]' in flux and 'flux/A2.force [N]' in flux
    coils = files['truth__coils.csv'].read_text().splitlines()[0].split(',')
    assert 'truth/coils/A1.flux [Wb]' in coils
    rows = np.loadtxt(files['sensors.csv'], delimiter=',', skiprows=1)
    assert rows.shape == (100, 8)


def test_csv_column_names_say_what_each_holds():
    from amb_ros.tools.export import column
    assert column('/voltage', 'effort', 'A1') == 'voltage/A1.voltage [V]'
    assert column('/voltage', 'effort', 'A1', force_law=True) == 'voltage/A1.force [N]'
    assert (column('/controller/shadow/pid', 'effort', 'A1')
            == 'controller/shadow/pid/A1.voltage [V]')
    assert (column('/controller/state', 'position', 'pid.i_ref_max')
            == 'controller/state/pid.i_ref_max.value [1]')
    assert (column('/reference', 'velocity', 'theta')
            == 'reference/theta.reference_velocity [rad/s]')
    assert column('/other/joints', 'velocity', 'j1') == 'other/joints/j1.velocity [1]'


def test_undecodable_type_is_skipped_and_named(tmp_path):
    from rosbags.rosbag2 import Writer as RawWriter
    from rosbags.typesys import get_types_from_msg
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg('float64 x', 'my_pkg/msg/Odd'))
    bag = tmp_path / 'odd'
    writer = RawWriter(bag, version=9)
    writer.open()
    conn = writer.add_connection('/odd', 'my_pkg/msg/Odd', typestore=store)
    writer.write(conn, 1, store.serialize_cdr(store.types['my_pkg/msg/Odd'](x=1.0),
                                              'my_pkg/msg/Odd'))
    writer.close()
    data = read_bag(bag)
    assert data.skipped and '/odd' in data.skipped[0]
    out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'analyze', str(bag)],
                         capture_output=True, text=True)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1
    assert '/odd (my_pkg/msg/Odd)' in out.stderr and 'Traceback' not in out.stderr


@pytest.mark.network
def test_player_refuses_a_topic_that_is_not_in_the_bag(run_scenario, tmp_path):
    from amb_ros.tools.launcher import executable
    bag = write_recording(run_scenario('baloh_beam_product_sine', 0.01), tmp_path / 'bag')
    out = subprocess.run(executable('player') + ['--ros-args', '-p', f'bag:={bag}', '-p',
                                                 'topics:=[/nothing]'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert 'not in the bag: /nothing' in out.stderr and 'Traceback' not in out.stdout + out.stderr
