"""Conformance of every law in the LAWS registry and the design properties of each paper."""

import numpy as np
import pytest

from amb_ros.core.estimators import EstimatorParams, FluxEstimator
from amb_ros.core.laws import LAWS, LawError, make_law
from amb_ros.core.laws.base import chain_coefficients
from amb_ros.core.laws.clf import divided_difference, spow
from amb_ros.core.laws.digital_inversion import (mean_force_cubic, rotation_model, solve_duty,
                                                 zoh_discretize)
from amb_ros.core.plants import PLANTS, make_plant
from amb_ros.core.signals import FluxEstimate, Measurement, Reference

PAIRS = [(law, plant) for law, cls in sorted(LAWS.items()) for plant in cls.PLANTS]
DT = 1e-4


def sample(plant, x):
    """Noise-free measurement and exact flux of state x."""
    q, qd, phi = plant.split(x)
    g = plant.gaps(q)
    meas = Measurement(0, g, plant.gap_rates(qd), plant.current(g, phi))
    return meas, FluxEstimate(0, phi, plant.force(g, phi))


def grid_states(plant, count=25, seed=0):
    """Random states inside the clearance around the nominal point."""
    rng = np.random.default_rng(seed)
    x_eq, _ = plant.equilibrium()
    box = plant.clearance_box()
    scale = plant.state_scale()
    out = []
    for _ in range(count):
        x = x_eq.copy()
        x[:plant.ndof] += rng.uniform(-0.9, 0.9, plant.ndof) * box / plant.ndof
        n = plant.ndof
        x[n:2 * n] = rng.normal(size=n) * scale[n:2 * n] * 0.01
        x[2 * n:] = np.abs(x_eq[2 * n:] + rng.normal(size=plant.ncoil) * scale[2 * n:] * 0.2)
        out.append(x)
    return out


@pytest.mark.parametrize('law', sorted(LAWS))
def test_unsupported_rig_is_refused_with_the_reason(law):
    others = [p for p in PLANTS if p not in LAWS[law].PLANTS]
    for name in others:
        with pytest.raises(LawError, match='does not support'):
            make_law(law, make_plant(name))


def test_unknown_law_and_bad_gains_are_refused():
    with pytest.raises(LawError, match='unknown control law'):
        make_law('lqr', make_plant('beam'))
    with pytest.raises(LawError, match='above the maximum'):
        make_law('fl_flux_sum', make_plant('beam'), {'poles': [-1.0, 2.0, -3.0]})
    with pytest.raises(LawError, match='needs 3 values'):
        make_law('explicit_fl', make_plant('ball'), {'poles': [-1.0, -2.0]})
    with pytest.raises(LawError, match='Hurwitz|below the minimum'):
        make_law('clf_praly', make_plant('zero_bias'), {'k2': 0.0})
    with pytest.raises(LawError, match='below the minimum'):
        make_law('backstepping', make_plant('disk'), {'ks': -1.0})


@pytest.mark.parametrize('law,plant_name', PAIRS)
def test_no_nan_over_a_grid_of_states(law, plant_name):
    plant = make_plant(plant_name)
    ctl = make_law(law, plant, None, DT)
    x_eq, _ = plant.equilibrium()
    ref = Reference.hold(x_eq[:plant.ndof])
    for x in grid_states(plant):
        meas, flux = sample(plant, x)
        out, _ = ctl.compute(0.0, meas, flux, ref)
        assert out.shape == (plant.ncoil,) and np.all(np.isfinite(out))


@pytest.mark.parametrize('law,plant_name', PAIRS)
def test_deterministic_after_reset(law, plant_name):
    plant = make_plant(plant_name)
    ctl = make_law(law, plant, None, DT)
    x_eq, _ = plant.equilibrium()
    ref = Reference.hold(x_eq[:plant.ndof])
    states = grid_states(plant, 10, seed=1)

    def sweep():
        outs = []
        for x in states:
            meas, flux = sample(plant, x)
            outs.append(ctl.compute(0.0, meas, flux, ref)[0])
        return np.array(outs)

    meas, flux = sample(plant, states[0])
    ctl.reset(meas, flux, ref)
    first = sweep()
    ctl.reset(meas, flux, ref)
    assert np.array_equal(first, sweep())


def test_chain_coefficients_place_the_poles():
    poles = [-3.0, -5.0 + 2j, -5.0 - 2j]
    k = chain_coefficients(poles)
    n = len(poles)
    A = np.diag(np.ones(n - 1), 1)
    A[-1] -= k
    assert np.allclose(np.sort_complex(np.linalg.eigvals(A)), np.sort_complex(poles))


def test_product_law_over_the_sample_tends_to_the_continuous_feedback():
    """Baloh (21): the sampled inverse of the diffeomorphism -> beta^-1 (u - alpha) as Te -> 0."""
    plant = make_plant('beam')
    x = np.array([1e-3, 0.02, 0.3 * 1.25e-4, 0.05 * 1.25e-4])
    meas, flux = sample(plant, x)
    ref = Reference.hold([0.0])
    errors = []
    for dt in (1e-4, 1e-5, 1e-6):
        law = make_law('fl_flux_product', plant, None, dt)
        exact = law.continuous_feedback(meas, flux, ref)
        errors.append(np.max(np.abs(law.compute(0.0, meas, flux, ref)[0] - exact)))
    assert errors[2] < errors[1] < errors[0]
    assert errors[1] / errors[0] == pytest.approx(0.1, rel=0.3)  # first order in Te


