"""
The bench's transport floor carries what the network carries: every loop topic, one message each.

``amb bench`` states the network's speed as a fraction of this floor; the ratio means something
only while the floor moves the network's messages (its topics, per sample) with no work.
"""

import pytest

from rosnet import isolate
from amb_ros.core.bag import topics as T
from amb_ros.tools import transport_floor

isolate()
SAMPLES = 300


@pytest.mark.network
def test_the_lockstep_floor_records_every_loop_topic_once_per_sample():
    result = transport_floor.run('lockstep', samples=SAMPLES)
    loop = {T.bag_topic(t) for t, ty in T.LOOP_TOPICS.items()
            if t not in (T.ACTIVE_LAW, '/diagnostics')} | {'/clock'}
    assert set(result['recorded']) == loop
    ahead = {T.bag_topic(T.DISTURBANCE), T.bag_topic(T.SENSOR_INJECTION)}
    for topic, count in result['recorded'].items():
        if topic in ahead:  # sent up to LEAD samples ahead of the plant
            assert SAMPLES <= count <= SAMPLES + transport_floor.LEAD, topic
        else:
            assert count == SAMPLES, topic
    assert result['rate'] > 0.0
    assert set(result['cpu_us']) == set(transport_floor.ROLES)
