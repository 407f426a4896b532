"""Typed, validated configuration: dataclasses built from YAML dicts, errors naming the key.

Every settings object in the core is a frozen dataclass whose ``__post_init__`` checks its
own ranges with :func:`check_range` / :func:`check_positive`, and is built from a mapping by
:func:`from_mapping`, which refuses unknown keys (a typo must never fall back to a silent
default). Values keep SI units; a key ending in ``_deg`` is in degrees and is converted by
the consumer.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import sys
import typing
from typing import Any, Mapping, TypeVar

import yaml

T = TypeVar("T")



def config_dir() -> pathlib.Path:
    """Folder of the YAML files shipped with the package.

    The source tree's ``config/`` when running from a checkout or an editable install,
    otherwise ``<prefix>/share/mpc_landing/config`` where setup.py installs it.
    """
    src = pathlib.Path(__file__).resolve().parents[3] / "config"
    if (src / "mpc_controller.yaml").is_file():
        return src
    return pathlib.Path(sys.prefix) / "share" / "mpc_landing" / "config"


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


def check_range(name: str, value: float, lo: float | None = None, hi: float | None = None,
                *, lo_open: bool = False, hi_open: bool = False) -> float:
    """Return ``value`` as float if finite and within [lo, hi] (open ends optional)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{name}: expected a finite number, got {value!r}")
    bad_lo = lo is not None and (v <= lo if lo_open else v < lo)
    bad_hi = hi is not None and (v >= hi if hi_open else v > hi)
    if bad_lo or bad_hi:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        raise ConfigError(f"{name}: {v:g} is outside the allowed range {left}{lo_s}, {hi_s}{right}")
    return v


def check_positive(name: str, value: float) -> float:
    """Return ``value`` if it is a finite number > 0."""
    return check_range(name, value, 0.0, None, lo_open=True)


def check_int(name: str, value: Any, lo: int | None = None, hi: int | None = None) -> int:
    """Return ``value`` if it is an integer within [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
        raise ConfigError(f"{name}: expected an integer, got {value!r}")
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ConfigError(f"{name}: {v} is outside the allowed range [{lo}, {hi}]")
    return v


def check_vector(name: str, value: Any, size: int | None = None) -> tuple[float, ...]:
    """Return ``value`` as a tuple of finite floats (of length ``size`` if given)."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
        raise ConfigError(f"{name}: expected a list of numbers, got {value!r}")
    out = []
    for i, v in enumerate(value):
        out.append(check_range(f"{name}[{i}]", v))
    if size is not None and len(out) != size:
        raise ConfigError(f"{name}: expected {size} values, got {len(out)}")
    return tuple(out)


def from_mapping(cls: type[T], data: Mapping[str, Any] | None, where: str = "") -> T:
    """Build dataclass ``cls`` from ``data``; unknown keys and wrong nesting raise ConfigError.

    Nested dataclass fields are built recursively from nested mappings. ``where`` prefixes
    key names in messages (e.g. ``"mpc."``) so the error names the full path.
    """
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where.rstrip('.') or cls.__name__}: expected a mapping, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{where}{unknown[0]}: unknown key (allowed: {', '.join(sorted(fields))})")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for key, value in data.items():
        hint = hints.get(key)
        if dataclasses.is_dataclass(hint) and isinstance(hint, type):
            kwargs[key] = from_mapping(hint, value, f"{where}{key}.")
        elif isinstance(value, list):
            kwargs[key] = tuple(value)
        else:
            kwargs[key] = value
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        if where and not str(exc).startswith(where):
            raise ConfigError(f"{where}{exc}") from None
        raise


def load_yaml(path: str | pathlib.Path) -> dict:
    """Read a YAML mapping; ConfigError naming the file on a parse error or a non-mapping."""
    path = pathlib.Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at top level")
    return data
