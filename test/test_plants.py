"""Conformance of every rig in the PLANTS registry, and the integrator against solve_ivp."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from amb_ros.core.integrator import ZohStepper, single_segment
from amb_ros.core.plants import MU0, PLANTS, PlantParams, make_plant

NAMES = sorted(PLANTS)


@pytest.mark.parametrize('name', NAMES)
def test_names_and_shapes(name):
    plant = make_plant(name)
    x, v = plant.equilibrium()
    assert len(plant.state_names) == plant.nx == x.size
    assert plant.J.shape == (plant.ncoil, plant.ndof)
    assert v.shape == (plant.ncoil,)
    assert plant.rhs(0.0, x, v, np.zeros(plant.ndof)).shape == (plant.nx,)


@pytest.mark.parametrize('name', NAMES)
def test_equilibrium_is_true(name):
    plant = make_plant(name)
    x, v = plant.equilibrium()
    xdot = plant.rhs(0.0, x, v, np.zeros(plant.ndof))
    scale = np.abs(plant.rhs(0.0, x + plant.state_scale() * 0.01, v, np.zeros(plant.ndof)))
    assert np.all(np.abs(xdot) <= 1e-9 * np.maximum(scale, 1.0))


@pytest.mark.parametrize('name', NAMES)
def test_linearization_predicts_small_perturbations(name):
    plant = make_plant(name)
    x, v = plant.equilibrium()
    if name == 'zero_bias':  # the origin has zero flux; linearize at a magnetized state
        x = x.copy()
        x[2] = 1e-4
        v = plant.holding_voltage(x)
    A, B = plant.linearize(x, v)
    rng = np.random.default_rng(3)
    d = np.zeros(plant.ndof)
    for _ in range(3):
        dx = rng.normal(size=plant.nx) * plant.state_scale() * 1e-6
        dv = rng.normal(size=plant.ncoil) * 1e-5
        exact = plant.rhs(0.0, x + dx, v + dv, d) - plant.rhs(0.0, x, v, d)
        linear = A @ dx + B @ dv
        assert np.linalg.norm(exact - linear) <= 1e-3 * np.linalg.norm(exact) + 1e-15


@pytest.mark.parametrize('name', NAMES)
def test_outputs_finite_over_the_clearance(name):
    plant = make_plant(name)
    x_eq, v = plant.equilibrium()
    box = plant.clearance_box()
    for frac in np.linspace(-0.95, 0.95, 7):
        x = x_eq.copy()
        x[:plant.ndof] = x_eq[:plant.ndof] + frac * box / plant.ndof  # all DOFs at once
        g = plant.gaps(x[:plant.ndof])
        assert np.all(g > 0)
        for out in (plant.current(g, x[2 * plant.ndof:]), plant.force(g, x[2 * plant.ndof:]),
                    plant.rhs(0.0, x, v, np.zeros(plant.ndof))):
            assert np.all(np.isfinite(out))


@pytest.mark.parametrize('name', NAMES)
def test_flux_current_maps_are_inverse(name):
    plant = make_plant(name)
    x, _ = plant.equilibrium()
    g = plant.gaps(x[:plant.ndof])
    i = np.linspace(0.1, 2.0, plant.ncoil)
    assert np.allclose(plant.current(g, plant.flux_from_current(g, i)), i, rtol=1e-12)


@pytest.mark.parametrize('name', NAMES)
def test_rk4_zoh_stepper_matches_solve_ivp(name):
    plant = make_plant(name, options=PlantParams(touchdown=False))
    x_eq, v = plant.equilibrium()
    x0 = x_eq + 0.05 * plant.state_scale() * np.linspace(-1, 1, plant.nx)
    if name == 'zero_bias':
        x0[2:] = [1e-4, 0.0]
    v = v + 0.5
    d = np.zeros(plant.ndof)
    dt, n = 1e-4, 50
    stepper = ZohStepper(plant, dt, substeps=2)
    x = x0.copy()
    for k in range(n):
        x, _ = stepper.step(k * dt, x, single_segment(v), d)
    ref = solve_ivp(lambda t, y: plant.rhs(t, y, v, d), (0, n * dt), x0, rtol=1e-11,
                    atol=1e-14 * np.maximum(plant.state_scale(), 1e-30), method='DOP853')
    err = np.abs(x - ref.y[:, -1]) / np.maximum(np.abs(ref.y[:, -1]), plant.state_scale())
    assert err.max() < 1e-7


@pytest.mark.parametrize('name', NAMES)
def test_touchdown_stops_at_the_clearance_and_is_flagged(name):
    plant = make_plant(name)
    x, v = plant.equilibrium()
    stepper = ZohStepper(plant, 1e-4)
    zero = np.zeros(plant.ncoil)
    push = np.zeros(plant.ndof)
    push[0] = -1e3 * plant.M[0, 0]  # slam the first DOF towards its lower stop
    touched = False
    for k in range(400):
        x, hit = stepper.step(k * 1e-4, x, single_segment(zero), push)
        touched |= hit
    g = plant.gaps(x[:plant.ndof])
    assert touched
    assert np.all(np.isfinite(x))
    assert np.all(g >= plant.gap_min - 1e-12) and np.all(g <= plant.gap_max + 1e-12)


def test_beam_torque_is_the_energy_derivative():
    """Baloh et al.: tau = -dE/dtheta with E = R(theta) phi^2 / 2 (the corrected eq. (5))."""
    plant = make_plant('beam')
    phi = np.array([3e-5, 1e-5])
    theta, h = 1e-3, 1e-8

    def energy(th):
        g = plant.gaps(np.array([th]))
        return 0.5 * np.sum(2 * g / (MU0 * plant.area) * phi ** 2)

    torque = -(energy(theta + h) - energy(theta - h)) / (2 * h)
    g = plant.gaps(np.array([theta]))
    assert plant.generalized_force(plant.force(g, phi))[0] == pytest.approx(torque, rel=1e-6)
    # theta'' = c1 (phi2^2 - phi1^2) of eq. (6) with c1 = La / (J mu0 A)
    assert torque / plant.rig.inertia == pytest.approx(
        plant.c1 * (phi[1] ** 2 - phi[0] ** 2), rel=1e-6)


def test_disk_force_matches_de_queiroz_31():
    plant = make_plant('disk')
    r = plant.rig
    y, current = 2e-4, np.array([0.5, 0.3, 0.0, 0.0])
    g = plant.gaps(np.array([0.0, y]))
    phi = plant.flux_from_current(g, current)
    den = 2 * (r.gap + np.array([-1, 1]) * y) + r.l1
    expected = np.array([1, -1]) * r.l0 * current[:2] ** 2 / den ** 2  # (31)
    assert plant.generalized_force(plant.force(g, phi))[1] == pytest.approx(expected.sum())


def test_shaft_gyroscopic_coupling_conserves_rotational_energy():
    """With no magnet forces the gyroscopic terms do no work: jy (theta'^2 + psi'^2) is kept."""
    plant = make_plant('shaft', {'rotor_speed': 800.0, 'gravity': 0.0},
                       PlantParams(touchdown=False))
    x = np.zeros(plant.nx)
    x[6:8] = [0.3, -0.1]
    stepper = ZohStepper(plant, 1e-4, 2)
    e0 = x[6] ** 2 + x[7] ** 2
    for k in range(200):
        x, _ = stepper.step(k * 1e-4, x, single_segment(np.zeros(8)), np.zeros(4))
    assert x[6] ** 2 + x[7] ** 2 == pytest.approx(e0, rel=1e-9)
    assert abs(x[6] - 0.3) > 0.1  # and the rates did precess


def test_unidirectional_amplifier_keeps_flux_non_negative():
    plant = make_plant('zero_bias', options=PlantParams(unidirectional=True))
    x = np.zeros(plant.nx)
    x[2] = 1e-5
    stepper = ZohStepper(plant, 1e-4)
    for k in range(20):
        x, _ = stepper.step(k * 1e-4, x, single_segment(np.array([-50.0, -50.0])), np.zeros(1))
    assert np.all(x[2:] == 0.0)
