"""``mpc-landing bench mpc``: controller step and QP solve timings, printed and as JSON.

A closed loop of the ``paper`` configuration on the ideal plant with 2 m steps every 3 s,
so the tilt bounds are active in part of the steps; then the flight default on the PX4-like
plant; then the paper's weights at n_p = n_c = 10, 20, 50. "step" is the whole controller
step (state in -> QP update -> solve -> command out), "solve" the QP call alone.
"""

from __future__ import annotations

import dataclasses
import json
import platform

import numpy as np

from mpc_landing.core.flight.mpc import PositionMPC, load_settings
from mpc_landing.core.flight.types import Reference
from mpc_landing.core.sim.linear_plant import (
    LinearPlant,
    LinearPlantParams,
    run_closed_loop,
)

STEPS = 3000


def stats_us(seconds) -> dict:
    a = np.asarray(seconds) * 1e6
    return {"median": round(float(np.median(a)), 2), "p90": round(float(np.percentile(a, 90)), 2),
            "p99": round(float(np.percentile(a, 99)), 2), "max": round(float(a.max()), 2)}


def closed_loop_timings(settings, plant_params, steps: int = STEPS):
    """(step times, solve times, fraction of steps with an active bound) [s]: 2 m steps in
    x every 3 s, so the tilt bounds are active in part of the steps."""
    period = 150 * settings.ts_s

    def reference(t):
        return Reference(t, np.array([2.0 if int(t / period + 1e-9) % 2 else 0.0, 0.0, 1.0]),
                         yaw=0.0)

    plant = LinearPlant(plant_params, position=(0.0, 0.0, 1.0))
    log = run_closed_loop(PositionMPC(settings), plant, reference, steps * settings.ts_s)
    return log.step_time_s, log.solve_time_s, float(np.mean(log.active > 0)), log.qp_time_s


def run_bench(steps: int = STEPS, progress=None) -> dict:
    paper = load_settings("paper")
    default = load_settings("default")
    ideal, px4 = LinearPlantParams(), LinearPlantParams(tau_s=0.165, delay_s=0.08)
    out: dict = {"machine": {"python": platform.python_version(), "cpu": platform.processor() or platform.machine()}}
    active_fraction = None
    for backend in ("proxsuite", "daqp"):
        st, so, act, sq = closed_loop_timings(dataclasses.replace(paper, solver=backend), ideal,
                                              steps)
        active_fraction = act if active_fraction is None else active_fraction
        dst, dso, _, dsq = closed_loop_timings(dataclasses.replace(default, solver=backend), px4,
                                               steps)
        block = {"step_us": stats_us(st), "solve_us": stats_us(so), "qp_us": stats_us(sq),
                 "step_over_qp": round(float(np.median(st) / np.median(sq)), 2),
                 "default_step_us": stats_us(dst), "default_solve_us": stats_us(dso),
                 "default_qp_us": stats_us(dsq),
                 "default_step_over_qp": round(float(np.median(dst) / np.median(dsq)), 2),
                 "active_fraction": round(act, 3), "horizon_scaling": {}}
        for n in (10, 20, 50):
            cfg = dataclasses.replace(paper, solver=backend, n_p=n, n_c=n)
            hs, hso, _, _ = closed_loop_timings(cfg, ideal, max(steps // 3, 500))
            block["horizon_scaling"][str(n)] = {"step_us": stats_us(hs), "solve_us": stats_us(hso)}
        out[backend] = block
        if progress:
            progress(backend)
    st, _, _, _ = closed_loop_timings(dataclasses.replace(paper, solver="unconstrained"), ideal,
                                      steps)
    out["closed_form_us"] = stats_us(st)
    out["active_fraction"] = round(active_fraction, 3)
    out["steps"] = steps
    return out


def print_table(res: dict) -> None:
    def row(name, s):
        return f"  {name:<34} {s['median']:>9.1f} {s['p90']:>9.1f} {s['p99']:>9.1f} {s['max']:>9.1f}"
    print(f"MPC timings over {res['steps']} closed-loop steps [us]; "
          f"active bound in {100 * res['active_fraction']:.0f} % of the paper steps")
    print(f"  {'':<34} {'median':>9} {'p90':>9} {'p99':>9} {'max':>9}")
    for b in ("proxsuite", "daqp"):
        blk = res[b]
        print(row(f"{b}: paper step", blk["step_us"]))
        print(row(f"{b}: paper QP update + solve", blk["qp_us"]))
        print(row(f"{b}: paper solve", blk["solve_us"]))
        print(row(f"{b}: default step (n_p=25)", blk["default_step_us"]))
        print(row(f"{b}: default QP update + solve", blk["default_qp_us"]))
        print(row(f"{b}: default solve", blk["default_solve_us"]))
        for n, h in blk["horizon_scaling"].items():
            print(row(f"{b}: step at n_p=n_c={n}", h["step_us"]))
    print(row("closed form eq. (31): step", res["closed_form_us"]))
    for b in ("proxsuite", "daqp"):
        blk = res[b]
        print(f"  {b}: step / (QP update + solve), medians: paper {blk['step_over_qp']:.2f}x, "
              f"default {blk['default_step_over_qp']:.2f}x")


def main(args) -> int:
    from tqdm import tqdm
    with tqdm(total=2, desc="bench mpc", unit="backend") as bar:
        res = run_bench(args.steps, progress=lambda _b: bar.update(1))
    print_table(res)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


def mission_speed(repeats: int = 3, scenarios=("default", "circle_0p5", "line_1p0")) -> dict:
    """Sim-seconds per wall-second of the ROS-free mission runner (best of ``repeats``)."""
    import time as _time

    from mpc_landing.core.evaluation.mission import run_mission

    out = {}
    for name in scenarios:
        best = None
        for _ in range(repeats):
            t0 = _time.perf_counter()
            res, _ = run_mission(name, "mpc")
            wall = _time.perf_counter() - t0
            ratio = res.sim_time_s / wall
            best = ratio if best is None else max(best, ratio)
        out[name] = {"sim_time_s": round(res.sim_time_s, 2), "realtime_factor": round(best, 1)}
    return out


def mission_main(args) -> int:
    res = mission_speed()
    print("ROS-free mission runner, controller mpc (best of 3):")
    for name, r in res.items():
        print(f"  {name:<12} {r['sim_time_s']:>7.1f} sim s   {r['realtime_factor']:>6.1f}x real time")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


def cli_main(args) -> int:
    """``mpc-landing bench mpc|mission|graph|lockstep|plumbing``."""
    # Options of one benchmark given to another are named, not ignored.
    takes = {"mpc": {"steps", "json"}, "mission": {"json"}, "plumbing": {"json"},
             "graph": {"config", "plot", "logs", "json"}, "lockstep": {"config", "json"}}
    given = {name for name, default in (("config", None), ("plot", None), ("logs", None),
                                        ("json", None), ("steps", STEPS))
             if getattr(args, name, default) != default}
    unused = sorted(given - takes[args.what])
    if unused:
        print(f"mpc-landing bench {args.what}: error: "
              f"{', '.join('--' + u for u in unused)} does not apply to this benchmark")
        return 2
    if args.what == "plumbing":
        from mpc_landing.cli import bench_plumbing

        return bench_plumbing.main(args)
    if args.what in ("graph", "lockstep"):
        from mpc_landing.cli import bench_graph

        if args.what == "lockstep":
            return bench_graph.lockstep_main(args)
        return bench_graph.main(args)
    return main(args) if args.what == "mpc" else mission_main(args)

