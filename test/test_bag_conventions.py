"""
Bag conventions of rosbag2 Jazzy (issue 10): sim-time bag times, QoS, split, distro, hash, ns.

* A recorder on sim time writes the rig's clock as bag time (header stamps, the clock, the
  sim clock for unstamped messages), not the system clock; a lockstep run's bag lasts its rig
  time, from 0 like an ``amb sim`` bag.
* ``offered_qos_profiles`` is recorded per topic and the player publishes with it: a late
  TRANSIENT_LOCAL subscriber still gets the last ``controller/active_law``.
* A split recording is one bag folder (``<bag>_0.mcap``, ``<bag>_1.mcap``, ...) that the
  reader, ``amb info`` and rosbags' AnyReader read as one.
* ``ros_distro: jazzy``; mcap channels carry ``topic_type_hash`` equal to rclpy's type hash.
* Under ``-r __ns:=/rig1`` the loop topics and the clock are recorded as ``/rig1/...``, and
  ``amb analyze`` finds them.

Real processes on this session's ROS domain (localhost discovery); bounded waits; every process
ended by its PID.
"""

import json
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
import rclpy.executors
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from amb_ros.core.bag import topics as T
from amb_ros.core.bag.bulk import synthetic_recording
from amb_ros.core.bag.reader import BagError, read_bag
from amb_ros.core.bag.writer import (LATCHED_OFFER, LOOP_OFFER, offered_qos, open_writer,
                                     typestore, write_recording)
from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import simulate
from amb_ros.nodes.messages import input_qos, LATCHED_QOS as LATCHED, LOOP_QOS as LOOP
from amb_ros.tools.info import bag_info
from amb_ros.tools.launcher import executable, stop
from rosnet import BASE_DOMAIN, Network, isolate, wait_for

isolate()
STORE = get_typestore(Stores.ROS2_JAZZY)
VOLATILE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
DT = 10_000_000  # 10 ms of rig time per sample [ns]
SAMPLES = 50


def cli(*words):
    return subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', *words],
                          capture_output=True, text=True, timeout=300)


def metadata(bag):
    return yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def mcap_channels(path):
    """Topic -> channel metadata of one mcap file (through the mcap library)."""
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    return {c.topic: dict(c.metadata) for c in summary.channels.values()}


def bag_times(bag):
    """Topic -> [(bag time, CDR bytes)] through rosbags' AnyReader (every file of the bag)."""
    out = {}
    with AnyReader([bag], default_typestore=STORE) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, bytes(raw)))
    return out


def stamp_of(raw):
    """Header (or clock) stamp of a little-endian CDR message [ns]."""
    sec, nsec = np.frombuffer(raw[4:8], '<i4')[0], np.frombuffer(raw[8:12], '<u4')[0]
    return int(sec) * 10**9 + int(nsec)


class Peer:
    """An in-process participant in namespace ``/rig1`` on this session's domain."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=BASE_DOMAIN)
        self.node = rclpy.create_node('peer', namespace='/rig1', context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin(self, seconds=0.0):
        end = time.monotonic() + seconds
        self.executor.spin_once(timeout_sec=0.01)
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def type_hash(self, topic):
        """Return rclpy's type hash (``RIHS01_...``) of the publishers of ``topic``."""
        return {str(i.topic_type_hash) for i in self.node.get_publishers_info_by_topic(topic)}

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope='module')
def peer():
    p = Peer()
    yield p
    p.close()


