"""``mpc-landing params``: params files and ``docs/parameters.md`` from the declarations.

Each node's parameters are declared once, on its root config class (:data:`NODES`). From
those declarations this module renders

- a params file: every parameter of the node, each line ``key: value  # [unit]
  description; allowed range``; the values are the file's own (or the defaults for a
  template), full-line comments above a key (tuning notes: why a shipped value differs
  from the default) and the comment lines heading the file are kept;
- ``docs/parameters.md``: one table per node.

``--write`` regenerates the shipped ``config/*.yaml`` and the docs; ``--check`` exits 1 if
any of them differs from what the declarations give (the test suite runs it), so comments,
keys and docs cannot drift from the code.
"""

from __future__ import annotations

import json
import math
import pathlib
import re
import sys
from typing import Any

import yaml

from mpc_landing.core.flight import node_params
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.params_file import PACKAGE_NODES, flatten, load_node_params
from mpc_landing.core.flight.schema import Entry, sections, specs, walk
from mpc_landing.core.sim.sih_params import SihBridgeParams
from mpc_landing.core.sim.sim_plant_params import SimPlantParams
from mpc_landing.io.bag.node_params import RecorderParams, ReplayerParams

#: Node name -> its root config class (every parameter of the node).
NODES = {
    "mocap_bridge": node_params.MocapBridgeParams,
    "target_estimator": node_params.TargetEstimatorParams,
    "guidance": node_params.GuidanceParams,
    "mpc_controller": node_params.MpcControllerParams,
    "px4_bridge": node_params.Px4BridgeParams,
    "sim_plant": SimPlantParams,
    "recorder": RecorderParams,
    "replayer": ReplayerParams,
    "sih_bridge": SihBridgeParams,
}
assert tuple(NODES) == PACKAGE_NODES

#: Shipped params files (under config/) -> the node they configure.
SHIPPED = {
    "mocap_bridge.yaml": "mocap_bridge",
    "target_estimator.yaml": "target_estimator",
    "guidance.yaml": "guidance",
    "mpc_controller.yaml": "mpc_controller",
    "mpc_controller_paper.yaml": "mpc_controller",
    "px4_bridge.yaml": "px4_bridge",
    "sim_plant.yaml": "sim_plant",
    "sih_bridge.yaml": "sih_bridge",
}

DOCS = "docs/parameters.md"

#: Comments line up at this column when the key and value leave room.
_COMMENT_COLUMN = 36


# --- values --------------------------------------------------------------------------------

def _float(v: float) -> str:
    text = repr(float(v))
    if "e" in text and "." not in text.split("e")[0]:
        mant, exp = text.split("e")
        text = f"{mant}.0e{exp}"       # YAML 1.1 (PyYAML) reads 1e-06 as a string
    return text


def _scalar_str(s: str) -> str:
    if s and re.fullmatch(r"[A-Za-z0-9_./\-]+", s) and yaml.safe_load(s) == s:
        return s
    return json.dumps(s)


def format_value(value: Any, kind: str) -> str:
    """``value`` as YAML that reads back as the same ROS type."""
    if kind == "bool":
        return "true" if value else "false"
    if kind == "int":
        return str(int(value))
    if kind == "float":
        return _float(value)
    if kind == "str":
        return _scalar_str(value)
    if kind == "floats":
        return "[" + ", ".join(_float(v) for v in value) + "]"
    if kind == "strs":
        return "[" + ", ".join(json.dumps(str(v)) for v in value) + "]"
    raise ValueError(f"unknown kind {kind!r}")


def comment(entry: Entry) -> str:
    """The trailing comment of a key: ``[unit] description; allowed``."""
    spec = entry.spec
    text = f"[{spec.unit}] {spec.description}" if spec.unit else spec.description
    extra = spec.constraint_text()
    if not spec.read_only:
        extra = "; ".join(x for x in (extra, "live (ros2 param set)") if x)
    return f"{text}; {extra}" if extra else text


# --- notes kept from an existing file -------------------------------------------------------

_KEY = re.compile(r"^(\s*)([^\s#:][^:#]*?):(\s|$)")


