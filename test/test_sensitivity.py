"""
ISO 14839-3 sensitivity: estimators against known answers, the PID loops against theory.

- Known answers: a discrete filter driven by a multisine or a stepped sine has an exactly
  known response; the estimators must find it, also from a bag written by plain rosbags.
- Theory: on every ``*_pid`` scenario the measured |Gs| of each DOF agrees with the analytic
  sensitivity of the linearized sampled loop within 0.5 dB at every retained line.
- Network: the lockstep node network measures what ``amb sim`` measures.
"""

import json
import math
import warnings

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from scipy.signal import lfilter

from amb_ros.core.plants import make_plant
from amb_ros.core.scenario import Scenario, list_scenarios
from amb_ros.core.sensitivity import estimation as est
from amb_ros.core.sensitivity.excitation import make_plan, multisine, stepped_sine
from amb_ros.core.sensitivity.measurement import evaluate, measure
from amb_ros.core.sensitivity.theory import sensitivity
from amb_ros.tools.cli import build_parser

RATE = 2000.0
PID_SCENARIOS = [name for name, _ in list_scenarios() if name.endswith('_pid')]
STORE = get_typestore(Stores.ROS2_JAZZY)
JS = 'sensor_msgs/msg/JointState'


def filter_response(b, a, f, rate):
    """Exact response of ``lfilter(b, a)`` at frequencies ``f`` [Hz]."""
    z = np.exp(-2j * np.pi * np.asarray(f) / rate)
    return np.polyval(b[::-1], z) / np.polyval(a[::-1], z)


def resonant_filter(rng, radius=(0.7, 0.9)):
    """Draw a stable second-order filter with a resonance (poles of |z| in ``radius``)."""
    radius, angle = rng.uniform(*radius), rng.uniform(0.05, 0.6)
    a = np.array([1.0, -2 * radius * math.cos(angle), radius ** 2])
    b = rng.uniform(0.2, 1.0, 3) * rng.choice((-1.0, 1.0), 3)
    return b, a


def excitation(plan, amplitude=1.0):
    """Tabulate the injection of a plan as the disturbance generator makes it."""
    from amb_ros.core.disturbances import DisturbanceGenerator, DisturbanceParams
    from amb_ros.core.simulation import parse_event
    values = {}
    for item in plan.overrides:
        key, value = item.split(':=')
        values[key.split('.', 1)[1]] = value
    params = DisturbanceParams.from_dict({k: (v if k == 'injection_kind' else float(v))
                                          for k, v in values.items()})
    gen = DisturbanceGenerator(params, 1.0 / plan.rate_hz, 1)
    times = np.arange(plan.samples) / plan.rate_hz
    schedule = {}
    for when, text in plan.events:
        _, _, name, value = parse_event((when, text))
        schedule.setdefault(int(round(when * plan.rate_hz)), {})[name] = value
    e = np.zeros(plan.samples)
    edges = sorted(set([0] + list(schedule) + [plan.samples]))
    for k0, k1 in zip(edges[:-1], edges[1:]):
        if k0 in schedule:
            gen.commit(gen.prepare(schedule[k0]))
        e[k0:k1] = gen.table(times[k0:k1])[1][:, 0]
    return e


# -- known answers ---------------------------------------------------------------------------
@pytest.mark.parametrize('signal', ['multisine', 'stepped_sine'])
def test_estimate_of_a_known_filter_is_exact(signal):
    rng = np.random.default_rng(3)
    for trial in range(3):
        b, a = resonant_filter(rng)
        plan = make_plan(signal, RATE, (5.0, 400.0), 1e-5, 10.0 if signal == 'multisine'
                         else None, **({'periods': 3, 'settle_periods': 2}
                                       if signal == 'multisine'
                                       else {'per_decade': 8, 'window_min': 0.1}))
        e = excitation(plan)
        vi = lfilter(b, a, e)
        result = evaluate(plan, e, vi, 'x')
        f = np.array(result['frequency_hz'])
        exact = filter_response(b, a, f, RATE)
        assert f.size >= 8 and not result['dropped_hz']
        err_db = np.abs(np.array(result['sensitivity_db']) - est.db(exact))
        err_deg = np.abs(np.angle(np.exp(1j * np.deg2rad(result['sensitivity_phase_deg']))
                                  / exact, deg=True))
        assert err_db.max() < 1e-3 and err_deg.max() < 0.05, (trial, err_db.max())
        k = int(np.argmax(np.abs(exact)))
        assert result['peak_frequency_hz'] == pytest.approx(f[k])
        assert result['peak_sensitivity_db'] == pytest.approx(est.db(exact[k]), abs=1e-3)