def _set_stamp(stamp, ns):
    stamp.sec, stamp.nanosec = int(ns // 10**9), int(ns % 10**9)


@pytest.fixture(scope='module')
def rig_bag(peer, tmp_path_factory):
    """
    Record a rig of namespace ``/rig1`` on sim time, split every 0.2 s of bag time.

    The peer publishes 50 samples 10 ms apart of rig time: ``/rig1/clock``, then
    ``/rig1/sensors`` and ``/rig1/disturbance`` stamped with it; ``controller/active_law``
    once (latched) after sample 0, and a ``/diagnostics`` stamped with the system clock (as a
    lockstep plant's, which is not on sim time).
    """
    root = tmp_path_factory.mktemp('rig')
    bag = root / 'rig'
    log = open(root / 'recorder.log', 'w')
    node = peer.node
    pubs = {'clock': node.create_publisher(Clock, 'clock', LOOP),
            'sensors': node.create_publisher(JointState, 'sensors', LOOP),
            'disturbance': node.create_publisher(WrenchStamped, 'disturbance', LOOP),
            'law': node.create_publisher(String, 'controller/active_law', LATCHED),
            'diagnostics': node.create_publisher(DiagnosticArray, '/diagnostics', 10)}
    recorder = subprocess.Popen(executable('recorder') + [
        '--ros-args', '-r', '__ns:=/rig1', '-r', '/clock:=/rig1/clock',
        '-p', f'path:={bag}', '-p', 'use_sim_time:=true', '-p', 'max_bag_duration:=0.2'],
        stdout=log, stderr=subprocess.STDOUT)
    try:
        # one clock subscription: the raw one it records also drives its sim time
        assert wait_for(lambda: all(
            pubs[k].get_subscription_count() >= 1
            for k in ('clock', 'sensors', 'disturbance', 'law')),
            60, spin=peer.spin), ('the recorder did not subscribe: '
                                  + (root / 'recorder.log').read_text())
        peer.spin(0.2)
        assert pubs['clock'].get_subscription_count() == 1
        peer.spin(0.5)
        for k in range(SAMPLES):
            ns = k * DT
            clock = Clock()
            _set_stamp(clock.clock, ns)
            pubs['clock'].publish(clock)
            peer.spin(0.002)
            sensors = JointState(name=['A1', 'A2'], position=[5e-4 + 1e-6 * k, 5e-4],
                                 velocity=[0.0, 0.0], effort=[1.0, 2.0])
            sensors.header.frame_id = 'beam'
            _set_stamp(sensors.header.stamp, ns)
            pubs['sensors'].publish(sensors)
            wrench = WrenchStamped()
            _set_stamp(wrench.header.stamp, ns)
            pubs['disturbance'].publish(wrench)
            if k == 0:
                pubs['law'].publish(String(data='pid'))
            if k == SAMPLES // 2:
                diag = DiagnosticArray(status=[DiagnosticStatus(name='plant', message='ok')])
                _set_stamp(diag.header.stamp, time.time_ns())
                pubs['diagnostics'].publish(diag)
            peer.spin(0.004)
        for pub in pubs.values():
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
        hashes = {topic: peer.type_hash(topic) for topic in
                  ('/rig1/sensors', '/rig1/clock', '/rig1/controller/active_law')}
        peer.spin(0.5)
    finally:
        code = stop(recorder)
        log.close()
    assert code == 0, (root / 'recorder.log').read_text()
    for pub in pubs.values():
        node.destroy_publisher(pub)
    return bag, hashes


@pytest.mark.network
def test_sim_time_recording_is_on_the_rig_clock(rig_bag):
    bag, _ = rig_bag
    messages = bag_times(bag)
    last = (SAMPLES - 1) * DT
    for topic in ('/rig1/sensors', '/rig1/disturbance', '/rig1/clock'):
        times = [t for t, _ in messages[topic]]
        assert times == [stamp_of(raw) for _, raw in messages[topic]], topic  # the stamps
        assert times == sorted(times)
    assert len(messages['/rig1/sensors']) == SAMPLES
    assert messages['/rig1/sensors'][0][0] == 0
    # unstamped (the law) and a stamp on the system clock (diagnostics): the sim clock
    (law_time, law), = messages['/rig1/controller/active_law']
    assert 0 <= law_time <= last and STORE.deserialize_cdr(law, T.STRING).data == 'pid'
    assert all(0 <= t <= last for t, _ in messages['/diagnostics'])
    info = metadata(bag)
    assert info['starting_time']['nanoseconds_since_epoch'] == 0
    assert info['duration']['nanoseconds'] <= last + DT  # the bag lasts the rig time


@pytest.mark.network
def test_namespaced_recorder_records_the_rig_topics(rig_bag):
    bag, _ = rig_bag
    topics = {t['topic_metadata']['name'] for t in metadata(bag)['topics_with_message_count']}
    assert {'/rig1/sensors', '/rig1/voltage', '/rig1/clock', '/rig1/controller/active_law',
            '/diagnostics', '/parameter_events'} <= topics
    assert not {'/sensors', '/clock', '/rig1/diagnostics'} & topics
    data = read_bag(bag)
    assert data.custom['namespace'] == '/rig1'
    assert len(data.joint('sensors')) == SAMPLES and data.joint('sensors').frame_id == 'beam'
    assert data.laws[-1] == 'pid'


@pytest.mark.network
def test_recorded_qos_and_type_hash_and_distro(rig_bag, peer):
    bag, hashes = rig_bag
    info = metadata(bag)
    assert info['ros_distro'] == 'jazzy'
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in info['topics_with_message_count']}
    (law,) = qos['/rig1/controller/active_law']
    assert law['durability'] == 'transient_local' and law['reliability'] == 'reliable'
    (sensors,) = qos['/rig1/sensors']  # as the peer offered it (the nodes' LOOP_QOS)
    assert sensors['durability'] == LOOP.durability.name.lower()
    assert sensors['reliability'] == 'reliable'
    for name in info['relative_file_paths']:
        channels = mcap_channels(bag / name)
        for topic, want in hashes.items():
            assert want and channels[topic]['topic_type_hash'] in want, (name, topic)
            assert yaml.safe_load(channels[topic]['offered_qos_profiles'])


