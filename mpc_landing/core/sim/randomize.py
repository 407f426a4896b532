"""Per-seed randomization of scenario keys: the ``randomize:`` block of a scenario file.

A scenario fixes everything; its ``randomize:`` block names keys (dotted paths, a vector
element as ``key[i]``) whose value is instead drawn per seed from a distribution::

    randomize:
      uav.start_position[0]: {uniform: [-0.3, 0.3]}                  # [m; map]
      plant.thrust_scale: {normal: [0.98, 0.02], within: [0.93, 1.03]}
      detection.dropout_prob: {choice: [0.0, 0.1], weights: [3, 1]}

Distributions: ``uniform: [lo, hi]``; ``normal: [mean, std]`` truncated to ``within: [lo,
hi]`` (required: every draw is a valid value, drawn by inverse CDF, one uniform per draw);
``choice: [v, ...]`` with optional ``weights`` (any values the key accepts, lists too).
Units are the key's own (a ``_deg`` key is drawn in degrees).

Determinism: key ``k`` draws from ``numpy.random.default_rng([seed, 6, crc32(k)])``, one
generator per key, so the same file and seed give the same values bit for bit, and adding
or removing one randomized key never changes another's draw. ROS-free.
"""

from __future__ import annotations

import math
import re
import zlib
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from mpc_landing.core.flight.config import ConfigError

#: Stream index of the randomization generators (see docs/scenarios.md, "Random streams").
RANDOMIZE_STREAM = 6

#: Keys that cannot be randomized (they name or seed the run itself).
NOT_RANDOMIZABLE = ("name", "description", "seed", "randomize")

KINDS = ("uniform", "normal", "choice")

_INDEX = re.compile(r"^(?P<key>[A-Za-z_][A-Za-z0-9_]*)\[(?P<i>\d+)\]$")