def test_noise_lowers_the_coherence_and_drops_lines():
    rng = np.random.default_rng(5)
    b, a = resonant_filter(rng)
    plan = multisine(RATE, (5.0, 400.0), 1e-5, 10.0, periods=6)
    e = excitation(plan)
    clean = lfilter(b, a, e)
    results = []
    for sigma in (0.0, 1e-8, 3e-5):
        vi = clean + sigma * rng.standard_normal(e.size)
        results.append(evaluate(plan, e, vi, 'x'))
    coherences = [np.mean(r['coherence']) if r['coherence'] else 0.0 for r in results]
    assert coherences[0] == pytest.approx(1.0, abs=1e-9)
    assert coherences[0] >= coherences[1] and not results[1]['dropped_hz']
    assert results[2]['dropped_hz'], 'heavy noise must drop lines'
    kept = np.array(results[2]['coherence'])
    assert np.all(kept >= est.MIN_COHERENCE)


def test_zones_follow_the_limits():
    for peak, zone in ((1.0, 'A'), (2.99, 'A'), (3.0, 'B'), (3.99, 'B'), (4.0, 'C'),
                       (4.99, 'C'), (5.0, 'D'), (50.0, 'D')):
        assert est.zone(peak) == zone
    assert est.zone(2.5, (2.0, 2.2, 2.4)) == 'D'
    assert est.zone(float('nan')) is None


def test_margins_of_an_integrator_with_delay():
    # Go = k e^{-j w T} / (j w): |Go| = 1 at w = k, PM = 90 - k T (deg); phase -180 at
    # w T = pi / 2, GM = 20 log10(pi / (2 k T)).
    f = np.geomspace(0.1, 1000.0, 20000)
    w = 2 * np.pi * f
    for k, delay in ((50.0, 0.005), (200.0, 0.002), (20.0, 0.02)):
        go = k * np.exp(-1j * w * delay) / (1j * w)
        gm, pm = est.margins(f, go)
        assert pm == pytest.approx(90.0 - math.degrees(k * delay), abs=0.05)
        assert gm == pytest.approx(20 * math.log10(math.pi / (2 * k * delay)), abs=0.01)
    assert est.margins(f, 0.1 / (1j * w + 1000.0)) == (None, None)


def test_stepped_sine_windows_are_whole_periods():
    plan = stepped_sine(10000.0, (3.0, 700.0), 1e-6, per_decade=10)
    for (start, count, cycles), f in zip(plan.windows, plan.frequencies):
        assert cycles * 10000.0 / count == pytest.approx(f, rel=1e-12)
        assert cycles >= 1 and count >= 0.1 * 10000.0 - 1
    starts = [w[0] for w in plan.windows]
    e = excitation(plan)
    assert np.max(np.abs(np.diff(e))) < 2 * np.pi * 700.0 / 10000.0 * 1e-6  # no jump
    assert starts == sorted(starts) and plan.samples == starts[-1] + plan.windows[-1][1]
    with pytest.raises(ValueError, match='Nyquist'):
        stepped_sine(1000.0, (1.0, 600.0), 1e-6)


def _rosbags_bag(path, e, vi, rate, model='beam'):
    """Write ``sensor_injection`` and ``sensors`` with plain rosbags (frame_id = model)."""
    plant = make_plant(model)
    gaps = plant.g0 + np.outer(vi, plant.J[:, 0])
    writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    c_inj = writer.add_connection('/sensor_injection', JS, typestore=STORE)
    c_sen = writer.add_connection('/sensors', JS, typestore=STORE)
    T = STORE.types
    period = int(round(1e9 / rate))
    for k in range(e.size):
        stamp = k * period
        header = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=model)
        inj = T[JS](header=header, name=list(plant.DOFS), position=np.array([e[k]]),
                    velocity=np.zeros(0), effort=np.zeros(0))
        sen = T[JS](header=header, name=list(plant.COILS), position=gaps[k],
                    velocity=np.zeros(plant.ncoil), effort=np.ones(plant.ncoil))
        writer.write(c_inj, stamp, STORE.serialize_cdr(inj, JS))
        writer.write(c_sen, stamp, STORE.serialize_cdr(sen, JS))
    writer.close()


def test_bag_from_another_tool_gives_the_known_sensitivity(tmp_path, capsys):
    rng = np.random.default_rng(11)
    b, a = resonant_filter(rng, (0.6, 0.7))
    plan = multisine(RATE, (10.0, 300.0), 2e-5, 10.0, periods=3)
    e = excitation(plan)
    e[:plan.start - plan.nperseg] = 0.0  # the lead-in is silent, as recorded
    vi = lfilter(b, a, e)
    bag = tmp_path / 'foreign'
    _rosbags_bag(bag, e, vi, RATE)
    code = build_parser().parse_args(['sensitivity', str(bag), '--json', '--out',
                                      str(tmp_path / 'out')])
    assert code.func(code) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    result = json.loads(lines[0])
    f = np.array(result['frequency_hz'])
    assert f.size == 30 and f[0] == pytest.approx(10.0)
    exact = filter_response(b, a, f, RATE)
    assert np.max(np.abs(np.array(result['sensitivity_db']) - est.db(exact))) < 1e-6
    assert result['dof'] == 'theta' and result['zone'] == est.zone(np.max(np.abs(exact)))


