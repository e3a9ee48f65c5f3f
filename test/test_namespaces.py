"""
Rigs in namespaces: the scenario's wildcard sections, and two rigs side by side on one domain.

The loader resolves a node's sections as rclpy does at start-up (rcl's wildcards, file order);
``amb run --namespace`` puts every node of a rig under ``/NS`` on its own ``/NS/clock``.
"""

import os
import subprocess
import sys

import pytest
import rclpy
import rclpy.executors
import yaml
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from amb_ros.core.bag.reader import read_bag
from amb_ros.core.laws import LAWS
from amb_ros.core.params import ParameterError
from amb_ros.core.plants import PlantParams
from amb_ros.core.scenario import Scenario, node_fqn, normalize_namespace, parse_params_file
from amb_ros.core.scenario import NODES, scenario_dir, section_matches
from amb_ros.tools.launcher import (STOP_ORDER, domain_nodes, free_domain, namespace_args,
                                    params_file, start_network, stop)

from rosnet import BASE_DOMAIN, isolate, wait_for

WILDCARDS = '''/**:
  ros__parameters: {model: beam, v_max: 1.0, rig: {rotor_speed: 1.0, mass: 1.0}}
/**/plant:
  ros__parameters: {v_max: 2.0, rig: {rotor_speed: 2.0}}
/*/plant:
  ros__parameters: {v_max: 3.0}
/rig1/plant:
  ros__parameters: {v_max: 4.0}
plant:
  ros__parameters: {b_sat: 5.0}
/**/controller:
  ros__parameters: {pid: {omega: 120.0}}
'''


def test_wildcard_sections_apply_as_rcl_applies_them():
    """``/**``, ``/**/plant``, ``/*/plant``, ``/rig1/plant`` and plain ``plant``, file order."""
    scenario = Scenario('w', parse_params_file(WILDCARDS))
    expect = {'/': ['/**', '/**/plant', 'plant'],
              '/rig1': ['/**', '/**/plant', '/*/plant', '/rig1/plant', 'plant'],
              '/rig2': ['/**', '/**/plant', '/*/plant', 'plant'],
              '/a/b': ['/**', '/**/plant', 'plant']}
    for namespace, keys in expect.items():
        assert scenario.sections('plant', namespace) == keys, namespace
    v_max = {'/': 2.0, '/rig1': 4.0, '/rig2': 3.0, '/a/b': 2.0}
    for namespace, value in v_max.items():
        params = scenario.params('plant', namespace)
        assert params['v_max'] == value, namespace
        assert params['rig'] == {'rotor_speed': 2.0, 'mass': 1.0}  # per leaf, as dotted names
        assert params['b_sat'] == 5.0  # the old plain form: the node's own section anywhere
    assert scenario.params('controller', '/rig1') == {
        'model': 'beam', 'v_max': 1.0, 'rig': {'rotor_speed': 1.0, 'mass': 1.0},
        'pid': {'omega': 120.0}}
    rig1 = Scenario('w', parse_params_file(WILDCARDS), namespace='rig1')
    assert rig1.namespace == '/rig1' and rig1.plant_options().v_max == 4.0
    assert rig1.in_namespace('/a/b').plant_options().v_max == 2.0
    # rcl's matching alone: the plain section is /plant's only
    assert section_matches('plant', '/plant') and not section_matches('plant', '/rig1/plant')
    assert section_matches('/*/plant', '/rig1/plant')
    assert not section_matches('/*/plant', '/plant')
    assert not section_matches('/*/plant', '/a/b/plant')
    assert section_matches('/**/plant', '/a/b/plant')
    assert not section_matches('/**/plant', '/rig1/controller')


def test_a_later_section_overrides_an_earlier_one_and_overrides_win():
    text = ('/**/plant:\n  ros__parameters: {v_max: 2.0}\n'
            '/**:\n  ros__parameters: {model: beam, v_max: 1.0}\n')
    scenario = Scenario('order', parse_params_file(text), namespace='/rig1')
    assert scenario.params('plant')['v_max'] == 1.0  # rclpy: file order, the later wins
    scenario = Scenario('w', parse_params_file(WILDCARDS), namespace='/rig1')
    scenario.override(['plant.v_max:=7.0', '/**.v_max:=8.0', 'controller.pid.omega:=90.0'])
    assert scenario.params('plant')['v_max'] == 7.0  # over /rig1/plant too
    assert scenario.params('controller')['v_max'] == 8.0
    assert scenario.params('controller')['pid'] == {'omega': 90.0}


