"""
Physical bounds on what a node accepts, and bounded work for whatever the core is given.

Sensor currents and gap rates are bounded by the rig (a current of 1e300 poisoned the blended
flux estimate for seconds); a wrench is bounded by a multiple of the rig's own force capacity
and expires as a voltage does; the integrator's work per sample is bounded for every finite
input (a wrench of 1e308 N never returned); a fallback law whose output is still out of range
is one event, not one per sample. No ROS graph: the codecs, the core and the node helpers.
"""

import numpy as np
import pytest

from amb_ros.core.bag.cdr import JointStateCodec
from amb_ros.core.controller_core import ControllerCore, ControllerParams
from amb_ros.core.estimators import EstimatorParams, FluxEstimator
from amb_ros.core.integrator import RESCUE_BUDGET, max_trials
from amb_ros.core.laws import laws_for
from amb_ros.core.plant_runner import PlantRunner
from amb_ros.core.plants import PLANTS, PlantParams, make_plant
from amb_ros.core.signals import Measurement
from amb_ros.core.wire import BadMessage
from amb_ros.nodes.messages import GAP_RATE_RANGE, current_range, sensor_wire
from amb_ros.nodes.sync import COMMAND_MAX, HeldInput, WRENCH_MARGIN, check_wrench, wrench_bound

RIGS = tuple(sorted(PLANTS))


def sensors(plant, gaps, rates, currents):
    """Serialize a ``sensors`` sample of ``plant`` from scalars or arrays."""
    nc = plant.ncoil
    return JointStateCodec(plant.COILS, plant.NAME).encode(
        0, *(np.broadcast_to(np.asarray(v, dtype=float), (nc,)).copy()
             for v in (gaps, rates, currents)))


# -- sensor currents and gap rates (the poisoned flux) ---------------------------------------
@pytest.mark.parametrize('model', RIGS)
@pytest.mark.parametrize('rates, currents', [(0.0, 1e300), (0.0, -1e300), (0.0, 1e12),
                                             (1e300, 1.0), (-1e5, 1.0)])
def test_implausible_currents_and_gap_rates_are_refused(model, rates, currents):
    """Before: only the gaps were bounded; every current at 1e300 was taken."""
    plant = make_plant(model, None, PlantParams())
    gap = float(plant.g0[0]) or 1e-2
    with pytest.raises(BadMessage, match='outside'):
        sensor_wire(plant).decode(sensors(plant, gap, rates, currents))


@pytest.mark.parametrize('model', RIGS)
def test_the_bounds_leave_room_for_the_rig_at_work(model):
    """The rig's own operating point, and its capacity, pass with their margins."""
    plant = make_plant(model, None, PlantParams())
    x, _ = plant.equilibrium()
    q, qd, phi = plant.split(x)
    g = plant.gaps(q)
    wire = sensor_wire(plant)
    wire.decode(sensors(plant, g, plant.gap_rates(qd), plant.current(g, phi)))
    wire.decode(sensors(plant, g, 0.5 * GAP_RATE_RANGE[1], -plant.current_capacity()))
    assert current_range(plant)[1] >= 10 * np.max(np.abs(plant.current(g, phi)))


@pytest.mark.parametrize('model', RIGS)
def test_no_accepted_sample_poisons_the_blended_estimate(model):
    """
    The worst sample the wire accepts, then the rig's operating point again.

    Before: currents at 1e300 made the estimate 6.6e292, the force inf, for 3 s at 10 kHz; a
    gap of 1e-300 (inside the gap range) made the flux inf as well. Now every estimate is
    finite, and the filter is back at the operating point within a few time constants.
    """
    plant = make_plant(model, None, PlantParams())
    x, v = plant.equilibrium()
    q, _, phi = plant.split(x)
    g = plant.gaps(q)
    i = plant.current(g, phi)
    est = FluxEstimator(plant, EstimatorParams(method='blended', crossover=200.0), 1e-4)
    wire = sensor_wire(plant)
    worst = current_range(plant)[1]
    hostile = [(1e-300, worst, COMMAND_MAX), (1.0, -worst, -COMMAND_MAX), (1e-300, worst, 0.0)]
    for gap, current, volts in hostile:
        _, (gaps, rates, currents) = wire.decode(sensors(plant, gap, 0.0, current))
        out = est.update(Measurement(0, gaps, rates, currents), np.full(plant.ncoil, volts))
        assert np.all(np.isfinite(out.flux)) and np.all(np.isfinite(out.force)), out
    back = None
    for k in range(3000):  # 0.3 s at 10 kHz; 1 / 200 rad/s is 50 samples
        out = est.update(Measurement(0, g, np.zeros(plant.ncoil), i), v)
        assert np.all(np.isfinite(out.flux)) and np.all(np.isfinite(out.force))
        if back is None and np.allclose(out.flux, phi, rtol=1e-3, atol=1e-9):
            back = k
    assert back is not None and back < 2000, back


