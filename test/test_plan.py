"""
The run plan that ``amb run`` and the launch file share (``amb_ros.tools.plan``).

Every scenario in both timings, the params file ``amb run`` writes from it, and the launch file
run against stand-ins of ``launch``, ``launch_ros`` and ``ament_index_python``.
"""

import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

from amb_ros.core.scenario import list_scenarios, NODES, Scenario
from amb_ros.tools.launcher import params_file
from amb_ros.tools.plan import run_plan, START_ORDER, STOP_ORDER

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize('timing', ['lockstep', 'realtime'])
@pytest.mark.parametrize('name', [n for n, _ in list_scenarios()])
def test_the_plan_of_every_scenario(name, timing):
    scenario = Scenario.load(name)
    duration = scenario.duration()
    plan = run_plan(scenario, timing, duration, '/tmp/bag')
    assert set(plan.nodes) == set(NODES) == set(START_ORDER) == set(STOP_ORDER)
    assert START_ORDER[0] == STOP_ORDER[-1] == 'recorder' and STOP_ORDER[0] == 'plant'
    assert all(v['timing'] == timing for v in plan.nodes.values())
    assert [n for n in NODES if plan.use_sim_time(n)] == (['recorder'] if timing == 'lockstep'
                                                          else [])
    plant, recorder = plan.nodes['plant'], plan.nodes['recorder']
    assert plant['run_steps'] == round(duration * scenario.rate_hz()) > 0
    assert plant['wait_for_disturbance'] and plant['wait_for_flux']
    assert plant['expected_subscribers'] == 3
    assert recorder['path'] == '/tmp/bag' and recorder['storage'] == 'mcap'
    if timing == 'lockstep':  # the recorder ends the run once it has every sample
        assert plant['hold_at_end'] and recorder['lockstep_samples'] == plant['run_steps']
    else:
        assert 'hold_at_end' not in plant and 'lockstep_samples' not in recorder
    assert plan.remappings() == []
    assert set(plan.sections()) == {f'/{n}' for n in NODES}
    # each node's values are the scenario's for it, under this run's settings
    for node in NODES:
        own = scenario.params(node)
        assert all(plan.nodes[node][k] == v for k, v in own.items()
                   if k not in ('timing', 'run_duration')), node


def test_a_realtime_run_without_a_duration_runs_until_stopped_and_a_namespace_remaps_the_clock():
    scenario = Scenario.load('beam_pid_1khz', 'rig1')
    plan = run_plan(scenario, 'realtime', 0.0, 'bag')
    assert 'run_steps' not in plan.nodes['plant']
    assert plan.remappings() == [('/clock', '/rig1/clock')]
    assert set(plan.sections()) == {f'/rig1/{n}' for n in NODES}
    assert run_plan(scenario, 'realtime', 0.0, 'bag', priority=20).nodes['plant'][
        'realtime_priority'] == 20


def test_amb_run_writes_the_plan_as_its_params_file(tmp_path):
    scenario = Scenario.load('beam_pid').override(['controller.pid.omega:=120.0'])
    path = params_file(scenario, 'lockstep', 0.05, tmp_path / 'bag', 'mcap')
    try:
        written = yaml.safe_load(path.read_text())
    finally:
        path.unlink()
    expected = run_plan(scenario, 'lockstep', 0.05, tmp_path / 'bag').sections()
    assert written == yaml.safe_load(yaml.safe_dump(expected))
    assert written['/controller']['ros__parameters']['pid']['omega'] == 120.0


class _Recorded:
    """A stand-in launch object that keeps what it was made with."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stand_ins(monkeypatch, share):
    """Modules ``launch``, ``launch_ros`` and ``ament_index_python`` that record, run nothing."""
    names = {
        'launch': ['LaunchDescription'],
        'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'OpaqueFunction',
                           'RegisterEventHandler'],
        'launch.event_handlers': ['OnProcessExit'],
        'launch.events': ['Shutdown'],
        'launch_ros': [], 'launch_ros.actions': ['Node'],
        'ament_index_python': [], 'ament_index_python.packages': [],
    }
    for module, classes in names.items():
        stand_in = types.ModuleType(module)
        for cls in classes:
            setattr(stand_in, cls, type(cls, (_Recorded,), {}))
        monkeypatch.setitem(sys.modules, module, stand_in)
    sys.modules['ament_index_python.packages'].get_package_share_directory = lambda p: share

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    substitutions = types.ModuleType('launch.substitutions')
    substitutions.LaunchConfiguration = LaunchConfiguration
    monkeypatch.setitem(sys.modules, 'launch.substitutions', substitutions)


@pytest.mark.parametrize('timing, last', [('lockstep', 'recorder'), ('realtime', 'plant')])
def test_the_launch_file_starts_the_planned_nodes_with_the_planned_parameters(
        monkeypatch, tmp_path, timing, last):
    (tmp_path / 'config').symlink_to(ROOT / 'config')
    _stand_ins(monkeypatch, str(tmp_path))
    spec = importlib.util.spec_from_file_location('amb_launch', ROOT / 'launch' / 'amb.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    arguments = {a.args[0]: a.kwargs['default_value'] for a in description.args[0][:-1]}
    assert set(arguments) == {'scenario', 'timing', 'duration', 'bag', 'namespace', 'transport',
                              'compose'}
    context = dict(arguments, scenario='beam_pid', timing=timing, duration='0.05',
                   bag=str(tmp_path / 'bag'), namespace='rig1')
    actions = description.args[0][-1].kwargs['function'](context)
    nodes, ended = actions[:-1], actions[-1]
    assert [n.kwargs['name'] for n in nodes] == list(START_ORDER)
    params = Path(nodes[0].kwargs['parameters'][0])
    try:
        written = yaml.safe_load(params.read_text())
    finally:
        params.unlink()
    scenario = Scenario.load('beam_pid', 'rig1')
    expected = run_plan(scenario, timing, 0.05, str(tmp_path / 'bag')).sections()
    assert written == yaml.safe_load(yaml.safe_dump(expected))
    for node in nodes:
        assert node.kwargs['namespace'] == 'rig1'
        assert node.kwargs['remappings'] == [('/clock', '/rig1/clock')]
        assert node.kwargs['parameters'] == [str(params)]
    handler = ended.args[0]
    assert handler.kwargs['target_action'] is nodes[list(START_ORDER).index(last)]
    composed = description.args[0][-1].kwargs['function'](dict(context, compose='true'))
    container, ended = composed
    assert container.kwargs['executable'] == 'container' and 'name' not in container.kwargs
    assert container.kwargs['arguments'] == list(START_ORDER)
    assert container.kwargs['namespace'] == 'rig1'
    assert ended.args[0].kwargs['target_action'] is container
    Path(container.kwargs['parameters'][0]).unlink()
