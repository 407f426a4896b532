"""The Jazzy ``main`` shared by every node of the package, and its start-up checks.

Before rclpy parses the command line, :func:`check_ros_args` reads every ``--params-file``
the way the nodes will (``core/flight/params_file.py``): a missing, unreadable, unparsable
or empty file, a block without ``ros__parameters`` or a block naming no node of this
package (a misspelt ``guidanc:``) is one line naming the file and the block, exit code 2,
instead of an rcl traceback or a file silently applying to nobody. Unknown keys and bad
values inside a block that does apply are the node's to refuse (``nodes/params.py``).
"""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.params_file import PACKAGE_NODES, read_params_file
from mpc_landing.nodes.params import StartupError

#: ``--ros-args`` flags that take a value (rcl's arguments.c).
_WITH_VALUE = ("-r", "--remap", "-p", "--param", "--params-file", "-e", "--enclave",
               "--log-level", "--log-config-file", "--log-file-name")


def ros_args(argv) -> tuple[list[str], list[str]]:
    """``(params files, -p overrides)`` given in the ``--ros-args`` sections of ``argv``."""
    files, params = [], []
    inside = False
    tokens = iter(argv)
    for tok in tokens:
        if tok == "--ros-args":
            inside = True
        elif tok == "--":
            inside = False
        elif inside and tok in _WITH_VALUE:
            value = next(tokens, None)
            if value is None:
                break
            if tok == "--params-file":
                files.append(value)
            elif tok in ("-p", "--param"):
                params.append(value)
    return files, params


def check_ros_args(argv) -> None:
    """StartupError naming the file (or override) for what :mod:`runtime` refuses up front."""
    files, params = ros_args(argv)
    for path in files:
        try:
            read_params_file(path)
        except ConfigError as exc:
            raise StartupError(f"params file {exc}") from None
    for item in params:
        name, sep, _ = item.partition(":=")
        if not sep:
            raise StartupError(f"-p {item}: expected name:=value")
        if ":" in name:   # node:name:=value sets one node's parameter
            node = name.split(":", 1)[0].strip("/").split("/")[-1]
            if node not in PACKAGE_NODES and node not in ("*", "**"):
                raise StartupError(f"-p {item}: '{node}' is no node of this package "
                                   f"({', '.join(PACKAGE_NODES)})")


def _fatal(name: str, text: str) -> None:
    rclpy.logging.get_logger(name).fatal(text)


def init(name: str, args=None) -> bool:
    """``rclpy.init(args)`` after :func:`check_ros_args`; False (reported) if either refuses."""
    try:
        check_ros_args(sys.argv if args is None else args)
        rclpy.init(args=args)
    except StartupError as exc:
        _fatal(name, str(exc))
        return False
    except _rclpy.RCLError as exc:
        # What rcl refuses beyond the checks above: its message, first line only.
        _fatal(name, f"command line refused by rcl: {str(exc).splitlines()[0]}")
        return False
    return True


def run_node(node_cls, args=None) -> int:
    """The Jazzy main for any of the package's nodes; returns the process exit code."""
    name = getattr(node_cls, "NODE_NAME", node_cls.__name__)
    if not init(name, args):
        return 2
    node = None
    try:
        node = node_cls()
        rclpy.spin(node)
    except StartupError as exc:
        # Bad parameters: refuse to start, naming the parameter.
        _fatal(name, str(exc))
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
