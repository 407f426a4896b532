"""``mpc-landing mission|eval|compare|faults``: the ROS-free evaluations behind the CLI."""

from __future__ import annotations

import json
import os
import sys


def _mission_config(args):
    """MissionConfig from the shipped params files, with --guidance-config /
    --estimator-config (params files of those nodes) and --estimator applied; the
    controller settings from --mpc-config (None = shipped)."""
    import dataclasses

    from mpc_landing.core.evaluation.mission import MissionConfig
    from mpc_landing.core.flight import node_params
    from mpc_landing.core.flight.params_file import load_node_params

    cfg = MissionConfig.shipped()
    if getattr(args, "guidance_config", None):
        g = load_node_params(args.guidance_config, node_params.GuidanceParams, "guidance")
        cfg = dataclasses.replace(cfg, guidance=g.guidance)
    if getattr(args, "estimator_config", None):
        e = load_node_params(args.estimator_config, node_params.TargetEstimatorParams,
                             "target_estimator")
        cfg = dataclasses.replace(cfg, estimator=e.estimator)
    if getattr(args, "estimator", None):
        method, _, model = args.estimator.partition("-")
        est = dataclasses.replace(cfg.estimator, method=method,
                                  **({"model": model} if model else {}))
        cfg = dataclasses.replace(cfg, estimator=est)
    settings = None
    if getattr(args, "mpc_config", None):
        from mpc_landing.core.flight.mpc import load_settings
        settings = load_settings(args.mpc_config)
    return cfg, settings


