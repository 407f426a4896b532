"""A node's parameters declared from its root config class, in one call.

The declarations live in the ROS-free core (``core/flight/schema.py``: one ``param(...)``
per field; the node's root class in ``core/flight/node_params.py`` and its peers). Here
every parameter becomes a typed ``declare_parameter`` with a ``ParameterDescriptor``
carrying the unit and description, ``read_only`` for structural ones, the range as
``FloatingPointRange`` / ``IntegerRange`` (so rclpy itself rejects an out-of-range
override at declaration, before the node has built anything) and choices, list lengths
and open ends in ``additional_constraints``. The declared values are then built into the
root config object, which checks what a descriptor cannot say (open ends, list elements,
rules between parameters). An override naming no declared parameter is refused too.
``StartupError`` carries every such message, naming the parameter, out of ``main``.
"""

from __future__ import annotations

import difflib
import sys
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
    ParameterUninitializedException,
)
from rclpy.parameter import Parameter

from mpc_landing.core.flight.config import ConfigError, from_mapping
from mpc_landing.core.flight.params_file import nested
from mpc_landing.core.flight.schema import Entry, walk


class StartupError(RuntimeError):
    """A node cannot start: bad parameter (named in the message) or unusable config."""


#: Parameters rclpy declares itself on every node.
BUILTIN = ("use_sim_time", "start_type_description_service")

_INT64 = (-2**63, 2**63 - 1)
_ARRAY = {"floats": Parameter.Type.DOUBLE_ARRAY, "strs": Parameter.Type.STRING_ARRAY}


def startup_error(exc: ConfigError) -> StartupError:
    """``key: text`` of a core ConfigError as ``parameter 'key': text``."""
    key, sep, rest = str(exc).partition(": ")
    return StartupError(f"parameter '{key}': {rest}" if sep else f"parameter {exc}")


def description(entry: Entry) -> str:
    """The descriptor's description: ``[unit] meaning``."""
    unit = entry.spec.unit
    return f"[{unit}] {entry.spec.description}" if unit else entry.spec.description


def descriptor(entry: Entry) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of one declared parameter."""
    spec = entry.spec
    d = ParameterDescriptor(description=description(entry), read_only=spec.read_only,
                            additional_constraints=spec.constraint_text())
    if spec.kind in _ARRAY:
        d.type = _ARRAY[spec.kind].value
    if spec.kind == "float" and spec.bounded:
        lo = -sys.float_info.max if spec.lo is None else float(spec.lo)
        hi = sys.float_info.max if spec.hi is None else float(spec.hi)
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif spec.kind == "int" and spec.bounded:
        lo = _INT64[0] if spec.lo is None else int(spec.lo)
        hi = _INT64[1] if spec.hi is None else int(spec.hi)
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


def _ros_default(entry: Entry) -> Any:
    kind, value = entry.spec.kind, entry.default
    if kind == "float":
        return float(value)
    if kind == "floats":
        return [float(v) for v in value]
    if kind == "strs":
        return [str(v) for v in value]
    return value


def _ros_range(entry: Entry) -> str:
    """The allowed range in the parameter's ROS type: ``[0.001, 1.0]``, ``(0.0, 3.0]``."""
    spec = entry.spec

    def fmt(bound, inf: str) -> str:
        if bound is None:
            return inf
        return repr(float(bound)) if spec.kind in ("float", "floats") else str(int(bound))

    left, right = "(" if spec.lo_open else "[", ")" if spec.hi_open else "]"
    return f"{left}{fmt(spec.lo, '-inf')}, {fmt(spec.hi, 'inf')}{right}"


_WANTED = {"float": "a float", "int": "an integer", "bool": "true or false", "str": "a string",
           "floats": "a list of floats", "strs": "a list of strings"}


def _refused(entry: Entry, exc: Exception, given: Any) -> StartupError:
    """The StartupError for an override rclpy refused at declaration."""
    kind = entry.spec.kind
    if isinstance(exc, InvalidParameterValueException) and entry.spec.bounded:
        return StartupError(f"parameter '{entry.name}': {given!r} is outside the allowed range "
                            f"{_ros_range(entry)}")
    if isinstance(exc, InvalidParameterTypeException):
        hint = ""
        if kind == "float" and isinstance(given, int) and not isinstance(given, bool):
            hint = f" (ROS parameters are typed: write {float(given)!r})"
        return StartupError(f"parameter '{entry.name}': expected {_WANTED[kind]}, got "
                            f"{given!r}{hint}")
    return StartupError(f"parameter '{entry.name}': {exc}")


def _overrides(node) -> dict:
    """``{name: Parameter}`` of the overrides rclpy holds for ``node``."""
    # rclpy has no public accessor for them; this is the dict its declare_parameter
    # consults, so a name in it that nobody declares would be ignored without a word.
    return getattr(node, "_parameter_overrides", {})


def refuse_undeclared(node, names) -> None:
    """StartupError for an override (params file, ``-p``, constructor) that names no
    parameter of ``node``: rclpy would ignore it silently."""
    overrides = _overrides(node)
    known = set(names) | set(BUILTIN)
    for name in overrides:
        if name in known or name.startswith("qos_overrides.") or node.has_parameter(name):
            continue
        close = difflib.get_close_matches(name, sorted(known), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise StartupError(f"parameter '{name}': not a parameter of {node.get_name()}{hint}")


def declare(node, root_cls: type) -> tuple[dict[str, Any], Any]:
    """Declare every parameter of root config class ``root_cls`` on ``node``.

    Returns ``({name: value}, root config object)``; raises StartupError naming the
    parameter for an unknown override, a wrong type, a value out of range or a rule
    between parameters broken. Live (not read-only) parameters are checked against their
    declaration on every ``set_parameters`` too.
    """
    entries = list(walk(root_cls))
    refuse_undeclared(node, [e.name for e in entries])
    values: dict[str, Any] = {}
    for e in entries:
        default = _ros_default(e)
        try:
            if isinstance(default, list) and not default:
                # An empty list carries no type (rclpy would call it a byte array), and a
                # parameter declared by type alone stays unset, which makes every
                # get_parameters request that names it fail (ros2 param get/dump). So it is
                # declared set to [] with dynamic typing; the schema checks what it holds.
                d = descriptor(e)
                d.dynamic_typing, d.type = True, Parameter.Type.NOT_SET.value
                node.declare_parameter(e.name, [], d)
            else:
                node.declare_parameter(e.name, default, descriptor(e))
        except (InvalidParameterValueException, InvalidParameterTypeException,
                ParameterException) as exc:
            given = _overrides(node).get(e.name)
            raise _refused(e, exc, default if given is None else given.value) from None
        try:
            value = node.get_parameter(e.name).value
        except ParameterUninitializedException:
            value = default
        if value is None and isinstance(default, list) and not default:
            value = []            # a params file's `[]` arrives untyped (rcl: not set)
        if isinstance(value, (list, tuple)) or hasattr(value, "tolist"):
            value = list(value)
        values[e.name] = value
    try:
        root = from_mapping(root_cls, nested(values))
    except ConfigError as exc:
        raise startup_error(exc) from None
    live = {e.name: e for e in entries if not e.spec.read_only}
    if live:
        node.add_on_set_parameters_callback(lambda params: _check_live(live, params))
    return values, root


def _check_live(live: dict[str, Entry], parameters) -> SetParametersResult:
    for p in parameters:
        entry = live.get(p.name)
        if entry is None:
            continue
        try:
            entry.spec.check(p.name, p.value)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)
