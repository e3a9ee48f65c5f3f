"""Parameter validation and the scenario files."""

import dataclasses

import pytest
import yaml

from amb_ros.core.controller_core import ControllerParams
from amb_ros.core.disturbances import DisturbanceParams
from amb_ros.core.estimators import EstimatorParams
from amb_ros.core.laws import LAWS
from amb_ros.core.params import ParameterError
from amb_ros.core.plants import PLANTS, PlantParams
from amb_ros.core.scenario import (Scenario, list_scenarios, parse_params_file,
                                   parse_value, scenario_dir)

REQUIRED = ['baloh_beam_sum_startup', 'baloh_beam_product_startup', 'baloh_beam_sum_sine',
            'baloh_beam_product_sine', 'queiroz_disk_backstepping', 'mouille_shaft_inversion',
            'mouille_shaft_ideal_actuator', 'tsiotras_zero_bias_clf',
            'tsiotras_zero_bias_sontag', 'tandon_ball_fl_step', 'beam_pid', 'disk_pid',
            'shaft_pid', 'zero_bias_pid', 'ball_pid']


def test_every_required_scenario_exists_and_validates():
    names = [n for n, _ in list_scenarios()]
    for name in REQUIRED:
        assert name in names
        scenario = Scenario.load(name).validate()
        assert scenario.description


def _float_fields(cls):
    return {f.name for f in dataclasses.fields(cls)
            if isinstance(f.default, float) and not isinstance(f.default, bool)}


@pytest.mark.parametrize('path', sorted(scenario_dir().glob('*.yaml')), ids=lambda p: p.stem)
def test_scenario_floats_are_written_as_floats(path):
    """Write floats as floats: rclpy never accepts an int (``1``) for a double (``1.0``)."""
    data = yaml.safe_load(path.read_text())
    scenario = Scenario.load(path)
    plant = PLANTS[scenario.model()]
    floats = {'plant': _float_fields(PlantParams) | {'rate_hz', 'run_duration'},
              'flux_estimator': _float_fields(EstimatorParams),
              'controller': _float_fields(ControllerParams),
              'disturbance': _float_fields(DisturbanceParams)}
    rig_floats = _float_fields(plant.Rig)
    for key, section in data.items():
        node = key.rsplit('/', 1)[-1]  # /**/plant -> plant
        values = section['ros__parameters']
        for key, value in values.items():
            if key == 'rig':
                for name, v in value.items():
                    assert name not in rig_floats or isinstance(v, float), (node, name)
            elif key in LAWS:
                law_floats = _float_fields(LAWS[key].Gains)
                for name, v in value.items():
                    assert name not in law_floats or isinstance(v, float), (node, key, name)
            elif key in ('rate_hz', 'run_duration'):
                assert isinstance(value, float), key
            elif node in floats and key in floats[node]:
                assert isinstance(value, float), (node, key)


def test_out_of_range_and_unknown_parameters_are_refused_with_the_reason():
    with pytest.raises(ParameterError, match='below the minimum'):
        PlantParams(v_max=-1.0)
    with pytest.raises(ParameterError, match='unknown parameter'):
        PlantParams.from_dict({'vmax': 1.0})
    with pytest.raises(ParameterError, match='not one of'):
        EstimatorParams(method='kalman')
    with pytest.raises(ParameterError, match='not finite'):
        DisturbanceParams(amplitude=float('nan'))
    with pytest.raises(ParameterError, match='unknown plant model'):
        Scenario.load('beam_pid').override(['/**.model:=rotor']).validate()


def test_override_typing_follows_ros():
    assert parse_value('2e-5') == 2e-5
    assert parse_value('[2e-5]') == [2e-5]
    assert parse_value('true') is True
    assert parse_value('3') == 3
    assert parse_value('pid') == 'pid'
    scenario = Scenario.load('beam_pid').override(['plant.initial_position:=[2e-5]',
                                                   'controller.pid.omega:=120.0'])
    assert scenario.plant_options().initial_position == (2e-5,)
    assert scenario.controller_params()[1]['pid']['omega'] == 120.0
    with pytest.raises(ParameterError, match='form node.param'):
        scenario.override(['initial_position=1'])


@pytest.mark.parametrize('name', ['beam_pid', 'baloh_beam_product_sine'])
def test_the_old_plain_sections_load_as_the_wildcard_ones(name):
    """A scenario written with plain ``plant:`` sections gives the same rig, in any namespace."""
    text = (scenario_dir() / f'{name}.yaml').read_text()
    assert '\n/**/plant:' in text
    plain = Scenario(name, parse_params_file(text.replace('\n/**/', '\n')))
    assert plain.plain_sections() and not Scenario.load(name).plain_sections()
    for namespace in ('/', '/rig2'):
        new = Scenario.load(name, namespace)
        plain.in_namespace(namespace)
        assert plain.plant_options() == new.plant_options()
        assert plain.controller_params() == new.controller_params()
        assert plain.estimator_params() == new.estimator_params()
        assert plain.disturbance_params() == new.disturbance_params()
        assert (plain.model(), plain.rate_hz(), plain.duration(), plain.rig()) == (
            new.model(), new.rate_hz(), new.duration(), new.rig())
    plant = yaml.safe_load(text)['/**/plant']['ros__parameters']
    assert new.plant_options().v_max == plant.get('v_max', PlantParams().v_max)


def test_overrides_keep_their_meaning_under_the_wildcard_sections():
    scenario = Scenario.load('beam_pid', 'rig1').override(['/**.rate_hz:=2000.0',
                                                           'plant.v_max:=20.0',
                                                           'controller.pid.omega:=120.0'])
    assert scenario.rate_hz() == 2000.0
    assert scenario.params('controller')['rate_hz'] == 2000.0
    assert scenario.plant_options().v_max == 20.0
    assert scenario.controller_params()[1]['pid']['omega'] == 120.0
    assert scenario.controller_params()[1]['pid']['voltage_limit'] == 50.0  # the file's, kept
    with pytest.raises(ParameterError, match='unknown node'):
        scenario.override(['/rig1/plant.v_max:=1.0'])


def test_a_descriptor_carries_the_choices_item_ranges_and_safety_rule_as_constraints():
    from amb_ros.core.controller_core import ControllerParams
    from amb_ros.core.plants import PlantParams
    from amb_ros.nodes.parameters import descriptor
    specs = {name: (default, meta) for name, default, meta in ControllerParams.specs()}
    law = descriptor('law', *specs['law'])
    assert law.additional_constraints.startswith('one of: ')
    assert 'pid' in law.additional_constraints
    assert 'one of' not in law.description  # the choices are constraints, not description
    plant = {name: (default, meta) for name, default, meta in PlantParams.specs()}
    arrays = [n for n, (d, m) in plant.items()
              if isinstance(d, tuple) and m.get('low') is not None]
    assert arrays, 'a float array with an item range'
    items = descriptor(arrays[0], *plant[arrays[0]])
    assert 'each item in [' in items.additional_constraints and not items.floating_point_range
    limits = [n for n, (d, m) in plant.items() if m.get('safety')]
    assert limits, 'a safety limit'
    rule = descriptor(limits[0], *plant[limits[0]])
    assert 'safety limit' in rule.additional_constraints and rule.floating_point_range
