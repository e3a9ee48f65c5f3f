"""
Real-time scheduling of a node's process: ``SCHED_FIFO`` at ``realtime_priority``.

As ``ros2_control_node`` does with its ``thread_priority``: a loop that must keep its rate runs
on the FIFO scheduler, above every time-shared process. A FIFO thread is not preempted by
another of the same priority when that one wakes: a callback runs to its end, where the
time-sharing scheduler would switch to every reader a publish wakes. Every thread of the
process is moved, the middleware's receive threads included (they exist once the node is
built). ``0`` keeps the normal scheduler. Moving needs ``CAP_SYS_NICE`` (root) or an
``rtprio`` limit (``/etc/security/limits.conf``); without it the node says why, once, and runs
on as before. ROS-free but for the parameter's declaration.
"""

import os

PRIORITY_MAX = 99  # Linux SCHED_FIFO priorities are 1..99


def declare_priority(node):
    """Declare the read-only ``realtime_priority`` parameter of ``node``; return its value."""
    from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
    return node.declare_parameter('realtime_priority', 0, ParameterDescriptor(
        description='SCHED_FIFO priority of the node\'s process (0 = the normal scheduler; '
                    'needs CAP_SYS_NICE or an rtprio limit)', read_only=True,
        integer_range=[IntegerRange(from_value=0, to_value=PRIORITY_MAX, step=1)])).value


def apply_priority(priority, pid='self'):
    """
    Move every thread of process ``pid`` to ``SCHED_FIFO`` at ``priority``.

    Parameters
    ----------
    priority : int
        1..99; 0 leaves the process as it is.
    pid : int or str
        The process (``'self'``: this one).

    Returns
    -------
    str
        What the process runs on: ``'SCHED_FIFO <priority>'``, ``'normal'``, or
        ``'refused: <reason>'`` (the process keeps its scheduler).

    """
    priority = int(priority)
    if priority <= 0:
        return 'normal'
    try:
        threads = os.listdir(f'/proc/{pid}/task')
    except OSError as err:
        return f'refused: {err.strerror}'
    try:
        for tid in threads:
            try:
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))
            except ProcessLookupError:  # the thread ended meanwhile
                continue
    except PermissionError:
        return 'refused: not permitted (needs CAP_SYS_NICE or an rtprio limit)'
    except OSError as err:
        return f'refused: {err.strerror}'
    return f'SCHED_FIFO {priority}'
