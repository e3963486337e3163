"""
One status per node on ``/diagnostics``: level, reason and the node's counters.

Design note. A node reports its level and reason when they change; the status is published
every ``diagnostics_period`` seconds (steady clock), at once when the level rises, and other
changes at a bounded rate (:class:`Diagnostics`), so a flickering input costs no message per
sample and a fail-safe is visible without waiting for the period.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType

from mr_adaptive_control import topics as T

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}

#: Seconds between two /diagnostics publications caused by changes that are not a rise.
DIAGNOSTICS_MIN_GAP_S = 0.1


class Diagnostics:
    """
    One DiagnosticStatus per node on ``/diagnostics``: level, reason and counters.

    Published every ``period`` seconds (steady clock), and at once when the level rises above
    the one last published (a fail-safe is visible without waiting for the period). Other
    changes (a lower level, a new reason) are published at once only when the last
    publication is :data:`DIAGNOSTICS_MIN_GAP_S` old, else with the next period: a late
    input that flips a node between OK and WARN every few samples costs no message per flip
    (at 1 kHz such flips once cost more than the samples and made them later still).
    WARN and ERROR reasons are logged when the level changes, at most once a second each.
    ``counters`` (a callable returning a dict) is read at each publication, so counting costs
    nothing per sample.
    """

    def __init__(self, node, period, counters=None):
        self.node = node
        self.counters = counters
        self.pub = node.create_publisher(DiagnosticArray, T.DIAGNOSTICS.name,
                                         T.DIAGNOSTICS.qos)
        self.level = OK
        self.reason = 'starting'
        self.values = {}
        self._published_level = OK
        self._published_at = -math.inf
        self._timer = node.create_timer(period, self.publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def period(self):
        """Seconds between two periodic publications (settable: takes effect at once)."""
        return self._timer.timer_period_ns / 1e9

    @period.setter
    def period(self, seconds):
        self._timer.timer_period_ns = round(seconds * 1e9)

    def report(self, level, reason):
        """Set the level and reason; publish at once if the level rose (see the class)."""
        if level == self.level and reason == self.reason:
            return
        if level != self.level:
            if level == ERROR:
                self.node.get_logger().error(reason, throttle_duration_sec=1.0)
            elif level == WARN:
                self.node.get_logger().warning(reason, throttle_duration_sec=1.0)
        self.level = level
        self.reason = reason
        if (level > self._published_level
                or time.monotonic() - self._published_at >= DIAGNOSTICS_MIN_GAP_S):
            self.publish()

    def publish(self):
        """Publish the current status."""
        status = DiagnosticStatus(level=self.level, name=self.node.get_fully_qualified_name(),
                                  message=self.reason, hardware_id='mr_adaptive_control')
        values = dict(self.values)
        if self.counters is not None:
            values.update(self.counters())
        status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._published_level = self.level
        self._published_at = time.monotonic()
        try:
            self.pub.publish(msg)
        except Exception:  # noqa: B902 - the context may be shutting down
            pass
