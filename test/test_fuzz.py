"""
Property-based fuzzing (hypothesis) of the input decoders and the stamp gate.

Whatever bytes arrive, a decoder returns a checked message or refuses it with its own error
(``BadMessage``; ``ValueError`` for the bag's generic decoder), never another exception; what
it accepts is finite and within its bounds, and an accepted sensor sample or wrench cannot make
the estimator or the plant's step non-finite. Whatever stamps arrive, the gate's accepted
stamps rise and stay within the window of the present, and a foreign stream that never waits
for an answer cannot take the live timeline over. Derandomized and bounded (a few seconds in
all), so the suite runs the same examples every time; ``AMB_FUZZ_EXAMPLES`` raises the count
for a longer hunt.
"""

import os

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from amb_ros.core.bag import topics as T
from amb_ros.core.bag.cdr import JointStateCodec, decode_joint_state
from amb_ros.core.estimators import EstimatorParams, FluxEstimator
from amb_ros.core.integrator import max_trials
from amb_ros.core.plant_runner import PlantRunner
from amb_ros.core.plants import PLANTS, PlantParams, make_plant
from amb_ros.core.signals import Measurement
from amb_ros.core.wire import BadMessage, ClockWire, JointWire, WrenchWire
from amb_ros.nodes.messages import sensor_wire
from amb_ros.nodes.sync import NEW, RESTART, StampGate, check_wrench, wrench_bound

EXAMPLES = int(os.environ.get('AMB_FUZZ_EXAMPLES', '300'))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize='AMB_FUZZ_EXAMPLES' not in
                os.environ, database=None, suppress_health_check=[HealthCheck.too_slow])
P = 100_000  # 10 kHz [ns]
PLANT = {name: make_plant(name, None, PlantParams()) for name in sorted(PLANTS)}
WIRES = {name: sensor_wire(plant) for name, plant in PLANT.items()}
FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def mutated(draw, names=('A1', 'A2'), frame='beam'):
    """Return a JointState of ``names`` (or others), its bytes flipped, cut, inserted, set."""
    n = len(names)
    chosen = draw(st.one_of(st.just(tuple(names)), st.lists(
        st.text(max_size=6), max_size=4).map(tuple)))
    frame = draw(st.one_of(st.just(frame), st.text(max_size=20)))
    fields = [np.array(draw(st.lists(FLOATS, min_size=k, max_size=k)))
              for k in (draw(st.sampled_from([0, n, len(chosen)])) for _ in range(3))]
    stamp = draw(st.integers(0, 2**31 * 10**9 - 1))  # header.stamp.sec is an int32
    data = bytearray(JointStateCodec(chosen, frame).encode(stamp, *fields))
    for _ in range(draw(st.integers(0, 4))):
        kind = draw(st.sampled_from(['flip', 'cut', 'insert', 'word']))
        at = draw(st.integers(0, max(0, len(data) - 1)))
        if kind == 'flip' and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == 'cut':
            del data[at:]
        elif kind == 'insert':
            data[at:at] = draw(st.binary(max_size=16))
        elif len(data) >= at + 4:  # a count or length word set to anything
            data[at:at + 4] = draw(st.integers(0, 2**32 - 1)).to_bytes(4, 'little')
    return bytes(data)


ANY_BYTES = st.one_of(st.binary(max_size=200), mutated())


@FUZZ
@given(model=st.sampled_from(sorted(PLANT)), draw=st.data())
def test_the_sensor_codec_refuses_or_returns_a_bounded_sample(model, draw):
    plant, wire = PLANT[model], WIRES[model]
    data = draw.draw(st.one_of(st.binary(max_size=200), mutated(plant.COILS, plant.NAME)))
    try:
        stamp, values = wire.decode(data)
    except BadMessage:
        return
    assert isinstance(stamp, int) and len(values) == 3
    for field, array in zip(('position', 'velocity', 'effort'), values):
        low, high = wire.bounds[field]
        assert array.shape == (PLANT[model].ncoil,)
        assert np.all(np.isfinite(array)) and np.all((low <= array) & (array <= high))


@FUZZ
@given(data=ANY_BYTES, topic=st.sampled_from([T.VOLTAGE, T.FLUX, T.SENSOR_INJECTION]))
def test_the_other_joint_codecs_refuse_or_return_finite_values(data, topic):
    wire = JointWire(topic, ('A1', 'A2'), 'beam')
    try:
        _stamp, values = wire.decode(data)
    except BadMessage:
        return
    assert all(np.all(np.isfinite(v)) and v.shape == (2,) for v in values)


