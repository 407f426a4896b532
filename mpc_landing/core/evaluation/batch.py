"""Monte Carlo evaluation: many seeded missions, success with a confidence interval.

ROS-free. Each mission is fully determined by (scenario, seed, controller, configs), so a
batch is reproducible and can run in parallel processes. Ctrl-C during a batch raises
:class:`BatchInterrupted` carrying the missions finished so far (in job order); the worker
processes ignore SIGINT and are terminated, so nothing half-finished is reported.
"""

from __future__ import annotations

import collections
import math
import multiprocessing
import signal

import numpy as np

from mpc_landing.core.evaluation.mission import MissionConfig, run_mission
from mpc_landing.core.sim.scenarios import load_scenario


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for z = 1.96)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def with_speed(scenario, speed: float):
    """``scenario`` with its platform's top speed set to ``speed`` [m/s], named
    ``<name>@<speed>``: ``speed`` for line/circle/figure8, the legs of a polyline scaled so the
    fastest is ``speed``, ``speed_max`` (and ``speed_min`` scaled alike) for a random walk."""
    traj = scenario.to_dict()["platform"]["trajectory"]
    kind = traj["type"]
    if kind in ("line", "circle", "figure8"):
        changes = {"platform.trajectory.speed": speed}
    elif kind == "polyline":
        k = speed / max(traj["speeds"])
        changes = {"platform.trajectory.speeds": [v * k for v in traj["speeds"]]}
    elif kind == "random":
        k = speed / traj["speed_max"]
        changes = {"platform.trajectory.speed_max": speed,
                   "platform.trajectory.speed_min": traj["speed_min"] * k}
    else:
        raise ValueError(f"platform.trajectory.type: {kind!r} has no speed to sweep")
    changes["name"] = f"{scenario.name}@{speed:g}"
    return scenario.with_overrides(changes)


def _one(job):
    scenario, seed, controller, config, settings = job
    res, _ = run_mission(scenario, controller, seed=seed, config=config, controller_settings=settings)
    return res


def _one_indexed(item):
    index, job = item
    return index, _one(job)


def _ignore_sigint() -> None:
    # Workers: Ctrl-C reaches the whole process group; only the parent decides.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_batch`: ``results`` holds the missions that finished (in job
    order, each as a full run would have it), ``planned`` how many were asked for."""

    def __init__(self, results: list, planned: int):
        super().__init__(f"interrupted after {len(results)} of {planned} missions")
        self.results, self.planned = results, planned


def run_batch(scenarios, seeds: int, controller: str = "mpc", jobs: int = 2,
              config: MissionConfig | None = None, progress=None, seed0: int = 0,
              controller_settings=None, speeds=None):
    """Run ``seeds`` missions per scenario; returns the list of MissionResult in job order
    (scenario-major, then seed).

    scenarios: names or paths; seeds are ``seed0 .. seed0 + seeds - 1`` (the scenario's own
    seed is replaced). ``progress(result)`` is called as each mission finishes. Ctrl-C:
    :class:`BatchInterrupted` with the finished missions.
    """
    work: list = []
    done: dict[int, object] = {}
    try:
        config = config or MissionConfig.shipped()
        loaded = [load_scenario(s) if isinstance(s, str) else s for s in scenarios]
        if speeds:
            loaded = [with_speed(sc, v) for sc in loaded for v in speeds]
        work = [(sc, seed0 + k, controller, config, controller_settings)
                for sc in loaded for k in range(seeds)]
        if jobs <= 1:
            for index, job in enumerate(work):
                done[index] = _one(job)
                if progress:
                    progress(done[index])
        else:
            # Leaving the block (normally or on Ctrl-C) terminates the workers.
            with multiprocessing.get_context().Pool(jobs, initializer=_ignore_sigint) as pool:
                for index, res in pool.imap_unordered(_one_indexed, enumerate(work),
                                                      chunksize=1):
                    done[index] = res
                    if progress:
                        progress(res)
    except KeyboardInterrupt:
        raise BatchInterrupted([done[i] for i in sorted(done)], len(work)) from None
    return [done[i] for i in range(len(work))]


def _stats(values, keys=("median", "p95", "max")) -> dict:
    a = np.array([v for v in values if v is not None], dtype=float)
    if a.size == 0:
        return {k: None for k in keys}
    fns = {"median": np.median, "p95": lambda x: np.percentile(x, 95), "max": np.max,
           "mean": np.mean}
    return {k: round(float(fns[k](a)), 4) for k in keys}


def summarize(results) -> dict:
    """Per scenario: runs, success rate and its Wilson 95 % interval, touchdown error,
    relative touchdown speed, time to land, failures by reason."""
    by = collections.defaultdict(list)
    for r in results:
        by[r.scenario].append(r)
    out = {}
    for name, rs in by.items():
        ok = [r for r in rs if r.landed]
        lo, hi = wilson_interval(len(ok), len(rs))
        out[name] = {
            "runs": len(rs),
            "success_rate": round(len(ok) / len(rs), 4),
            "success_ci95": [round(lo, 4), round(hi, 4)],
            "touchdown_error_m": _stats([r.touchdown_error_m for r in ok]),
            "relative_touchdown_speed_mps": _stats([r.relative_touchdown_speed_mps for r in ok],
                                                   ("median", "p95")),
            "time_to_land_s": _stats([r.mission_time_s for r in ok], ("median", "p95")),
            "failures": dict(collections.Counter(r.failure for r in rs if not r.landed)),
        }
    return out


def format_table(summary: dict) -> str:
    """A short text table of :func:`summarize`'s output."""
    head = (f"{'scenario':<14} {'runs':>4} {'success':>8} {'95% CI':>13} {'err med':>8} "
            f"{'err p95':>8} {'v_rel p95':>9} {'T med':>6}  failures")
    lines = [head, "-" * len(head)]
    def fmt(x, k=100.0, unit=""):
        return "-" if x is None else f"{x * k:.1f}{unit}"

    def fmtv(x):
        return "-" if x is None else f"{x:.2f} m/s"

    for name, s in summary.items():
        e, v, t = s["touchdown_error_m"], s["relative_touchdown_speed_mps"], s["time_to_land_s"]
        lo, hi = s["success_ci95"]
        ci = f"[{100 * lo:.0f}, {100 * hi:.0f}]"
        fails = ", ".join(f"{k} {n}" for k, n in s["failures"].items()) or "none"
        lines.append(f"{name:<14} {s['runs']:>4} {100 * s['success_rate']:>7.1f}% {ci:>13} "
                     f"{fmt(e['median'], unit='cm'):>8} {fmt(e['p95'], unit='cm'):>8} "
                     f"{fmtv(v['p95']):>9} {fmt(t['median'], 1.0, 's'):>6}  {fails}")
    return "\n".join(lines)
