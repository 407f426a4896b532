"""The parameter schema: one declaration per parameter, on the config dataclass field.

A config dataclass declares each field with :func:`param`::

    descent_speed: float = param(0.7, "m/s", "descent speed [PX4 MPC_LAND_SPEED = 0.7]",
                                 "(0, 3]")

which carries, besides the name (the field's) and the type and default (the field's), the
unit, the description, the allowed range, the allowed choices or list lengths and whether
the parameter is read-only (structural, fixed once a node started). Everything else follows
from it:

- :func:`validate`, called first in ``__post_init__``, checks and normalises every declared
  field (a ``ConfigError`` naming the key and the allowed range; quoted numbers refused;
  integers given for floats become floats, lists become tuples), so ``__post_init__`` keeps
  only the rules between fields;
- :func:`walk` lists a (nested) config class's parameters by dotted name, which the nodes
  turn into ``ParameterDescriptor`` s (``nodes/params.py``) and the ``mpc-landing params``
  command into the shipped ``config/*.yaml`` and ``docs/parameters.md``.

A field without ``param`` metadata is a section (a nested config dataclass) or, in the
scenario classes, a free-form value that its ``__post_init__`` checks itself.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import typing
from dataclasses import dataclass
from typing import Any, Iterator

from mpc_landing.core.flight.config import ConfigError, check_range

#: Key of the :class:`Param` in a dataclass field's metadata.
PARAM = "mpc_landing.param"

KINDS = ("bool", "int", "float", "str", "floats", "strs")

_RANGE = re.compile(r"^\s*([\[(])\s*([^,\s]+)\s*,\s*([^\])\s]+)\s*([\])])\s*$")


def _bound(text: str) -> float | None:
    if text in ("-inf", "inf"):
        return None
    return int(text) if re.fullmatch(r"-?\d+", text) else float(text)


def _num(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


@dataclass(frozen=True)
class Param:
    """How one parameter is declared (its name, type and default are the field's).

    unit: "m", "m/s", "s", "Hz", "deg", "-" (dimensionless), a frame after a semicolon
        ("m; map"); "" for text and switches.
    description: what it means and where its default comes from, one complete sentence
        (shown in the YAML comment, the ROS descriptor and the docs).
    lo, hi, lo_open, hi_open: allowed range of a number, or of every element of a list
        (None: unbounded on that side).
    choices: the allowed values of a string.
    sizes: the allowed lengths of a list.
    read_only: fixed once the node has started; False: may be changed live
        (``ros2 param set``) within the same range.
    optional: ``None`` is allowed (core objects only; a node parameter always has a value).
    kind: one of :data:`KINDS`; filled from the field's type by :func:`specs`.
    """

    unit: str
    description: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None
    sizes: tuple[int, ...] | None = None
    read_only: bool = True
    optional: bool = False
    kind: str = ""

    @property
    def bounded(self) -> bool:
        return self.lo is not None or self.hi is not None

    def range_text(self) -> str:
        """The allowed range as ``[lo, hi]`` / ``(lo, hi]`` ..., or "" if unbounded."""
        if not self.bounded:
            return ""
        lo = "-inf" if self.lo is None else _num(self.lo)
        hi = "inf" if self.hi is None else _num(self.hi)
        return f"{'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"

    def constraint_text(self) -> str:
        """Range, choices and list lengths in words (ROS ``additional_constraints``, docs)."""
        parts = []
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.sizes:
            n = " or ".join(str(s) for s in self.sizes)
            parts.append(f"{n} value{'s' if self.sizes != (1,) else ''}")
        if self.bounded:
            each = "each in " if self.kind == "floats" else "in "
            parts.append(each + self.range_text())
        if self.optional:
            parts.append("or null")
        return "; ".join(parts)

    def check(self, name: str, value: Any) -> Any:
        """``value`` checked and normalised for this declaration; ConfigError naming ``name``."""
        if value is None and self.optional:
            return None
        kind = self.kind
        if kind == "bool":
            if not isinstance(value, bool):
                raise ConfigError(f"{name}: expected true or false, got {value!r}")
            return value
        if kind == "str":
            if not isinstance(value, str):
                raise ConfigError(f"{name}: expected a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ConfigError(f"{name}: {value!r} is not one of {', '.join(self.choices)}")
            return value
        if kind == "int":
            return self._check_int(name, value)
        if kind == "float":
            return self._check_float(name, value)
        if kind in ("floats", "strs"):
            if isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__"):
                what = "numbers" if kind == "floats" else "strings"
                raise ConfigError(f"{name}: expected a list of {what}, got {value!r}")
            items = list(value)
            if self.sizes and len(items) not in self.sizes:
                n = " or ".join(str(s) for s in self.sizes)
                raise ConfigError(f"{name}: expected {n} values, got {len(items)}")
            if kind == "strs":
                for i, v in enumerate(items):
                    if not isinstance(v, str):
                        raise ConfigError(f"{name}[{i}]: expected a string, got {v!r}")
                return tuple(items)
            return tuple(self._check_float(f"{name}[{i}]", v) for i, v in enumerate(items))
        return value

    def _check_float(self, name: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{name}: expected a number, got {value!r}")
        return check_range(name, value, self.lo, self.hi, lo_open=self.lo_open,
                           hi_open=self.hi_open)

    def _check_int(self, name: str, value: Any) -> int:
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or not math.isfinite(value) or int(value) != value):
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
        v = int(value)
        if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            raise ConfigError(f"{name}: {v} is outside the allowed range {self.range_text()}")
        return v


def param(default: Any, unit: str, description: str, bounds: str = "", *,
          choices: tuple[str, ...] | None = None, sizes: tuple[int, ...] | int | None = None,
          read_only: bool = True, optional: bool = False) -> Any:
    """A dataclass field declaring one parameter (see :class:`Param`).

    ``bounds`` is the allowed range as written in the docs: ``"[0.005, 5]"`` closed,
    ``"(0, 3]"`` open at 0, ``"[0, inf)"`` unbounded above (for lists: of every element).
    """
    lo = hi = None
    lo_open = hi_open = False
    if bounds:
        m = _RANGE.match(bounds)
        if not m:
            raise ValueError(f"param bounds {bounds!r}: expected '[lo, hi]', '(lo, hi]' ...")
        lo_open, lo, hi, hi_open = m[1] == "(", _bound(m[2]), _bound(m[3]), m[4] == ")"
    if isinstance(sizes, int):
        sizes = (sizes,)
    spec = Param(unit=unit, description=description, lo=lo, hi=hi, lo_open=lo_open,
                 hi_open=hi_open, choices=tuple(choices) if choices else None, sizes=sizes,
                 read_only=read_only, optional=optional)
    return dataclasses.field(default=default, metadata={PARAM: spec})


def _kind(hint: Any) -> tuple[str, bool]:
    """(kind, optional) of a field type: float, int, bool, str, tuple[...], Optional[...]."""
    optional = False
    if typing.get_origin(hint) is typing.Union:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional = len(args) < len(typing.get_args(hint))
        hint = args[0] if len(args) == 1 else Any
    if hint in (bool, int, float, str):
        return hint.__name__, optional
    if hint is tuple or typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        return ("strs" if args and args[0] is str else "floats"), optional
    return "", optional


@functools.lru_cache(maxsize=None)
def specs(cls: type) -> tuple[tuple[str, Param], ...]:
    """``(field name, Param)`` of every declared field of dataclass ``cls``, kinds filled."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        spec = f.metadata.get(PARAM)
        if spec is None:
            continue
        kind, optional = _kind(hints[f.name])
        if not kind:
            raise TypeError(f"{cls.__name__}.{f.name}: param() on an unsupported type "
                            f"{hints[f.name]!r}")
        if optional and not spec.optional:
            raise TypeError(f"{cls.__name__}.{f.name}: Optional type needs optional=True")
        out.append((f.name, dataclasses.replace(spec, kind=kind)))
    return tuple(out)


def validate(obj: Any) -> None:
    """Check and normalise every declared field of config dataclass instance ``obj``.

    Called first in ``__post_init__``; raises ConfigError naming the field.
    """
    for name, spec in specs(type(obj)):
        value = getattr(obj, name)
        new = spec.check(name, value)
        if new is not value:
            object.__setattr__(obj, name, new)


@dataclass(frozen=True)
class Entry:
    """One parameter of a (nested) config class: dotted ``name``, its ``spec``, ``default``."""

    name: str
    spec: Param
    default: Any


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    raise TypeError(f"field {f.name} has no default")


def sections(cls: type) -> dict[str, type]:
    """``{field name: config class}`` of the nested config dataclasses of ``cls``."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)
            if PARAM not in f.metadata and isinstance(hints[f.name], type)
            and dataclasses.is_dataclass(hints[f.name])}


def walk(cls: type, prefix: str = "") -> Iterator[Entry]:
    """Every parameter of config class ``cls`` (sections recursively), in field order."""
    declared = dict(specs(cls))
    subs = sections(cls)
    for f in dataclasses.fields(cls):
        if f.name in declared:
            yield Entry(prefix + f.name, declared[f.name], _default(f))
        elif f.name in subs:
            yield from walk(subs[f.name], f"{prefix}{f.name}.")
        else:
            raise TypeError(f"{cls.__name__}.{f.name}: neither a param() nor a config section")
