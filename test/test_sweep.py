"""
``amb sweep`` without a cluster.

The axes, the validation, one point against ``amb sim``, the statuses, the sweep folder and the
pages; the Dask runs are in ``test_sweep_cluster.py``.
"""

import json
import math

import numpy as np
import pytest

from amb_ros.core.params import ParameterError
from amb_ros.core.plants.disk import DiskRig
from amb_ros.core.scenario import Scenario
from amb_ros.tools import cli
from amb_ros.tools.sweep import axes as ax
from amb_ros.tools.sweep.plots import default_metrics, plot_sweep
from amb_ros.tools.sweep.point import classify, Job, run_point
from amb_ros.tools.sweep.store import (columns, read_rows, read_spec, RowLog, write_spec,
                                       write_tables)


def test_a_range_has_n_values_from_lo_to_hi_and_a_grid_keeps_the_types_of_p():
    axis = ax.parse_range('controller.pid.omega=80:400:5')
    assert axis.values == (80.0, 160.0, 240.0, 320.0, 400.0)
    grid = ax.parse_grid('controller.law=pid,backstepping')
    assert grid.values == ('pid', 'backstepping')
    assert ax.parse_grid('plant.seed=1,2').values == (1, 2)
    assert ax.parse_grid('/**.rig.mass=1.5').name == '/**.rig.mass'


def test_a_range_over_an_integer_parameter_gives_integers():
    scenario = Scenario.load('beam_pid')
    seeds = ax.integral(ax.parse_range('plant.seed=0:4:5'), scenario)
    assert seeds.values == (0, 1, 2, 3, 4) and all(type(v) is int for v in seeds.values)
    omega = ax.parse_range('controller.pid.omega=100:200:3')
    assert ax.integral(omega, scenario) == omega  # a float parameter keeps its floats
    ax.check(scenario.name, scenario.data, ax.Plan([seeds]))


def test_the_grid_is_the_full_product_with_the_last_axis_fastest():
    plan = ax.Plan([ax.parse_grid('controller.pid.omega=1.0,2.0,3.0'),
                    ax.parse_grid('controller.pid.zeta=0.5,0.7')])
    points = plan.points()
    assert len(points) == 6
    assert points[:2] == [{'controller.pid.omega': 1.0, 'controller.pid.zeta': 0.5},
                          {'controller.pid.omega': 1.0, 'controller.pid.zeta': 0.7}]
    assert len({tuple(p.values()) for p in points}) == 6


def test_an_override_reads_back_bit_for_bit():
    value = 0.1 + 0.2  # not a short decimal
    text = ax.assignment('controller.pid.zeta', value)
    scenario = Scenario.load('beam_pid').override([text])
    assert scenario.params('controller')['pid']['zeta'] == value


@pytest.mark.parametrize('option, text, words', [
    ('grid', 'controller.pid.omega', 'NODE.PARAM=...'),
    ('grid', 'controller.pid.omega:=3', 'not :='),
    ('grid', 'robot.gain=1,2', "unknown node 'robot'"),
    ('grid', 'controller=1', 'is not NODE.PARAM'),
    ('range', 'controller.pid.omega=1:2', 'LO:HI:N'),
    ('range', 'controller.pid.omega=1:2:1', 'at least 2'),
    ('range', 'controller.pid.omega=a:2:3', "bound 'a'"),
    ('range', 'controller.pid.omega=1:nan:3', 'not finite'),
])
def test_a_malformed_axis_is_refused_naming_the_option(option, text, words):
    parse = ax.parse_grid if option == 'grid' else ax.parse_range
    with pytest.raises(ParameterError, match=f'--{option}') as err:
        parse(text)
    assert words in str(err.value)


def test_the_nominal_of_a_rig_constant_is_what_the_node_runs_with():
    scenario = Scenario.load('disk_pid')
    assert ax.nominal_value(scenario, 'plant.rig.mass') == DiskRig().mass
    scenario.override(['plant.rig.mass:=2.5'])
    assert ax.nominal_value(scenario, 'plant.rig.mass') == 2.5
    assert ax.nominal_value(scenario, 'controller.rig.mass') == DiskRig().mass
    with pytest.raises(ParameterError, match='no such parameter'):
        ax.nominal_value(scenario, 'plant.rig.weight')
    with pytest.raises(ParameterError, match='not a number'):
        ax.nominal_value(scenario, 'controller.law')


