"""
The shaft's sensitivity through the lockstep node network equals the in-process one.

One DOF of the four (the tilt psi, which the gyroscopic coupling at the scenario's 500 rad/s
ties to theta), a short multisine at 5 kHz (2100 samples; the sampled loop is stable there,
pole radius 0.992): the network runs the same cores in the same order, so every line agrees
within 0.2 dB (the issue's bound; lockstep makes it exact in practice).
"""

import json

import numpy as np
import pytest

from amb_ros.tools.cli import build_parser


@pytest.mark.network
def test_shaft_network_measurement_equals_the_in_process_one(tmp_path, capsys):
    from rosnet import isolate
    isolate()
    common = ['shaft_pid', '--dof', 'psi', '--signal', 'multisine', '--band', '50', '400',
              '--resolution', '50', '-p', '/**.rate_hz:=5000.0', '--json', '--no-linearity']
    results = {}
    for mode in ('sim', 'network'):
        words = common + ['--out', str(tmp_path / mode)] + (['--network'] if mode == 'network'
                                                            else [])
        args = build_parser().parse_args(['sensitivity'] + words)
        assert args.func(args) == 0
        results[mode] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    sim, net = results['sim'], results['network']
    assert sim['dof'] == net['dof'] == 'psi'
    assert net['frequency_hz'] == pytest.approx(sim['frequency_hz'])
    assert len(sim['frequency_hz']) >= 6
    diff = np.abs(np.array(net['sensitivity_db']) - np.array(sim['sensitivity_db']))
    assert diff.max() < 0.2, diff.tolist()
    assert sim['theory_difference_db_max'] < 0.5  # and both are the linearized loop's
    assert sim['theory_pole_radius'] < 1.0
