"""A node's ``/diagnostics`` status and its measured loop rate."""

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


class Diagnostics:
    """
    Publish one node's ``/diagnostics`` status at 1 Hz.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.
    values : callable
        Returns ``(level, message, dict of key -> value)``.

    """

    def __init__(self, node, values):
        self.node = node
        self.values = values
        self.pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.timer = node.create_timer(1.0, self.publish)

    def publish(self):
        """Publish the present status."""
        level, message, values = self.values()
        status = DiagnosticStatus(level=bytes([level]), name=self.node.get_fully_qualified_name(),
                                  message=message, hardware_id='amb_ros',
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