def test_monte_carlo_draws_are_seeded_and_within_their_distributions():
    scenario = Scenario.load('disk_pid')
    axes = [ax.parse_vary('plant.rig.mass=+-10%', scenario),
            ax.parse_vary('plant.rig.gap=0.0009:0.0011', scenario),
            ax.parse_normal('plant.rig.l0=5%', scenario)]
    plan = ax.Plan(axes, [], 4000, 7)
    draws = plan.draws()
    assert np.array_equal(draws, ax.Plan(axes, [], 4000, 7).draws())
    assert not np.array_equal(draws, ax.Plan(axes, [], 4000, 8).draws())
    mass = DiskRig().mass
    assert 0.9 * mass <= draws[0].min() < draws[0].max() <= 1.1 * mass
    assert 0.0009 <= draws[1].min() and draws[1].max() <= 0.0011
    l0 = DiskRig().l0
    # the sample mean and deviation of 4000 normal draws: within 4 standard errors
    assert abs(draws[2].mean() - l0) < 4 * 0.05 * l0 / math.sqrt(4000)
    assert abs(draws[2].std() / l0 - 0.05) < 0.004
    assert plan.points()[0] == dict(zip([a.name for a in axes], draws[:, 0]))


@pytest.mark.parametrize('text, words', [
    ('controller.pid.omega=-5.0,150.0', 'controller.pid.omega=-5.0,150.0 (value -5.0)'),
    ('controller.pid.omegaa=1.0', 'omegaa'),
    ('plant.rig.mass=0.0', 'plant.rig.mass=0.0 (value 0.0)'),
])
def test_every_value_is_validated_as_p_is_before_anything_runs(text, words):
    scenario = Scenario.load('beam_pid')
    plan = ax.Plan([ax.parse_grid(text)])
    with pytest.raises(ParameterError) as err:
        ax.check(scenario.name, scenario.data, plan)
    assert words in str(err.value)


def test_a_sweep_with_a_bad_axis_is_one_error_line_and_exit_2(capsys, tmp_path):
    for words in (['--grid', 'controller.pid.omega=-1.0'],
                  ['--range', 'controller.pid.omega=1:2'],
                  ['--grid', 'controller.pid.omega=1.0', '--monte-carlo', '10'],
                  ['--monte-carlo', '10'],
                  ['--vary', 'plant.rig.mass=+-10%']):
        code = cli.main(['sweep', 'beam_pid', '--out', str(tmp_path / 'x'), *words])
        err = capsys.readouterr().err
        assert code == 2, words
        assert err.startswith('amb sweep: error: ') and err.count('\n') == 1, err
    assert not (tmp_path / 'x').exists()  # nothing written for a refused sweep


@pytest.fixture(scope='module')
def beam_job():
    scenario = Scenario.load('beam_pid')
    return Job(scenario.name, scenario.data, 0.3)


def test_a_point_is_amb_sim_with_the_same_p_bit_for_bit(beam_job, capsys):
    overrides = ['controller.pid.omega:=120.5', 'controller.pid.zeta:=0.8']
    row = run_point(beam_job, 3, overrides)
    assert cli.main(['sim', 'beam_pid', '--no-bag', '--json', '--duration', '0.3',
                     *sum((['-p', o] for o in overrides), [])]) == 0
    expected = cli.flatten(json.loads(capsys.readouterr().out))
    compared = 0
    for key, value in expected.items():
        if isinstance(value, list):
            continue
        assert row[key] == value or (value != value and row[key] != row[key]), key
        compared += 1
    assert compared > 20 and row['status'] == 'ok' and row['error'] is None


def test_an_unstable_gain_is_a_row_with_its_status_not_a_crash(beam_job):
    slow = run_point(beam_job, 0, ['controller.pid.omega:=5.0'])
    assert slow['status'] in ('unstable', 'touchdown') and slow['reason']
    crash = run_point(Job('beam_pid', {'/**': {'ros__parameters': {'model': 'nope'}}}, 0.1),
                      1, [])
    assert crash['status'] == 'error' and 'nope' in crash['error']
    assert crash['point'] == 1 and crash['wall_s'] >= 0.0


