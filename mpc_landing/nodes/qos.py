"""QoS profiles of the graph, in one place (docs/design.md, "Topics").

The 50 Hz pipeline is reliable, keep-last, shallow; mode and arm are reliable, transient
local, depth 1 (latched), so a node started late still learns the current mode. A reliable
subscriber does not match a best-effort publisher: external mocap drivers that publish
best effort need ``sensor_qos()`` on the bridge's subscription (parameter there).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

PIPELINE_DEPTH = 5


def pipeline_qos() -> QoSProfile:
    """Reliable, volatile, keep last 5: every 50 Hz pose/twist/reference/setpoint topic."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PIPELINE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> QoSProfile:
    """Reliable, transient local, depth 1: ``guidance/mode``, ``guidance/arm``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def sensor_qos() -> QoSProfile:
    """Best effort, keep last 5: for mocap drivers that publish best effort."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=PIPELINE_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def diagnostics_qos() -> QoSProfile:
    """Reliable, volatile, keep last 10: ``/diagnostics`` (diagnostic_updater's profile)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