def mission_main(args) -> int:
    from tqdm import tqdm

    from mpc_landing.cli.plots import plot_mission
    from mpc_landing.core.sim.scenarios import load_scenario

    sc = load_scenario(args.scenario)
    if args.seed is not None:
        sc = sc.with_overrides(seed=args.seed)
    draws = {}
    if args.nominal:
        sc = sc.nominal()
    else:
        sc, draws = sc.realize()
    config, settings = _mission_config(args)
    if getattr(args, "vehicle", None):
        from mpc_landing.core.evaluation.robustness import vehicle_mission
        from mpc_landing.core.flight.vehicle import load_vehicle
        vehicle = load_vehicle(args.vehicle)
        sc, config, settings = vehicle_mission(sc, vehicle, args.controller, settings, config)
        print(f"vehicle '{vehicle.name}': hover thrust {vehicle.hover_thrust:g}, inner loop "
              f"tau {vehicle.attitude_tau_s:g} s / delay {vehicle.attitude_delay_s:g} s, gear "
              f"{vehicle.gear_height_m:g} m")
    with tqdm(total=int(sc.time_limit_s), desc=f"mission {sc.name}", unit="sim s",
              disable=not sys.stderr.isatty(), leave=False) as bar:
        from mpc_landing.core.evaluation.mission import MissionRunner
        runner = MissionRunner(sc, args.controller, config, log=bool(args.plot or args.trace),
                               controller_settings=settings)
        res = runner.run(progress=lambda t: bar.update(1))
    if draws:
        print("  drawn (randomize): " + ", ".join(f"{k} {_fmt(v)}" for k, v in draws.items()))
    for t, a, b, why in res.transitions:
        print(f"  t = {t:6.2f} s  {a:>8} -> {b:<8} {why}")
    status = "LANDED" if res.landed else f"FAILED ({res.failure})"
    print(f"{status}: scenario '{res.scenario}', controller '{res.controller}', seed {res.seed}")
    if res.touchdown_error_m is not None:
        print(f"  touchdown error {100 * res.touchdown_error_m:.1f} cm, relative touchdown speed "
              f"{res.relative_touchdown_speed_mps:.2f} m/s")
    if res.mission_time_s is not None:
        print(f"  mission time {res.mission_time_s:.1f} s (take-off to motors off)"
              + (f", {res.time_to_land_after_detection_s:.1f} s after first detection"
                 if res.time_to_land_after_detection_s is not None else ""))
    print(f"  max tilt {res.max_tilt_deg:.1f} deg")
    if args.json:
        _write_json(args.json, res.to_json() | {"draws": draws})
    if args.trace:
        from mpc_landing.core.evaluation.batch import write_trace
        write_trace(runner.log, args.trace)
        print(f"  trace: {args.trace} ({len(runner.log.t)} rows)")
    if args.plot:
        plot_mission(runner.log, res, args.plot)
        print(f"  plot: {args.plot}")
    return 0 if res.landed else 1


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def eval_main(args) -> int:
    """Writes every mission to ``<out>/runs.jsonl`` as it finishes; at the end (or on Ctrl-C,
    or when missions were lost) the table, ``runs.csv``, ``runs.parquet`` (with pyarrow),
    ``summary.json`` and the plots. Exit codes: 0 complete, 130 Ctrl-C, 1 missions lost
    (``--resume`` completes both)."""
    import pathlib

    from tqdm import tqdm

    from mpc_landing.core.evaluation import batch as B
    from mpc_landing.core.sim.scenarios import list_scenarios, load_scenario

    # Loaded before the progress bar starts, so a bad file is the only line printed.
    scenarios = [load_scenario(s) for s in (args.scenario or list_scenarios())]
    config, settings = _mission_config(args)
    if getattr(args, "vehicle", None):
        from mpc_landing.core.evaluation.robustness import vehicle_mission
        from mpc_landing.core.flight.vehicle import load_vehicle
        vehicle = load_vehicle(args.vehicle)
        flown = [vehicle_mission(sc, vehicle, args.controller, settings, config)
                 for sc in scenarios]
        scenarios = [f[0] for f in flown]
        config, settings = flown[0][1], flown[0][2]
    sweeps = [B.parse_set(text) for text in (args.set or [])]
    if args.speed:
        sweeps.append((B.SPEED_KEY, list(args.speed)))
    keys = [k for k, _ in sweeps]
    if len(set(keys)) != len(keys):
        from mpc_landing.core.flight.config import ConfigError
        raise ConfigError(f"--set: a key is swept twice ({', '.join(keys)})")
    if args.seeds < 1 or args.seed_offset < 0:
        from mpc_landing.core.flight.config import ConfigError
        raise ConfigError(f"--seeds {args.seeds} / --seed-offset {args.seed_offset}: "
                          f"need at least one seed and an offset >= 0")
    seeds = list(range(args.seed_offset, args.seed_offset + args.seeds))
    jobs = B.plan(scenarios, seeds, sweeps)
    spec = B.RunSpec(args.controller, config, settings, randomize=not args.nominal)
    stamp = B.batch_stamp(jobs, spec, seeds, sweeps)
    out = pathlib.Path(args.out or f"eval-{stamp['batch'][:12]}")
    runs = B.RunsFile.open(out / "runs.jsonl", {"batch": stamp["batch"], "stamp": stamp,
                                                "planned": len(jobs)}, resume=args.resume)
    todo = [j for j in jobs if j.index not in runs.records]
    if args.resume:
        print(f"resuming {out}: {len(jobs) - len(todo)} of {len(jobs)} missions already done")
    workers = args.jobs or os.cpu_count() or 1
    where = (f"Dask cluster {args.scheduler or args.scheduler_file}"
             if args.scheduler or args.scheduler_file else
             f"{min(workers, max(1, len(todo)))} local process(es)")
    print(f"eval: {len(jobs)} missions ({len(jobs) // len(seeds)} cells x {len(seeds)} seeds) "
          f"on {where}; runs file {runs.path}", flush=True)
    interrupted, missing = False, {}
    import time
    t0 = time.monotonic()
    with tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="eval", unit="mission") as bar:
        def record(rec):
            runs.append(rec)
            bar.update(1)
        try:
            _, missing = B.execute(todo, spec, workers, on_record=record,
                                   scheduler=args.scheduler, scheduler_file=args.scheduler_file)
        except KeyboardInterrupt:
            interrupted = True
        except (ImportError, ConnectionError) as exc:
            runs.close()
            print(f"mpc-landing eval: error: {exc}", file=sys.stderr)
            return 2
        finally:
            runs.close()
    wall = time.monotonic() - t0
    rows = B.rows_of(runs.records.values())
    left = [j for j in jobs if j.index not in runs.records]
    summary = B.summarize(rows, total=True)
    if interrupted or left:
        why = "interrupted" if interrupted else "missions lost"
        print(f"PARTIAL ({why}): {len(rows)} of {len(jobs)} missions finished")
    print(B.format_table(summary, stamp))
    print(f"{len(todo) - len(left)} missions in {wall:.0f} s wall on {where}")
    result = {"stamp": stamp, "partial": bool(left), "missions_planned": len(jobs),
              "missions_finished": len(rows), "wall_s": round(wall, 1),
              "missing": [{"job": j.index, "scenario": j.cell, "seed": j.seed,
                           "reason": missing.get(j.index, "not run (interrupted)")}
                          for j in left],
              "scenarios": summary}
    B.write_csv(rows, out / "runs.csv")
    written = [out / "runs.csv"]
    if B.parquet_available():
        B.write_parquet(rows, out / "runs.parquet")
        written.append(out / "runs.parquet")
    _write_json(out / "summary.json", result)
    written.append(out / "summary.json")
    if args.plots and rows:
        from mpc_landing.cli import plots

        plots.plot_error_cdfs(rows, out / "touchdown_error_cdf.png")
        plots.plot_speed_boxes(rows, out / "touchdown_speed_box.png")
        written += [out / "touchdown_error_cdf.png", out / "touchdown_speed_box.png"]
        if len(sweeps) == 2:
            for base, rs in plots._by(rows, "base_scenario").items():
                path = out / f"success_{base}.png"
                plots.plot_success_heatmap(rs, keys[0], keys[1], path,
                                           f"{base}: success over {keys[0]} x {keys[1]}")
                written.append(path)
            if len({r["base_scenario"] for r in rows}) > 1:
                plots.plot_success_heatmap(rows, keys[0], keys[1], out / "success_all.png",
                                           f"every scenario: success over {keys[0]} x {keys[1]}")
                written.append(out / "success_all.png")
    print("wrote " + ", ".join(str(p) for p in written))
    if args.json:
        trans = {r["job"]: r["transitions"] for r in runs.records.values()}
        _write_json(args.json, result | {
            "controller": args.controller, "seeds": args.seeds, "speeds": args.speed,
            "missions": [r | {"transitions": trans[r["job"]]} for r in rows]})
        if left:
            print(f"wrote the finished missions to {args.json}")
    if left:
        missed = sorted({j.cell for j in left})
        print(f"MISSING {len(left)} missions ({', '.join(missed[:6])}"
              f"{', ...' if len(missed) > 6 else ''})"
              + (f"; first reason: {next(iter(missing.values()))}" if missing else "")
              + f"; complete them: the same command with --resume --out {out}")
    if interrupted:
        return 130
    return 1 if left else 0


