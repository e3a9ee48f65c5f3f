"""
``amb analyze`` and ``amb info`` on bags of any origin; the report pages.

Bags written here with plain rosbags (no amb custom data, empty frame_id, joint names of no
rig, a foreign message among the valid ones) must still give every metric that needs no rig,
and name the reason of each one that does.
"""

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
from PIL import Image
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from amb_ros.core.bag import topics as T
from amb_ros.core.bag.reader import read_bag
from amb_ros.core.bag.writer import write_recording
from amb_ros.core.metrics import METRICS, analyze, find_model, settling_time
from amb_ros.core.plants import make_plant
from amb_ros.core.recording import JointSeries, Recording

STORE = get_typestore(Stores.ROS2_JAZZY)
TY = STORE.types
JS = 'sensor_msgs/msg/JointState'
PERIOD = 1_000_000  # 1 kHz [ns]
LATENCY = 250_000   # bag time of a voltage after its sensors [ns]


def cli(*words):
    return subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', *words],
                          capture_output=True, text=True, timeout=300)


def _header(stamp, frame=''):
    return TY['std_msgs/msg/Header'](
        stamp=TY['builtin_interfaces/msg/Time'](sec=stamp // 10**9, nanosec=stamp % 10**9),
        frame_id=frame)


def joint_state(stamp, names, position=(), velocity=(), effort=(), frame=''):
    msg = TY[JS](header=_header(stamp, frame), name=list(names),
                 position=np.asarray(position, float), velocity=np.asarray(velocity, float),
                 effort=np.asarray(effort, float))
    return STORE.serialize_cdr(msg, JS)


def foreign_bag(path, names=('a', 'b'), n=400, foreign_at=(), damaged_at=(), seed=0,
                storage=StoragePlugin.MCAP):
    """
    Write ``sensors`` and ``voltage`` as another tool would (plain rosbags, empty frame_id).

    ``foreign_at``: indices before which a sensors message with other joint names is written;
    ``damaged_at``: before which a truncated one is. Returns the arrays written.
    """
    rng = np.random.default_rng(seed)
    gaps = 5e-4 + 1e-5 * rng.standard_normal((n, len(names)))
    currents = 1.0 + rng.random((n, len(names)))
    volts = rng.uniform(-10.0, 10.0, (n, len(names)))
    writer = Writer(path, version=8, storage_plugin=storage)
    writer.open()
    sensors = writer.add_connection('/sensors', JS, typestore=STORE)
    voltage = writer.add_connection('/voltage', JS, typestore=STORE)
    for k in range(n):
        stamp = 10**9 + k * PERIOD
        if k in foreign_at:
            writer.write(sensors, stamp, joint_state(stamp, ['odd'], [1.0], [2.0], [3.0]))
        if k in damaged_at:
            writer.write(sensors, stamp, joint_state(stamp, names, gaps[k], [0.0] * len(names),
                                                     currents[k])[:40])
        writer.write(sensors, stamp, joint_state(stamp, names, gaps[k], np.zeros(len(names)),
                                                 currents[k]))
        writer.write(voltage, stamp + LATENCY, joint_state(stamp, names, effort=volts[k]))
    writer.close()
    return gaps, currents, volts


def test_valid_messages_are_read_around_foreign_and_damaged_ones(tmp_path):
    rng = np.random.default_rng(1)
    for trial in range(4):
        n = 120
        foreign = set(rng.choice(n, 1 + trial, replace=False).tolist())
        damaged = set(rng.choice(n, trial, replace=False).tolist())
        if trial == 0:
            foreign = {0}  # a foreign first message must not decide the topic's layout
        bag = tmp_path / f'b{trial}'
        gaps, currents, _ = foreign_bag(bag, n=n, foreign_at=foreign, damaged_at=damaged,
                                        seed=trial)
        data = read_bag(bag)
        sensors = data.joint(T.SENSORS)
        assert sensors.names == ['a', 'b']
        assert np.array_equal(sensors.position, gaps)
        assert np.array_equal(sensors.effort, currents)
        assert np.array_equal(sensors.stamp_ns, 10**9 + np.arange(n) * PERIOD)
        notes = [s for s in data.skipped if s.startswith('/sensors')]
        left_out = len(foreign) + len(damaged)
        assert len(notes) == 1 and f'{left_out} of {n + left_out} messages left out' in notes[0]


def test_plain_rosbags_bag_gives_the_model_free_metrics_and_says_why_not_the_others(tmp_path):
    bag = tmp_path / 'foreign'
    gaps, currents, volts = foreign_bag(bag, foreign_at={50})
    metrics = analyze(read_bag(bag))
    assert metrics['model'] is None and metrics['samples'] == len(gaps)
    assert metrics['current_rms_A']['b'] == pytest.approx(np.sqrt(np.mean(currents[:, 1] ** 2)))
    assert metrics['current_peak_A']['a'] == pytest.approx(np.max(currents[:, 0]))
    assert metrics['gap_min_m']['b'] == pytest.approx(np.min(gaps[:, 1]))
    assert metrics['voltage_peak']['a'] == pytest.approx(np.max(np.abs(volts[:, 0])))
    assert metrics['loop_latency_us_p50'] == pytest.approx(LATENCY * 1e-3)
    assert metrics['stale_steps'] == 0 and metrics['missing_samples'] == 0
    assert metrics['duration_s'] == pytest.approx(len(gaps) * PERIOD * 1e-9)
    needs_rig = ('rms_error', 'settling_time_s', 'copper_loss_mean_W', 'peak_flux_density_T')
    for key in needs_rig + ('voltage_saturation_fraction', 'estimator_rms_error_rel'):
        assert metrics[key] is None
        assert len(metrics['unavailable'][key]) > 10, key
    for key in ('rms_error', 'copper_loss_mean_W'):
        assert '--model' in metrics['unavailable'][key]
    out = cli('analyze', str(bag))
    assert out.returncode == 0, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and '1 of 401 messages left out' in lines[0]
    for key in needs_rig:
        row = next(r for r in out.stdout.splitlines() if r.startswith(key + ' '))
        assert row.split()[-1] == 'n/a'
        assert any(r.startswith(f'n/a {key} (foreign): ') for r in out.stdout.splitlines())


def test_model_and_rig_overrides_give_the_rig_metrics(tmp_path):
    bag = tmp_path / 'foreign'
    gaps, currents, _ = foreign_bag(bag)
    resistance = 3.5
    out = cli('analyze', str(bag), '--json', '--model', 'beam', '-p',
              f'rig.resistance:={resistance}')
    assert out.returncode == 0, out.stderr
    metrics = json.loads(out.stdout)
    assert metrics['model'] == 'beam' and metrics['model_source'] == '--model'
    assert metrics['copper_loss_mean_W'] == pytest.approx(
        resistance * np.mean(np.sum(currents ** 2, axis=1)))
    beam = make_plant('beam', {'resistance': resistance})
    theta = np.array([beam.dofs_from_gaps(g)[0] for g in gaps])
    assert metrics['max_abs_error']['theta'] == pytest.approx(np.max(np.abs(theta)))
    for words in (('--model', 'nothing'), ('--model', 'disk'), ('-p', 'rig.resistance:=2'),
                  ('--model', 'beam', '-p', 'controller.kp:=1'),
                  ('--model', 'beam', '-p', 'rig.nothing:=1')):
        out = cli('analyze', str(bag), *words)
        assert out.returncode == 2, words
        assert len(out.stderr.strip().splitlines()) == 1 and 'Traceback' not in out.stderr
        assert out.stderr.startswith('amb analyze: error: ')


def test_the_rig_is_found_from_metadata_frame_id_or_joint_names(tmp_path):
    for names, model in ((('A1', 'A2'), 'beam'), (('y1', 'y2', 'x3', 'x4'), 'disk'),
                         (('c1', 'c2'), 'zero_bias'), (('p', 'q'), None)):
        bag = tmp_path / f'names_{len(names)}_{names[0]}'
        foreign_bag(bag, names=names, n=20)
        data = read_bag(bag)
        assert find_model(data) == (model, 'joint names' if model else None)
        assert find_model(data, 'ball') == ('ball', '--model')
        data.custom['model'] = 'shaft'
        assert find_model(data) == ('shaft', 'metadata')
        data.custom.clear()
        data.joint(T.SENSORS).frame_id = 'disk'
        assert find_model(data) == ('disk', 'frame_id')


def test_settling_needs_the_error_to_stay_in_the_band_for_a_dwell_to_the_end():
    t = np.linspace(0.0, 1.0, 10001)
    for enter in (0.3, 0.9, 0.94, 0.96, 0.99):
        error = np.where(t < enter, 1.0, 0.001)
        settled = settling_time(t, error)
        if 1.0 - enter >= 0.05:
            assert settled == pytest.approx(enter, abs=2e-4), enter
        else:
            assert settled is None, enter
    error = np.where(t < 0.5, 1.0, 0.001)
    error[-1] = 1.0  # leaves the band at the end: not settled
    assert settling_time(t, error) is None


def _synthetic(model, n=600, rate=1000.0):
    """Build a run of ``model`` with orbits, flux, events and a disturbance, as amb sim does."""
    plant = make_plant(model)
    k = np.arange(n)
    stamps = (10**9 + k * (10**9 / rate)).astype(np.int64)
    t = k / rate
    q = np.zeros((n, plant.ndof))
    q[:, 0] = 2e-5 * np.cos(2 * np.pi * 25 * t)
    q[:, 1] = 2e-5 * np.sin(2 * np.pi * 25 * t)
    if plant.ndof > 2:
        q[:, 2:] = 1e-5 * np.sin(2 * np.pi * 40 * t)[:, None]
    gaps = plant.g0 + q @ plant.J.T
    flux = 1e-4 * (1.0 + 0.1 * np.sin(2 * np.pi * 5 * t))[:, None] * np.ones(plant.ncoil)
    coils, dofs = list(plant.COILS), list(plant.DOFS)
    empty = np.zeros((n, 0))
    joints = {
        T.SENSORS: JointSeries(coils, stamps, stamps, gaps, np.zeros_like(gaps),
                               1.0 + 0.1 * np.cos(2 * np.pi * 5 * t)[:, None] + 0 * gaps),
        T.FLUX: JointSeries(coils, stamps, stamps, flux * 1.02, empty, 0 * flux),
        T.VOLTAGE: JointSeries(coils, stamps, stamps, empty, empty, 3.0 * np.sin(t)[:, None]
                               + 0 * flux),
        T.TRUTH_ROTOR: JointSeries(dofs, stamps, stamps, q, 0 * q, 0 * q),
        T.TRUTH_COILS: JointSeries(coils, stamps, stamps, flux, empty, 0 * flux),
        T.REFERENCE: JointSeries(dofs, stamps, stamps, 0 * q, 0 * q, 0 * q),
    }
    wrench = np.zeros((n, 6))
    wrench[n // 2:, 2] = -5.0
    touchdown = np.zeros(n, bool)
    touchdown[n // 3:n // 3 + 5] = True
    return Recording(
        joints={T.bag_topic(name): s for name, s in joints.items()},
        wrenches={T.bag_topic(T.DISTURBANCE): (stamps, wrench)},
        strings={T.bag_topic(T.ACTIVE_LAW): [(int(stamps[0]), 'pid'),
                                             (int(stamps[n // 2]), 'fallback')]},
        # rate_hz: the writer's /diagnostics come every rate_hz samples, so every 0.1 s here
        custom={'model': model, 'scenario': f'synthetic_{model}', 'rate_hz': rate / 10.0,
                'v_max': 50.0, 'rig': {}, 'events': [[0.25, 'controller.pid.zeta:=0.9']]},
        samples={'touchdown': touchdown, 'fallback': np.zeros(n, bool)})


def _check_png(path, size):
    with Image.open(path) as image:
        assert image.format == 'PNG' and image.size == size, path
        pixels = np.asarray(image.convert('L'), float)
    assert pixels.std() > 5.0, path  # something is drawn


@pytest.mark.parametrize('model', ['shaft', 'disk'])
def test_report_pages_open_as_images_of_the_page_size_without_warnings(model, tmp_path,
                                                                       capsys):
    from amb_ros.tools.report import PAGE_PIXELS, comparison_pages, events, report_pages
    bag = write_recording(_synthetic(model), tmp_path / model)
    foreign = tmp_path / 'foreign'
    foreign_bag(foreign)
    datasets = [read_bag(bag), read_bag(foreign)]
    marks = events(datasets[0])
    kinds = {kind for _, kind, _ in marks}
    assert kinds >= {'parameter', 'law', 'touchdown'}
    law = next(when for when, kind, _ in marks if kind == 'law')
    assert law == pytest.approx(0.3, abs=1e-9)  # sample n // 2 at 1 kHz
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        pages = []
        for data in datasets:
            pages += report_pages(data, tmp_path / f'{data.path.name}_report')
        pages.append(comparison_pages(datasets, tmp_path / 'cmp'))
    captured = capsys.readouterr()
    assert captured.err == '' and captured.out == ''
    names = sorted({p.name for p in pages})
    assert names == ['comparison.png', 'effort.png', 'orbit.png', 'overview.png', 'psd.png']
    for page in pages:
        _check_png(page, PAGE_PIXELS)


def test_a_one_dof_rig_gets_no_empty_orbit_page_and_its_own_units(run_scenario, tmp_path):
    from amb_ros.tools.report import position_unit, report_pages
    data = read_bag(write_recording(run_scenario('beam_pid', 0.05), tmp_path / 'beam'))
    names = sorted(p.name for p in report_pages(data, tmp_path / 'beam_report'))
    assert names == ['effort.png', 'overview.png', 'psd.png']
    assert position_unit(['theta']) == 'mrad'
    assert position_unit(['x', 'y']) == 'mm'
    assert position_unit(['y0', 'z0', 'theta', 'psi']) == 'mm, mrad'
    assert position_unit(['y0', 'theta'], '', '^2/Hz') == 'm^2/Hz, rad^2/Hz'


def test_the_spectrum_starts_after_the_settling():
    from amb_ros.tools.report import settled_index
    t = np.arange(4000) / 1000.0
    error = np.column_stack([np.exp(-t / 0.1), 0.5 * np.exp(-t / 0.3)])
    k = settled_index(t, error)
    # the slower DOF is within 2 % of its start after 0.3 ln 50 = 1.17 s
    assert abs(t[k] - 0.3 * np.log(50.0)) < 2e-3
    assert settled_index(t[:200], error[:200]) == 0  # too short to cut
    still = np.column_stack([np.sin(2 * np.pi * 5 * t)])  # never settles: the second half
    assert settled_index(t, still) == 2000


def test_true_and_estimated_flux_of_a_coil_share_a_colour(tmp_path):
    import matplotlib.pyplot as plt
    from amb_ros.tools.report import _flux_panel
    data = read_bag(write_recording(_synthetic('disk'), tmp_path / 'disk'))
    fig, ax = plt.subplots()
    _flux_panel(ax, data, make_plant('disk'), data.joint(T.SENSORS).stamp_ns[0], [])
    colours = {line.get_label(): line.get_color() for line in ax.lines}
    plt.close(fig)
    for coil in make_plant('disk').COILS:
        assert colours[f'{coil} true'] == colours[f'{coil} estimated']
    assert len({colours[f'{c} true'] for c in make_plant('disk').COILS}) == 4


def test_diagnostics_and_parameter_events_become_markers(tmp_path):
    from amb_ros.tools.report import events
    bag = tmp_path / 'net'
    writer = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    sensors = writer.add_connection('/sensors', JS, typestore=STORE)
    diag = writer.add_connection('/diagnostics', T.DIAGNOSTICS, typestore=STORE)
    params = writer.add_connection('/parameter_events', T.PARAMETER_EVENT, typestore=STORE)
    ty = TY
    trips = {0: 0, 1: 0, 2: 1, 3: 1, 4: 2}
    touch = {0: False, 1: True, 2: True, 3: False, 4: True}
    for k in range(500):
        stamp = 10**9 + k * PERIOD
        writer.write(sensors, stamp, joint_state(stamp, ['A1', 'A2'], [5e-4, 5e-4], [0, 0],
                                                 [1, 1]))
        if k % 100 == 0:
            second = k // 100
            pair = ty['diagnostic_msgs/msg/KeyValue']
            status = ty['diagnostic_msgs/msg/DiagnosticStatus'](
                level=0, name='plant', message='ok', hardware_id='',
                values=[pair(key='watchdog_trips', value=str(trips[second])),
                        pair(key='touchdown_now', value=str(touch[second]))])
            msg = ty[T.DIAGNOSTICS](header=_header(stamp), status=[status])
            writer.write(diag, stamp, STORE.serialize_cdr(msg, T.DIAGNOSTICS))
    value = ty['rcl_interfaces/msg/ParameterValue'](
        type=3, bool_value=False, integer_value=0, double_value=0.7, string_value='',
        byte_array_value=np.zeros(0, np.uint8), bool_array_value=np.zeros(0, bool),
        integer_array_value=np.zeros(0, np.int64),
        double_array_value=np.zeros(0), string_array_value=[])
    event = ty[T.PARAMETER_EVENT](
        stamp=ty['builtin_interfaces/msg/Time'](sec=1, nanosec=0), node='/controller',
        new_parameters=[], deleted_parameters=[],
        changed_parameters=[ty['rcl_interfaces/msg/Parameter'](name='pid.zeta', value=value)])
    writer.write(params, 10**9 + 150 * PERIOD, STORE.serialize_cdr(event, T.PARAMETER_EVENT))
    writer.close()
    marks = events(read_bag(bag))
    by_kind = {}
    for when, kind, text in marks:
        by_kind.setdefault(kind, []).append(round(when, 6))
    assert by_kind['watchdog'] == [0.2, 0.4]
    assert by_kind['touchdown'] == [0.1, 0.4]
    assert by_kind['parameter'] == [0.15]
    assert any('pid.zeta=0.7' in text for _, _, text in marks)


def test_amb_info_prints_what_ros2_bag_info_prints_and_the_custom_data(tmp_path):
    rec = _synthetic('disk', n=200)
    bag = write_recording(rec, tmp_path / 'disk', 'sqlite3', {'overrides': ['a.b:=1']})
    out = cli('info', str(bag))
    assert out.returncode == 0, out.stderr
    text = out.stdout
    data = read_bag(bag)
    for label in ('Files:', 'Bag size:', 'Storage id:', 'Duration:', 'Start:', 'End:',
                  'Messages:', 'Topic information:', 'Custom data:'):
        assert label in text
    assert 'sqlite3' in text
    for topic, count in data.counts.items():
        assert any(f'Topic: {topic} |' in line and f'Count: {count} |' in line
                   for line in text.splitlines()), topic
    assert 'model: disk' in text and 'overrides: ["a.b:=1"]' in text
    info = json.loads(cli('info', str(bag), '--json').stdout)
    assert info['messages'] == sum(data.counts.values())
    assert info['duration_s'] == pytest.approx(199e-3)
    assert info['custom']['scenario'] == 'synthetic_disk'
    out = cli('info', str(tmp_path / 'nothing'))
    assert out.returncode == 2 and out.stderr.startswith('amb info: error: ')


def test_csv_headers_carry_units(tmp_path):
    from amb_ros.tools.export import export_csv
    data = read_bag(write_recording(_synthetic('shaft', n=50), tmp_path / 'shaft'))
    files = {p.name: p for p in export_csv(data, tmp_path / 'csv')}
    for path in files.values():
        header = path.read_text().splitlines()[0].split(',')
        assert all(h.endswith(']') and ' [' in h for h in header), path.name
    rotor = files['truth__rotor.csv'].read_text().splitlines()[0].split(',')
    assert 'truth/rotor/theta.position [rad]' in rotor and 'truth/rotor/y0.position [m]' in rotor
    assert 'truth/rotor/psi.torque [N m]' in rotor and 'truth/rotor/z0.force [N]' in rotor


def test_every_subcommand_and_option_has_a_help_line_and_analyze_lists_the_metrics():
    import argparse
    from amb_ros.tools.cli import build_parser
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help for c in sub._choices_actions}
    for name, command in sub.choices.items():
        assert helps.get(name), name
        for action in command._actions:
            assert action.help, f'{name} {action.dest}'
    out = cli('analyze', '--help')
    assert out.returncode == 0
    for key in METRICS:
        assert f'  {key} ' in out.stdout, key


def test_the_runs_overrides_are_stored_and_replay_uses_them(tmp_path):
    from amb_ros.tools.replay import replay
    bag = tmp_path / 'ball'
    override = 'controller.explicit_fl.poles:=[-60.0,-60.0,-60.0]'
    out = cli('sim', 'tandon_ball_fl_step', '--duration', '0.1', '--bag', str(bag),
              '--no-plot', '-p', override)
    assert out.returncode == 0, out.stderr
    data = read_bag(bag)
    assert data.custom['overrides'] == [override]
    recorded = data.joint(T.VOLTAGE)
    stamps, commands, _ = replay(data, 'explicit_fl')
    common, ia, ib = np.intersect1d(stamps, recorded.stamp_ns, return_indices=True)
    assert len(common) == len(stamps)
    assert np.array_equal(commands[ia], recorded.effort[ib])
    data.custom['overrides'] = []
    _, without, _ = replay(data, 'explicit_fl')
    assert np.sqrt(np.mean((without[ia] - recorded.effort[ib]) ** 2)) > 1e-3 * np.sqrt(
        np.mean(recorded.effort ** 2))


def test_touchdowns_are_marked_from_the_true_position_at_the_backup_bearing(tmp_path):
    from amb_ros.tools.report import events
    plant = make_plant('disk')
    rec = _synthetic('disk')
    q = rec.joints['/truth/rotor'].position
    box = plant.clearance_box()
    assert np.max(np.abs(q)) < 0.5 * box.min()  # the orbit itself touches nothing
    q[100:110, 0] = box[0]
    q[300:305, 1] = -box[1]
    data = read_bag(write_recording(rec, tmp_path / 'disk'))
    touch = [when for when, kind, _ in events(data, plant) if kind == 'touchdown']
    assert touch == pytest.approx([0.1, 0.3])
    # without the rig, the flags of /diagnostics (sampled every 0.1 s here) are all there is
    touch = [when for when, kind, _ in events(data) if kind == 'touchdown']
    assert touch == pytest.approx([0.2])