@pytest.mark.parametrize('key', ['/rig*/plant', '/1rig/plant', '/rig-1/plant', '/a//plant',
                                 'plant/', '/', '/**/pl*nt'])
def test_section_names_rcl_refuses_are_refused_with_one_line(key):
    with pytest.raises(ParameterError, match='is not a node name'):
        parse_params_file(f'"{key}":\n  ros__parameters: {{x: 1}}\n', 'f.yaml')


def test_namespaces_and_full_names():
    assert normalize_namespace(None) == normalize_namespace('/') == '/'
    assert normalize_namespace('rig1') == normalize_namespace('/rig1/') == '/rig1'
    assert node_fqn('plant', '/a/b') == '/a/b/plant' and node_fqn('plant') == '/plant'
    for bad in ('rig-1', '1rig', 'a//b'):
        with pytest.raises(ParameterError, match='not a ROS name'):
            normalize_namespace(bad)
    assert namespace_args('rig1') == ['-r', '__ns:=/rig1', '-r', '/clock:=/rig1/clock']
    assert namespace_args(None) == []


def test_every_scenario_file_works_in_any_namespace():
    """Node sections are ``/**/<node>``: what a by-hand node under ``/rig2`` gets is the same."""
    for path in sorted(scenario_dir().glob('*.yaml')):
        data = yaml.safe_load(path.read_text())
        assert all(k == '/**' or k.startswith('/**/') for k in data), path.name
        root, rig2 = Scenario.load(path), Scenario.load(path, '/rig2')
        for node in ('plant', 'flux_estimator', 'controller', 'disturbance'):
            assert root.params(node) == rig2.params(node), (path.name, node)
            keys = [k for k in data if section_matches(k, f'/rig2/{node}')]
            assert rig2.sections(node) == keys


def test_params_file_names_the_rigs_nodes(tmp_path):
    scenario = Scenario.load('beam_pid', 'rig1')
    raw = yaml.safe_load((scenario_dir() / 'beam_pid.yaml').read_text())
    path = params_file(scenario, 'lockstep', 0.01, tmp_path / 'bag', 'mcap')
    try:
        data = yaml.safe_load(path.read_text())
    finally:
        path.unlink()
    assert sorted(data) == sorted(f'/rig1/{n}' for n in NODES)
    plant = data['/rig1/plant']['ros__parameters']
    assert plant['v_max'] == raw['/**/plant']['ros__parameters']['v_max']
    assert plant['run_steps'] == 100 and 'use_sim_time' not in plant
    assert 'run_duration' not in plant
    controller = data['/rig1/controller']['ros__parameters']
    assert controller['pid'] == raw['/**/controller']['ros__parameters']['pid']
    for name in NODES[1:]:  # the recorder stamps the bag from the rig clock; the loop
        values = data[f'/rig1/{name}']['ros__parameters']  # nodes take the sample stamps
        assert values.get('use_sim_time', False) is (name == 'recorder'), name
        assert values['timing'] == 'lockstep' and values['model'] == 'beam', name
    assert plant['wait_for_flux'] is True


def test_a_given_domain_is_refused_only_for_nodes_of_the_rigs_own_names():
    graph = ['/rig1/controller', '/rig1/plant', '/squatter']

    def probe(domain):
        return graph

    assert free_domain(50, probe, namespace='rig2') == 50
    with pytest.raises(ParameterError, match='50 already runs /rig1/controller, /rig1/plant'):
        free_domain(50, probe, namespace='/rig1')
    assert free_domain(50, probe) == 50  # /squatter is an observer, not a rig of our names
    graph.append('/recorder')
    with pytest.raises(ParameterError, match='already runs /recorder'):
        free_domain(50, probe)


# -- two rigs on one domain, with real nodes --------------------------------------------------
START = 180.0  # longest wait for the nodes of a loaded machine to come up [s] (a bound only)


def node_logs(tmp_path, rig):
    """Return the last lines of each node log of a rig, for the message of a failure."""
    out = {}
    for path in sorted((tmp_path / rig).glob('*.log')):
        out[path.stem] = path.read_text().splitlines()[-3:]
    return rig, out