@FUZZ
@given(data=ANY_BYTES)
def test_the_generic_decoder_raises_value_error_only(data):
    try:
        decoded = decode_joint_state(data)
    except ValueError:
        return
    assert len(decoded) == 6 and isinstance(decoded[2], list)


@FUZZ
@given(data=st.binary(max_size=120), bound=st.sampled_from([1.0, 1e300]))
def test_the_wrench_and_clock_codecs_refuse_or_return_checked_values(data, bound):
    try:
        _stamp, values = WrenchWire('beam', bound).decode(data)
    except BadMessage:
        pass
    else:
        assert values.shape == (6,) and np.all(np.abs(values) <= bound)
    try:
        assert isinstance(ClockWire.decode(data), int)
    except BadMessage:
        assert len(data) < ClockWire.SIZE


@FUZZ
@given(model=st.sampled_from(sorted(PLANT)), samples=st.lists(st.tuples(
    FLOATS, FLOATS, FLOATS, FLOATS), min_size=1, max_size=8))
def test_an_accepted_sensor_sample_keeps_the_blended_estimate_finite(model, samples):
    """Each sample: gap, rate, current for every coil, and the voltage applied before it."""
    plant = PLANT[model]
    nc = plant.ncoil
    codec = JointStateCodec(plant.COILS, plant.NAME)
    est = FluxEstimator(plant, EstimatorParams(method='blended', crossover=200.0), 1e-4)
    for gap, rate, current, volts in samples:
        try:
            _, (g, r, i) = WIRES[model].decode(codec.encode(
                0, np.full(nc, gap), np.full(nc, rate), np.full(nc, current)))
        except BadMessage:
            continue
        v = np.full(nc, volts if np.isfinite(volts) and abs(volts) <= 1e7 else 0.0)
        out = est.update(Measurement(0, g, r, i), v)
        assert np.all(np.isfinite(out.flux)) and np.all(np.isfinite(out.force))


@FUZZ
@given(model=st.sampled_from(sorted(PLANT)), wrench=st.lists(FLOATS, min_size=6, max_size=6),
       volts=st.floats(-1e4, 1e4), rate=st.sampled_from([500.0, 10_000.0]))
def test_an_accepted_wrench_keeps_the_plant_finite_within_its_work_bound(model, wrench, volts,
                                                                         rate):
    plant = PLANT[model]
    values = np.array(wrench)
    if check_wrench(plant, values, wrench_bound(plant)) is not None:
        return
    runner = PlantRunner(plant, rate)
    runner.x, _ = plant.equilibrium()
    for _ in range(3):
        runner.advance(np.full(plant.ncoil, volts), (values[:3], values[3:]))
        assert np.all(np.isfinite(runner.x))
        assert runner.trials <= max_trials(runner.steps)


STAMP = st.integers(-2**62, 2**62)


@FUZZ
@given(events=st.lists(st.tuples(STAMP, st.one_of(st.none(), STAMP)), max_size=60),
       slack=st.sampled_from([0, 10 * P, 10**9]))
def test_the_gate_accepts_rising_stamps_near_the_present(events, slack):
    gate = StampGate(P, slack_ns=slack)
    last = None
    for stamp, now in events:
        present = gate.present(now)
        verdict = gate.check(stamp, now)
        if verdict == NEW:
            assert last is None or stamp > last
            assert present is None or stamp <= present + gate.window_ns
        if verdict in (NEW, RESTART):
            last = stamp
        assert gate.last == last
        assert len(gate.candidate) < gate.follow


@FUZZ
@given(foreign=st.lists(st.integers(0, 400_000), max_size=400), every=st.integers(1, 8),
       clock=st.booleans())
def test_a_foreign_stream_that_never_waits_never_takes_the_timeline_over(foreign, every, clock):
    """
    Live samples at 50 s, a foreign stream of older stamps in bursts of ``every`` between them.

    The foreign stream may run on, jump or repeat a stamp, but never sends one stamp three
    times in a row (it does not wait for an answer): every live sample is accepted.
    """
    gate = StampGate(P, slack_ns=10**8 if clock else 0)
    live = 500_000
    stream = []
    for stamp in foreign:  # no stamp three times in a row
        if stream[-(gate.follow - 1):] != [stamp * P] * (gate.follow - 1):
            stream.append(stamp * P)
    k = 0
    for start in range(0, len(stream) + 1, every):
        now = (live + k) * P
        assert gate.check(now, now if clock else None) == NEW
        k += 1
        for stamp in stream[start:start + every]:
            assert gate.check(stamp, now if clock else None) != RESTART