# -- the fallback law (one event, not one log line per sample) -------------------------------
def test_a_fallback_still_out_of_range_is_one_hand_over():
    """
    ``output_limit`` tightened to 0.0: every output is out of range, the fallback's too.

    Before: each sample counted (and the node logged) another fall-back and reset the
    fallback law. Now the hand-over is counted once; each sample after it commands 0 and is
    counted as zeroed.
    """
    plant = make_plant('beam', None, PlantParams())
    core = ControllerCore(plant, ControllerParams(), {name: {} for name in laws_for('beam')},
                          1e-3)
    core.commit(core.prepare({'output_limit': 0.0}))
    x, _ = plant.equilibrium()
    q, qd, phi = plant.split(x)
    g = plant.gaps(q)
    meas = Measurement(0, g + 1e-5, plant.gap_rates(qd), plant.current(g, phi))
    flags = []
    for k in range(50):
        out, info, _ = core.compute(Measurement(k * 10**6, meas.gaps, meas.gap_rates,
                                                meas.currents), None)
        flags.append((info['fallback'], info['zeroed']))
        assert np.all(out == 0.0)
    assert sum(f for f, _ in flags) == 1 and flags[0] == (True, True)
    assert all(z for _, z in flags)
    assert core.fallbacks == 1


# -- the wrench: a physical bound, an expiry ---------------------------------------------------
@pytest.mark.parametrize('model', RIGS)
def test_the_wrench_bound_is_a_multiple_of_the_rigs_force_capacity(model):
    """Before: 1e5 N s times the rate, 1e9 N at 10 kHz, whatever the rig."""
    plant = make_plant(model, None, PlantParams())
    bound = wrench_bound(plant)
    assert np.allclose(bound, WRENCH_MARGIN * plant.force_capacity())
    assert np.all(bound < 1e7)
    for k in range(6):
        w = np.zeros(6)
        w[k] = 1e9
        d = plant.wrench_to_generalized(w[:3], w[3:])
        assert (check_wrench(plant, w, bound) is None) == (not np.any(d)), (model, k)
    assert check_wrench(plant, np.full(6, np.nan), bound) == 'wrench is not finite'
    # what the scenarios ask for stays well inside: a tenth of the capacity on every DOF
    w = np.linalg.pinv(plant.wrench_map()) @ (0.1 * plant.force_capacity())
    assert check_wrench(plant, w, bound) is None


def test_a_held_input_expires_as_a_voltage_does():
    """Before: the realtime plant held the last wrench and injection for ever."""
    held = HeldInput(0.05)
    assert held.get(0.0) is None
    held.put('w', 1.0)
    assert held.get(1.04) == 'w' and held.get(1.049) == 'w'
    assert held.get(1.0501) is None and held.expired == 1
    assert held.get(5.0) is None and held.expired == 1   # one expiry, counted once
    held.put('w2', 5.0)
    held.timeout_s = 0.01                                # watchdog_ms tightened at runtime
    assert held.get(5.02) is None and held.expired == 2


# -- the integrator's work per sample ---------------------------------------------------------
WRENCHES = (0.0, 1e5, 5e7, 1e9, 1e12, 1e100, 1e308)


@pytest.mark.parametrize('model', RIGS)
@pytest.mark.parametrize('rate, amplifier', [(500.0, 'linear'), (10_000.0, 'linear'),
                                             (2000.0, 'chopper')])
def test_the_work_per_sample_is_bounded_for_every_finite_input(model, rate, amplifier):
    """
    Count the RK4 steps of the worst samples: wrenches up to 1e308 N, voltages of both signs.

    Before: the ball at 500 Hz took 12 ms per sample at 5e7 N, 330 ms at 1e12 N, and did not
    return at 1e308 N. Now a sample takes at most ``max_trials`` RK4 steps, the sub-steps
    plus a fixed budget, and the state stays finite.
    """
    options = PlantParams(amplifier=amplifier, v_max=200.0 if amplifier == 'chopper' else 0.0)
    plant = make_plant(model, None, options)
    runner = PlantRunner(plant, rate)
    nseg = plant.ncoil + 1 if amplifier == 'chopper' else 1
    bound = max_trials(runner.steps, nseg)
    worst = 0
    for k, size in enumerate(WRENCHES * 2):
        sign = 1.0 if k % 2 else -1.0
        wrench = (np.full(3, sign * size), np.full(3, -sign * size))
        runner.advance(np.full(plant.ncoil, sign * 1e4), wrench)
        assert np.all(np.isfinite(runner.x)), (size, runner.x)
        worst = max(worst, runner.trials)
        assert runner.trials <= bound, (size, runner.trials, bound)
    assert worst > runner.steps      # the hostile inputs did need the rescue
    assert bound - runner.steps - nseg == RESCUE_BUDGET


def test_amb_bench_times_the_worst_case():
    """``amb bench --only worst``: the worst sample within its bound, timed (values vary)."""
    from amb_ros.tools.bench_worst import worst_case
    r = worst_case('ball', 500.0, 1)
    assert r['steps'] < r['trials'] <= r['bound'] == max_trials(r['steps'])
    assert r['normal_us'] > 0 and r['accepted_us'] > 0 and r['worst_us'] > 0