def test_praly_law_is_continuous_across_its_removable_singularity():
    """Tsiotras (19) at x3 -> u0: the continuous extension, no division by zero."""
    plant = make_plant('zero_bias')
    law = make_law('clf_praly', plant, None, DT)
    x1, x2 = law.kappa * 1e-4, law.kappa * 0.01
    _, u0 = law.sigma_u0(x1, x2)
    at = law.control(x1, x2, u0)
    near = [law.control(x1, x2, u0 * (1 + e)) for e in (1e-3, -1e-3, 1e-6, -1e-6)]
    assert np.isfinite(at)
    assert np.allclose(near[2:], at, rtol=1e-4)
    assert abs(near[0] - at) < 1e-2 * abs(at) + 1e-12


def test_divided_differences_match_the_quotient():
    for a, b in ((0.3, 0.1), (-0.2, 0.5), (-0.4, -0.1), (0.7, -0.7)):
        for q in (2, 4):
            assert divided_difference(a, b, q) == pytest.approx(
                (spow(a, q) - spow(b, q)) / (a - b))


def test_clf_decreases_along_the_closed_loop(run_scenario):
    run = run_scenario('tsiotras_zero_bias_clf', 0.1)
    plant = run.plant
    law = make_law('clf_praly', plant, None, DT)
    values = [law.lyapunov(law.kappa * q, law.kappa * qd, phi[0] - phi[1])
              for q, qd, phi in zip(run['q'][:, 0], run['qd'][:, 0], run['flux'])]
    values = np.array(values)
    assert np.all(np.diff(values[::10]) < 0.0)


def test_mouille_discretization_matches_the_papers_closed_form():
    """F of Mouille & Lottin (5), rotation block, with alpha = -p jx / jy."""
    omega, te = 120.0, 1e-3
    F, _ = zoh_discretize(*rotation_model(omega), te)
    a = -omega
    f1, f2 = (1 - np.cos(a * te)) / a, np.sin(a * te) / a
    c, s = np.cos(a * te), np.sin(a * te)
    paper = np.array([[1, f2, 0, f1], [0, c, 0, s], [0, -f1, 1, f2], [0, -s, 0, c]])
    assert np.allclose(F, paper, atol=1e-12)


@pytest.mark.parametrize('speed', [0.0, 300.0, 1000.0, -700.0])
def test_mouille_poles_stay_where_placed_as_the_speed_varies(speed):
    plant = make_plant('shaft', {'rotor_speed': speed})
    law = make_law('digital_inversion', plant, None, DT)
    wanted_t = np.exp(np.array(law.gains.translation_poles) * DT)
    wanted_r = np.exp(np.array(law.gains.rotation_poles) * DT)
    law.operating_point(speed)
    poles_t, poles_r = law.closed_loop_poles()
    assert np.allclose(np.sort(poles_t.real), np.sort(wanted_t), atol=1e-9)
    assert np.allclose(np.sort_complex(poles_r), np.sort_complex(wanted_r), atol=1e-8)


def test_mouille_inversion_gives_the_required_mean_force():
    """Duty ratio from the cubic; the true (exponential) current gives the force asked for."""
    plant = make_plant('shaft')
    te, supply = DT, 100.0
    g = np.full(8, plant.rig.gap) * np.linspace(0.6, 1.4, 8)
    i0 = np.linspace(0.1, 1.5, 8)
    L = plant.inductance(g)
    R = plant.R
    coeffs = mean_force_cubic(i0, g, L, R, supply, te, plant.D)
    target = coeffs[:, 0] + 0.5 * (coeffs.sum(axis=1) - coeffs[:, 0])
    gamma = solve_duty(coeffs, target)
    assert np.all((gamma > 0) & (gamma < 1))
    # exact current of an RL coil: on for gamma Te at U, then free-wheeling at 0 V
    t = np.linspace(0, te, 20001)
    tau = L[:, None] / R[:, None]
    on = t[None, :] <= gamma[:, None] * te
    i_on = supply / R[:, None] + (i0[:, None] - supply / R[:, None]) * np.exp(-t / tau)
    i_sw = supply / R + (i0 - supply / R) * np.exp(-gamma * te / tau[:, 0])
    i_off = i_sw[:, None] * np.exp(-(t[None, :] - gamma[:, None] * te) / tau)
    i = np.where(on, i_on, i_off)
    mean_force = plant.D / g ** 2 * np.trapezoid(i ** 2, t, axis=1) / te
    assert np.allclose(mean_force, target, rtol=2e-3)
    # saturation rules
    assert np.all(solve_duty(coeffs, coeffs.sum(axis=1) + 1.0) == 1.0)
    assert np.all(solve_duty(coeffs, coeffs[:, 0] - 1.0) == 0.0)


def test_blended_estimator_rejects_sensor_noise_and_tracks_the_flux(run_scenario):
    run = run_scenario('baloh_beam_sum_sine', 0.3)
    plant = make_plant('beam')
    rng = np.random.default_rng(5)
    results = {}
    for method in ('algebraic', 'blended'):
        est = FluxEstimator(plant, EstimatorParams(method=method, crossover=100.0), DT)
        errs = []
        v_prev = None
        for k in range(1000, 3000):
            gaps = run['gaps'][k]
            current = plant.current(gaps, run['flux'][k]) + rng.normal(0, 0.02, 2)
            est_k = est.update(Measurement(k, gaps, run['gap_rates'][k], current), v_prev)
            v_prev = run['voltage'][k]
            errs.append(est_k.flux - run['flux'][k])
        results[method] = np.sqrt(np.mean(np.square(errs)))
    assert results['blended'] < 0.5 * results['algebraic']


def test_every_law_has_its_own_kernel_number_from_the_one_registry():
    from amb_ros.core.laws import kinds
    numbers = {name: value for name, value in vars(kinds).items() if name.isupper()}
    used = [law.KIND for law in LAWS.values()]
    assert sorted(used) == sorted(numbers.values())  # each number once, none left over