def _number(where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _pair(where: str, value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ConfigError(f"{where}: expected [a, b], got {value!r}")
    return _number(f"{where}[0]", value[0]), _number(f"{where}[1]", value[1])


@dataclass(frozen=True)
class Distribution:
    """One key's distribution: ``kind`` uniform (``low``, ``high``), normal (``mean``, ``std``
    truncated to [``low``, ``high``]) or choice (``values``, ``weights`` or None)."""

    kind: str
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = None
    values: tuple = ()
    weights: tuple | None = None

    @classmethod
    def from_spec(cls, where: str, spec: Any) -> "Distribution":
        """Parse ``{uniform: [lo, hi]}``, ``{normal: [mean, std], within: [lo, hi]}`` or
        ``{choice: [...], weights: [...]}``; a ConfigError names ``where`` and the fault."""
        if isinstance(spec, Distribution):
            return spec
        if not isinstance(spec, Mapping):
            raise ConfigError(f"{where}: expected a mapping such as {{uniform: [lo, hi]}}, "
                              f"got {spec!r}")
        kinds = [k for k in spec if k in KINDS]
        if len(kinds) != 1:
            raise ConfigError(f"{where}: expected exactly one of {', '.join(KINDS)}, "
                              f"got {sorted(spec)}")
        kind = kinds[0]
        allowed = {"uniform": {"uniform"}, "normal": {"normal", "within"},
                   "choice": {"choice", "weights"}}[kind]
        extra = sorted(set(spec) - allowed)
        if extra:
            raise ConfigError(f"{where}.{extra[0]}: unknown key for a {kind} distribution "
                              f"(allowed: {', '.join(sorted(allowed))})")
        if kind == "uniform":
            lo, hi = _pair(f"{where}.uniform", spec["uniform"])
            if not lo < hi:
                raise ConfigError(f"{where}.uniform: expected lo < hi, got [{lo:g}, {hi:g}]")
            return cls("uniform", low=lo, high=hi)
        if kind == "normal":
            mean, std = _pair(f"{where}.normal", spec["normal"])
            if not std > 0.0:
                raise ConfigError(f"{where}.normal: std must be > 0, got {std:g}")
            if "within" not in spec:
                raise ConfigError(f"{where}.within: required for a normal distribution "
                                  f"(the bounds [lo, hi] every draw stays in)")
            lo, hi = _pair(f"{where}.within", spec["within"])
            if not lo < hi:
                raise ConfigError(f"{where}.within: expected lo < hi, got [{lo:g}, {hi:g}]")
            if not lo <= mean <= hi:
                raise ConfigError(f"{where}.normal: mean {mean:g} is outside "
                                  f"within [{lo:g}, {hi:g}]")
            return cls("normal", low=lo, high=hi, mean=mean, std=std)
        values = spec["choice"]
        if not isinstance(values, (list, tuple)) or not values:
            raise ConfigError(f"{where}.choice: expected a non-empty list, got {values!r}")
        weights = spec.get("weights")
        if weights is not None:
            if not isinstance(weights, (list, tuple)) or len(weights) != len(values):
                raise ConfigError(f"{where}.weights: expected {len(values)} numbers "
                                  f"(one per choice), got {weights!r}")
            weights = tuple(_number(f"{where}.weights[{i}]", w) for i, w in enumerate(weights))
            if min(weights) < 0.0 or sum(weights) <= 0.0:
                raise ConfigError(f"{where}.weights: expected >= 0 with a positive sum, "
                                  f"got {list(weights)}")
        return cls("choice", values=tuple(_freeze(v) for v in values), weights=weights)

    def to_spec(self) -> dict:
        """The YAML form that :meth:`from_spec` reads back."""
        if self.kind == "uniform":
            return {"uniform": [self.low, self.high]}
        if self.kind == "normal":
            return {"normal": [self.mean, self.std], "within": [self.low, self.high]}
        spec = {"choice": [_thaw(v) for v in self.values]}
        if self.weights is not None:
            spec["weights"] = list(self.weights)
        return spec

    def extremes(self) -> list:
        """The values the key must accept for every draw to be valid."""
        if self.kind == "choice":
            return [_thaw(v) for v in self.values]
        return [self.low, self.high]

    def draw(self, rng: np.random.Generator) -> Any:
        """One value (one uniform draw from ``rng`` for every kind)."""
        u = float(rng.random())
        if self.kind == "uniform":
            return self.low + (self.high - self.low) * u
        if self.kind == "normal":
            from scipy.special import ndtr, ndtri

            a = float(ndtr((self.low - self.mean) / self.std))
            b = float(ndtr((self.high - self.mean) / self.std))
            x = self.mean + self.std * float(ndtri(a + (b - a) * u))
            return min(self.high, max(self.low, x))
        w = np.ones(len(self.values)) if self.weights is None else np.array(self.weights)
        cdf = np.cumsum(w) / np.sum(w)
        i = min(int(np.searchsorted(cdf, u, side="right")), len(self.values) - 1)
        return _thaw(self.values[i])


def _freeze(v: Any) -> Any:
    return tuple(_freeze(x) for x in v) if isinstance(v, (list, tuple)) else v


def _thaw(v: Any) -> Any:
    return [_thaw(x) for x in v] if isinstance(v, (list, tuple)) else v


def parse_block(data: Any) -> tuple:
    """The ``randomize`` mapping as a sorted tuple of (key, :class:`Distribution`); keys
    are checked for syntax here, against the scenario by :func:`check_block`."""
    if data is None:
        return ()
    if isinstance(data, tuple) and all(isinstance(d, Distribution) for _, d in data):
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(f"randomize: expected a mapping of key: distribution, got {data!r}")
    out = []
    for key, spec in data.items():
        if not isinstance(key, str) or not key:
            raise ConfigError(f"randomize: expected dotted key names, got {key!r}")
        if key.split(".")[0].split("[")[0] in NOT_RANDOMIZABLE:
            raise ConfigError(f"randomize.{key}: cannot be randomized")
        out.append((key, Distribution.from_spec(f"randomize.{key}", spec)))
    return tuple(sorted(out, key=lambda kv: kv[0]))


def set_path(data: dict, path: str, value: Any) -> None:
    """Set ``path`` (dotted, last part optionally ``key[i]``) in the nested dict ``data``
    (a scenario's :meth:`to_dict`); ConfigError naming the path if it does not exist."""
    keys = path.split(".")
    node = data
    for i, key in enumerate(keys[:-1]):
        sub = node.get(key) if isinstance(node, dict) else None
        if not isinstance(sub, dict):
            raise ConfigError(f"{'.'.join(keys[:i + 1])}: not a section, cannot set {path}")
        node = sub
    last = keys[-1]
    m = _INDEX.match(last)
    if m:
        name, i = m.group("key"), int(m.group("i"))
        if name not in node:
            raise ConfigError(f"{path}: unknown key")
        vec = node[name]
        if not isinstance(vec, list):
            raise ConfigError(f"{path}: {'.'.join(keys[:-1] + [name])} is not a list")
        if i >= len(vec):
            raise ConfigError(f"{path}: index {i} out of range ({len(vec)} values)")
        vec[i] = _thaw(value)
        return
    if last not in node:
        raise ConfigError(f"{path}: unknown key")
    node[last] = _thaw(value)


def key_rng(seed: int, key: str) -> np.random.Generator:
    """The generator key ``key`` draws from under scenario seed ``seed``."""
    return np.random.default_rng([int(seed), RANDOMIZE_STREAM, zlib.crc32(key.encode())])


def draw_values(block: tuple, seed: int) -> dict:
    """``{key: value}`` for seed ``seed``: one draw per key from its own generator."""
    return {key: dist.draw(key_rng(seed, key)) for key, dist in block}
