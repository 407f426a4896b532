"""Monte Carlo evaluation: many seeded missions, success with a confidence interval.

ROS-free. A batch is a list of :class:`Job` (a scenario cell, a seed); each mission is
fully determined by (cell, seed, controller, configs), so a batch is reproducible and runs
in any order on any worker: serially, on a local process pool, or on a Dask distributed
cluster (:mod:`mpc_landing.core.evaluation.cluster`), each giving the same rows.

Per seed, a scenario's ``randomize:`` block is drawn (:meth:`Scenario.realize`) unless
the batch is nominal; a sweep (``sets``) fixes some keys per cell, which then are no
longer randomized. One mission gives one *row* (:func:`mission_row`): scenario, seed,
every drawn and swept value, outcome, cause, errors, speeds, times. Rows are what the
statistics (:func:`summarize`), the tables (CSV, Parquet) and the runs file (JSONL,
written as missions finish, read back by ``--resume``) hold.

Ctrl-C during :func:`run_batch` raises :class:`BatchInterrupted` carrying the missions
finished so far (in job order); the worker processes ignore SIGINT and are terminated, so
nothing half-finished is reported. A mission whose worker was lost is reported missing
(:class:`BatchIncomplete`), never silently dropped.
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import hashlib
import itertools
import json
import math
import pathlib
import signal
import threading
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from mpc_landing.core.evaluation.mission import MissionConfig, run_mission
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.sim.scenarios import Scenario, load_scenario

#: Columns every row has, in table order; then ``set:<key>`` (swept) and ``draw:<key>``
#: (randomized) columns, sorted.
ROW_COLUMNS = ("job", "scenario", "base_scenario", "seed", "controller", "landed", "outcome",
               "cause", "touchdown_error_m", "relative_touchdown_speed_mps", "mission_time_s",
               "time_to_land_after_detection_s", "max_tilt_deg", "sim_time_s")


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % for z = 1.96)."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def quantile_interval(values, q: float = 0.95, level: float = 0.95):
    """Distribution-free ``level`` confidence interval of the ``q`` quantile of the
    distribution ``values`` were drawn from: the order statistics x_(l) <= x_(u) (1-based
    ranks) with l the largest rank with P(B < l) <= (1 - level) / 2 and u the smallest with
    P(B >= u) <= (1 - level) / 2, B ~ Binomial(n, q) the number of draws below the quantile.
    Returns (lower, upper); either is None when the runs are too few to bound that side
    (the interval reaches past the smallest or largest value: e.g. the upper end of a p95
    from fewer than 72 runs at 95 %: 0.95^71 > 0.025)."""
    x = sorted(float(v) for v in values if v is not None)
    n = len(x)
    if not 0.0 < q < 1.0 or not 0.0 < level < 1.0:
        raise ValueError(f"quantile_interval: q {q!r} and level {level!r} must be in (0, 1)")
    if n == 0:
        return (None, None)
    tail = 0.5 * (1.0 - level)
    lq, lp = math.log(q), math.log1p(-q)
    pmf = [math.exp(math.lgamma(n + 1) - math.lgamma(k + 1) - math.lgamma(n - k + 1)
                    + k * lq + (n - k) * lp) for k in range(n + 1)]
    # lower: P(B <= l - 1) <= tail, the largest such l (>= 1)
    lo, below = None, 0.0
    for rank in range(1, n + 1):
        below += pmf[rank - 1]                 # P(B <= rank - 1)
        if below > tail:
            break
        lo = rank
    # upper: P(B >= u) <= tail, the smallest such u (<= n)
    hi, above = None, 0.0
    for rank in range(n, 0, -1):
        above += pmf[rank]                     # P(B >= rank)
        if above > tail:
            break
        hi = rank
    return (None if lo is None else x[lo - 1], None if hi is None else x[hi - 1])


def with_speed(scenario, speed: float):
    """``scenario`` with its platform's top speed set to ``speed`` [m/s], named
    ``<name>@<speed>``: ``speed`` for line/circle/figure8, the legs of a polyline scaled so the
    fastest is ``speed``, ``speed_max`` (and ``speed_min`` scaled alike) for a random walk."""
    changes = speed_changes(scenario, speed)
    return scenario.fixing(changes).with_overrides(name=f"{scenario.name}@{speed:g}")


def speed_changes(scenario, speed: float) -> dict:
    """The scenario keys that set its platform's top speed to ``speed`` [m/s]."""
    traj = scenario.to_dict()["platform"]["trajectory"]
    kind = traj["type"]
    if kind in ("line", "circle", "figure8"):
        return {"platform.trajectory.speed": speed}
    if kind == "polyline":
        k = speed / max(traj["speeds"])
        return {"platform.trajectory.speeds": [v * k for v in traj["speeds"]]}
    if kind == "random":
        k = speed / traj["speed_max"]
        return {"platform.trajectory.speed_max": speed,
                "platform.trajectory.speed_min": traj["speed_min"] * k}
    raise ConfigError(f"platform.trajectory.type: {kind!r} has no speed to sweep")