def read_layout(text: str) -> tuple[list[str], str | None, dict[str, list[str]]]:
    """``(header comment lines, block name, {dotted key: note lines})`` of a params file.

    Notes are the full-line comments right above a key, kept as written (unindented).
    """
    header: list[str] = []
    block = None
    notes: dict[str, list[str]] = {}
    pending: list[str] = []
    stack: list[tuple[int, str]] = []
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("#"):
            (pending if block is not None else header).append(stripped)
            continue
        if not stripped:
            if block is None and header:
                header.append("")
            continue
        m = _KEY.match(line)
        if not m:
            continue
        indent, key = len(m.group(1)), m.group(2).strip().strip("'\"")
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, key))
        if block is None:
            block = key
            continue
        path = [k for _, k in stack[1:]]
        if path and path[0] == "ros__parameters":
            path = path[1:]
        if path and pending:
            notes[".".join(path)] = pending
        pending = []
    while header and header[-1] == "":
        header.pop()
    return header, block, notes


# --- params files ---------------------------------------------------------------------------

def _lines(cls: type, values: dict[str, Any], notes: dict[str, list[str]], prefix: str,
           indent: int) -> list[str]:
    declared = dict(specs(cls))
    subs = sections(cls)
    out: list[str] = []
    pad = " " * indent
    for name in cls.__dataclass_fields__:
        key = prefix + name
        out.extend(pad + n for n in notes.get(key, []))
        if name in declared:
            entry = Entry(key, declared[name], None)
            text = f"{pad}{name}: {format_value(values[key], entry.spec.kind)}"
            out.append(f"{text.ljust(max(_COMMENT_COLUMN, len(text) + 2))}# {comment(entry)}")
        elif name in subs:
            out.append(f"{pad}{name}:")
            out.extend(_lines(subs[name], values, notes, f"{key}.", indent + 2))
    return out


def render_params_file(node: str, values: dict[str, Any] | None = None,
                       notes: dict[str, list[str]] | None = None,
                       header: list[str] | None = None, block: str | None = None) -> str:
    """The params file of ``node``: ``values`` (flat, dotted; missing ones default)."""
    root = NODES[node]
    full = {e.name: e.default for e in walk(root)}
    full.update(values or {})
    if header is None:
        doc = (root.__doc__ or node).strip().splitlines()[0].replace("``", "")
        header = [f"# {doc}",
                  "# Written by `mpc-landing params`: every parameter with its unit, meaning and",
                  f"# allowed range. Use: ros2 run mpc_landing {node} --ros-args --params-file "
                  f"<this>"]
    # "/**/<node>": the block applies under any namespace (mpc-landing run --namespace).
    key = block or f"/**/{node}"
    lines = [*header, f"{key}:", "  ros__parameters:"]
    lines += _lines(root, full, notes or {}, "", 4)
    return "\n".join(lines) + "\n"


def regenerate(path: str | pathlib.Path, node: str) -> str:
    """The shipped params file ``path`` as the declarations write it: its values (checked
    whole), its header and notes, every key with its comment."""
    path = pathlib.Path(path)
    text = path.read_text()
    header, block, notes = read_layout(text)
    load_node_params(path, NODES[node], node)       # every key known, every value valid
    data = yaml.safe_load(text)
    values = flatten(data[block]["ros__parameters"])
    return render_params_file(node, values, notes, header, block)


# --- docs -----------------------------------------------------------------------------------

_TYPES = {"bool": "bool", "int": "int", "float": "float", "str": "string",
          "floats": "float[]", "strs": "string[]"}

DOCS_INTRO = """\
# Parameters

Every parameter of every node, generated by `mpc-landing params --write` from the
declarations in the code; do not edit by hand (the test suite fails when this file, or a
shipped `config/*.yaml`, differs from what the declarations give).

- Units are SI, angles in radians, except where the key ends in `_deg` (degrees). A frame
  after the unit (`m; map`) says which frame a position is in.
- Allowed: `[a, b]` is closed, `(a, b]` excludes `a`. Lists give their length and the range
  of every element. The range is in each parameter's ROS descriptor
  (`ros2 param describe <node> <name>`); rclpy refuses an out-of-range value when the node
  declares it, and the node's core refuses what a descriptor cannot say (an open end, a list
  element, a rule between parameters), so a bad value stops the node at start-up with a
  message naming the parameter (exit code 2).
- Every parameter is read-only (fixed once the node runs) unless it says *live*.
- Unknown input is refused, never ignored: a key the node does not declare (in its own
  block or in a wildcard block such as `/**` that applies to it), a params-file block that
  names no node of this package, a `-p` override of an undeclared name, a quoted number, an
  integer where a float is expected (ROS parameters are typed: write `2.0`), an empty,
  missing or unparsable params file.
- Params files keep the ROS 2 layout `<node>:` / `ros__parameters:`; the shipped ones are in
  `config/`, and `mpc-landing params <node>` prints a complete one with the defaults.

Adding a parameter: declare it once, as a field of the node's root class (node level; see
the list below) or of the core class of its section:

```python
    descent_speed: float = param(0.7, "m/s", "descent speed [PX4 MPC_LAND_SPEED = 0.7]",
                                 "(0, 3]")
```

(a rule between fields goes in that class's `__post_init__`, after `validate(self)`); then
run `mpc-landing params --write` to add it to the shipped params files and to this page.
"""


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _value_cell(value: Any, kind: str) -> str:
    if kind in ("floats", "strs") and not value:
        return "`[]`"
    return f"`{format_value(value, kind)}`"


