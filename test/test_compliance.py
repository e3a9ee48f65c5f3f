"""Compliance (disturbance force -> displacement) of the running loop against the linear theory."""

import numpy as np
import pytest

from amb_ros.core.plants import make_plant
from amb_ros.core.scenario import Scenario
from amb_ros.core.sensitivity.compliance import force_channel, force_plan, measure_compliance
from amb_ros.core.sensitivity.excitation import stepped_sine
from amb_ros.core.sensitivity.theory import compliance

NOISE = ('noise_position', 'noise_velocity', 'noise_current', 'quant_position', 'quant_current')
QUIET = [f'plant.{k}:=0.0' for k in NOISE]


@pytest.mark.parametrize('name, amplitude, band', [('ball_pid', 0.05, (1.0, 300.0)),
                                                   ('beam_pid', 0.5, (2.0, 500.0))])
def test_measured_compliance_is_the_linearized_sampled_loop(name, amplitude, band):
    scenario = Scenario.load(name).override(QUIET)  # noise-free: the machinery, line by line
    result = measure_compliance(scenario, 0, 'stepped_sine', band, amplitude)
    f = np.array(result['frequency_hz'])
    assert len(f) > 50 and not result['dropped_hz']
    theory = compliance(scenario, f, 0)
    assert np.max(np.abs(np.array(result['compliance_db'])
                         - 20.0 * np.log10(np.abs(theory)))) < 0.1
    phase = np.array(result['compliance_phase_deg']) - np.degrees(np.angle(theory))
    assert np.max(np.abs((phase + 180.0) % 360.0 - 180.0)) < 1.0
    # above the loop's bandwidth the bearing no longer acts: the rotor's mass line 1 / (M w^2)
    mass = make_plant(scenario.model(), scenario.rig('plant')).M[0, 0]
    top = np.abs(theory[-1]) * mass * (2.0 * np.pi * f[-1]) ** 2
    assert 0.7 < top < 1.4
    assert np.array(result['dynamic_stiffness'])[-1] > np.min(result['dynamic_stiffness'])


def test_force_channels_act_on_one_dof_and_plans_move_to_the_force():
    shaft = make_plant('shaft', {})  # forces act at the tool: they tilt the shaft too
    assert [force_channel(shaft, j)[0] for j in (2, 3)] == ['torque.y', 'torque.z']
    with pytest.raises(ValueError, match='acts on y0 alone'):
        force_channel(shaft, 0)
    disk = make_plant('disk', {})
    assert [force_channel(disk, j)[0] for j in range(disk.ndof)] == ['force.x', 'force.y']
    plan = stepped_sine(1000.0, (5.0, 50.0), 0.1)
    overrides, events = force_plan(plan, 'force.y')
    assert 'disturbance.kind:=sine' in overrides and 'disturbance.channel:=force.y' in overrides
    assert not any(o.startswith('disturbance.injection_amplitude') for o in overrides)
    assert events and all('injection' not in change for _, change in events)


def test_amb_sensitivity_compliance_prints_json_and_refuses_a_coupled_dof(tmp_path, capsys):
    import json
    from amb_ros.tools.cli import main
    assert main(['sensitivity', 'ball_pid', '--compliance', '--json', '--band', '2', '50',
                 '--out', str(tmp_path / 'c')]) == 0
    (result,) = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert result['dof'] == 'x' and result['channel'] == 'force.x'
    assert len(result['frequency_hz']) == len(result['compliance_db']) > 10
    assert (tmp_path / 'c' / 'compliance.json').exists()
    assert main(['sensitivity', 'shaft_pid', '--compliance', '--dof', 'y0']) == 2
    assert 'acts on y0 alone' in capsys.readouterr().err


def test_compliance_plot_page_with_the_theory(tmp_path, capsys):
    import json
    import matplotlib.image
    from amb_ros.tools.cli import main
    from amb_ros.tools.report import PAGE_PIXELS
    out = tmp_path / 'c'
    quiet = [w for k in QUIET for w in ('-p', k)]  # noise-free: the theory line by line
    assert main(['sensitivity', 'beam_pid', '--compliance', '--plot', '--json', '--band', '5',
                 '300', '--resolution', '59', '--amplitude', '0.5', '--out', str(out)]
                + quiet) == 0
    captured = capsys.readouterr()
    (result,) = [json.loads(line) for line in captured.out.splitlines()]
    assert len(result['theory_db']) == len(result['frequency_hz']) == 6
    assert result['theory_difference_db_max'] < 0.1
    assert f'plot: {out / "compliance.png"}' in captured.err
    image = matplotlib.image.imread(out / 'compliance.png')
    assert image.shape[:2] == (PAGE_PIXELS[1], PAGE_PIXELS[0])
    ink = image[..., :3].min(axis=2) < 0.5  # dark pixels: axes, text and the curves
    assert 0.005 < ink.mean() < 0.5
    # the analytic curve is drawn (dashed C0) beside the measured dots in the same colour
    blue = (np.abs(image[..., 0] - 0.12) < 0.08) & (np.abs(image[..., 2] - 0.71) < 0.1)
    assert blue.sum() > 500
