"""What each paper shows, reproduced by its scenario (numbers in the issue notes)."""

import numpy as np
import pytest
from scipy import signal

from amb_ros.core.laws import make_law
from amb_ros.core.reference import ReferenceGenerator
from amb_ros.core.scenario import Scenario
from amb_ros.core.signals import Measurement

A_BEAM = 1.25e-4  # pole area of the beam rig [m^2]


def net_rms_flux_density(run, start):
    b = np.abs(run['flux'][start:]) / A_BEAM
    return float(np.sqrt(np.mean(np.sum(b, axis=1) ** 2)))


# -- Baloh, Tao & Allaire ----------------------------------------------------------------------
@pytest.mark.parametrize('law', ['sum', 'product'])
def test_baloh_startup_brings_theta_to_zero(run_scenario, law):
    run = run_scenario(f'baloh_beam_{law}_startup')
    theta = run['q'][:, 0]
    assert theta[0] == pytest.approx(-0.008)
    assert abs(theta[-1]) < 1e-6
    assert not run['fallback'].any() and set(run.laws) == {f'fl_flux_{law}'}


def test_baloh_mechanical_response_is_independent_of_the_flux_constraint(run_scenario):
    a = run_scenario('baloh_beam_sum_startup')['q'][:, 0]
    b = run_scenario('baloh_beam_product_startup')['q'][:, 0]
    assert np.max(np.abs(a - b)) < 0.02 * np.max(np.abs(a))
    s = run_scenario('baloh_beam_sum_sine')['q'][:, 0]
    p = run_scenario('baloh_beam_product_sine')['q'][:, 0]
    assert np.max(np.abs(s - p)) < 0.01 * np.max(np.abs(s))


def test_baloh_sine_disturbance_net_rms_flux(run_scenario):
    start = 5000  # after the first 0.5 s
    assert net_rms_flux_density(run_scenario('baloh_beam_sum_sine'), start) == pytest.approx(
        0.8, rel=0.2)
    assert net_rms_flux_density(run_scenario('baloh_beam_product_sine'), start) == \
        pytest.approx(0.32, rel=0.2)


@pytest.mark.parametrize('name', ['baloh_beam_product_startup', 'baloh_beam_product_sine'])
def test_baloh_product_keeps_fluxes_positive_and_product_at_epsilon(run_scenario, name):
    run = run_scenario(name)
    flux = run['flux']
    after = slice(int(0.05 * run.rate_hz), None)  # after start-up
    assert np.all(flux[after] >= 0.0)
    product = flux[after, 0] * flux[after, 1] / A_BEAM ** 2
    assert np.allclose(product, 1e-4, rtol=0.02)


def test_baloh_sum_needs_more_startup_voltage_than_product(run_scenario):
    v_sum = np.abs(run_scenario('baloh_beam_sum_startup')['voltage']).max()
    v_prod = np.abs(run_scenario('baloh_beam_product_startup')['voltage']).max()
    assert v_sum > v_prod


# -- de Queiroz & Dawson -----------------------------------------------------------------------
def test_queiroz_tracking_error_decays_exponentially_and_v_decreases(run_scenario):
    run = run_scenario('queiroz_disk_backstepping')
    t = run['stamp_ns'] * 1e-9
    e = run['reference'][:, 1] - run['q'][:, 1]
    # exponential decay: log|e| falls at least linearly after the transient
    late = (t > 0.5)
    slope = np.polyfit(t[late], np.log(np.abs(e[late]) + 1e-15), 1)[0]
    assert slope < -1.0
    assert abs(e[-1]) < 0.01 * abs(e[0])
    law = make_law('backstepping', run.plant, None, 1e-4)
    params, _ = Scenario.load('queiroz_disk_backstepping').controller_params()
    reference = ReferenceGenerator(params, 2, np.zeros(2))
    values = []
    for k in range(0, len(t), 50):
        meas = Measurement(int(run['stamp_ns'][k]), run['gaps'][k], run['gap_rates'][k],
                           run['currents'][k])
        values.append(law.compute(t[k], meas, None, reference(t[k]))[1]['V'])  # V of (21)
    values = np.array(values)
    live = values[1:-1] > 1e-9 * values[0]  # down to the numerical floor
    assert live.sum() > 20
    assert np.all(np.diff(values[1:])[live] < 0.0)
    currents = run['currents']
    assert np.all(currents[10:] > 0.0) and currents.max() < 1.0


# -- Mouille & Lottin --------------------------------------------------------------------------
def test_mouille_inversion_tracks_the_ideal_actuator(run_scenario):
    ideal = run_scenario('mouille_shaft_ideal_actuator')['q']
    chopper = run_scenario('mouille_shaft_inversion')['q']
    span = np.max(np.abs(ideal), axis=0)
    assert np.all(np.max(np.abs(ideal - chopper), axis=0) < 0.08 * span)
    rms = np.sqrt(np.mean((ideal - chopper) ** 2, axis=0))
    assert np.all(rms < 0.02 * span)


