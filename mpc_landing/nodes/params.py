"""Declarative parameter tables: one ``ParamSpec`` per parameter, declared in one call.

Each spec carries its unit in the description and its range in the descriptor
(``FloatingPointRange`` / ``IntegerRange``), so rclpy itself rejects an out-of-range
override at ``declare_parameter`` — before the node has built anything. Vectors and
cross-field rules are checked by the core's settings dataclasses, whose ``ConfigError``
names the parameter too. ``StartupError`` carries either message out of ``main``.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from typing import Any, Iterable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
    ParameterUninitializedException,
)
from rclpy.parameter import Parameter


class StartupError(RuntimeError):
    """A node cannot start: bad parameter (named in the message) or unusable config."""


@dataclass(frozen=True)
class ParamSpec:
    """name: ROS parameter name (dots nest); default: value and type; description: meaning
    and unit; lo/hi: allowed range of a scalar; read_only: structural, fixed at start."""

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    read_only: bool = False


_ARRAY_TYPES = {float: ParameterType.PARAMETER_DOUBLE_ARRAY, int: ParameterType.PARAMETER_INTEGER_ARRAY,
                str: ParameterType.PARAMETER_STRING_ARRAY}


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if isinstance(spec.default, (list, tuple)):
        d.type = _ARRAY_TYPES[float]
    if spec.lo is not None or spec.hi is not None:
        lo = -1e300 if spec.lo is None else spec.lo
        hi = 1e300 if spec.hi is None else spec.hi
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                         step=0.0)]
    return d


def declare(node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node``; return ``{name: value}``.

    Raises StartupError naming the parameter if an override is of the wrong type or out of
    range.
    """
    values = {}
    for spec in specs:
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        if isinstance(default, list):
            default = [float(v) for v in default]
        # An empty list carries no type: declare the type only; unset means "the core's
        # default" and the name is left out of the returned values.
        empty = isinstance(default, list) and not default
        try:
            if empty:
                node.declare_parameter(spec.name, Parameter.Type.DOUBLE_ARRAY,
                                       ParameterDescriptor(description=spec.description,
                                                           read_only=spec.read_only))
            else:
                node.declare_parameter(spec.name, default, _descriptor(spec))
        except (InvalidParameterValueException, InvalidParameterTypeException,
                ParameterException) as exc:
            rng = "" if spec.lo is None and spec.hi is None else f" (allowed range [{spec.lo}, {spec.hi}])"
            raise StartupError(f"parameter '{spec.name}': {exc}{rng}") from None
        try:
            value = node.get_parameter(spec.name).value
        except ParameterUninitializedException:
            continue
        values[spec.name] = list(value) if isinstance(value, (list, tuple)) or hasattr(value, "tolist") else value
    return values


def nested(values: dict[str, Any], prefix: str) -> dict[str, Any]:
    """``{"mpc.observer.enabled": x}`` with prefix ``"mpc."`` -> ``{"observer": {"enabled": x}}``."""
    out: dict[str, Any] = {}
    for name, value in values.items():
        if not name.startswith(prefix):
            continue
        parts = name[len(prefix):].split(".")
        cur = out
        for p in parts[:-1]:
            cur = cur.setdefault(p, {})
        cur[parts[-1]] = value
    return out


def field_docs(cls) -> dict[str, str]:
    """``{field: description}`` from a config dataclass docstring of lines ``name: text``
    (continuation lines indented deeper); the core documents every field this way."""
    docs: dict[str, str] = {}
    names, indent = None, 0
    for line in (cls.__doc__ or "").splitlines():
        m = re.match(r"(\s*)([a-z_][a-z0-9_]*(?:, [a-z_][a-z0-9_]*)*): (.*)", line)
        lead = len(line) - len(line.lstrip())
        if m:
            names, indent = [n.strip() for n in m.group(2).split(",")], len(m.group(1))
            for n in names:
                docs[n] = m.group(3).strip()
        elif names and line.strip() and lead > indent:
            for n in names:
                docs[n] += " " + line.strip()
        else:
            names = None
    return docs


def specs_from_dataclass(cls, prefix: str, read_only: bool = True) -> tuple[ParamSpec, ...]:
    """One ParamSpec per field of config dataclass ``cls``, named ``<prefix>.<field>``.

    Defaults are the dataclass defaults (the shipped params file overrides them);
    descriptions come from the dataclass docstring (units included). Ranges are enforced by
    the dataclass itself when the node builds it (:func:`build_config`), so a bad value still
    fails at start-up naming the parameter. An empty-tuple default is declared by type only
    (see :func:`declare`).
    """
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        default = getattr(cls(), f.name)
        if dataclasses.is_dataclass(default):
            out.extend(specs_from_dataclass(type(default), f"{prefix}.{f.name}", read_only))
            continue
        out.append(ParamSpec(f"{prefix}.{f.name}", default, docs.get(f.name, f.name),
                             read_only=read_only))
    return tuple(out)


def build_config(cls, values: dict[str, Any], prefix: str):
    """The core's config dataclass from the declared parameters under ``prefix``;
    StartupError naming the parameter when the dataclass rejects a value."""
    from mpc_landing.core.flight.config import ConfigError, from_mapping

    try:
        return from_mapping(cls, nested(values, f"{prefix}."), f"{prefix}.")
    except ConfigError as exc:
        raise StartupError(f"parameter {exc}") from None