# --- the plan -------------------------------------------------------------------------------

#: The sweep pseudo-key of ``--speed``: the platform's top speed [m/s] (:func:`speed_changes`).
SPEED_KEY = "speed"


@dataclass(frozen=True)
class Job:
    """One mission of a batch: ``index`` in the plan, the ``cell`` name (scenario, or
    ``<scenario>@<key>=<v>,...`` in a sweep), the cell's scenario (swept keys fixed, the
    ``randomize`` block kept), the seed and the swept values ``sets`` ((key, value), ...)."""

    index: int
    cell: str
    scenario: Scenario
    seed: int
    sets: tuple = ()


def parse_set(text: str) -> tuple[str, list]:
    """``KEY=V1,V2,...`` (the ``--set`` option) as (key, [values]); values are YAML
    scalars (``0.5``, ``true``, ``ground``); ConfigError naming the option otherwise."""
    import yaml

    key, sep, rest = text.partition("=")
    key = key.strip()
    if not sep or not key or not rest.strip():
        raise ConfigError(f"--set {text!r}: expected KEY=V1,V2,... (e.g. link.delay_s=0.02,0.05)")
    values = []
    for part in rest.split(","):
        try:
            v = yaml.safe_load(part.strip())
        except yaml.YAMLError:
            raise ConfigError(f"--set {text!r}: {part!r} is not a value") from None
        if v is None or isinstance(v, (dict, list)):
            raise ConfigError(f"--set {text!r}: {part!r} is not a single value")
        values.append(v)
    if len(set(map(repr, values))) != len(values):
        raise ConfigError(f"--set {text!r}: a value is repeated")
    return key, values


def _short(key: str) -> str:
    return key.rsplit(".", 1)[-1]


def _cells(scenario: Scenario, sweeps: Sequence[tuple[str, list]]) -> list[tuple[str, Scenario, tuple]]:
    if not sweeps:
        return [(scenario.name, scenario, ())]
    shorts = [_short(k) for k, _ in sweeps]
    if len(set(shorts)) != len(shorts):
        shorts = [k for k, _ in sweeps]
    out = []
    for combo in itertools.product(*[vals for _, vals in sweeps]):
        changes: dict = {}
        sets = []
        for (key, _), v in zip(sweeps, combo):
            sets.append((key, v))
            if key == SPEED_KEY:
                changes.update(speed_changes(scenario, float(v)))
            else:
                changes[key] = v
        try:
            sc = scenario.fixing(changes)
        except ConfigError as exc:
            raise ConfigError(f"--set on {scenario.name!r}: {exc}") from None
        if [k for k, _ in sweeps] == [SPEED_KEY]:
            name = f"{scenario.name}@{float(combo[0]):g}"          # the --speed names
        else:
            name = scenario.name + "@" + ",".join(f"{s}={_fmt_value(v)}"
                                                  for s, v in zip(shorts, combo))
        out.append((name, sc.with_overrides(name=name), tuple(sets)))
    return out