def amb_param(env, *args, timeout=10):
    result = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'param', *args,
                             '--timeout', str(timeout)], env=env, capture_output=True,
                            text=True, timeout=timeout + 60)
    return result.returncode, result.stdout.strip(), result.stderr


class ClockProbe:
    """An in-process node that counts the clock of each rig."""

    def __init__(self, domain, rigs):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('test_clock_probe', context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.stamps = {rig: [] for rig in rigs}
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        for rig in rigs:
            self.node.create_subscription(
                Clock, f'/{rig}/clock',
                lambda m, rig=rig: self.stamps[rig].append(
                    m.clock.sec * 10**9 + m.clock.nanosec), qos)

    def spin(self):
        self.executor.spin_once(timeout_sec=0.05)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.network
def test_two_rigs_side_by_side_each_with_its_scenario_clock_and_bag(tmp_path):
    isolate()
    domain = BASE_DOMAIN + 3
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    raw = yaml.safe_load((scenario_dir() / 'beam_pid.yaml').read_text())
    v_max = raw['/**/plant']['ros__parameters']['v_max']
    omega = raw['/**/controller']['ros__parameters']['pid']['omega']
    assert v_max != PlantParams().v_max and omega != LAWS['pid'].Gains().omega  # can fail
    rigs, probe = {}, None
    try:
        for rig in ('rig1', 'rig2'):
            scenario = Scenario.load('beam_pid', rig).validate()
            (tmp_path / rig).mkdir()
            # lockstep without a duration: the loop runs until it is stopped
            rigs[rig] = start_network(scenario, 'lockstep', 0.0, tmp_path / rig / 'bag',
                                      'mcap', domain, tmp_path / rig)[0]
            if rig == 'rig1':  # rig2 then joins a domain that already holds rig1's nodes
                assert domain_nodes(domain, START), node_logs(tmp_path, rig)
        with pytest.raises(ParameterError, match='already runs /rig1/'):
            # a probe as long as a loaded machine needs to discover nodes it knows are there
            free_domain(domain, lambda d: domain_nodes(d, START, settle=5.0), namespace='rig1')
        for rig in rigs:
            rc, out, err = amb_param(env, 'get', f'/{rig}/plant', 'v_max', timeout=START)
            why = (rig, err, node_logs(tmp_path, rig))
            assert (rc, out) == (0, f'Double value is: {v_max}'), why
            rc, out, err = amb_param(env, 'get', f'/{rig}/controller', 'pid.omega',
                                     timeout=START)
            assert (rc, out) == (0, f'Double value is: {omega}'), (rig, err)
        probe = ClockProbe(domain, rigs)
        assert wait_for(lambda: all(len(s) > 50 for s in probe.stamps.values()), START,
                        spin=probe.spin), ({r: len(s) for r, s in probe.stamps.items()},
                                           [node_logs(tmp_path, r) for r in rigs])
        assert probe.node.count_publishers('/clock') == 0  # each plant on its own clock
        for rig in rigs:
            assert probe.node.count_publishers(f'/{rig}/clock') == 1, rig
            stamps = probe.stamps[rig]
            assert stamps[-1] > stamps[0], rig  # each rig's lockstep advances
    finally:
        if probe is not None:
            probe.close()
        codes = {}
        for rig, processes in rigs.items():  # every process ended by its PID
            codes[rig] = {n: stop(processes[n]) for n in STOP_ORDER}
    for rig, rig_codes in codes.items():
        assert all(c in (0, -2, 130) for c in rig_codes.values()), (rig, rig_codes)
    for rig, other in (('rig1', 'rig2'), ('rig2', 'rig1')):
        bag = tmp_path / rig / 'bag'
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        recorded = {t['topic_metadata']['name']: t['message_count']
                    for t in info['topics_with_message_count']}
        for topic in ('sensors', 'flux', 'voltage', 'clock'):  # the rig's own topics, named so
            assert recorded.get(f'/{rig}/{topic}', 0) > 0, (rig, topic, recorded)
            assert f'/{topic}' not in recorded, (rig, topic, recorded)
        assert not [t for t in recorded if t.startswith(f'/{other}/')], (rig, recorded)
        sensors = read_bag(bag).joint('sensors')  # the reader finds the rig's loop
        assert sensors is not None and len(sensors) == recorded[f'/{rig}/sensors'], rig