@pytest.mark.network
def test_split_recording_is_one_bag_of_several_files(rig_bag):
    bag, _ = rig_bag
    info = metadata(bag)
    files = info['relative_file_paths']
    assert len(files) >= 2 and files == [f'rig_{k}.mcap' for k in range(len(files))]
    assert sorted(p.name for p in bag.iterdir()) == sorted(files + ['metadata.yaml'])
    assert [f['path'] for f in info['files']] == files
    assert sum(f['message_count'] for f in info['files']) == info['message_count']
    for f in info['files']:
        assert f['duration']['nanoseconds'] < 0.2e9 + DT  # max_bag_duration of bag time
    with AnyReader([bag], default_typestore=STORE) as reader:
        counts = {}
        for conn, _, _ in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    assert counts['/rig1/sensors'] == SAMPLES
    assert read_bag(bag).counts['/sensors'] == SAMPLES
    shown = bag_info(bag)
    assert shown['files'] == files and shown['messages'] == info['message_count']
    assert shown['size_bytes'] == sum((bag / f).stat().st_size for f in files)
    assert [f['messages'] for f in shown['file_info']] == [
        f['message_count'] for f in info['files']]


@pytest.mark.network
def test_player_publishes_with_the_recorded_qos_and_the_rig_clock(rig_bag, peer):
    """A late TRANSIENT_LOCAL subscriber gets the law; ``/clock`` replays the rig time."""
    bag, _ = rig_bag
    node = peer.node
    sensors, laws, clocks = [], [], []
    node.create_subscription(JointState, 'sensors', sensors.append, VOLATILE)
    node.create_subscription(Clock, '/clock', clocks.append, VOLATILE)
    player = subprocess.Popen(executable('player') + [
        '--ros-args', '-p', f'bag:={bag}', '-p', 'rate:=0.05', '-p', 'publish_clock:=true',
        '-p', 'topics:=[/rig1/sensors,/rig1/controller/active_law]'],
        stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    try:
        assert wait_for(lambda: len(sensors) >= 3, 60, spin=peer.spin)
        node.create_subscription(String, 'controller/active_law', laws.append, LATCHED)
        assert wait_for(lambda: laws, 10, spin=peer.spin), 'the law did not latch on replay'
    finally:
        stop(player)
    assert laws[0].data == 'pid'
    ns = [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks]
    assert ns and max(ns) <= (SAMPLES - 1) * DT  # rig time, not the system clock


def test_sim_bag_is_a_jazzy_bag_with_type_hashes(tmp_path, peer):
    rec = synthetic_recording(0.01, 1000.0)
    bag = write_recording(rec, tmp_path / 'sim')
    info = metadata(bag)
    assert info['ros_distro'] == 'jazzy' and info['relative_file_paths'] == ['sim_0.mcap']
    channels = mcap_channels(bag / 'sim_0.mcap')
    pubs = {msgtype: peer.node.create_publisher(cls, f'/hash_{i}', 1) for i, (msgtype, cls) in
            enumerate(((T.JOINT_STATE, JointState), (T.WRENCH, WrenchStamped),
                       (T.STRING, String), (T.DIAGNOSTICS, DiagnosticArray)))}
    want = {msgtype: peer.type_hash(pub.topic_name) for msgtype, pub in pubs.items()}
    for msgtype, pub in pubs.items():
        peer.node.destroy_publisher(pub)
    types = {t['topic_metadata']['name']: t['topic_metadata']['type']
             for t in info['topics_with_message_count']}
    for topic, meta in channels.items():
        assert {meta['topic_type_hash']} == want[types[topic]], topic
    with Reader(bag) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert qos['/controller/active_law'] == [LATCHED_OFFER] and qos['/sensors'] == [LOOP_OFFER]
    sq = write_recording(rec, tmp_path / 'sq', 'sqlite3')
    assert metadata(sq)['ros_distro'] == 'jazzy'
    with sqlite3.connect(sq / 'sq_0.db3') as db:
        assert db.execute('SELECT ros_distro FROM schema').fetchone() == ('jazzy',)


@pytest.mark.network
def test_lockstep_and_sim_bags_share_one_timeline(tmp_path):
    """A lockstep ``amb run`` bag: bag time = sample stamp from 0, as ``amb sim`` writes it."""
    net = Network(tmp_path, 'beam_pid', (), 'lockstep', duration=0.02, domain=1)
    try:
        assert net.wait_run(120) == 0, net.log('plant')
    finally:
        net.close()
    data = read_bag(net.bag)
    sim = simulate(Scenario.load('beam_pid'), 0.02)
    sensors = data.joint('sensors')
    assert np.array_equal(sensors.bag_ns, sensors.stamp_ns)
    assert np.array_equal(sensors.stamp_ns, sim['stamp_ns'][:len(sensors)])
    info = metadata(net.bag)
    assert info['starting_time']['nanoseconds_since_epoch'] == 0
    assert info['duration']['nanoseconds'] <= int(sim['stamp_ns'][-1]) + 10**6


def test_split_writer_reads_as_one_in_rosbags_and_the_reader(tmp_path):
    rec = synthetic_recording(0.03, 1000.0)
    whole = read_bag(write_recording(rec, tmp_path / 'whole'))
    store = typestore()
    with Reader(tmp_path / 'whole') as reader:
        messages = [(c.topic, c.msgtype, t, bytes(d)) for c, t, d in reader.messages()]
        conns = {c.topic: c for c in reader.connections}
    writer = open_writer(tmp_path / 'split')
    ours = {t: writer.add_connection(t, c.msgtype, typestore=store,
                                     offered_qos_profiles=c.ext.offered_qos_profiles)
            for t, c in conns.items()}
    for k, (topic, _, stamp, data) in enumerate(messages):
        if k and k % 100 == 0:
            writer.split()
        writer.write(ours[topic], stamp, data)
    writer.close()
    info = metadata(tmp_path / 'split')
    assert len(info['files']) == -(-len(messages) // 100)
    assert [f['message_count'] for f in info['files']][:-1] == [100] * (len(info['files']) - 1)
    with AnyReader([tmp_path / 'split'], default_typestore=STORE) as reader:
        again = [(c.topic, c.msgtype, t, bytes(d)) for c, t, d in reader.messages()]
    assert sorted(again) == sorted(messages)
    split = read_bag(tmp_path / 'split')
    assert np.array_equal(split['gaps'], whole['gaps']) and split.laws == whole.laws


def test_namespaced_bag_analyzes_like_the_same_bag_at_the_root(tmp_path):
    root = write_recording(simulate(Scenario.load('beam_pid'), 0.05), tmp_path / 'root')
    rig = tmp_path / 'rig'
    store = typestore()
    with Reader(root) as reader:
        writer = Writer(rig, version=9)
        writer.open()
        conns = {c.id: writer.add_connection(
            c.topic if c.topic == '/diagnostics' else '/rig1' + c.topic, c.msgtype,
            typestore=store) for c in reader.connections}
        for conn, stamp, data in reader.messages():
            writer.write(conns[conn.id], stamp, data)
        for key, value in (metadata(root).get('custom_data') or {}).items():
            writer.set_custom_data(key, value)
        writer.close()
    a, b = (json.loads(cli('analyze', str(p), '--json').stdout) for p in (root, rig))
    assert a.pop('bag') == str(root) and b.pop('bag') == str(rig)
    assert a == b and a['samples'] == len(read_bag(root)['stamp_ns'])
    with pytest.raises(BagError, match='no loop topics in namespace /rig2'):
        read_bag(rig, namespace='/rig2')
    assert read_bag(rig, namespace='rig1').custom['namespace'] == '/rig1'


def test_replay_qos_follows_the_recorded_offers():
    from amb_ros.nodes.player import replay_qos
    latched = replay_qos([offered_qos(0, transient_local=True)], LATCHED)  # depth not known
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.depth == 1
    assert latched.reliability == ReliabilityPolicy.RELIABLE
    assert replay_qos([offered_qos(0, transient_local=True)], VOLATILE).depth == 1000
    mixed = replay_qos([offered_qos(5), offered_qos(7, reliable=False, transient_local=True)],
                       LATCHED)
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT
    assert mixed.durability == DurabilityPolicy.VOLATILE and mixed.depth == 7
    assert replay_qos([], LATCHED) is LATCHED
    assert QosReliability.RELIABLE == LOOP_OFFER.reliability
    assert LATCHED_OFFER.durability == QosDurability.TRANSIENT_LOCAL


def test_a_killed_split_recording_is_recovered_file_after_file(tmp_path):
    from amb_ros.core.bag.recover import recover
    rec = synthetic_recording(0.2, 1000.0)
    with Reader(write_recording(rec, tmp_path / 'whole')) as reader:
        messages = [(c.topic, c.msgtype, t, bytes(d)) for c, t, d in reader.messages()]
        conns = {c.topic: c for c in reader.connections}
    writer = open_writer(tmp_path / 'killed')
    ours = {t: writer.add_connection(t, c.msgtype, typestore=typestore(),
                                     offered_qos_profiles=c.ext.offered_qos_profiles)
            for t, c in conns.items()}
    for k, (topic, _, stamp, data) in enumerate(messages):
        if k and k % 600 == 0:
            writer.split()
        writer.write(ours[topic], stamp, data)
    writer.close()
    killed = tmp_path / 'killed'
    (killed / 'metadata.yaml').unlink()
    last = killed / 'killed_3.mcap'
    last.write_bytes(last.read_bytes()[:len(last.read_bytes()) // 2])  # torn
    out, count = recover(killed)
    with Reader(out) as reader:
        again = [(c.topic, c.msgtype, t, bytes(d)) for c, t, d in reader.messages()]
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert 3 * 600 <= count == len(again) < len(messages)
    assert sorted(again) == sorted(messages[:count])  # every message of the complete files
    assert qos['/controller/active_law'] == [LATCHED_OFFER]


def test_loop_inputs_are_reliable_in_lockstep_and_best_effort_in_realtime():
    lockstep, realtime = input_qos('lockstep'), input_qos('realtime')
    # lockstep needs every sample in order; a realtime law needs the newest, and a reliable
    # volatile reader joining a deep transient-local writer walks its history first
    assert lockstep.reliability == ReliabilityPolicy.RELIABLE
    assert realtime.reliability == ReliabilityPolicy.BEST_EFFORT
    for qos in (lockstep, realtime):  # the newest samples, none from before the reader joined
        assert qos.durability == DurabilityPolicy.VOLATILE and qos.depth <= 10
    # what the recorder needs stays on the writers: reliable, transient local
    assert (LOOP.reliability, LOOP.durability) == (ReliabilityPolicy.RELIABLE,
                                                   DurabilityPolicy.TRANSIENT_LOCAL)
