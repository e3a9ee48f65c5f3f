"""In-process delivery (``nodes.intraprocess``): order, turns, DDS copies taken once; no ROS."""

import pytest

from amb_ros.nodes import intraprocess
from amb_ros.nodes.intraprocess import Bus, LoopPublisher, Reader


class FakePublisher:
    """What ``LoopPublisher`` uses of an rclpy publisher, with ``matched`` DDS readers."""

    def __init__(self, topic, log, matched=0):
        self.topic_name = topic
        self.qos_profile = None
        self.matched = matched
        self.log = log

    def publish(self, data):
        self.log.append(('dds', self.topic_name, data))

    def get_subscription_count(self):
        return self.matched


class Executor:
    """What the bus uses of an executor: ``create_task``, here a list run by ``run``."""

    def __init__(self, bus):
        self.tasks = []
        bus.attach(self)

    def create_task(self, fn):
        self.tasks.append(fn)

    def run(self):
        """Run the tasks, and those they schedule, until none is left; return how many."""
        count = 0
        while self.tasks:
            self.tasks.pop(0)()
            count += 1
        return count


def reader_on(bus, topic, callback):
    """Register and return a reader of ``topic`` calling ``callback``."""
    reader = Reader(callback)
    bus.add(topic, reader)
    return reader


def test_a_chain_of_answers_runs_in_publish_order_and_never_nests():
    bus, log, depth = Bus(), [], [0]
    executor = Executor(bus)
    pubs = {t: LoopPublisher(FakePublisher(t, log), bus)
            for t in ('/sensors', '/flux', '/voltage')}

    def node(name, answer=None):
        def callback(data):
            depth[0] += 1
            log.append((name, depth[0], data))
            if answer is not None:
                pubs[answer].publish(data + b'>' + name.encode())
            depth[0] -= 1
        return callback

    reader_on(bus, '/sensors', node('estimator', '/flux'))
    reader_on(bus, '/sensors', node('recorder'))
    reader_on(bus, '/flux', node('controller', '/voltage'))
    reader_on(bus, '/voltage', node('plant'))
    pubs['/sensors'].publish(b's0')
    assert log == []  # a publish only queues: nothing runs inside the publisher's callback
    assert executor.run() == 1  # one turn
    assert log == [('estimator', 1, b's0'), ('recorder', 1, b's0'),
                   ('controller', 1, b's0>estimator'), ('plant', 1, b's0>estimator>controller')]
    assert not bus.queue and not bus.running


def test_what_a_callback_publishes_is_queued_whole_before_any_of_it_is_delivered():
    bus, got = Bus(), []
    executor = Executor(bus)
    pubs = {t: LoopPublisher(FakePublisher(t, []), bus) for t in ('/sensors', '/truth')}

    def plant(k):  # a sample's sensors, then its truth; the answer to k asks for k + 1
        pubs['/sensors'].publish(k)
        pubs['/truth'].publish(k)

    reader_on(bus, '/sensors', lambda k: (got.append(('sensors', k)), k < 3 and plant(k + 1)))
    reader_on(bus, '/truth', lambda k: got.append(('truth', k)))
    plant(0)
    executor.run()
    assert [k for topic, k in got if topic == 'truth'] == [0, 1, 2, 3]  # each topic in order
    assert got[:3] == [('sensors', 0), ('truth', 0), ('sensors', 1)]


def test_a_loop_that_never_ends_gives_the_executor_its_turns(monkeypatch):
    monkeypatch.setattr(intraprocess, 'TURN_S', -1.0)  # a turn ends after one delivery
    bus, log, scheduled = Bus(), [], []
    bus.schedule = scheduled.append
    pub = LoopPublisher(FakePublisher('/clock', log), bus)
    received = []

    def plant(data):  # a lockstep loop: each answer asks for the next sample
        received.append(data)
        if data < 5:
            pub.publish(data + 1)

    reader_on(bus, '/clock', plant)
    pub.publish(0)
    pub.publish(0)
    assert received == [] and scheduled == [bus.turn]  # one task, not one per message
    scheduled.pop()()
    assert received == [0] and scheduled == [bus.turn]  # the rest: the next turn
    while scheduled:
        scheduled.pop()()
    assert received == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5]  # in publish order
    assert not log  # no reader outside the process: nothing went to DDS


