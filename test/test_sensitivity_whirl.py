"""
Forward and backward whirl of the shaft: directional sensitivity in a bearing plane.

- The estimator: a known 2x2 filter pair driven by a rotating excitation gives the
  directional response ``(H_yy + H_zz) / 2 + j (H_zy - H_yz) / 2`` at the signed frequency.
- Standstill: a reciprocal (symmetric) plane has forward = backward; measured within 0.2 dB.
- At speed: the gyroscopic coupling splits them, by what the linearized loop at that speed
  says; the measured split follows it (a swapped sense would flip its sign).
"""

import json

import numpy as np
import pytest
from scipy.signal import lfilter

from amb_ros.core.plants import make_plant
from amb_ros.core.scenario import Scenario
from amb_ros.core.sensitivity import estimation as est
from amb_ros.core.sensitivity import whirl as W
from amb_ros.core.sensitivity.excitation import stepped_sine
from amb_ros.tools.cli import build_parser

LINES = [8.0, 25.0, 45.0, 80.0, 150.0]
AMPLITUDE = 4e-6  # 1 % of the shaft's clearance, radius of the rotating excitation [m]


def _shaft(speed):
    return Scenario.load('shaft_pid').override([f'/**.rig.rotor_speed:={speed!r}'])


def test_directional_estimate_of_a_known_filter_pair():
    rate = 2000.0
    rng = np.random.default_rng(7)
    filters = {}
    for pair in ('yy', 'yz', 'zy', 'zz'):
        r, angle = rng.uniform(0.6, 0.85), rng.uniform(0.05, 0.5)
        filters[pair] = (rng.uniform(0.2, 1.0, 3) * rng.choice((-1.0, 1.0), 3),
                         np.array([1.0, -2 * r * np.cos(angle), r * r]))
    plan = stepped_sine(rate, (5.0, 300.0), 1.0, per_decade=6)
    f_of_t = np.zeros(plan.samples)  # each line's frequency up to the end of its window
    begin = 0
    for (start, count, _), f in zip(plan.windows, plan.frequencies):
        f_of_t[begin:start + count] = f
        begin = start + count
    th = 2 * np.pi * np.cumsum(f_of_t) / rate  # continuous phase, whole cycles per window
    for sense in (1.0, -1.0):
        e_y, e_z = np.sin(th), -sense * np.cos(th)
        out = {k: lfilter(b, a, e_y if k[1] == 'y' else e_z) for k, (b, a) in filters.items()}
        v_y, v_z = out['yy'] + out['yz'], out['zy'] + out['zz']
        lines = W.directional_lines(e_y + 1j * e_z, v_y + 1j * v_z, plan.windows, sense)
        nu = sense * plan.frequencies
        z = np.exp(-2j * np.pi * nu / rate)
        h = {k: np.polyval(b[::-1], z) / np.polyval(a[::-1], z)
             for k, (b, a) in filters.items()}
        exact = 0.5 * (h['yy'] + h['zz']) + 0.5j * (h['zy'] - h['yz'])
        # the filters start from rest: the first window still carries the start's transient
        assert np.max(np.abs(lines['gs'][1:] / exact[1:] - 1.0)) < 1e-3, sense
        assert np.all(lines['coherence'][1:] > 0.99)


def test_directional_response_of_a_reciprocal_plane_is_the_same_both_ways():
    rng = np.random.default_rng(1)
    rows = (np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.array([1.0, 0.0]),
            np.array([0.0, 1.0]))
    for _ in range(20):
        a = rng.normal(size=(2, 2)) + 1j * rng.normal(size=(2, 2))
        symmetric = a + a.T  # H_yz = H_zy: no gyroscopic (skew) coupling
        h = np.stack((symmetric, symmetric.conj()))  # at +w and at -w
        forward, backward = W.directional(h, rows)
        assert abs(forward) == pytest.approx(abs(backward), rel=1e-12)
        skew = symmetric + np.array([[0.0, 0.3], [-0.3, 0.0]])
        forward, backward = W.directional(np.stack((skew, skew.conj())), rows)
        assert abs(abs(forward) - abs(backward)) > 1e-6


