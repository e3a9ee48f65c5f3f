"""
Contact physics: a unidirectional coil emptied inside a step, and the backup-bearing impact.

The impulse of a coil emptied inside one RK4 step is the physical one (not that of a negative
intermediate flux); a touchdown is an impact in the mass-matrix metric (it never adds kinetic
energy, leaves no stop penetrated and no closed contact approaching); a flat drop stays
symmetric; and the closed-loop scenarios never pass the stops.
"""

import numpy as np
import pytest

from amb_ros.core.integrator import ZohStepper, single_segment
from amb_ros.core.plants import MU0, PlantParams, make_plant


def test_coil_emptied_inside_one_step_gives_the_physical_impulse():
    """
    The zero-bias bar kicked by a coil emptied at -126 V within one 1e-4 s sample.

    With R = 0 the flux falls linearly, ``phi(t) = phi0 - (V / N) t``, to zero at
    ``t0 = phi0 N / V`` (~8.5 us, a twelfth of the sample), so the impulse of the force is
    ``int phi^2 / (mu0 A) dt = phi0^3 N / (3 V mu0 A)``.
    """
    plant = make_plant('zero_bias', None, PlantParams(unidirectional=True))
    phi0, volts, dt = 2.67e-6, 126.0, 1e-4
    x = np.zeros(plant.nx)
    x[2] = phi0  # coil c1 (on +x) loaded, c2 empty, bar centred at rest
    v = np.array([-volts, 0.0])
    x1, _ = ZohStepper(plant, dt).step(0.0, x, single_segment(v), np.zeros(1))
    n, area, mass = plant.N[0], plant.area[0], plant.M[0, 0]
    assert phi0 * n / volts < 0.2 * dt  # the flux does reach zero inside the sample
    physical = phi0 ** 3 * n / (3.0 * volts * MU0 * area)
    ratio = mass * x1[1] / physical  # the momentum change m dv is the impulse
    assert 0.5 < ratio < 2.0, ratio
    assert np.all(x1[2:] >= 0.0)
    assert x1[2] == 0.0
    xd = plant.rhs(0.0, x1, v, np.zeros(1))
    assert np.all(plant.force(plant.gaps(x1[:1]), x1[2:]) == 0.0)
    assert xd[1] == 0.0 and np.all(xd[2:] == 0.0)
    # and over finer samples the flux never goes negative
    stepper = ZohStepper(plant, dt / 50)
    x = np.zeros(plant.nx)
    x[2] = phi0
    for k in range(50):
        x, _ = stepper.step(k * dt / 50, x, single_segment(v), np.zeros(1))
        assert np.all(x[2:] >= 0.0)
    assert mass * x[1] / physical == pytest.approx(1.0, rel=1e-3)


def _landings(plant, rng, count):
    """
    Random shaft landings on the backup bearings, as ``(q, qd)`` pairs.

    Four kinds in turn: a random direction; a flat landing (a translation: both bearing planes
    at once); a rocking one (resting on one stop, pivoting onto another); a tumbling one
    (random rotation rates). The deepest gap is 1e-4 to 5e-2 of the clearance beyond its limit
    and the velocity approaches that stop.
    """
    a, lim = plant.arrays.contact_a, plant.arrays.contact_lim
    clearance = plant.rig.clearance
    box = plant.clearance_box()
    out = []
    for k in range(count):
        kind = k % 4
        depth = rng.uniform(1e-4, 5e-2) * clearance
        u = rng.normal(size=4) * box
        if kind == 1:
            u[2:] = 0.0
        q = u * (-lim.min() + depth) / -(a @ u).min()
        qd = q * rng.uniform(10.0, 300.0)  # straight outwards, up to ~0.1 m/s at the gaps
        if kind == 2:
            q = u * -lim.min() / -(a @ u).min()  # resting on the stop i
            i = np.argmin(a @ q - lim)
            w = rng.normal(size=4) * box
            w -= a[i] * (a[i] @ w) / (a[i] @ a[i])  # pivoting about it
            rate = a @ w
            reach = rate < -1e-9 * np.abs(rate).max()  # the stops it pivots towards
            s = np.full(lim.size, np.inf)
            s[reach] = (a @ q - lim + depth)[reach] / -rate[reach]
            s[i] = np.inf
            q = q + s.min() * w
            qd = w * rng.uniform(10.0, 300.0) * np.sign(s.min())
        if kind == 3:
            deepest = np.argmin(a @ q - lim)
            while True:
                spin = qd.copy()
                spin[2:] += rng.normal(size=2) * rng.uniform(0.0, 1.0)  # [rad/s]
                if a[deepest] @ spin < 0.0:
                    qd = spin
                    break
        out.append((q, qd))
    return out


