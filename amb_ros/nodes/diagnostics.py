"""
A node's ``/diagnostics`` status, its measured loop rate, and its start-up summary line.

The status follows ``diagnostic_updater``: name ``<node name>: <task>`` (``plant: loop``),
``hardware_id`` the rig (``beam``), published once a second of wall time (a steady-clock
timer, so a node on sim time still reports while the rig's clock is stopped) and stamped with
the node's clock (the rig's time on sim time, so a bag lines it up with the samples).
"""

import time
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

#: Task of a node's one status (``diagnostic_updater``'s task name).
TASK = 'loop'


class Diagnostics:
    """
    Publish one node's ``/diagnostics`` status at 1 Hz of wall time.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    values : callable
        Returns ``(level, message, dict of key -> value)``.
    hardware_id : str, optional
        The hardware the status is about; the node's ``model`` parameter (the rig) if None and
        it has one, else the node's name.
    task : str
        Task name: the status is ``<node name>: <task>``.

    """

    def __init__(self, node, values, hardware_id=None, task=TASK):
        self.node = node
        self.values = values
        if hardware_id is None:
            hardware_id = (str(node.get_parameter('model').value)
                           if node.has_parameter('model') else node.get_name())
        self.hardware_id = hardware_id
        self.name = f'{node.get_name()}: {task}'
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.timer = node.create_timer(1.0, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self):
        """Publish the present status (the node's full name under ``node``, ``scheduler``)."""
        level, message, values = self.values()
        values = dict(values, node=self.node.get_fully_qualified_name(),
                      scheduler=getattr(self.node, 'scheduler', 'normal'))
        status = DiagnosticStatus(level=bytes([level]), name=self.name, message=message,
                                  hardware_id=self.hardware_id,
                                  values=[KeyValue(key=k, value=str(v))
                                          for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)


class RateMeter:
    """Measured loop rate over the last diagnostics period [Hz]."""

    def __init__(self):
        self.count = 0
        self.since = time.monotonic()

    def tick(self):
        """Count one loop iteration."""
        self.count += 1

    def rate(self):
        """Return the rate since the last call and restart."""
        now = time.monotonic()
        rate = self.count / max(now - self.since, 1e-9)
        self.count, self.since = 0, now
        return rate


class LatencyWindow:
    """
    The latest loop latencies and their percentiles [us].

    Parameters
    ----------
    size : int
        Latencies kept (the newest).

    """

    def __init__(self, size=10000):
        self.values = deque(maxlen=int(size))

    def add(self, ns):
        """Keep one latency [ns]."""
        self.values.append(ns)

    def percentiles(self, *q):
        """Return the ``q``-th percentiles of the kept latencies [us] (None each when empty)."""
        if not self.values:
            return [None] * len(q)
        found = np.percentile(np.fromiter(self.values, float, len(self.values)), q) * 1e-3
        return [round(float(v), 1) for v in found]


def startup_summary(node, **fields):
    """
    Log at info the one line that says what the node runs: ``started: rig beam, rate ...``.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    **fields
        What to say, in order (``rig='beam', rate_hz=10000.0, timing='lockstep', law='pid'``);
        ``rate_hz`` is shown as ``rate 10000 Hz``, a None value is left out, ``use_sim_time``
        is added (the clock the node follows).

    Returns
    -------
    str
        The line logged.

    """
    parts = []
    for key, value in fields.items():
        if value is None:
            continue
        if key == 'rate_hz':
            parts.append(f'rate {float(value):g} Hz')
        elif isinstance(value, (list, tuple)):
            parts.append(f'{key} [{", ".join(str(v) for v in value)}]')
        else:
            parts.append(f'{key} {value}')
    if getattr(node, 'clock_source', False):
        parts.append('clock wall time, the /clock source (use_sim_time:=true accepted)')
    elif node.has_parameter('use_sim_time'):
        sim = bool(node.get_parameter('use_sim_time').value)
        parts.append(f'clock {"sim time (/clock)" if sim else "wall time"}')
    line = f'started: {", ".join(parts)}'
    node.get_logger().info(line)
    return line