def test_a_saturated_run_is_told_from_a_good_one(beam_job):
    run_scenario = Scenario.load('beam_pid').override(['controller.pid.omega:=400.0'])
    from amb_ros.core.simulation import simulate
    run = simulate(run_scenario, 0.3)
    metrics = cli.run_metrics(run, cli.sim_metadata(run_scenario, []))
    share = metrics['voltage_saturation_fraction']
    assert share > 0.05
    assert classify(run, metrics, share * 0.9)[0] == 'saturated'
    assert classify(run, metrics, share * 1.1)[0] == 'ok'


def test_the_theory_sensitivity_columns_name_a_zone(beam_job):
    from amb_ros.tools.sweep.point import sensitivity_columns
    columns = sensitivity_columns(Scenario.load('beam_pid'))
    assert columns['sensitivity.theta.zone'] in 'ABCD'
    assert 1.0 <= columns['sensitivity.theta.peak_hz'] <= 5000.0
    assert columns['sensitivity.theta.peak_db'] > 0.0  # |Gs| peaks above 1 in any loop


def _plan():
    return ax.Plan([ax.parse_grid('controller.pid.omega=1.0,2.0'),
                    ax.parse_grid('controller.pid.zeta=0.5,0.7,0.9')])


def test_the_sweep_folder_keeps_rows_across_a_cut_line_and_writes_typed_tables(tmp_path):
    import pyarrow.parquet as pq
    plan = _plan()
    spec = {'scenario': 'beam_pid', 'data': Scenario.load('beam_pid').data, 'plan': plan,
            'duration': 0.5, 'saturation_limit': 0.2, 'sensitivity': '', 'bags': False}
    write_spec(tmp_path, spec)
    back = read_spec(tmp_path)
    assert back['plan'].points() == plan.points() and back['versions']['amb_ros']
    log = RowLog(tmp_path)
    log.add({'point': 0, 'status': 'ok', 'x': 1.5})
    log.close()
    with open(tmp_path / 'points.jsonl', 'a') as handle:
        handle.write('{"point": 1, "stat')  # a kill in the middle of a line
    assert list(read_rows(tmp_path)) == [0]
    log = RowLog(tmp_path)
    log.add({'point': 2, 'status': 'error', 'x': float('nan'), 'error': 'E'})
    log.close()
    rows = read_rows(tmp_path)
    assert sorted(rows) == [0, 2] and rows[2]['x'] is None
    parquet, text = write_tables(tmp_path, rows.values(), ['point', 'status'])
    table = pq.read_table(parquet)
    assert table.column_names == columns(rows.values(), ['point', 'status'])
    assert table.column('point').to_pylist() == [0, 2]
    assert str(table.schema.field('point').type) == 'int64'
    assert table.column('x').to_pylist() == [1.5, None]
    assert text.read_text().splitlines()[0] == ','.join(table.column_names)


def test_a_folder_without_a_sweep_is_refused(tmp_path):
    with pytest.raises(ValueError, match='not a sweep folder'):
        read_spec(tmp_path)
    (tmp_path / 'sweep.yaml').write_text('plan: 3\n')
    with pytest.raises(ValueError, match='not a sweep description'):
        read_spec(tmp_path)


def _rows(plan, status=lambda p: 'ok'):
    rows = []
    for k, point in enumerate(plan.points()):
        omega, zeta = point['controller.pid.omega'], point['controller.pid.zeta']
        rows.append({'point': k, **point, 'status': status(point),
                     'settling_time_s': None, 'rms_error.theta': omega * zeta})
    return rows


def test_the_pages_draw_only_metrics_that_have_values(tmp_path):
    plan = _plan()
    rows = _rows(plan, lambda p: 'unstable' if p['controller.pid.zeta'] < 0.6 else 'ok')
    assert default_metrics(rows) == ['rms_error_max']  # settling time: null everywhere
    page = plot_sweep(rows, plan, tmp_path, 'beam_pid')[0]
    assert page.name == 'heatmap.png' and page.stat().st_size > 10_000
    line = ax.Plan([plan.axes[0]])
    page = plot_sweep(rows[::3], line, tmp_path, 'beam_pid')[0]
    assert page.name == 'sweep.png'
    mc = ax.Plan(plan.axes, [], 6, 0)
    page = plot_sweep(rows, mc, tmp_path, 'beam_pid')[0]
    assert page.name == 'monte_carlo.png'