# -- Tsiotras, Wilson & Bartlett ---------------------------------------------------------------
@pytest.mark.parametrize('name', ['tsiotras_zero_bias_clf', 'tsiotras_zero_bias_sontag'])
def test_tsiotras_origin_with_one_coil_at_a_time(run_scenario, name):
    run = run_scenario(name)
    x, xd, phi = run['q'][:, 0], run['qd'][:, 0], run['flux']
    assert abs(x[-1]) < 1e-3 * abs(x[0]) and abs(xd[-1]) < 1e-3
    # flux has dilation weight 1 against 2 for x: the homogeneous norm shrinks alike
    assert np.max(np.abs(phi[-1])) < np.sqrt(1e-3) * np.max(np.abs(phi))
    both = np.minimum(np.abs(phi[:, 0]), np.abs(phi[:, 1]))
    assert np.all(both <= 1e-9 * np.max(np.abs(phi)) + 1e-15)


def test_tsiotras_closed_loop_is_homogeneous_of_degree_zero(run_scenario):
    lam = 0.5
    base = run_scenario('tsiotras_zero_bias_clf', 0.1)
    scaled = run_scenario('tsiotras_zero_bias_clf', 0.1,
                          f'plant.initial_position:=[{lam ** 2 * 0.2e-3}]')
    assert np.allclose(scaled['q'], lam ** 2 * base['q'], rtol=1e-6, atol=1e-12)
    assert np.allclose(scaled['flux'], lam * base['flux'], rtol=1e-6, atol=1e-15)


# -- Tandon, Narayan & Kumar -------------------------------------------------------------------
def _step_response(run):
    x = run['q'][:, 0]
    return x - x[0]


def test_tandon_exact_linearization_scales_linearly(run_scenario):
    small = _step_response(run_scenario('tandon_ball_fl_step'))
    big = _step_response(run_scenario('tandon_ball_fl_step', None,
                                      'controller.setpoint_step:=[2.0e-3]'))
    assert np.max(np.abs(big - 4.0 * small)) < 0.01 * np.max(np.abs(big))
    # the PID baseline does not scale linearly on the same steps
    pid = ['/**.run_duration:=0.5', 'controller.law:=pid', 'controller.pid.omega:=30.0',
           'controller.pid.integral_time:=0.0']
    p_small = _step_response(run_scenario('tandon_ball_fl_step', None, *pid))
    p_big = _step_response(run_scenario('tandon_ball_fl_step', None, *pid,
                                        'controller.setpoint_step:=[2.0e-3]'))
    assert np.max(np.abs(p_big - 4.0 * p_small)) > 0.03 * np.max(np.abs(p_big))


def test_tandon_matches_the_designed_linear_response(run_scenario):
    run = run_scenario('tandon_ball_fl_step')
    t = run['stamp_ns'] * 1e-9
    k0, k1, k2 = 30.0 ** 3, 3 * 30.0 ** 2, 3 * 30.0
    system = signal.lti([k0], [1.0, k2, k1, k0])
    t_step = 0.05
    after = t >= t_step
    _, y = signal.step(system, T=t[after] - t_step)
    designed = 0.5e-3 * y
    measured = _step_response(run)[after]
    assert np.max(np.abs(measured - designed)) < 0.01 * 0.5e-3


# -- PID baselines -----------------------------------------------------------------------------
@pytest.mark.parametrize('name', ['beam_pid', 'disk_pid', 'shaft_pid', 'zero_bias_pid',
                                  'ball_pid'])
def test_pid_baseline_levitates_from_touchdown_and_rejects_a_load_step(run_scenario, name):
    run = run_scenario(name)
    plant = run.plant
    t = run['stamp_ns'] * 1e-9
    err = run['reference'] - run['q']
    gaps0 = plant.gaps(run['q'][0])
    assert np.any(np.isclose(gaps0, plant.gap_min) | np.isclose(gaps0, plant.gap_max))
    step_time = Scenario.load(name).disturbance_params().start_time
    before = (t > step_time - 0.1) & (t < step_time)
    end = t > t[-1] - 0.05
    clearance = plant.clearance_box()
    assert np.all(np.abs(err[before]) < 0.05 * clearance)  # levitated, centred
    assert np.all(np.abs(err[end]) < 0.05 * clearance)     # load step rejected
    moved = np.max(np.abs(err[t > step_time]), axis=0)
    assert np.any(moved > 5 * np.max(np.abs(err[end]), axis=0))  # the step did act
