"""Each metric against a synthetic signal with a known answer."""

import numpy as np
import pytest

from amb_ros.core.metrics import (loop_timing, net_flux_density, overshoot, reference_jump_index,
                                  rms, settling_time)


def test_settling_time_of_a_first_order_decay():
    tau = 0.05
    t = np.arange(0, 1, 1e-5)
    error = np.exp(-t / tau)
    assert settling_time(t, error) == pytest.approx(tau * np.log(50), abs=2e-5)


def test_settling_time_and_overshoot_of_a_second_order_step():
    zeta, wn = 0.3, 40.0
    t = np.arange(0, 2, 1e-5)
    wd = wn * np.sqrt(1 - zeta ** 2)
    phase = np.arccos(zeta)
    response = 1 - np.exp(-zeta * wn * t) / np.sqrt(1 - zeta ** 2) * np.sin(wd * t + phase)
    error = 1.0 - response
    assert overshoot(error) == pytest.approx(np.exp(-np.pi * zeta / np.sqrt(1 - zeta ** 2)),
                                             rel=1e-4)
    ts = settling_time(t, error)
    envelope_bound = -np.log(0.02 * np.sqrt(1 - zeta ** 2)) / (zeta * wn)
    assert 0.7 * envelope_bound < ts <= envelope_bound


def test_unsettled_and_zero_errors_have_no_settling_time():
    t = np.linspace(0, 1, 1001)
    assert settling_time(t, np.sin(20 * t) + 0.5) is None
    assert settling_time(t, np.zeros_like(t)) is None
    assert overshoot(np.zeros(5)) is None


def test_step_is_found_in_the_reference_but_not_in_a_smooth_decay():
    t = np.linspace(0, 1, 1001)
    ref = np.where(t >= 0.3, 1e-3, 0.0)
    assert reference_jump_index(ref, t) == 300
    assert reference_jump_index(0.5e-3 * np.exp(-t), t) == 0


def test_rms_of_a_sine():
    t = np.linspace(0, 1, 100001)[:-1]
    assert rms(3.0 * np.sin(2 * np.pi * 5 * t)) == pytest.approx(3.0 / np.sqrt(2), rel=1e-9)


def test_net_flux_density_of_pairs_and_single_coils():
    b = np.array([[0.3, -0.5, 0.2, 0.2, 0.7]])
    assert net_flux_density(b, [(0, 1), (2, 3)], [4])[0] == pytest.approx((0.8 + 0.4 + 0.7) / 3)


def test_loop_timing_counts_stale_steps_and_latency():
    period = 1_000_000
    sensors = np.arange(10) * period
    sensor_bag = sensors + 10_000
    volt_stamps = np.delete(sensors, 4)                      # sample 4 never answered
    volt_bag = volt_stamps + 210_000
    volt_bag[volt_stamps == 7 * period] += 2 * period         # sample 7 answered too late
    out = loop_timing(sensors, sensor_bag, volt_stamps, volt_bag)
    assert out['stale_steps'] == 2 and out['stale_fraction'] == pytest.approx(2 / 9)
    assert out['loop_latency_us_p50'] == pytest.approx(200.0)


def test_missing_samples_are_counted_from_the_stamps():
    from amb_ros.core.metrics import stamp_gaps
    stamps = np.arange(100) * 1000
    assert stamp_gaps(stamps) == 0
    assert stamp_gaps(np.delete(stamps, [10, 11, 50])) == 3


class Received:
    """The receive times of a topic in a bag (what ``achieved_rate_fraction`` reads)."""

    def __init__(self, bag_ns):
        self.bag_ns = bag_ns

    def __len__(self):
        return len(self.bag_ns)


def test_achieved_rate_is_the_receive_rate_over_the_set_rate_of_a_realtime_bag():
    from types import SimpleNamespace
    from amb_ros.core.metrics import achieved_rate_fraction
    sensors = Received(10**9 + np.arange(1001) * 1_250_000)  # one sample every 1.25 ms
    realtime = SimpleNamespace(custom={'timing': 'realtime', 'rate_hz': 1000.0})
    missing = {}
    assert achieved_rate_fraction(realtime, sensors, missing) == pytest.approx(0.8)
    assert not missing
    lockstep = SimpleNamespace(custom={'timing': 'lockstep', 'rate_hz': 1000.0})
    assert achieved_rate_fraction(lockstep, sensors, missing) is None
    assert 'realtime runs only' in missing['achieved_rate_fraction']


def test_recorder_dropped_is_read_from_the_recorders_last_status_in_the_bag():
    import json
    from types import SimpleNamespace
    from amb_ros.core.metrics import recorder_dropped

    def status(node, dropped):
        return json.dumps([{'name': 'recorder: loop', 'level': 0, 'message': 'recording',
                            'values': {'node': node, 'dropped': str(dropped)}}])

    data = SimpleNamespace(strings={'/diagnostics': [
        (1, status('/rig1/recorder', 0)), (2, status('/rig1/recorder', 7)),
        (3, json.dumps([{'name': 'plant: loop', 'level': 0, 'message': 'ok',
                         'values': {'node': '/rig1/plant'}}]))]})
    missing = {}
    assert recorder_dropped(data, missing) == 7 and not missing
    assert recorder_dropped(SimpleNamespace(strings={}), missing) is None
    assert 'no status of the recorder' in missing['recorder_dropped']
