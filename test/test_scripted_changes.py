"""
Scripted changes (``simulate(..., events)``, ``amb sim --at T node.param:=value``).

A change at rig time T is prepared on the node's core (refused with the time and the reason)
and applied at the top of the sample at T, as a parameter set on a running node is; the
compiled stretches between changes give the same samples as ``Loop.step`` run one by one.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from amb_ros.core.params import ParameterError
from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import Loop, simulate

SWITCH = 0.5  # s
# Noise and quantization off and the PID's bias flux matched to fl_flux_sum's 0.4 T, as in
# the network test of the switch: with sensor noise the PID's own sample-to-sample steps
# exceed the holding voltage, and a bias mismatch is a designed common-mode step, not a bump.
QUIET_BEAM = ['plant.noise_position:=0.0', 'plant.noise_velocity:=0.0',
              'plant.noise_current:=0.0', 'plant.quant_position:=0.0',
              'plant.quant_current:=0.0', 'controller.pid.bias_flux_density:=0.4']


def close(got, want):
    """Equal to 1e-12 relative."""
    got, want = np.asarray(got), np.asarray(want)
    return got.shape == want.shape and bool(
        np.all(np.abs(got - want) <= 1e-12 * np.maximum(np.abs(want), 1e-300)))


def stepwise(scenario, n, changes=()):
    """
    Run ``n`` samples through ``Loop.step`` as the nodes do.

    Parameters
    ----------
    scenario : Scenario
        Loaded scenario.
    n : int
        Samples.
    changes : sequence of (float, str, dict)
        ``(T, node, {param: value})``, set on the node before the step of the sample at T.

    Returns
    -------
    Loop
        The loop after the run.
    list of dict
        The record of every sample.

    """
    loop = Loop(scenario)
    schedule = {}
    for when, node, values in changes:
        schedule.setdefault(int(round(when * loop.rate_hz)), []).append((node, values))
    samples = []
    for k in range(n):
        for node, values in schedule.get(k, []):
            loop.change(node, values)
        samples.append(loop.step())
    return loop, samples


def assert_same_samples(rec, samples):
    """Voltages, gaps, q, shadows, flags and laws of the stretch path equal the step path."""
    assert close(rec['voltage'], [s['command'] for s in samples])
    assert close(rec['gaps'], [s['meas'].gaps for s in samples])
    assert close(rec['q'], [s['truth']['q'] for s in samples])
    assert np.array_equal(rec['saturated'], [s['saturated'] for s in samples])
    assert np.array_equal(rec['fallback'], [s['info']['fallback'] for s in samples])
    assert rec.laws == [s['info']['law'] for s in samples]
    for law in {name for s in samples for name in s['shadow']}:
        series = rec.joint(f'controller/shadow/{law}')
        kept = [k for k, s in enumerate(samples) if law in s['shadow']]
        assert np.array_equal(series.stamp_ns, rec['stamp_ns'][kept]), law
        assert close(series.effort, [samples[k]['shadow'][law] for k in kept]), law


def cli(*words):
    """Run ``amb`` in a subprocess."""
    return subprocess.run([sys.executable, '-m', 'amb_ros.tools.cli', *words],
                          capture_output=True, text=True)


@pytest.fixture(scope='module')
def switched():
    """beam_pid for 1 s with a switch to fl_flux_sum at 0.5 s."""
    return simulate(Scenario.load('beam_pid'), 1.0, [(SWITCH, 'controller.law:=fl_flux_sum')])


def test_a_switch_at_t_drives_from_that_sample_and_keeps_the_beam_levitated(switched):
    rec = switched
    n = int(round(SWITCH * rec.rate_hz))
    assert len(rec.laws) == 10000
    assert set(rec.laws[:n]) == {'pid'} and set(rec.laws[n:]) == {'fl_flux_sum'}
    assert not rec['fallback'].any()
    theta = rec['q'][:, 0]
    lifted = int(0.25 * rec.rate_hz)  # lift-off from the backup bearing at -8 mrad is over
    assert np.abs(theta[lifted:]).max() < rec.plant.clearance_box()[0] / 8.0


def test_controller_state_carries_the_driving_law_entries(switched):
    state = switched.joint('controller/state')
    n = int(round(SWITCH * switched.rate_hz))
    names = state.names
    pid = [j for j, name in enumerate(names) if name.startswith('pid.')]
    flux_sum = [j for j, name in enumerate(names) if name.startswith('fl_flux_sum.')]
    others = [j for j in range(len(names) - 1) if j not in pid + flux_sum]
    assert pid and flux_sum and names[-1] == 'fallback'
    x = state.position
    assert np.all(np.isfinite(x[:n, pid])) and np.all(np.isnan(x[n:, pid]))
    assert np.all(np.isnan(x[:n, flux_sum])) and np.all(np.isfinite(x[n:, flux_sum]))
    assert np.all(np.isnan(x[:, others]))
    assert np.all(x[:, -1] == 0.0)


def test_the_scripted_switch_is_bumpless():
    rec = simulate(Scenario.load('beam_pid').override(QUIET_BEAM), 1.0,
                   [(SWITCH, 'controller.law:=fl_flux_sum')])
    n = int(round(SWITCH * rec.rate_hz))
    assert rec.laws[n - 1] == 'pid' and rec.laws[n] == 'fl_flux_sum'
    v = rec['voltage']
    level = np.abs(v[n - 300:n - 150]).max()
    steps = np.abs(np.diff(v, axis=0)).max(axis=1)
    around = slice(n - 150, n + 150)
    # the bounds of the network test of the switch (test_network.py)
    assert steps[around].max() < 0.25 * level
    assert np.abs(v[around]).max() < 1.5 * level


@pytest.mark.parametrize('assignment, reason', [
    ('controller.law:=clf_praly', 'does not support the beam'),
    ('controller.pid.omega:=-5.0', 'omega: -5 rad/s is below the minimum'),
])
def test_a_refused_change_names_the_time_and_the_reason(assignment, reason):
    with pytest.raises(ParameterError) as err:
        simulate(Scenario.load('beam_pid'), 1.0, [(0.25, assignment)])
    message = str(err.value)
    assert 'at t = 0.25 s' in message and reason in message, message


def test_amb_sim_refuses_a_change_in_one_line_and_exits_2():
    out = cli('sim', 'beam_pid', '--duration', '1', '--no-bag', '--at', '0.5',
              'controller.law:=clf_praly')
    assert out.returncode == 2, out.stderr
    assert 'Traceback' not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('amb sim: error: at t = 0.5 s'), lines
    assert 'does not support the beam' in lines[0]


def test_amb_sim_at_without_a_bag_prints_the_metrics():
    out = cli('sim', 'beam_pid', '--duration', '0.6', '--no-bag', '--json', '--at', '0.5',
              'controller.law:=fl_flux_sum')
    assert out.returncode == 0, out.stderr
    metrics = json.loads(out.stdout)
    assert metrics['model'] == 'beam' and metrics['scenario'] == 'beam_pid'
    assert metrics['samples'] == 6000 and metrics['bag'] is None
    assert metrics['voltage_saturation_fraction'] is not None  # v_max of the scenario known


def test_a_gain_change_equals_a_parameter_set_on_the_running_loop():
    when, n = 0.3, 6000
    rec = simulate(Scenario.load('beam_pid'), 0.6, [(when, 'controller.pid.omega:=200.0')])
    _, samples = stepwise(Scenario.load('beam_pid'), n,
                          [(when, 'controller', {'pid.omega': 200.0})])
    assert_same_samples(rec, samples)
    unchanged = simulate(Scenario.load('beam_pid'), 0.6)
    k = int(round(when * rec.rate_hz))
    assert np.array_equal(rec['voltage'][:k], unchanged['voltage'][:k])
    assert not np.allclose(rec['voltage'][k:], unchanged['voltage'][k:])


@pytest.mark.parametrize('name, overrides, duration', [
    ('beam_pid', [], 0.6),  # sensor noise, quantization, computation delay, a load step
    ('baloh_beam_product_sine', ['controller.shadow_laws:=[pid]'], 0.3),  # shadow, sine
])
def test_the_stretch_path_equals_the_step_path(name, overrides, duration):
    def scenario():
        return Scenario.load(name).override(overrides)
    rec = simulate(scenario(), duration)
    _, samples = stepwise(scenario(), len(rec['stamp_ns']))
    assert_same_samples(rec, samples)
    if overrides:
        assert rec.joint('controller/shadow/pid') is not None


def test_a_rotor_speed_change_of_the_plant_acts_from_t():
    when, duration = 0.6, 0.7
    rec = simulate(Scenario.load('shaft_pid'), duration, [(when, 'plant.rig.rotor_speed:=800.0')])
    loop, samples = stepwise(Scenario.load('shaft_pid'), len(rec['stamp_ns']),
                             [(when, 'plant', {'rig.rotor_speed': 800.0})])
    assert_same_samples(rec, samples)
    assert loop.runner.speed == 800.0
    unchanged = simulate(Scenario.load('shaft_pid'), duration)
    k = int(round(when * rec.rate_hz))
    q, q0 = rec['q'], unchanged['q']
    assert np.array_equal(q[:k + 1], q0[:k + 1])  # the state at T is not touched
    assert np.all(np.abs(q[k + 1:] - q0[k + 1:]).max(axis=1) > 0.0)  # the gyroscopics from T


def test_a_supply_limit_change_saturates_from_t():
    when = 0.6
    rec = simulate(Scenario.load('beam_pid'), 1.0, [(when, 'plant.v_max:=5.0')])
    unchanged = simulate(Scenario.load('beam_pid'), 1.0)
    k = int(round(when * rec.rate_hz))
    saturated = rec['saturated']
    assert not unchanged['saturated'].any()
    assert not saturated[:k].any() and saturated[k:].mean() > 0.3
    assert np.array_equal(rec['voltage'][:k], unchanged['voltage'][:k])


def test_a_disturbance_change_acts_from_t():
    when = 0.7
    rec = simulate(Scenario.load('beam_pid'), 1.0, [(when, 'disturbance.amplitude:=0.6')])
    unchanged = simulate(Scenario.load('beam_pid'), 1.0)
    k, start = int(round(when * rec.rate_hz)), int(round(0.5 * rec.rate_hz))
    torque = rec['wrench'][:, 5]
    assert np.all(torque[:start] == 0.0)
    assert np.all(torque[start:k] == 0.3) and np.all(torque[k:] == 0.6)
    assert np.all(rec['wrench'][:, :5] == 0.0)
    assert np.array_equal(rec['q'][:k + 1], unchanged['q'][:k + 1])
    assert not np.allclose(rec['q'][k + 1:], unchanged['q'][k + 1:])
    assert not rec['fallback'].any()
