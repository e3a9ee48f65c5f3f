"""
The realtime scenarios hold their rotor at the rates realtime reaches; the 10 kHz tunings do not.

The rigs whose PID needs a faster loop (the disk and zero-bias 1 kHz, the shaft 2 kHz) have a
variant tuned at that rate; every realtime variant's linearized loop lies in ISO 14839-3 zone
A or B.

"Holds": after the lift-off (the first 30 % of the run) the rotor never touches the backup
bearing, its error stays within half the travel between the reference and the stops, and the
amplifier is not pinned at its limit (a limit cycle at the stop would be).
"""

import numpy as np
import pytest

from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import simulate

DURATION = 3.0  # s: lift-off, settling, the load step at 2 s and its recovery
#: The scenarios tuned for a realtime network.
REALTIME = ('beam_pid_1khz', 'ball_pid_1khz', 'disk_pid_1khz', 'zero_bias_pid_1khz',
            'shaft_pid_2khz')


def holds(name, rate_hz):
    """Tell whether scenario ``name`` run at ``rate_hz`` [Hz] holds its rotor (see above)."""
    scenario = Scenario.load(name).override([f'/**.rate_hz:={rate_hz}',
                                             'disturbance.start_time:=2.0'])
    rec = simulate(scenario, DURATION)
    plant = rec.plant
    tail = slice(int(0.3 * len(rec['q'])), None)
    q, ref = rec['q'][tail], rec['reference'][tail]
    if not np.all(np.isfinite(q)):
        return False
    travel = float(np.min(plant.gaps(ref[-1]) - plant.gap_min))
    error = np.max(np.abs(q - ref) * np.max(np.abs(plant.J), axis=0))
    v_max = float(scenario.plant_options().v_max)
    pinned = np.mean(np.abs(rec['voltage'][tail]) >= 0.999 * v_max) if v_max > 0 else 0.0
    return not np.any(rec['touchdown'][tail]) and error < 0.5 * travel and pinned < 0.05


@pytest.mark.parametrize('name', ['beam_pid_1khz', 'ball_pid_1khz'])
@pytest.mark.parametrize('rate_hz', [500.0, 1000.0, 2000.0])
def test_realtime_variant_holds_from_half_to_twice_its_rate(name, rate_hz):
    assert holds(name, rate_hz)


@pytest.mark.parametrize('name, rate_hz', [('disk_pid_1khz', 1000.0),
                                           ('zero_bias_pid_1khz', 1000.0),
                                           ('shaft_pid_2khz', 2000.0)])
def test_the_fast_rigs_realtime_variants_hold_at_their_rate(name, rate_hz):
    assert Scenario.load(name).rate_hz() == rate_hz
    assert holds(name, rate_hz)


@pytest.mark.parametrize('name', REALTIME)
def test_every_realtime_variant_is_in_zone_a_or_b(name):
    from amb_ros.tools.sweep.point import sensitivity_columns
    columns = sensitivity_columns(Scenario.load(name))
    zones = {key: value for key, value in columns.items() if key.endswith('.zone')}
    assert zones and set(zones.values()) <= {'A', 'B'}, columns


def test_the_10khz_beam_tuning_does_not_hold_at_500hz():
    assert holds('beam_pid', 10000.0)
    assert not holds('beam_pid', 500.0)
