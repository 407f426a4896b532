"""Declarative parameter tables: one ``ParamSpec`` per parameter, declared in one call.

Each spec carries its unit in the description and its range in the descriptor
(``FloatingPointRange`` / ``IntegerRange``), so rclpy itself rejects an out-of-range
override at ``declare_parameter`` — before the node has built anything. Vectors and
cross-field rules are checked by the core's settings dataclasses, whose ``ConfigError``
names the parameter too. ``StartupError`` carries either message out of ``main``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)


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
        try:
            node.declare_parameter(spec.name, default, _descriptor(spec))
        except (InvalidParameterValueException, InvalidParameterTypeException,
                ParameterException) as exc:
            rng = "" if spec.lo is None and spec.hi is None else f" (allowed range [{spec.lo}, {spec.hi}])"
            raise StartupError(f"parameter '{spec.name}': {exc}{rng}") from None
        value = node.get_parameter(spec.name).value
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