def _fmt_value(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def plan(scenarios: Iterable, seeds: Sequence[int], sweeps: Sequence[tuple[str, list]] = ()
         ) -> list[Job]:
    """The jobs of a batch, cell-major (scenario, then sweep cell), then seed.

    scenarios: names, paths or :class:`Scenario`; seeds: the seed list (each replaces the
    scenario's own); sweeps: [(key, values), ...], a grid over every key (``speed`` is the
    platform's top speed, :func:`speed_changes`), each value checked on every scenario.
    """
    loaded = [load_scenario(s) if isinstance(s, (str, pathlib.Path)) else s for s in scenarios]
    names = [sc.name for sc in loaded]
    if len(set(names)) != len(names):
        raise ConfigError(f"scenarios: a name is repeated ({', '.join(names)})")
    if not seeds:
        raise ConfigError("seeds: at least one seed is needed")
    jobs: list[Job] = []
    for sc in loaded:
        for name, cell, sets in _cells(sc, sweeps):
            for seed in seeds:
                jobs.append(Job(len(jobs), name, cell, int(seed), sets))
    return jobs


# --- one mission ----------------------------------------------------------------------------

@dataclass(frozen=True)
class RunSpec:
    """What every job of a batch shares: the controller, its settings (None = shipped),
    the nodes' configuration and whether the ``randomize`` blocks are drawn."""

    controller: str = "mpc"
    config: MissionConfig | None = None
    controller_settings: Any = None
    randomize: bool = True


def _cause(res) -> str:
    # Developer "guidance" adds a named cause to MissionResult; fall back to the outcome.
    cause = getattr(res, "cause", None)
    return cause if cause else (res.failure or "")


def mission_row(job: Job, res, draws: Mapping[str, Any]) -> dict:
    """The table row of one mission: :data:`ROW_COLUMNS`, then ``set:<key>`` and
    ``draw:<key>`` for every swept and drawn value (vectors as lists)."""
    row = {"job": job.index, "scenario": job.cell, "base_scenario": job.cell.split("@")[0],
           "seed": job.seed, "controller": res.controller, "landed": bool(res.landed),
           "outcome": "landed" if res.landed else (res.failure or "failed"),
           "cause": "" if res.landed else _cause(res)}
    for k in ROW_COLUMNS[8:]:
        v = getattr(res, k)
        row[k] = None if v is None else round(float(v), 6)
    for k, v in job.sets:
        row[f"set:{k}"] = v
    for k, v in sorted(draws.items()):
        row[f"draw:{k}"] = v
    return row


def run_job(job: Job, spec: RunSpec) -> dict:
    """Fly one job; the runs-file record ``{"job", "row", "transitions"}`` (plain JSON
    types, so it is the same whichever process or machine ran it)."""
    sc = job.scenario.with_overrides(seed=job.seed)
    draws: dict = {}
    if spec.randomize:
        sc, draws = sc.realize()
    else:
        sc = sc.nominal()
    res, _ = run_mission(sc, spec.controller, config=spec.config,
                         controller_settings=spec.controller_settings)
    record = {"job": job.index, "row": mission_row(job, res, draws),
              "transitions": [[round(t, 3), a, b, why] for t, a, b, why in res.transitions]}
    return json.loads(json.dumps(record))


def _run_job_star(args):
    return run_job(*args)


def _ignore_sigint() -> None:
    # Workers: Ctrl-C reaches the whole process group; only the parent decides. SIGTERM
    # (the parent's terminate()) ends a worker, whatever handler the fork gave it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


# --- execution ------------------------------------------------------------------------------

class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_batch`: ``results`` holds the missions that finished (in job
    order, each as a full run would have it), ``planned`` how many were asked for."""

    def __init__(self, results: list, planned: int):
        super().__init__(f"interrupted after {len(results)} of {planned} missions")
        self.results, self.planned = results, planned


class BatchIncomplete(RuntimeError):
    """Some missions did not finish (a lost worker, a dead scheduler, a mission raising):
    ``results`` the finished ones (job order), ``missing`` {job index: reason}."""

    def __init__(self, results: list, missing: Mapping[int, str], planned: int):
        first = next(iter(missing.values()), "")
        super().__init__(f"{len(missing)} of {planned} missions did not finish "
                         f"(first: {first})")
        self.results, self.missing, self.planned = results, dict(missing), planned


def execute(jobs: Sequence[Job], spec: RunSpec, workers: int = 1, on_record=None,
            scheduler: str | None = None, scheduler_file: str | None = None,
            client=None) -> tuple[dict, dict]:
    """Run ``jobs`` (seed-major); returns ({job index: record}, {job index: reason it is
    missing}).

    workers <= 1 and no cluster: serially here; else a local process pool of ``workers``
    processes; ``scheduler`` (``tcp://host:8786``), ``scheduler_file`` or a ``client``
    (a ``distributed.Client``): on that Dask cluster. ``on_record(record)`` is called in
    this process as each mission finishes (write it down there: a later Ctrl-C keeps it).
    KeyboardInterrupt propagates with the records so far in ``exc.records``.
    """
    done: dict[int, dict] = {}
    missing: dict[int, str] = {}
    # Submitted seed-major (every cell's first seed, then every cell's second, ...): a batch
    # cut short is a balanced sample of its cells, not the first cells complete. Records
    # keep their job index, so the order changes nothing else.
    jobs = sorted(jobs, key=lambda j: (j.seed, j.index))

    def finished(rec):
        done[rec["job"]] = rec
        if on_record:
            on_record(rec)

    pool = not (scheduler or scheduler_file or client is not None) and workers > 1 \
        and len(jobs) > 1
    # SIGTERM (a batch system's time limit, `kill`) ends a batch as Ctrl-C does: what
    # finished is kept and reported. The pool installs its own handlers.
    old = None
    if not pool and threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        if scheduler or scheduler_file or client is not None:
            from mpc_landing.core.evaluation.cluster import run_on_dask

            run_on_dask(jobs, spec, finished, missing, scheduler=scheduler,
                        scheduler_file=scheduler_file, client=client)
        elif not pool:
            for job in jobs:
                finished(run_job(job, spec))
        else:
            _run_pool(jobs, spec, workers, finished, missing)
    except KeyboardInterrupt as exc:
        exc.records = done
        raise
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
    return done, missing


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _run_pool(jobs, spec, workers, finished, missing) -> None:
    import concurrent.futures as cf
    import multiprocessing

    # Ctrl-C only sets a flag, checked between results: a KeyboardInterrupt raised in the
    # middle of the pool's own bookkeeping (a fork, a weakref callback) can be lost.
    stop = threading.Event()
    old = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, lambda signum, frame: stop.set())
    pool = cf.ProcessPoolExecutor(min(workers, len(jobs)), initializer=_ignore_sigint,
                                  mp_context=multiprocessing.get_context())
    futures = {}
    try:
        for job in jobs:
            if stop.is_set():
                raise KeyboardInterrupt
            futures[pool.submit(run_job, job, spec)] = job.index
        pending = set(futures)
        while pending:
            if stop.is_set():
                raise KeyboardInterrupt
            done, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            for fut in sorted(done, key=futures.get):
                try:
                    finished(fut.result())
                except Exception as exc:              # a lost worker (BrokenProcessPool) too
                    missing[futures[fut]] = f"{type(exc).__name__}: {exc}"
    except BaseException:
        # Nothing half-finished is kept; the running missions' processes are ended.
        for fut in futures:
            fut.cancel()
        procs = getattr(pool, "_processes", None) or {}
        for p in list(procs.values()):
            p.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    pool.shutdown(wait=True)


def run_batch(scenarios, seeds: int, controller: str = "mpc", jobs: int = 2,
              config: MissionConfig | None = None, progress=None, seed0: int = 0,
              controller_settings=None, speeds=None, sweeps=(), randomize: bool = True,
              scheduler: str | None = None, scheduler_file: str | None = None):
    """Run ``seeds`` missions per scenario cell; returns the rows (:func:`mission_row`) in
    job order (cell-major, then seed).

    scenarios: names, paths or Scenarios; seeds are ``seed0 .. seed0 + seeds - 1`` (the
    scenario's own seed is replaced); sweeps: [(key, values)] (``speeds`` = a ``speed``
    sweep). ``progress(row)`` is called as each mission finishes. Ctrl-C:
    :class:`BatchInterrupted` with the finished rows; a lost mission: :class:`BatchIncomplete`.
    """
    planned = 0
    try:
        sweeps = list(sweeps)
        if speeds:
            sweeps.append((SPEED_KEY, list(speeds)))
        work = plan(scenarios, range(seed0, seed0 + seeds), sweeps)
        planned = len(work)
        spec = RunSpec(controller, config or MissionConfig.shipped(), controller_settings,
                       randomize)
        done, missing = execute(work, spec, jobs, scheduler=scheduler,
                                scheduler_file=scheduler_file,
                                on_record=(lambda rec: progress(rec["row"])) if progress else None)
    except KeyboardInterrupt as exc:
        recs = getattr(exc, "records", {})
        raise BatchInterrupted([recs[i]["row"] for i in sorted(recs)], planned) from None
    rows = [done[i]["row"] for i in sorted(done)]
    if missing:
        raise BatchIncomplete(rows, missing, planned)
    return rows


# --- the runs file (JSONL) ------------------------------------------------------------------

class RunsFile:
    """``runs.jsonl``: a header line ``{"batch": id, "stamp": ..., "planned": n}``, then one
    record per finished mission, appended and flushed as it finishes (a Ctrl-C, a kill or a
    lost worker keeps every finished mission). :meth:`open` refuses a file of another batch;
    a torn last line (a kill while writing) is ignored and rewritten."""

    def __init__(self, path: pathlib.Path, header: dict, records: dict):
        self.path, self.header, self.records = path, header, records
        self._f = None

    @classmethod
    def open(cls, path, header: dict, resume: bool) -> "RunsFile":
        path = pathlib.Path(path)
        records: dict[int, dict] = {}
        if path.exists() and path.stat().st_size > 0:
            if not resume:
                raise ConfigError(f"{path}: exists (a batch was started there); add --resume "
                                  f"to complete it, or choose another --out")
            lines = path.read_text().splitlines()
            try:
                old = json.loads(lines[0])
            except (json.JSONDecodeError, IndexError):
                raise ConfigError(f"{path}: not a runs file (no header line)") from None
            if old.get("batch") != header["batch"]:
                raise ConfigError(
                    f"{path}: holds batch {old.get('batch')}, this command is batch "
                    f"{header['batch']} (a different configuration, scenario, controller or "
                    f"seed list); run the same command to resume, or choose another --out")
            good = [lines[0]]
            for line in lines[1:]:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue                           # torn by a kill mid-write
                if rec.get("job") is not None and rec["job"] not in records:
                    records[rec["job"]] = rec
                    good.append(line)
            path.write_text("\n".join(good) + "\n")
            header = old
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps(header) + "\n")
        return cls(path, header, records)

    def append(self, record: dict) -> None:
        if self._f is None:
            self._f = open(self.path, "a")
        self._f.write(json.dumps(record) + "\n")
        self._f.flush()
        self.records[record["job"]] = record

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def read_runs(path) -> tuple[dict, list[dict]]:
    """(header, records in job order) of a runs file."""
    lines = pathlib.Path(path).read_text().splitlines()
    header = json.loads(lines[0])
    recs = {}
    for line in lines[1:]:
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        recs.setdefault(rec["job"], rec)
    return header, [recs[i] for i in sorted(recs)]


# --- stamping -------------------------------------------------------------------------------

def _canon(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _canon(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, Mapping):
        return {str(k): _canon(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_canon(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _canon(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    return obj


def config_hash(obj: Any) -> str:
    """16 hex digits of the SHA-256 of ``obj``'s canonical JSON (dataclasses field by field,
    sorted keys): equal configurations, equal hashes."""
    text = json.dumps(_canon(obj), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def code_hash(root: pathlib.Path | None = None) -> str:
    """16 hex digits of the SHA-256 of the ``mpc_landing`` package's Python sources (each
    file's path relative to the package, then its bytes, in sorted path order): two builds
    with the same parameter files but different code get different batch ids, also when
    they run from a copy that is no git checkout. ``root``: the package directory (default:
    the one this module is imported from)."""
    root = pathlib.Path(root) if root is not None else pathlib.Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        if "__pycache__" in f.parts:
            continue
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def package_version() -> str:
    try:
        from importlib.metadata import version

        return version("mpc_landing")
    except Exception:                                  # not installed (PYTHONPATH=.)
        return "unknown"


def git_commit(start: pathlib.Path | None = None) -> dict | None:
    """{"commit", "dirty"} of the mpc_landing checkout the code runs from, or of the current
    directory if it is an mpc_landing checkout; None outside one (an installed package)."""
    import subprocess

    here = pathlib.Path(__file__).resolve().parents[3]
    for d in ([start] if start else []) + [here, pathlib.Path.cwd()]:
        if not (d / "mpc_landing" / "__init__.py").is_file():
            continue
        try:
            top = subprocess.run(["git", "-C", str(d), "rev-parse", "--show-toplevel"],
                                 capture_output=True, text=True, timeout=10)
            # Only mpc_landing's own checkout (a venv inside it counts), not any repository
            # that happens to hold an installed copy.
            if top.returncode != 0 or not (pathlib.Path(top.stdout.strip()) / "mpc_landing"
                                           / "__init__.py").is_file():
                continue
            commit = subprocess.run(["git", "-C", str(d), "rev-parse", "HEAD"],
                                    capture_output=True, text=True, timeout=10)
            if commit.returncode != 0:
                continue
            dirty = subprocess.run(["git", "-C", str(d), "status", "--porcelain",
                                    "--untracked-files=no"], capture_output=True, text=True,
                                   timeout=10)
            return {"commit": commit.stdout.strip(), "dirty": bool(dirty.stdout.strip()),
                    "where": "package" if d == here else "cwd"}
        except (OSError, subprocess.SubprocessError):
            continue
    return None


def mpc_settings_of(spec: RunSpec):
    """The controller settings a batch flies (the shipped ones when none are given)."""
    if spec.controller_settings is not None:
        return spec.controller_settings
    if spec.controller in ("mpc", "mpc_paper"):
        from mpc_landing.core.flight.mpc import load_settings

        return load_settings("default" if spec.controller == "mpc" else "paper")
    from mpc_landing.core.evaluation.mission import make_controller

    return make_controller(spec.controller).settings


def batch_stamp(jobs: Sequence[Job], spec: RunSpec, seeds: Sequence[int],
                sweeps: Sequence[tuple[str, list]] = ()) -> dict:
    """What makes a batch reproducible and comparable: package version, git commit (when
    run from a checkout), a hash of each configuration (every scenario cell, the
    controller's settings, guidance, estimator, mocap bridge), of the seed list and of the
    package's source code (:func:`code_hash`); the ``batch`` id hashes all of them (not the
    version or commit)."""
    config = spec.config or MissionConfig.shipped()
    cells = {}
    for job in jobs:
        cells.setdefault(job.cell, config_hash(job.scenario.to_dict()))
    seeds = [int(s) for s in seeds]
    hashes = {"scenarios": cells,
              "controller": config_hash({"name": spec.controller,
                                         "settings": mpc_settings_of(spec)}),
              "guidance": config_hash(config.guidance),
              "estimator": config_hash(config.estimator),
              "mocap_bridge": config_hash({"mocap": config.mocap, "camera": config.camera}),
              "seeds": config_hash(seeds),
              "code": code_hash()}
    ident = {"hashes": hashes, "randomize": spec.randomize, "sweeps": _canon(list(sweeps)),
             "jobs": len(jobs)}
    return {"batch": config_hash(ident), "package_version": package_version(),
            "git": git_commit(), "controller": spec.controller, "randomize": spec.randomize,
            "seeds": {"first": min(seeds), "last": max(seeds), "count": len(seeds),
                      "contiguous": seeds == list(range(seeds[0], seeds[0] + len(seeds)))},
            "sweeps": _canon(list(sweeps)), "config_hashes": hashes}


def format_stamp(stamp: dict) -> str:
    """Two lines under a table: where the figures come from."""
    git = stamp.get("git")
    g = ("no checkout" if not git else
         f"git {git['commit'][:10]}{' (dirty)' if git['dirty'] else ''}")
    s = stamp["seeds"]
    seeds = (f"seeds {s['first']}..{s['last']}" if s["contiguous"]
             else f"{s['count']} seeds {s['first']}..{s['last']} (not contiguous)")
    h = stamp["config_hashes"]
    cells = h["scenarios"]
    scen = (", ".join(f"{k} {v[:8]}" for k, v in cells.items()) if len(cells) <= 6
            else f"{len(cells)} cells {config_hash(cells)[:8]}")
    return (f"batch {stamp['batch']}: mpc_landing {stamp['package_version']}, {g}, "
            f"controller {stamp['controller']}, {seeds} (hash {h['seeds'][:8]}), "
            f"{'randomized' if stamp['randomize'] else 'nominal'}\n"
            f"config hashes: controller {h['controller'][:8]}, guidance {h['guidance'][:8]}, "
            f"estimator {h['estimator'][:8]}, mocap_bridge {h['mocap_bridge'][:8]}"
            f"{', code ' + h['code'][:8] if 'code' in h else ''}; scenarios {scen}")


# --- statistics -----------------------------------------------------------------------------

def _rowish(r) -> dict:
    """A row from a row or a MissionResult (so callers holding either can summarize)."""
    if isinstance(r, Mapping):
        return r
    return {"scenario": r.scenario, "seed": r.seed, "landed": bool(r.landed),
            "cause": "" if r.landed else _cause(r),
            **{k: getattr(r, k) for k in ROW_COLUMNS[8:]}}


def _stats(values, keys=("median", "p95", "max")) -> dict:
    a = np.array([v for v in values if v is not None], dtype=float)
    if a.size == 0:
        return {k: None for k in keys}
    fns = {"median": np.median, "p95": lambda x: np.percentile(x, 95), "max": np.max,
           "mean": np.mean}
    return {k: round(float(fns[k](a)), 4) for k in keys}


def _summary_of(rs: list) -> dict:
    ok = [r for r in rs if r["landed"]]
    lo, hi = wilson_interval(len(ok), len(rs))
    errs = [r["touchdown_error_m"] for r in rs if r["touchdown_error_m"] is not None]
    speeds = [r["relative_touchdown_speed_mps"] for r in rs
              if r["relative_touchdown_speed_mps"] is not None]
    return {
        "runs": len(rs),
        "landed": len(ok),
        "success_rate": round(len(ok) / len(rs), 4),
        "success_ci95": [round(lo, 4), round(hi, 4)],
        # over the landed runs
        "touchdown_error_m": _stats([r["touchdown_error_m"] for r in ok]),
        "relative_touchdown_speed_mps": _stats([r["relative_touchdown_speed_mps"] for r in ok]),
        "time_to_land_s": _stats([r["mission_time_s"] for r in ok], ("median", "p95")),
        # 95 % intervals of the two p95 (quantile_interval; None: too few runs for that end)
        "p95_ci95": {
            k: [None if b is None else round(b, 4) for b in
                quantile_interval([r[k] for r in ok])]
            for k in ("touchdown_error_m", "relative_touchdown_speed_mps")},
        # over every run that touched down (the pad for the error; anything for the speed)
        "worst_all_runs": {
            "touchdown_error_m": round(float(max(errs)), 4) if errs else None,
            "relative_touchdown_speed_mps": round(float(max(speeds)), 4) if speeds else None,
            "runs_without_pad_touchdown": len(rs) - len(errs),
        },
        "failures": dict(sorted(collections.Counter(r["cause"] or "failed"
                                                    for r in rs if not r["landed"]).items(),
                                key=lambda kv: (-kv[1], kv[0]))),
    }


def summarize(results, total: bool = False) -> dict:
    """Per scenario cell: runs, success over all runs and its Wilson 95 % interval,
    touchdown error and relative touchdown speed (median, p95, max) and time to land
    over the landed runs, the worst error and speed over all runs that touched down, and
    the failures by cause. ``total``: an ``"ALL"`` entry over every run as well."""
    rows = [_rowish(r) for r in results]
    by = collections.defaultdict(list)
    for r in rows:
        by[r["scenario"]].append(r)
    out = {name: _summary_of(rs) for name, rs in by.items()}
    if total and len(by) > 1:
        out["ALL"] = _summary_of(rows)
    return out


def format_table(summary: dict, stamp: dict | None = None) -> str:
    """A text table of :func:`summarize`'s output, with its stamp under it."""
    width = max([8] + [len(name) for name in summary])
    head = (f"{'scenario':<{width}} {'runs':>5} {'success':>8} {'95% CI':>12} {'err med':>8} "
            f"{'err p95':>8} {'p95 CI [cm]':>12} {'err max':>8} {'v p95':>5} "
            f"{'p95 CI':>12} {'v max':>5} {'worst err':>9} "
            f"{'worst v':>7} {'T med':>6}  failures")
    lines = [head, "-" * len(head)]

    def cm(x):
        return "-" if x is None else f"{100 * x:.1f}cm"

    def mps(x):
        return "-" if x is None else f"{x:.2f}"

    def interval(pair, fmt, p95):
        # no landed run: '-'; an end the runs are too few to bound: '?'
        if p95 is None:
            return "-"
        return "[" + ", ".join("?" if b is None else fmt(b) for b in pair) + "]"

    for name, s in summary.items():
        e, v, t = s["touchdown_error_m"], s["relative_touchdown_speed_mps"], s["time_to_land_s"]
        w = s.get("worst_all_runs", {})
        p95ci = s["p95_ci95"]
        lo, hi = s["success_ci95"]
        ci = f"[{100 * lo:.1f}, {100 * hi:.1f}]"
        fails = ", ".join(f"{k} {n}" for k, n in s["failures"].items()) or "none"
        tm = "-" if t["median"] is None else f"{t['median']:.1f}s"
        e_ci = interval(p95ci["touchdown_error_m"], lambda b: f"{100 * b:.1f}", e["p95"])
        v_ci = interval(p95ci["relative_touchdown_speed_mps"], mps, v["p95"])
        lines.append(f"{name:<{width}} {s['runs']:>5} {100 * s['success_rate']:>7.1f}% {ci:>12} "
                     f"{cm(e['median']):>8} {cm(e['p95']):>8} {e_ci:>12} {cm(e.get('max')):>8} "
                     f"{mps(v['p95']):>5} {v_ci:>12} {mps(v.get('max')):>5} "
                     f"{cm(w.get('touchdown_error_m')):>9} "
                     f"{mps(w.get('relative_touchdown_speed_mps')):>7} {tm:>6}  {fails}")
    lines.append("err, v (relative touchdown speed [m/s]), T (take-off to motors off): landed "
                 "runs; worst: every run that touched down (the pad for err); p95 CI: the "
                 "p95's distribution-free 95 % interval ('?': too few runs to bound that end)")
    if stamp:
        lines.append(format_stamp(stamp))
    return "\n".join(lines)


# --- tables ---------------------------------------------------------------------------------

def table_columns(rows: Sequence[Mapping]) -> list[str]:
    """:data:`ROW_COLUMNS`, then the sorted ``set:`` and ``draw:`` columns of any row."""
    extra = sorted({k for r in rows for k in r if k not in ROW_COLUMNS},
                   key=lambda k: (not k.startswith("set:"), k))
    return list(ROW_COLUMNS) + extra


def write_csv(rows: Sequence[Mapping], path) -> None:
    """One line per mission; a missing value is empty, a vector value JSON (``[0.1, 0.2]``)."""
    import csv

    cols = table_columns(rows)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow(["" if r.get(c) is None else
                        json.dumps(r[c]) if isinstance(r.get(c), (list, dict)) else r[c]
                        for c in cols])


def parquet_available() -> bool:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


def write_parquet(rows: Sequence[Mapping], path) -> None:
    """The same table as Parquet (pyarrow, the optional extra ``mpc_landing[parquet]``);
    ImportError naming the extra without it. A vector value is stored as JSON text."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError("Parquet needs pyarrow: pip install 'mpc_landing[parquet]'") from None
    cols = table_columns(rows)
    data = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        if any(isinstance(v, (list, dict)) for v in vals):
            vals = [None if v is None else json.dumps(v) for v in vals]
        elif any(isinstance(v, float) for v in vals) and all(
                v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
                for v in vals):
            vals = [None if v is None else float(v) for v in vals]
        data[c] = vals
    pq.write_table(pa.table(data), path)


def write_trace(log, path) -> None:
    """One mission's :class:`MissionLog` as CSV: t [s], uav/platform/reference/target x y z
    [m; map], mode, tilt [deg], detected, thrust [0..1]."""
    import csv

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s"] + [f"{b}_{a}_m" for b in ("uav", "platform", "reference", "target")
                              for a in "xyz"] + ["mode", "tilt_deg", "detected", "thrust"])
        for i, t in enumerate(log.t):
            w.writerow([f"{t:.3f}"] + [f"{v:.5f}" for b in (log.uav, log.platform,
                                                            log.reference, log.target)
                                       for v in b[i]]
                       + [log.mode[i], f"{log.tilt_deg[i]:.3f}", int(log.detected[i]),
                          f"{log.thrust[i]:.5f}"])


def rows_of(records: Iterable[Mapping]) -> list[dict]:
    """The rows of runs-file records, in job order."""
    return [r["row"] for r in sorted(records, key=lambda r: r["job"])]


Progress = Callable[[dict], None]
