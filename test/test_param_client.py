"""``amb param`` against a running controller node, and the params-file section rules."""

import os
import subprocess
import sys

import pytest

from amb_ros.core.scenario import Scenario
from amb_ros.tools.launcher import executable, params_file, stop
from amb_ros.tools.param_client import file_parameters, section_matches

from rosnet import BASE_DOMAIN, isolate


@pytest.mark.parametrize('key, node, applies', [
    ('/**', '/plant', True), ('/**', '/rig1/plant', True),
    ('/**/plant', '/plant', True), ('/**/plant', '/rig1/plant', True),
    ('/**/plant', '/rig1/controller', False), ('plant', '/plant', True),
    ('plant', '/rig1/plant', False), ('/*/plant', '/rig1/plant', True),
    ('/*/plant', '/plant', False), ('/rig*/plant', '/rig2/plant', True),
])
def test_params_file_sections_follow_the_rcl_wildcards(key, node, applies):
    assert section_matches(key, node) is applies


def test_file_parameters_merge_the_specific_section_after_the_wildcard(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('controller:\n  ros__parameters:\n    pid:\n      omega: 120.0\n'
                    '/**:\n  ros__parameters:\n    model: beam\n    pid:\n      omega: 1.0\n'
                    '/**/plant:\n  ros__parameters:\n    v_max: 5.0\n')
    assert file_parameters(str(path), '/controller') == {'model': 'beam', 'pid.omega': 120.0}
    assert file_parameters(str(path), '/rig1/plant') == {'model': 'beam', 'pid.omega': 1.0,
                                                         'v_max': 5.0}
    path.write_text('{not: [yaml')
    with pytest.raises(ValueError, match='cannot read'):
        file_parameters(str(path), '/controller')


@pytest.fixture(scope='module')
def controller(tmp_path_factory):
    """Start a controller node of beam_pid on this session's domain (ended by PID)."""
    isolate()
    tmp = tmp_path_factory.mktemp('param')
    env = dict(os.environ, ROS_DOMAIN_ID=str(BASE_DOMAIN + 4))
    params = params_file(Scenario.load('beam_pid'), 'lockstep', 0.0, tmp / 'bag', 'mcap')
    log = open(tmp / 'controller.log', 'w')
    process = subprocess.Popen(executable('controller') + ['--ros-args', '--params-file',
                                                           str(params)],
                               stdout=log, stderr=subprocess.STDOUT, env=env)
    yield env, tmp
    stop(process)
    params.unlink(missing_ok=True)


def amb_param(env, *args, timeout=10):
    result = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'param', *args,
                             '--timeout', str(timeout)], env=env, capture_output=True,
                            text=True, timeout=timeout + 60)
    return result.returncode, result.stdout, result.stderr


@pytest.mark.network
def test_get_set_describe_load_and_unknown_names(controller):
    env, tmp = controller
    rc, out, err = amb_param(env, 'get', '/controller', 'pid.omega', timeout=60)  # node start
    assert rc == 0, err
    assert out.startswith('Double value is: ')
    rc, out, _ = amb_param(env, 'set', '/controller', 'pid.omega', '180.0')
    assert (rc, out.strip()) == (0, 'Set parameter successful')
    assert amb_param(env, 'get', '/controller', 'pid.omega')[1].strip() == \
        'Double value is: 180.0'
    rc, out, _ = amb_param(env, 'get', '/controller', 'no_such_parameter')
    assert (rc, out.strip()) == (1, 'Parameter not set.')
    rc, out, _ = amb_param(env, 'describe', '/controller', 'pid.omega')
    assert rc == 0 and 'Parameter name: pid.omega' in out and 'Type: double' in out
    rc, out, _ = amb_param(env, 'describe', '/controller', 'pid.omega', 'law')  # as ros2 param
    assert rc == 0 and [line for line in out.splitlines() if line.startswith('Parameter name')] \
        == ['Parameter name: pid.omega', 'Parameter name: law']
    assert '    one of: ' in out and 'Min value: ' in out  # law's choices, pid.omega's range
    rc, _, err = amb_param(env, 'set', '/controller', 'pid.omega', '1.0', '2.0')
    assert rc == 2 and 'set takes no further word: 2.0' in err
    params = tmp / 'load.yaml'
    params.write_text('/**/controller:\n  ros__parameters:\n    pid:\n      omega: 140.0\n')
    rc, out, _ = amb_param(env, 'load', '/controller', str(params))
    assert (rc, out.strip()) == (0, 'Set parameter pid.omega successful')
    assert amb_param(env, 'get', '/controller', 'pid.omega')[1].strip() == \
        'Double value is: 140.0'
    rc, out, err = amb_param(env, 'get', '/no_such_node', 'x')
    assert rc == 2 and 'not found' in err and 'Traceback' not in err