def _closed(plant, q):
    """Contacts at their limit (within rounding) and the penetration of each row [m]."""
    a, lim = plant.arrays.contact_a, plant.arrays.contact_lim
    slack = a @ q - lim
    return slack <= 1e-12 * plant.rig.clearance, -slack


@pytest.mark.parametrize('restitution', [0.0, 0.5, 1.0])
def test_shaft_touchdown_is_an_impact_in_the_mass_matrix_metric(restitution):
    """
    1000 landings, one ``constrain`` each: no energy gain, no penetration, no approach.

    With e = 0 no closed contact approaches afterwards; with e = 1 a single contact keeps
    the kinetic energy and reverses its normal velocity.
    """
    plant = make_plant('shaft', {'gravity': 0.0}, PlantParams(restitution=restitution))
    a = plant.arrays.contact_a
    mass = plant.M
    clearance = plant.rig.clearance
    worst_gain, worst_depth, worst_approach, worst_kept, worst_reversal = (
        -np.inf, -np.inf, np.inf, 0.0, 0.0)
    singles = 0
    for q0, qd0 in _landings(plant, np.random.default_rng(7), 1000):
        x = np.concatenate((q0, qd0, np.zeros(plant.ncoil)))
        y, hit = plant.constrain(x)
        assert hit
        q, qd = y[:4], y[4:8]
        energy0, energy = 0.5 * qd0 @ mass @ qd0, 0.5 * qd @ mass @ qd
        worst_gain = max(worst_gain, (energy - energy0) / energy0)
        closed, depth = _closed(plant, q)
        worst_depth = max(worst_depth, depth.max() / clearance)
        speed = np.abs(a @ qd0).max()
        if restitution == 0.0:
            worst_approach = min(worst_approach, (a[closed] @ qd).min() / speed)
        if restitution == 1.0 and closed.sum() == 1:
            singles += 1
            i = np.flatnonzero(closed)[0]
            worst_kept = max(worst_kept, abs(energy - energy0) / energy0)
            worst_reversal = max(worst_reversal, abs(a[i] @ qd + a[i] @ qd0) / speed)
    assert worst_gain <= 1e-12, worst_gain
    assert worst_depth <= 1e-3, worst_depth
    if restitution == 0.0:
        assert worst_approach >= -1e-12, worst_approach
    if restitution == 1.0:
        assert singles > 100
        assert worst_kept <= 1e-9, worst_kept
        assert worst_reversal <= 1e-9, worst_reversal


def test_flat_drop_onto_both_lower_stops_stays_symmetric():
    """The shaft falls 0.4 mm from the centre with the coils off and lands level."""
    plant = make_plant('shaft')
    stepper = ZohStepper(plant, 1e-4)
    off = single_segment(np.zeros(plant.ncoil))
    x = np.zeros(plant.nx)
    touched = False
    worst = 0.0
    for k in range(2000):
        x, hit = stepper.step(k * 1e-4, x, off, np.zeros(4))
        touched |= hit
        worst = max(worst, abs(x[2]), abs(x[3]))
        assert x[0] == 0.0
    assert touched
    assert worst < 1e-12, worst
    assert x[1] == pytest.approx(-plant.rig.clearance, abs=1e-3 * plant.rig.clearance)
    assert np.all(np.abs(x[4:8]) < 1e-9)


@pytest.mark.parametrize('name', ['shaft_pid', 'beam_pid'])
def test_touchdown_holds_over_a_closed_loop_run(run_scenario, name):
    """The true gaps of a 0.3 s lift-off from the stops stay within the gap limits."""
    rec = run_scenario(name, 0.3)
    plant = rec.plant
    q = rec['q']
    assert len(q) >= 2999
    gaps = np.array([plant.gaps(row) for row in q])
    slack = 1e-3 * np.min(plant.g0 - plant.gap_min)
    assert np.all(gaps >= plant.gap_min - slack), (gaps - plant.gap_min).min()
    assert np.all(gaps <= plant.gap_max + slack), (gaps - plant.gap_max).max()