def test_dds_gets_the_message_first_when_a_reader_outside_matched_and_its_copy_is_taken_once():
    bus, log = Bus(), []
    executor = Executor(bus)
    dds = FakePublisher('/sensors', log, matched=3)  # two readers here, one outside
    pub = LoopPublisher(dds, bus)
    readers = [reader_on(bus, '/sensors', lambda data, n=n: log.append((n, data)))
               for n in ('controller', 'recorder')]
    pub.publish(b'k1')
    for reader in readers:  # the DDS copy may come before the direct delivery: dropped
        reader.from_dds(b'k1')
    executor.run()
    assert log == [('dds', '/sensors', b'k1'), ('controller', b'k1'), ('recorder', b'k1')]
    assert [r.dropped for r in readers] == [1, 1]
    readers[0].from_dds(b'k1')  # the same bytes from outside (a resend): taken
    readers[0].from_dds(b'k2')  # a message from outside the process: taken
    assert log[3:] == [('controller', b'k1'), ('controller', b'k2')]


def test_no_reader_outside_means_no_dds_message_and_no_token():
    bus, log = Bus(), []
    executor = Executor(bus)
    pub = LoopPublisher(FakePublisher('/flux', log, matched=1), bus)
    reader = reader_on(bus, '/flux', lambda data: log.append(('controller', data)))
    pub.publish(b'f')
    executor.run()
    assert log == [('controller', b'f')] and not reader.tokens


def test_a_publisher_without_readers_here_goes_through_dds_only():
    bus, log = Bus(), []
    LoopPublisher(FakePublisher('/voltage', log, matched=1), bus).publish(b'v')
    assert log == [('dds', '/voltage', b'v')] and not bus.queue


def test_tokens_of_copies_that_never_come_are_bounded():
    bus = Bus()
    pub = LoopPublisher(FakePublisher('/sensors', [], matched=2), bus)
    reader = reader_on(bus, '/sensors', lambda data: None)
    for k in range(3 * intraprocess.TOKENS):
        pub.publish(k.to_bytes(4, 'little'))
    assert len(reader.tokens) == intraprocess.TOKENS


def test_a_callback_that_raises_leaves_the_bus_idle_and_the_rest_for_a_later_turn():
    bus, got, scheduled = Bus(), [], []
    bus.schedule = scheduled.append
    pub = LoopPublisher(FakePublisher('/sensors', [], matched=0), bus)

    def broken(data):
        raise RuntimeError('law failed')

    reader_on(bus, '/sensors', broken)
    reader_on(bus, '/sensors', got.append)
    pub.publish(b'x')
    with pytest.raises(RuntimeError):
        scheduled.pop()()
    assert not bus.running and scheduled == [bus.turn]
    scheduled.pop()()
    assert got == [b'x']


def test_a_reader_removed_during_a_turn_gets_nothing_more():
    bus, got = Bus(), []
    executor = Executor(bus)
    pub = LoopPublisher(FakePublisher('/voltage', [], matched=0), bus)
    late = Reader(lambda data: got.append(('late', data)))

    def first(data):
        got.append(('first', data))
        bus.remove('/voltage', late)

    reader_on(bus, '/voltage', first)
    bus.add('/voltage', late)
    pub.publish(b'v')
    executor.run()
    assert got == [('first', b'v')] and bus.readers_of('/voltage') == pub.readers


def test_the_end_of_a_run_delivers_what_is_queued_without_the_executor():
    bus, got = Bus(), []
    pub = LoopPublisher(FakePublisher('/sensors', [], matched=0), bus)
    reader_on(bus, '/sensors', lambda k: (got.append(k), k < 3 and pub.publish(k + 1)))
    pub.publish(0)  # not attached: no executor runs a turn
    assert got == []
    bus.flush()
    assert got == [0, 1, 2, 3] and not bus.queue


def test_a_kept_count_of_matched_readers_decides_without_asking_the_publisher():
    bus, log = Bus(), []
    executor = Executor(bus)
    dds = FakePublisher('/sensors', log, matched=1)
    pub = LoopPublisher(dds, bus)
    reader_on(bus, '/sensors', lambda data: None)
    pub.on_matched(type('Info', (), {'current_count': 2})())  # a reader outside matched
    dds.matched = 0  # what asking would say now: not asked
    pub.publish(b'k')
    executor.run()
    assert log == [('dds', '/sensors', b'k')]