# -- the PID loops against theory -------------------------------------------------------------
def _pid_lines(scenario):
    from amb_ros.tools.sensitivity import default_band
    f1, f2 = default_band(scenario)
    return (f1, f2), np.geomspace(4.0, f2, 10)


@pytest.mark.parametrize('name', PID_SCENARIOS)
def test_pid_sensitivity_matches_the_linearized_sampled_loop(name):
    scenario = Scenario.load(name)
    plant = make_plant(scenario.model(), scenario.rig('plant'))
    band, lines = _pid_lines(scenario)
    for j, dof in enumerate(plant.DOFS):
        amplitude = 0.01 * float(np.atleast_1d(plant.clearance_box())[j])
        result = measure(scenario, j, 'stepped_sine', band, amplitude, lines=lines,
                         check_linearity=False)
        f = np.array(result['frequency_hz'])
        assert len(result['dropped_hz']) <= 1, (dof, result['dropped_hz'])
        theory, radius = sensitivity(scenario, f, j)
        assert radius < 1.0
        diff = np.array(result['sensitivity_db']) - est.db(theory)
        assert np.max(np.abs(diff)) < 0.5, (dof, f.tolist(), diff.tolist())
        assert result['zone'] in 'ABCD' and result['phase_margin_deg'] > 0.0


def test_amplitude_halving_shows_linearity_and_its_loss():
    scenario = Scenario.load('beam_pid')
    lines = np.geomspace(30.0, 150.0, 4)
    names = ('noise_position', 'noise_velocity', 'noise_current', 'quant_position',
             'quant_current')
    quiet = [f'plant.{k}:=0.0' for k in names]
    scenario = scenario.override(quiet)
    small = measure(scenario, 0, 'stepped_sine', (1.0, 240.0), 4e-5, lines=lines)
    large = measure(scenario, 0, 'stepped_sine', (1.0, 240.0), 6.4e-4, lines=lines)
    assert small['linearity_db'] < 0.05
    assert large['linearity_db'] > 4 * small['linearity_db']


# -- the command ------------------------------------------------------------------------------
def test_command_json_plot_and_bag_reanalysis(tmp_path, capsys):
    out = tmp_path / 'ball'
    args = build_parser().parse_args(['sensitivity', 'ball_pid', '--json', '--plot',
                                      '--band', '5', '100', '--resolution', '20',
                                      '--no-linearity', '--out', str(out)])
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        assert args.func(args) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out.strip())
    for key in ('dof', 'frequency_hz', 'sensitivity_db', 'sensitivity_phase_deg', 'coherence',
                'peak_sensitivity_db', 'peak_frequency_hz', 'zone', 'gain_margin_db',
                'phase_margin_deg'):
        assert key in result
    assert result['frequency_hz'] == pytest.approx([5.0, 25.0, 45.0, 65.0, 85.0], rel=1e-3)
    assert result['theory_difference_db_max'] < 0.5
    assert (out / 'sensitivity.png').stat().st_size > 10000
    assert 'Warning' not in captured.err
    again = build_parser().parse_args(['sensitivity', str(out / 'x'), '--json'])
    assert again.func(again) == 0
    other = json.loads(capsys.readouterr().out.strip())
    assert other['sensitivity_db'] == pytest.approx(result['sensitivity_db'], abs=1e-9)


@pytest.mark.parametrize('words, message', [
    (['beam_pid', '--dof', 'nope'], 'unknown DOF'),
    (['beam_pid', '--band', '10', '6000'], 'Nyquist'),
    (['beam_pid', '--amplitude', '-1'], 'amplitude'),
    (['no_such_scenario'], 'no scenario'),
    (['beam_pid', '--network', '--signal', 'stepped_sine'], 'network'),
])
def test_bad_input_is_one_line_and_exit_2(words, message, tmp_path, capsys):
    args = build_parser().parse_args(['sensitivity'] + words + ['--out', str(tmp_path / 'o')])
    assert args.func(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('amb sensitivity: error:') and message in err[0]


# -- through the network -----------------------------------------------------------------------
@pytest.mark.network
def test_network_measurement_equals_the_in_process_one(tmp_path, capsys):
    from rosnet import isolate
    isolate()
    common = ['beam_pid', '--signal', 'multisine', '--band', '20', '200', '--resolution',
              '20', '--amplitude', '1e-4', '-p', '/**.rate_hz:=4000.0', '--json',
              '--no-linearity']
    results = {}
    for mode in ('sim', 'network'):
        words = common + ['--out', str(tmp_path / mode)] + (['--network'] if mode == 'network'
                                                            else [])
        args = build_parser().parse_args(['sensitivity'] + words)
        assert args.func(args) == 0
        results[mode] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    sim, net = results['sim'], results['network']
    assert net['frequency_hz'] == pytest.approx(sim['frequency_hz'])
    assert len(sim['frequency_hz']) >= 5
    diff = np.abs(np.array(net['sensitivity_db']) - np.array(sim['sensitivity_db']))
    assert diff.max() < 0.2
    assert sim['theory_pole_radius'] < 1.0  # a stable loop at this rate, not a limit cycle
