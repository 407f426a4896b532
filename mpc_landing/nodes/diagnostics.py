"""Diagnostics of every node on the global ``/diagnostics`` (diagnostic_msgs/DiagnosticArray).

That topic is what ``diagnostic_aggregator`` and ``rqt_robot_monitor`` read. Each status is
named "<node name>: <what>" with hardware_id "mpc_landing"; its level follows
``core.flight.health`` (OK, WARN when inputs were skipped / rejected / a fallback happened
since the last report, ERROR when the node cannot do its job).
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from mpc_landing.core.flight.health import Report
from mpc_landing.nodes.qos import diagnostics_qos

TOPIC = "/diagnostics"
HARDWARE_ID = "mpc_landing"


def to_msg(node_name: str, report: Report) -> DiagnosticStatus:
    return DiagnosticStatus(
        level=bytes([int(report.level)]), name=f"{node_name}: {report.what}",
        message=report.message, hardware_id=HARDWARE_ID,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in report.values.items()])


class DiagnosticsPublisher:
    """Publishes a node's reports on ``/diagnostics``, stamped by the node's clock."""

    def __init__(self, node) -> None:
        self.node = node
        self.pub = node.create_publisher(DiagnosticArray, TOPIC, diagnostics_qos())

    def publish(self, reports: list[Report], stamp=None) -> DiagnosticArray:
        name = self.node.get_name()
        msg = DiagnosticArray(status=[to_msg(name, r) for r in reports])
        msg.header.stamp = self.node.get_clock().now().to_msg() if stamp is None else stamp
        self.pub.publish(msg)
        return msg
