"""Typed, validated configuration: dataclasses built from YAML dicts, errors naming the key.

Every settings object in the core is a frozen dataclass built from a mapping by
:func:`from_mapping`, which refuses unknown keys (a typo must never fall back to a silent
default). Its fields are declared with :func:`schema.param` (unit, range, description) and
checked by :func:`schema.validate` in ``__post_init__``; the checks here
(:func:`check_range` ...) serve the rules between fields and the classes not declared that
way. Values keep SI units; a key ending in ``_deg`` is in degrees and is converted by the
consumer.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
import pathlib
import sys
import typing
from typing import Any, Mapping, TypeVar

import yaml

T = TypeVar("T")



PACKAGE = "mpc_landing"


def config_dir() -> pathlib.Path:
    """Folder of the YAML files shipped with the package.

    In this order: the source tree's ``config/`` (a checkout, or an editable install); the
    ``share/mpc_landing/config`` of the prefix this module is installed in (pip into a venv
    or ``--prefix``, and colcon's ``install/mpc_landing``: both put the package under
    ``<prefix>/lib/pythonX.Y/site-packages``); the package's share directory in the ament
    index (``AMENT_PREFIX_PATH``); ``sys.prefix``. The first that holds the shipped files wins.
    """
    for candidate in _config_candidates():
        if (candidate / "mpc_controller.yaml").is_file():
            return candidate
    raise FileNotFoundError(
        f"{PACKAGE}: no shipped config folder found (looked in: "
        + ", ".join(str(c) for c in _config_candidates()) + ")")


def _config_candidates() -> list[pathlib.Path]:
    here = pathlib.Path(__file__).resolve()
    package_root = here.parents[2]          # .../mpc_landing (the package folder)
    out = [package_root.parent / "config"]  # a checkout: <repo>/config
    for parent in package_root.parents:     # <prefix>/lib/pythonX.Y/site-packages/mpc_landing
        if parent.name == "lib":
            out.append(parent.parent / "share" / PACKAGE / "config")
            break
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
        try:
            out.append(pathlib.Path(get_package_share_directory(PACKAGE)) / "config")
        except (PackageNotFoundError, OSError):   # not indexed / AMENT_PREFIX_PATH unset
            pass
    except ImportError:
        pass
    out.append(pathlib.Path(sys.prefix) / "share" / PACKAGE / "config")
    return out


class ConfigError(ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range."""


def check_range(name: str, value: float, lo: float | None = None, hi: float | None = None,
                *, lo_open: bool = False, hi_open: bool = False) -> float:
    """Return ``value`` as float if finite and within [lo, hi] (open ends optional).

    A string (a quoted ``"0.03"`` in a YAML file) or a bool is not a number.
    """
    if isinstance(value, (str, bytes, bool)):
        raise ConfigError(f"{name}: expected a number, got {value!r}")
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
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ConfigError(f"{where}{unknown[0]}: {unknown_key_hint(unknown[0], fields, cls)}")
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


def unknown_key_hint(key: Any, allowed, cls: type | None = None) -> str:
    """"unknown key" and the likeliest meant one (or the new name of a renamed key)."""
    renamed = getattr(cls, "RENAMED", {}) if cls is not None else {}
    if key in renamed:
        return f"unknown key (renamed: {renamed[key]})"
    names = sorted(str(a) for a in allowed)
    close = difflib.get_close_matches(str(key), names, n=1)
    guess = f"; did you mean {close[0]}?" if close else ""
    return f"unknown key (allowed: {', '.join(names)}{guess})"


@functools.lru_cache(maxsize=128)
def _parse_yaml(text: str) -> Any:
    """The parsed text (libyaml's loader where PyYAML has it; cached by content: an
    evaluation reads the same parameter files for every mission)."""
    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def load_yaml(path: str | pathlib.Path) -> dict:
    """Read a YAML mapping; ConfigError naming the file on a parse error or a non-mapping."""
    path = pathlib.Path(path)
    try:
        data = copy.deepcopy(_parse_yaml(path.read_text()))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}: not valid YAML ({where}{problem})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at top level")
    return data