def _write_json(path: str, data) -> None:
    with open(path, "w") as f:
        json.dump(data, f, indent=1)


def compare_main(args) -> int:
    from tqdm import tqdm

    from mpc_landing.cli.plots import plot_compare
    from mpc_landing.core.evaluation.compare import COMPARED, format_table, run_compare

    with tqdm(total=len(COMPARED), desc="compare", unit="controller") as bar:
        res, traces = run_compare(progress=lambda _n: bar.update(1))
    print(format_table(res))
    if args.json:
        _write_json(args.json, res)
    if args.plot:
        plot_compare(traces, res, args.plot)
        print(f"plot: {args.plot}")
    return 0


def faults_main(args) -> int:
    from tqdm import tqdm

    from mpc_landing.core.evaluation.faults import FAULTS, format_table, run_matrix

    faults = [f for f in FAULTS if not args.fault or any(k in f.name for k in args.fault)]
    if not faults:
        print(f"mpc-landing faults: error: no fault matches {args.fault}", file=sys.stderr)
        return 2
    jobs = args.jobs or os.cpu_count() or 1
    with tqdm(total=len(faults), desc="faults", unit="fault") as bar:
        results = run_matrix(faults, args.scenario, args.seed, jobs=jobs,
                             progress=lambda r: bar.update(1))
    print(format_table(results))
    unsafe = [r.fault for r in results if not r.safe]
    print(f"{len(results) - len(unsafe)}/{len(results)} faults ended safely"
          + (f"; NOT safe: {', '.join(unsafe)}" if unsafe else ""))
    if args.json:
        _write_json(args.json, {"scenario": args.scenario, "seed": args.seed,
                                "faults": [r.to_json() for r in results]})
    return 0 if not unsafe else 1
