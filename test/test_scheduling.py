"""
``realtime_priority``: every thread of a process moved to SCHED_FIFO, or a refusal that says why.

The process moved is a child ``sleep`` (never the test process itself); on a machine that does
not permit SCHED_FIFO the refusal is checked instead, and the child stays as it was.
"""

import os
import subprocess

import pytest

from amb_ros.nodes import scheduling
from amb_ros.nodes.scheduling import apply_priority


@pytest.fixture
def child():
    """Start the process to move: a child ``sleep``, never the test process itself."""
    process = subprocess.Popen(['sleep', '30'])
    yield process.pid
    process.kill()
    process.wait()


def policies(pid):
    return {os.sched_getscheduler(int(t)) for t in os.listdir(f'/proc/{pid}/task')}


def test_priority_zero_leaves_the_scheduler_alone(child):
    assert apply_priority(0, child) == 'normal'
    assert policies(child) == {os.SCHED_OTHER}


def test_every_thread_moves_to_fifo_or_the_refusal_says_why(child):
    said = apply_priority(7, child)
    if said.startswith('refused'):
        assert 'CAP_SYS_NICE' in said
        assert policies(child) == {os.SCHED_OTHER}
    else:
        assert said == 'SCHED_FIFO 7'
        assert policies(child) == {os.SCHED_FIFO}
        assert {os.sched_getparam(int(t)).sched_priority
                for t in os.listdir(f'/proc/{child}/task')} == {7}


def test_a_refused_move_is_said_not_raised(child, monkeypatch):
    def refuse(*_):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(scheduling.os, 'sched_setscheduler', refuse)
    said = apply_priority(50, child)
    assert said.startswith('refused: not permitted')
    assert policies(child) == {os.SCHED_OTHER}


def test_a_process_that_is_gone_is_a_refusal():
    process = subprocess.Popen(['true'])
    process.wait()
    assert apply_priority(50, process.pid).startswith('refused: ')