def render_docs(root: pathlib.Path | None = None) -> str:
    """``docs/parameters.md``, with the shipped values of source tree ``root``."""
    root_dir = source_root() if root is None else root
    out = [DOCS_INTRO]
    shipped_by_node: dict[str, list[str]] = {}
    for filename, node in SHIPPED.items():
        shipped_by_node.setdefault(node, []).append(filename)
    for node, root in NODES.items():
        files = shipped_by_node.get(node, [])
        shipped = {}
        if files:
            cfg = load_node_params(root_dir / "config" / files[0], root, node)
            shipped = _flat_values(cfg)
        doc = " ".join((root.__doc__ or "").split()).replace("``", "`")
        out.append(f"## {node}\n")
        where = f"`{root.__module__}.{root.__qualname__}`"
        files_text = ", ".join(f"`config/{f}`" for f in files) or "none"
        out.append(f"{doc} Declared by {where}; shipped params files: {files_text}.\n")
        head = "| parameter | type | unit | allowed | default |"
        rule = "|---|---|---|---|---|"
        if files:
            head += f" `{files[0]}` |"
            rule += "---|"
        out += [head + " description |", rule + "---|"]
        for e in walk(root):
            kind = e.spec.kind
            typ = _TYPES[kind] + ("" if e.spec.read_only else ", live")
            row = [f"`{e.name}`", typ, e.spec.unit, _cell(e.spec.constraint_text()),
                   _value_cell(e.default, kind)]
            if files:
                v = shipped[e.name]
                row.append("" if _same(v, e.default) else _value_cell(v, kind))
            row.append(_cell(e.spec.description))
            out.append("| " + " | ".join(row) + " |")
        out.append("")
    return "\n".join(out)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return list(a) == list(b)
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def _flat_values(obj: Any, prefix: str = "") -> dict[str, Any]:
    out = {}
    declared = dict(specs(type(obj)))
    subs = sections(type(obj))
    for name in type(obj).__dataclass_fields__:
        if name in declared:
            out[prefix + name] = getattr(obj, name)
        elif name in subs:
            out.update(_flat_values(getattr(obj, name), f"{prefix}{name}."))
    return out


# --- the command ----------------------------------------------------------------------------

def generated(root: pathlib.Path) -> dict[pathlib.Path, str]:
    """``{path: text}`` of every generated file under source tree ``root``."""
    out = {root / "config" / f: regenerate(root / "config" / f, node)
           for f, node in SHIPPED.items()}
    out[root / DOCS] = render_docs(root)
    return out


def source_root() -> pathlib.Path:
    """The source tree whose ``config/`` and ``docs/`` ``--write`` / ``--check`` handle."""
    return pathlib.Path(__file__).resolve().parents[2]


def cli_main(args) -> int:
    if args.node:
        if args.write or args.check:
            raise ConfigError("params: give a node name or --write/--check, not both")
        if args.node not in NODES:
            raise ConfigError(f"params: no node {args.node!r} (nodes: {', '.join(NODES)})")
        sys.stdout.write(render_params_file(args.node))
        return 0
    root = source_root()
    if (args.write or args.check) and not (root / "docs").is_dir():
        raise ConfigError(f"params: --write and --check need the source tree (config/ and "
                          f"docs/), not an install ({root})")
    stale = []
    for path, text in generated(root).items():
        old = path.read_text() if path.is_file() else None
        if old == text:
            continue
        stale.append(path)
        if args.write:
            path.write_text(text)
            print(f"wrote {path}")
    if args.check and stale:
        print("out of date (run `mpc-landing params --write`): "
              + ", ".join(str(p) for p in stale), file=sys.stderr)
        return 1
    if not args.write and not args.check:
        for node in NODES:
            print(node)
    return 0
