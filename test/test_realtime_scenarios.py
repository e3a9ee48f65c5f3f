"""
The realtime scenarios hold their rotor at the rates realtime reaches; the 10 kHz tunings do not.

"Holds": after the lift-off (the first 30 % of the run) the rotor never touches the backup
bearing, its error stays within half the travel between the reference and the stops, and the
amplifier is not pinned at its limit (a limit cycle at the stop would be).
"""

import numpy as np
import pytest

from amb_ros.core.scenario import Scenario
from amb_ros.core.simulation import simulate

DURATION = 3.0  # s: lift-off, settling, the load step at 2 s and its recovery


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


def test_the_10khz_beam_tuning_does_not_hold_at_500hz():
    assert holds('beam_pid', 10000.0)
    assert not holds('beam_pid', 500.0)
