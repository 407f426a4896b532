"""ROS 2 params files read without ROS: layout, node blocks, strict values.

A params file is ``<node>: {ros__parameters: {...}}`` blocks. A block's name is a node
name, absolute or relative (``guidance`` = ``/guidance``), with rcl's wildcards: ``*``
stands for one name token, ``**`` for any number (``/**/guidance`` is the guidance node in
any namespace, ``/**`` every node). The ROS-free loaders (the MPC settings of
``mpc-landing mission --mpc-config``, the mission's shipped blocks) and the nodes' start-up
check (``nodes/runtime.py``) read files through here, so a file is refused the same way by
both: one line naming the file and the key.
"""

from __future__ import annotations

import pathlib
import re
from typing import Any, Mapping

from mpc_landing.core.flight.config import ConfigError, from_mapping, load_yaml
from mpc_landing.core.flight.schema import walk

#: The package's node names: a block naming none of them is a misspelling.
PACKAGE_NODES = ("mocap_bridge", "target_estimator", "guidance", "mpc_controller",
                 "px4_bridge", "sim_plant", "recorder", "replayer", "sih_bridge")

_TOKEN = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*|\*|\*\*)$")


def _tokens(name: str) -> list[str]:
    return [t for t in name.strip("/").split("/") if t]


def block_applies(block: str, node_fqn: str) -> bool:
    """Whether params-file block ``block`` sets the node ``node_fqn`` (``/ns/name``)."""
    want, have = _tokens(block), _tokens(node_fqn)

    def match(i: int, j: int) -> bool:
        if i == len(want):
            return j == len(have)
        if want[i] == "**":
            return any(match(i + 1, k) for k in range(j, len(have) + 1))
        return j < len(have) and want[i] in ("*", have[j]) and match(i + 1, j + 1)

    return match(0, 0)


def read_params_file(path: str | pathlib.Path) -> dict[str, dict]:
    """``{block name: its ros__parameters}`` of a params file, its layout checked.

    ConfigError naming the file for a missing, unreadable, unparsable or empty file, a
    block without ``ros__parameters``, and a block naming no node of this package.
    """
    data = load_yaml(path)
    if not data:
        raise ConfigError(f"{path}: empty params file (expected <node>: ros__parameters: ...)")
    blocks = {}
    for block, body in data.items():
        tokens = _tokens(str(block))
        if not isinstance(block, str) or not tokens or not all(_TOKEN.match(t) for t in tokens):
            raise ConfigError(f"{path}: {block!r}: not a node name")
        if tokens[-1] not in ("*", "**") and tokens[-1] not in PACKAGE_NODES:
            raise ConfigError(f"{path}: {block}: unknown node block (this package's nodes: "
                              f"{', '.join(PACKAGE_NODES)})")
        if (not isinstance(body, Mapping) or list(body) != ["ros__parameters"]
                or not isinstance(body["ros__parameters"], Mapping)):
            keys = list(body) if isinstance(body, Mapping) else body
            raise ConfigError(f"{path}: {block}: expected only 'ros__parameters:' with a "
                              f"mapping under it, got {keys!r}")
        blocks[block] = dict(body["ros__parameters"])
    return blocks


def flatten(mapping: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"mpc": {"observer": {"enabled": x}}}`` -> ``{"mpc.observer.enabled": x}``."""
    out: dict[str, Any] = {}
    for key, value in mapping.items():
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def nested(values: Mapping[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`flatten`."""
    out: dict[str, Any] = {}
    for name, value in values.items():
        *parts, last = name.split(".")
        cur = out
        for p in parts:
            cur = cur.setdefault(p, {})
        cur[last] = value
    return out


def check_ros_types(values: Mapping[str, Any], root_cls: type) -> None:
    """Refuse what a node would refuse for its type: an integer for a float (ROS parameters
    are typed: ``2`` is an integer, ``2.0`` a double), also inside a list."""
    kinds = {e.name: e.spec.kind for e in walk(root_cls)}
    for name, value in values.items():
        kind = kinds.get(name)
        items = value if kind == "floats" and isinstance(value, (list, tuple)) else [value]
        if kind in ("float", "floats"):
            for v in items:
                if isinstance(v, int) and not isinstance(v, bool):
                    raise ConfigError(f"{name}: expected a float, got {v!r} (a ROS parameter "
                                      f"is typed: write {float(v)!r})")


def node_values(path: str | pathlib.Path, node_fqn: str) -> dict[str, Any]:
    """The flat ``{name: value}`` the file gives node ``node_fqn``, blocks merged in order.

    ConfigError if no block of the file applies to that node.
    """
    blocks = read_params_file(path)
    values: dict[str, Any] = {}
    applied = False
    for block, params in blocks.items():
        if block_applies(block, node_fqn):
            applied = True
            values.update(flatten(params))
    if not applied:
        raise ConfigError(f"{path}: no block for node {node_fqn} (blocks: {', '.join(blocks)})")
    return values


def load_node_params(path: str | pathlib.Path, root_cls: type, node: str,
                     namespace: str = "/"):
    """Node ``node``'s parameters from a params file as its root config class ``root_cls``
    (see ``core/flight/node_params.py``): every key known, every value of its type and in
    range, or ConfigError naming the file and the key."""
    fqn = "/" + "/".join(_tokens(namespace) + [node])
    try:
        values = node_values(path, fqn)
        check_ros_types(values, root_cls)
        return from_mapping(root_cls, nested(values))
    except ConfigError as exc:
        text = str(exc)
        raise ConfigError(text if text.startswith(str(path)) else f"{path}: {text}") from None