def test_planes_excite_one_bearing_only():
    shaft = make_plant('shaft', {})
    T, names = W.plane_transform(shaft)
    assert names == ['left', 'right']
    for plane in names:
        d_y, d_z = W.injection_directions(shaft, plane)
        k = 2 * names.index(plane)
        expect = np.zeros(4)
        expect[k] = 1.0
        assert T @ d_y == pytest.approx(expect, abs=1e-12)
        expect = np.roll(expect, 1)
        assert T @ d_z == pytest.approx(expect, abs=1e-12)
    with pytest.raises(ValueError, match='bearing plane'):
        W.injection_directions(shaft, 'middle')
    assert W.bearing_planes(make_plant('ball', {})) == {}


def _both(scenario, plane):
    out = {}
    for whirl in W.WHIRLS:
        r = W.measure_whirl(scenario, plane, whirl, (1.0, 400.0), AMPLITUDE, lines=LINES)
        assert not r['dropped_hz'], (whirl, r['dropped_hz'])
        f = np.array(r['frequency_hz'])
        theory, radius = W.theory(scenario, f, plane, whirl)
        assert radius < 1.0
        diff = np.array(r['sensitivity_db']) - est.db(theory)
        assert np.max(np.abs(diff)) < 0.5, (plane, whirl, diff.tolist())
        out[whirl] = (np.array(r['sensitivity_db']), est.db(theory))
    return out


@pytest.mark.parametrize('plane', ['left', 'right'])
def test_forward_equals_backward_at_standstill(plane):
    out = _both(_shaft(0.0), plane)
    measured = out['forward'][0] - out['backward'][0]
    assert np.max(np.abs(measured)) < 0.2, measured.tolist()
    analytic = out['forward'][1] - out['backward'][1]
    assert np.max(np.abs(analytic)) < 1e-6


def test_at_speed_the_split_is_the_gyroscopic_one():
    out = _both(_shaft(500.0), 'left')
    analytic = out['forward'][1] - out['backward'][1]
    measured = out['forward'][0] - out['backward'][0]
    assert np.max(np.abs(analytic)) > 1.5  # the coupling matters at 500 rad/s
    assert np.max(np.abs(measured - analytic)) < 0.3, (measured.tolist(), analytic.tolist())
    # the spin stiffens the forward conical mode and softens the backward one: below the
    # modes (25 Hz) the backward whirl is the more sensitive by about 3 dB
    assert measured[1] < -2.0


def test_command_whirl_json(tmp_path, capsys):
    args = build_parser().parse_args(['sensitivity', 'shaft_pid', '--whirl', 'both', '--plane',
                                      'right', '--band', '10', '200', '--resolution', '95',
                                      '--json', '--out', str(tmp_path / 'w')])
    assert args.func(args) == 0
    results = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [(r['plane'], r['whirl']) for r in results] == [('right', 'forward'),
                                                           ('right', 'backward')]
    for r in results:
        assert r['rotor_speed'] == 500.0 and len(r['frequency_hz']) == 3
        assert r['theory_difference_db_max'] < 0.5 and r['settle_s'] >= 0.3
        bag = tmp_path / 'w' / f'right_{r["whirl"]}'
        again = build_parser().parse_args(['sensitivity', str(bag), '--json'])
        assert again.func(again) == 0  # the bag alone gives the same directional estimate
        (other,) = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        assert (other['plane'], other['whirl']) == (r['plane'], r['whirl'])
        assert other['sensitivity_db'] == pytest.approx(r['sensitivity_db'], abs=1e-9)
    for words, message in ((['--network'], 'whirl'), (['--plane', 'left'], '--plane'),
                           (['--signal', 'multisine'], 'whirl')):
        extra = ['--whirl', 'forward'] if words[0] != '--plane' else []
        args = build_parser().parse_args(['sensitivity', 'shaft_pid'] + extra + words
                                         + ['--out', str(tmp_path / 'x')])
        assert args.func(args) == 2
        assert message in capsys.readouterr().err
    args = build_parser().parse_args(['sensitivity', 'ball_pid', '--whirl', 'both', '--out',
                                      str(tmp_path / 'y')])
    assert args.func(args) == 2
    assert 'no bearing plane' in capsys.readouterr().err
