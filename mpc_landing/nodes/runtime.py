"""The Jazzy ``main`` shared by every node of the package."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException

from mpc_landing.nodes.params import StartupError


def run_node(node_cls, args=None) -> int:
    """The Jazzy main for any of the package's nodes; returns the process exit code."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_cls()
        rclpy.spin(node)
    except StartupError as exc:
        # Bad parameters: refuse to start, naming the parameter (DESIGN §8).
        rclpy.logging.get_logger(getattr(node_cls, "NODE_NAME", node_cls.__name__)).fatal(str(exc))
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
