"""
Start-up conventions a ROS user can follow: one error line, an integer for a double, logs.

Real node processes: a bad value, type or choice, an unknown name and a ``-p`` shadowed by the
params file's own section give ONE line on stderr, ``<node>: error: parameter <name>: <reason>``,
and exit 2; an integer for a double parameter is taken at start-up (``-p`` and params file) and
at runtime (a set through the parameter service); the node logs its start-up summary, the
changes it accepts (info) and refuses (warn, shortened); its ``/diagnostics`` status is named as
diagnostic_updater names it and keeps coming on sim time without a clock.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from rosnet import BASE_DOMAIN, isolate, wait_for
from amb_ros.nodes.parameters import parameter_message
from amb_ros.tools.launcher import executable, stop

isolate()
ROOT = Path(__file__).resolve().parents[1]
BEAM = str(ROOT / 'config' / 'scenarios' / 'beam_pid.yaml')
DOMAIN = BASE_DOMAIN + 4
CONTROLLER = executable('controller')
NS = f'/startup{os.getpid()}'  # a namespace of its own: no other controller answers
LINE = re.compile(r'(?P<node>\w+): error: parameter (?P<name>[\w.]+): (?P<reason>\S.*)')

#: (node, ros arguments, parameter named, words of the reason)
BAD = [
    ('controller', ['-p', 'pid.omega:=-5.0'], 'pid.omega', 'outside'),
    ('controller', ['--params-file', BEAM, '-p', 'pid.omega:=-5.0'], 'pid.omega',
     'overridden by section /\\*\\*/controller.*controller:pid.omega:=-5.0'),
    ('controller', ['-p', 'law:=no_such_law'], 'law', 'not one of'),
    ('controller', ['-p', 'law:=explicit_fl'], 'law', 'does not support the beam rig'),
    ('controller', ['-p', 'pid.omegaa:=150.0'], 'pid.omegaa',
     'not a parameter of node controller; did you mean pid.omega'),
    ('plant', ['-p', 'v_max:=fast'], 'v_max', 'is a string, expected a number'),
    ('plant', ['--params-file', BEAM, '-p', 'v_max:=fast'], 'v_max', 'overridden'),
    ('plant', ['-p', 'timing:=realtime', '-p', 'use_sim_time:=true'], 'use_sim_time', 'wall'),
    ('flux_estimator', ['-p', 'method:=nope'], 'method', 'not one of algebraic'),
    ('disturbance', ['-p', 'model:=nope'], 'model', 'unknown plant model'),
    ('recorder', ['-p', 'topics:=[/a,,b]', '-p', 'path:=/nonexistent/bag'], 'topics',
     'cannot parse -p topics:='),
    ('recorder', ['-p', 'realtime_priority:=120'], 'realtime_priority', 'outside'),
]


def env():
    return dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


@pytest.fixture(scope='module')
def refused():
    """Start every bad case at once (they are independent); their (rc, stdout, stderr)."""
    processes = [subprocess.Popen(executable(node) + ['--ros-args', *args], env=env(),
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for node, args, _, _ in BAD]
    out = []
    try:
        for process in processes:
            stdout, stderr = process.communicate(timeout=120)
            out.append((process.returncode, stdout, stderr))
    finally:
        for process in processes:
            stop(process)
    return out


@pytest.mark.network
@pytest.mark.parametrize('case', range(len(BAD)),
                         ids=[f'{n}-{" ".join(a[-2:])}' for n, a, _, _ in BAD])
def test_a_bad_start_value_is_one_line_naming_the_parameter_and_exit_2(refused, case):
    node, args, name, reason = BAD[case]
    code, stdout, stderr = refused[case]
    lines = stderr.strip().splitlines()
    assert code == 2, (args, stdout, stderr)
    assert len(lines) == 1 and not stdout.strip(), (args, stdout, stderr)
    m = LINE.fullmatch(lines[0])
    assert m, lines[0]
    assert (m['node'], m['name']) == (node, name), lines[0]
    assert re.search(reason, m['reason']), lines[0]


def test_the_message_names_the_parameter_of_rclpy_and_core_refusals():
    names = {'pid.omega', 'law', 'v_max', 'amplifier', 'fl_flux_sum.poles', 'clf_sontag.alpha'}
    rclpy_type = ("Trying to set parameter 'pid.omega' to 'abc' of type 'STRING', expecting type "
                  "'DOUBLE': pid.omega")
    assert parameter_message(rclpy_type, names) == \
        "parameter pid.omega: 'abc' is a string, expected a number"
    rclpy_range = ('Invalid parameter value (-5.0) for parameter. Reason: Parameter pid.omega out '
                   'of range Min: 0.001, Max: 100000.0, value: -5.0: pid.omega')
    assert parameter_message(rclpy_range, names) == \
        'parameter pid.omega: -5.0 is outside [0.001, 100000.0]'
    assert parameter_message('omega: -5 is below the minimum 0.001', names, prefix='pid.') == \
        'parameter pid.omega: -5 is below the minimum 0.001'
    assert parameter_message('fl_flux_sum: poles needs 3 values', names) == \
        'parameter fl_flux_sum.poles: poles needs 3 values'
    assert parameter_message('the chopper amplifier needs the supply voltage v_max > 0', names,
                             preferred={'v_max'}).startswith('parameter v_max: the chopper')
    assert parameter_message('alpha must exceed 1/2', names).startswith(
        'parameter clf_sontag.alpha: ')
    assert parameter_message('parameter bag is required', {'bag'}) == \
        'parameter bag: is required'


@pytest.mark.network
def test_an_integer_for_a_double_logs_and_diagnostics_on_a_running_controller(tmp_path):
    """
    A controller on sim time with no clock: ints for doubles from the file, -p and a set.

    It logs its summary, the accepted change (info) and the refusals (warn, a long value cut),
    and its status ``controller: loop`` (hardware_id the rig) comes on the wall timer.
    """
    params = tmp_path / 'ints.yaml'
    params.write_text('/**/controller:\n  ros__parameters:\n    pid:\n      omega: 120\n')
    log = tmp_path / 'controller.log'
    with open(log, 'w') as sink:
        process = subprocess.Popen(CONTROLLER + [
            '--ros-args', '--params-file', str(params), '-p', 'output_limit:=5000',
            '-p', 'use_sim_time:=true', '-r', f'__ns:={NS}'], env=env(), stdout=sink,
            stderr=subprocess.STDOUT)
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    statuses = []
    try:
        probe = rclpy.create_node('startup_probe', context=context)
        probe.create_subscription(DiagnosticArray, '/diagnostics',
                                  lambda msg: statuses.extend(
                                      (msg.header.stamp, s) for s in msg.status), 10)
        client = AsyncParameterClient(probe, f'{NS}/controller')
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(probe)

        def spin():
            executor.spin_once(timeout_sec=0.05)

        assert wait_for(lambda: process.poll() is not None
                        or client.wait_for_services(timeout_sec=0.5), 120.0), 'no services'
        assert process.poll() is None, log.read_text()  # it started (ints for doubles taken)

        def call(future):
            assert wait_for(future.done, 10.0, spin=spin)
            return future.result()

        def get(name):
            (value,) = call(client.get_parameters([name])).values
            return value.type, value.double_value

        double = Parameter.Type.DOUBLE.value
        assert get('pid.omega') == (double, 120.0)       # an int in the params file
        assert get('output_limit') == (double, 5000.0)   # an int given with -p
        (result,) = call(client.set_parameters([Parameter('pid.omega', value=130)])).results
        assert result.successful, result.reason          # an int through the service
        assert get('pid.omega') == (double, 130.0)
        amb = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'param', 'set',
                              f'{NS}/controller', 'pid.zeta', '1', '--timeout', '30'],
                             env=env(),
                             capture_output=True, text=True, timeout=120)
        assert amb.returncode == 0 and 'successful' in amb.stdout, amb.stdout + amb.stderr
        assert get('pid.zeta') == (double, 1.0)
        for name, value in (('output_limit', 1e9), ('law', 'x' * 5000), ('pid.omega', 'fast')):
            (result,) = call(client.set_parameters([Parameter(name, value=value)])).results
            assert not result.successful, name

        def ours():
            return [(t, s) for t, s in statuses if {'node': f'{NS}/controller'}.items()
                    <= {kv.key: kv.value for kv in s.values}.items()]

        assert wait_for(ours, 10.0, spin=spin), [s.name for _, s in statuses]
        stamp, status = ours()[0]
        values = {kv.key: kv.value for kv in status.values}
        assert status.name == 'controller: loop' and status.hardware_id == 'beam'
        assert values['active_law'] == 'pid'
        # on sim time with no /clock: still published (a wall timer), stamped with the node's
        # clock, which stands at 0
        assert (stamp.sec, stamp.nanosec) == (0, 0), stamp
        probe.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        code = stop(process)
    text = log.read_text()
    assert code == 0, text[-2000:]
    started = [line for line in text.splitlines() if 'started: ' in line]
    assert len(started) == 1 and '[INFO]' in started[0], text[-2000:]
    assert re.search(r'started: rig beam, rate 10000 Hz, timing lockstep, law pid', started[0])
    assert re.search(r'\[INFO\].*parameter pid\.omega := 130\.0$', text, re.M), text[-2000:]
    refusals = [line for line in text.splitlines() if 'refused' in line]
    assert refusals and all('[WARN]' in line for line in refusals), refusals
    assert any('output_limit' in line for line in refusals), refusals
    assert all(len(line) < 600 for line in text.splitlines()), 'a refused value is not cut'
    assert 'Traceback' not in text


@pytest.mark.network
def test_the_installed_node_executable_names_itself_in_the_error_line():
    """``ros2 run amb_ros plant`` runs ``lib/amb_ros/plant``: the line says ``plant:``."""
    here = Path(sys.executable).parent / 'plant'
    if not here.is_file():
        pytest.skip('the plant console script is not installed in this environment')
    out = subprocess.run([str(here), '--ros-args', '-p', 'rate_hz:=0.5'], env=env(),
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert re.fullmatch(r'plant: error: parameter rate_hz: 0\.5 is outside \[1\.0, 1000000\.0\]',
                        out.stderr.strip()), out.stderr


@pytest.mark.network
def test_use_sim_time_on_every_node_runs_a_lockstep_rig_with_the_plant_as_the_clock(tmp_path):
    """A launch file's ``use_sim_time:=true`` for all: the plant takes it, stays on wall time."""
    bag = tmp_path / 'bag'
    out = subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', 'run', 'beam_pid',
                          '--timing', 'lockstep', '--duration', '0.02', '--no-plot',
                          '--bag', str(bag), '-p', '/**.use_sim_time:=true'],
                         capture_output=True, text=True, timeout=240, env=env())
    assert out.returncode == 0, out.stderr[-2000:]
    from amb_ros.core.bag.reader import read_bag
    assert len(read_bag(bag).joint('sensors')) == 200  # every sample: its timers kept going
    logs = re.search(r'logs in (\S+)', out.stderr)
    plant = (Path(logs.group(1)) / 'plant.log').read_text() if logs else out.stderr
    assert 'the /clock source (use_sim_time:=true accepted)' in plant, plant[-1500:]
