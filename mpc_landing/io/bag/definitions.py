"""Message definitions for MCAP schemas: the ``ros2msg`` text of a type and its dependencies.

The ``.msg`` files come from ``<prefix>/share/<pkg>/msg/`` of every prefix on
``AMENT_PREFIX_PATH`` and of this interpreter's prefix (where the ROS wheels install them);
dependencies are appended DFS in sorted order, as rosbag2's ``LocalMessageDefinitionSource`` does.
"""

from __future__ import annotations

import functools
import os
import pathlib
import re
import sys
from dataclasses import dataclass

from mpc_landing.io.bag.metadata import DELIMITER, BagError

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
               "int32", "uint32", "int64", "uint64", "string", "wstring"}


# rosbag2's field-type pattern: the first word of a line ("foo_msgs/Bar" in "foo_msgs/Bar[] x").
_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


_IDL_INCLUDE = re.compile(r"(?:^|\n)#include\s+(?:\"|<)([a-zA-Z0-9_/]+)\.idl(?:\"|>)")


_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"


TYPE_NAME = re.compile(rf"^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$")


class DefinitionNotFoundError(BagError):
    """No ``.msg``/``.idl`` file for a message type under any interface prefix."""


@dataclass(frozen=True)
class MessageDefinition:
    """A schema: type name ``pkg/msg/Name``, encoding ``ros2msg`` | ``ros2idl``, full text."""

    type_name: str
    encoding: str
    text: str


def interface_prefixes() -> tuple[pathlib.Path, ...]:
    """Install prefixes searched for ``share/<pkg>/``: ``AMENT_PREFIX_PATH`` in order, then
    this interpreter's prefix (the ROS wheels install their ``share/`` into the venv)."""
    out: list[pathlib.Path] = []
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if p:
            out.append(pathlib.Path(p))
    out += [pathlib.Path(sys.prefix), pathlib.Path(sys.base_prefix)]
    seen, unique = set(), []
    for p in out:
        if p not in seen:
            seen.add(p)
            unique.append(p)
    return tuple(unique)


def _split_type(type_name: str) -> tuple[str, str, str]:
    m = TYPE_NAME.match(type_name)
    if not m:
        raise BagError(f"message type '{type_name}' is not of the form pkg/msg/Name or pkg/Name")
    return m.group(1), m.group(2) or "msg", m.group(3)


def find_interface_file(type_name: str, ext: str = ".msg") -> pathlib.Path:
    """``<prefix>/share/<pkg>/<msg>/<Name><ext>`` for the first prefix that has it."""
    pkg, ns, name = _split_type(type_name)
    for prefix in interface_prefixes():
        path = prefix / "share" / pkg / ns / f"{name}{ext}"
        if path.is_file():
            return path
    raise DefinitionNotFoundError(
        f"no {ext} file for '{type_name}' under share/{pkg}/{ns}/ of "
        f"{', '.join(str(p) for p in interface_prefixes())}")


def _dependencies(text: str, package: str, encoding: str) -> list[str]:
    if encoding == "ros2idl":
        return sorted(set(_IDL_INCLUDE.findall(text)))
    deps = set()
    for t in _MSG_FIELD_TYPE.findall(text):
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> MessageDefinition:
    """The schema text of ``type_name`` as rosbag2 records it.

    The type's ``.msg`` text, then for each dependency not yet written (sorted, depth-first)
    ``"\\n" + 80*"=" + "\\nMSG: <dep as written in the field>\\n" + <its text>``. Falls back to
    the ``.idl`` files (encoding ``ros2idl``, every part after an ``IDL:`` delimiter) when
    there is no ``.msg``, as rosbag2 does. DefinitionNotFoundError if neither exists.
    """
    try:
        return MessageDefinition(type_name, "ros2msg", _full_text(type_name, "ros2msg"))
    except DefinitionNotFoundError:
        pkg, ns, name = _split_type(type_name)
        text = _full_text(type_name, "ros2idl")
        return MessageDefinition(type_name, "ros2idl",
                                 f"{DELIMITER}\nIDL: {pkg}/{ns}/{name}\n{text}")


def _full_text(root: str, encoding: str) -> str:
    ext, tag = (".msg", "MSG") if encoding == "ros2msg" else (".idl", "IDL")
    seen: set[str] = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"message definition of '{root}': dependencies nest too deep")
        text = find_interface_file(type_name, ext).read_text()
        out = text
        for dep in _dependencies(text, _split_type(type_name)[0], encoding):
            if dep not in seen:
                seen.add(dep)
                out += f"\n{DELIMITER}\n{tag}: {dep}\n" + append(dep, depth - 1)
        return out

    return append(root, 50)
