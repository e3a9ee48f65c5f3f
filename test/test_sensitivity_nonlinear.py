"""
Sensitivity of the loops of static nonlinear laws against their linearization.

Tandon's explicit feedback linearization (ball) and de Queiroz & Dawson's backstepping (disk)
read the measured position inside their inversion, so a sensor error moves the operating
point a lot: both have a large low-frequency sensitivity (about 16 dB and 31 dB at 0.01 Hz).
The law's Jacobian (central differences of its kernel) closed around the plant's
linearization gives it; the measurement agrees once each line settles for five time
constants of the loop's slowest pole (the backstepping's is 0.5 s) and the scenario's
scripted reference is held (the backstepping's decaying reference otherwise lands in the
lowest lines).
"""

import numpy as np
import pytest

from amb_ros.core.plants import make_plant
from amb_ros.core.scenario import Scenario
from amb_ros.core.sensitivity import estimation as est
from amb_ros.core.sensitivity.linearized import law_jacobian, loop_model, settle_time
from amb_ros.core.sensitivity.measurement import measure
from amb_ros.core.sensitivity.theory import frequency_response, operating_point

LINES = [1.0, 2.0, 5.0, 12.0, 40.0]


@pytest.mark.parametrize('name, dof, static_db', [
    ('tandon_ball_fl_step', 0, (15.5, 17.0)), ('queiroz_disk_backstepping', 1, (29.0, 34.0))])
def test_static_law_loop_matches_its_linearization(name, dof, static_db):
    scenario = Scenario.load(name)
    plant = make_plant(scenario.model(), scenario.rig('plant'))
    (A, B, C, D), loop = loop_model(scenario)
    assert np.max(np.abs(np.linalg.eigvals(A))) < 1.0
    static = est.db(frequency_response((A, B, C, D), [0.01], loop.rate_hz)[0, dof, dof])
    assert static_db[0] < static < static_db[1]  # a sensor offset moves the rotor a lot
    settle = settle_time((A, B, C, D), loop.rate_hz)
    amplitude = 0.01 * float(np.atleast_1d(plant.clearance_box())[dof])
    result = measure(scenario, dof, 'stepped_sine', (1.0, 100.0), amplitude, lines=LINES,
                     settle=settle)
    assert not result['dropped_hz'] and result['linearity_db'] < 0.1
    f = np.array(result['frequency_hz'])
    theory = frequency_response((A, B, C, D), f, loop.rate_hz)[:, dof, dof]
    diff = np.array(result['sensitivity_db']) - est.db(theory)
    assert np.max(np.abs(diff)) < 0.5, diff.tolist()
    assert result['sensitivity_db'][0] > 14.0  # the large low-frequency sensitivity is real


def test_short_settling_misses_the_slow_pole():
    # 0.3 s per line against a 0.5 s time constant: the previous line's transient remains
    scenario = Scenario.load('queiroz_disk_backstepping')
    (A, B, C, D), loop = loop_model(scenario)
    assert settle_time((A, B, C, D), loop.rate_hz) > 2.0
    result = measure(scenario, 0, 'stepped_sine', (1.0, 100.0), 4e-6, lines=LINES[:3],
                     settle=0.3, check_linearity=False)
    theory = frequency_response((A, B, C, D), result['frequency_hz'], loop.rate_hz)[:, 0, 0]
    assert np.max(np.abs(np.array(result['sensitivity_db']) - est.db(theory))) > 0.5


def test_the_jacobian_is_the_law_and_a_law_with_state_is_refused():
    x_op, loop = operating_point(Scenario.load('tandon_ball_fl_step'))
    v_op, Kg, Kr, Ki = law_jacobian(loop, x_op)
    # Tandon's v = R x3 - 2C x2 x3 / x1^2 + L(x1) i_dot: dv/dx2 at the operating point
    c = loop.plant.rig.c
    gaps = loop.plant.gaps(x_op[:1])
    g, i = gaps[0], loop.plant.current(gaps, x_op[2:])[0]
    law = loop.controller.law
    k1 = law.k[1]
    inductance = loop.plant.inductance(np.array([g]))[0]
    expect = -2.0 * c * i / g ** 2 + inductance * (2 * c / law.m * i * i / g ** 3 + k1) * (
        law.m * g * g / (2.0 * c * i))
    assert Kr[0, 0] == pytest.approx(expect, rel=1e-5)
    x_op, loop = operating_point(Scenario.load('beam_pid'))
    with pytest.raises(ValueError, match='state'):
        law_jacobian(loop, x_op)
