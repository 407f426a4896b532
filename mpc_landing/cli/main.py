"""``mpc-landing``: the project's command line (ROS-free evaluations and tools)."""

from __future__ import annotations

import argparse
import os
import sys

# Every matrix here is small (at most 200 x 200): a multi-threaded BLAS only adds thread
# wake-ups, and on a loaded 2-core machine it halved the mission runner's speed. Set before
# numpy is imported; an explicit setting in the environment wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: Position controllers the mission can fly (kept here so --help needs no heavy import).
CONTROLLERS = ("mpc", "mpc_paper", "pid", "lqr", "backstepping")


def _udp_port(text: str) -> int:
    """argparse type: a UDP port 1..65535."""
    try:
        port = int(text)
    except ValueError:
        port = 0
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"'{text}' is not a UDP port 1..65535")
    return port


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mpc-landing",
        description="Landing a quadrotor on a moving platform with linear MPC (ROS 2 Jazzy).")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    d = sub.add_parser("mpc-demo", help="the MPC alone on the light plant: the paper-style "
                       "waypoint sequence and a 1 m/s circular target, with a plot",
                       description="Fly the MPC on the light plant (ROS-free). The paper "
                       "configuration flies the ideal eq. (17) plant, the flight default a plant "
                       "with a PX4-like attitude lag (0.165 s) and 80 ms delay (override with --plant).")
    d.add_argument("--config", default="default", help="MPC configuration: default | paper | "
                   "path to a params file (default: default)")
    d.add_argument("--plant", choices=("ideal", "px4"), default=None,
                   help="light plant: ideal = eq. (17), px4 = 0.165 s attitude lag + 80 ms delay")
    d.add_argument("--plot", help="write the figure to this PNG")
    d.add_argument("--json", help="write the metrics to this JSON file")

    m = sub.add_parser("mission", help="one simulated landing mission (ROS-free), printing each "
                       "mode change, with the paper's Fig. 8 as a plot",
                       description="Fly one mission in the simulator with the guidance, estimator "
                       "and a position controller. Exit code 0 if it landed.")
    m.add_argument("--scenario", default="default", help="shipped scenario name or YAML file "
                   "(default: default)")
    m.add_argument("--controller", default="mpc", choices=CONTROLLERS,
                   help="mpc (flight default), mpc_paper (printed tuning), pid, lqr")
    m.add_argument("--mpc-config", help="MPC params file to fly instead of the shipped one")
    m.add_argument("--seed", type=int, help="override the scenario's seed")
    m.add_argument("--vehicle", help="vehicle file (shipped name: px4_sih, sim_default; or a "
                   "path): the simulated vehicle (hover thrust, inner loop, gear, camera) and "
                   "the controller's and guidance's vehicle parameters")
    m.add_argument("--nominal", action="store_true", help="fly the file's fixed values "
                   "(ignore its randomize: block; default: draw it for the seed, as eval does)")
    m.add_argument("--guidance-config", help="guidance params file to fly instead of the "
                   "shipped config/guidance.yaml")
    m.add_argument("--estimator-config", help="target_estimator params file to fly instead "
                   "of the shipped one")
    m.add_argument("--plot", help="write the figure to this PNG")
    m.add_argument("--trace", help="write the mission's 50 Hz time series to this CSV")
    m.add_argument("--json", help="write the result to this JSON file")

    e = sub.add_parser("eval", help="Monte Carlo over seeds, scenarios and sweeps, with a "
                       "table; local processes or a Dask cluster",
                       description="Run N seeded missions per scenario cell (each seed draws "
                       "the scenario's randomize: block) and report success over all runs "
                       "(Wilson 95 % interval), touchdown error and relative touchdown speed "
                       "over the landed runs and the worst over all, time to land and failures "
                       "by cause, stamped with the version, commit and configuration hashes. "
                       "Every mission is written to OUT/runs.jsonl as it finishes; then "
                       "OUT/runs.csv, runs.parquet, summary.json (and --plots).")
    e.add_argument("--scenario", action="append", help="scenario name or file (repeatable; "
                   "default: every shipped scenario)")
    e.add_argument("--seeds", type=int, default=50, help="missions per scenario cell "
                   "(default 50)")
    e.add_argument("--seed-offset", type=int, default=0, help="first seed (default 0): seeds "
                   "are OFFSET .. OFFSET + SEEDS - 1")
    e.add_argument("--jobs", type=int, help="parallel processes (default: all cores)")
    e.add_argument("--controller", default="mpc", choices=CONTROLLERS)
    e.add_argument("--mpc-config", help="MPC params file to fly instead of the shipped one")
    e.add_argument("--guidance-config", help="guidance params file instead of the shipped one")
    e.add_argument("--estimator-config", help="target_estimator params file instead of the "
                   "shipped one")
    e.add_argument("--set", action="append", metavar="KEY=V1,V2,...", help="sweep a scenario "
                   "key (dotted, vector element as key[i], e.g. link.delay_s=0.02,0.05); "
                   "repeatable: a grid; a swept key is no longer randomized")
    e.add_argument("--nominal", action="store_true", help="fly the files' fixed values "
                   "(ignore their randomize: blocks)")
    e.add_argument("--out", help="folder for runs.jsonl, tables, summary and plots (default: "
                   "eval-<batch id>)")
    e.add_argument("--resume", action="store_true", help="complete the batch in --out (the "
                   "same command): run only the missions not yet in runs.jsonl")
    e.add_argument("--plots", action="store_true", help="touchdown-error CDFs, speed box "
                   "plots, and with two swept keys success heat maps, into --out")
    e.add_argument("--scheduler", metavar="tcp://HOST:8786", help="run on this Dask "
                   "distributed scheduler (pip install 'mpc_landing[cluster]')")
    e.add_argument("--scheduler-file", help="run on the Dask cluster this scheduler file "
                   "names (dask-jobqueue, `dask scheduler --scheduler-file`)")
    e.add_argument("--estimator", choices=("paper", "kalman-cv", "kalman-ca", "kalman-ct",
                                           "kalman-imm"),
                   help="target filter instead of the shipped one (config/target_estimator.yaml: "
                   "kalman-ca); the other estimator settings stay as shipped")
    e.add_argument("--speed", type=float, action="append", help="sweep: fly every scenario "
                   "with its platform's top speed set to this [m/s] (repeatable; cells are "
                   "named <scenario>@<speed>)")
    e.add_argument("--vehicle", help="vehicle file (name or path), as for mission")
    e.add_argument("--json", help="write the summary and every mission to this JSON file")

    rb = sub.add_parser("robustness", help="the missions against a simulated inner loop "
                        "slower and later than the MPC models: a table and a heat map",
                        description="Emulate an inner loop of lag TAU and command-to-attitude "
                        "delay DELAY in the simulator (attitude gain and link delay, checked "
                        "by identification) and fly the scenarios against it, for every cell "
                        "of the grid: landed, max tilt, tilt oscillation (limit-cycle "
                        "amplitude), touchdown error and relative speed. Exit code 0 if every "
                        "mission landed.")
    rb.add_argument("--scenario", action="append", help="scenario (repeatable; default: every "
                    "shipped scenario)")
    rb.add_argument("--seeds", type=int, default=2, help="missions per scenario and cell "
                    "(default 2)")
    rb.add_argument("--tau", type=float, action="append", help="inner-loop lag [s] of the "
                    "grid (repeatable; default 0.15 0.165 0.25 0.33)")
    rb.add_argument("--delay", type=float, action="append", help="delay [s] of the grid "
                    "(repeatable; default 0.08 0.12 0.15 0.16)")
    rb.add_argument("--cell", action="append", help="TAU/DELAY [s] instead of the grid "
                    "(repeatable), e.g. 0.15/0.15")
    rb.add_argument("--controller", default="mpc", choices=CONTROLLERS)
    rb.add_argument("--mpc-config", help="MPC params file to fly instead of the shipped one")
    rb.add_argument("--jobs", type=int, help="parallel processes (default: all cores)")
    rb.add_argument("--plot", help="write the heat map to this PNG")
    rb.add_argument("--json", help="write the cells and every mission to this JSON file")

    idf = sub.add_parser("identify", help="fit the inner loop (dead time + first-order lag of "
                         "roll and pitch) from a recorded bag",
                         description="Fit tau * d(angle)/dt = gain * setpoint(t - delay) - "
                         "angle to roll and pitch: the MPC's attitude setpoint against the "
                         "measured attitude (px4/attitude if recorded, else uav/pose), with R2 "
                         "and NRMSE. Record a hover with small roll/pitch steps "
                         "(docs/hardware.md).")
    idf.add_argument("bag", help="bag folder (metadata.yaml + .mcap) or .mcap file")
    idf.add_argument("--setpoint-topic", default="mpc/attitude_setpoint",
                     help="attitude setpoint topic (default mpc/attitude_setpoint)")
    idf.add_argument("--attitude-topic", help="measured attitude topic (PoseStamped, "
                     "QuaternionStamped, Odometry or Imu; default: px4/attitude, else uav/pose)")
    idf.add_argument("--start", type=float, help="ignore the first START seconds [s]")
    idf.add_argument("--end", type=float, help="ignore everything after END seconds [s]")
    idf.add_argument("--write-vehicle", metavar="FILE", help="write attitude_tau_s and "
                     "attitude_delay_s into this vehicle file (created from the template)")
    idf.add_argument("--json", help="write the fits to this JSON file")

    f = sub.add_parser("faults", help="the fault-injection matrix on the default mission "
                       "(ROS-free, deterministic), with a table",
                       description="Fly the default mission once per injected fault (NaN, "
                       "frozen, stale, jumps, offsets, bad stamps, platform loss, node restarts, "
                       "offboard loss, QP exceptions, CPU starvation, a lagging vehicle) and "
                       "judge each on the simulator's truth: setpoints finite and in range, "
                       "motors off only within 5 cm of the pad or the floor, never beyond the "
                       "arena + 0.5 m, a named safe end with its reason. Exit code 0 if every "
                       "fault ended safely.")
    f.add_argument("--fault", action="append", help="run only faults whose name contains "
                   "this (repeatable)")
    f.add_argument("--scenario", default="default", help="scenario (default: default)")
    f.add_argument("--seed", type=int, help="override the scenario's seed")
    f.add_argument("--jobs", type=int, help="parallel processes (default: all cores)")
    f.add_argument("--json", help="write every result to this JSON file")

    c = sub.add_parser("compare", help="the paper's section VI-A: MPC vs PID vs LQR vs backstepping on a "
                       "waypoint sequence in the simulator, with a table and a plot",
                       description="Fly the waypoint sequence in the full simulator with the MPC "
                       "flight default (mpc), the paper's tuning (mpc_paper), PID, LQR and backstepping.")
    c.add_argument("--json", help="write the metrics to this JSON file")
    c.add_argument("--plot", help="write the figure to this PNG")

    r = sub.add_parser("run", help="start the node graph as separate processes (the launch "
                       "file stand-in), watch it, stop it at mission end",
                       description="Start every node of a profile as its own process with its "
                       "shipped params file, prefix their logs, and shut the graph down on "
                       "Ctrl-C, mission end (LANDED/ABORT, motors off), a time limit, or when "
                       "any node dies. Exit code 0 if the mission landed.")
    r.add_argument("--profile", default="sim", help="sim (lockstep simulation, all nodes on sim "
                   "time); sim_mavlink (the same, but the plant speaks MAVLink as PX4 does and "
                   "px4_bridge links the controller to it; about real time); px4_sitl (a real "
                   "PX4 SITL with SIH, the sih_bridge stand-in and the onboard nodes in real "
                   "time; needs --px4-build or PX4_SITL_BUILD, docs/px4_sitl.md); hardware "
                   "(the onboard nodes against the vehicle's PX4 and mocap: a pre-flight gate, "
                   "take-off with --takeoff or guidance/start, Ctrl-C lands and disarms first; "
                   "docs/hardware.md)")
    r.add_argument("--takeoff", action="store_true", help="hardware: request the take-off "
                   "once the pre-flight gate passed (default: wait for guidance/start)")
    r.add_argument("--preflight-timeout", type=float, default=30.0, help="hardware: refuse "
                   "(exit 2, nothing armed) unless mocap and the autopilot link are healthy "
                   "within this long [s]")
    r.add_argument("--px4-url", help="hardware: px4_bridge's pymavlink connection instead of "
                   "its params file's (e.g. /dev/ttyTHS1,921600 or udpin:0.0.0.0:14540)")
    r.add_argument("--scenario", default="default", help="scenario for the sim profiles")
    r.add_argument("--seed", type=int, help="override the scenario's seed")
    r.add_argument("--vehicle", help="vehicle file (name or path): its values as the nodes' "
                   "parameter overrides (and, in the sim profiles, the simulated vehicle)")
    r.add_argument("--namespace", default="", help="ROS namespace for the whole graph")
    r.add_argument("--record", help="also record the run to this bag folder (rosbag2 + MCAP)")
    r.add_argument("--time-limit", type=float, default=300.0, help="wall-time limit [s]")
    r.add_argument("--composed", action="store_true", help="the flight nodes (and px4_bridge) "
                   "in one `onboard` process on the EventsExecutor, the recommended onboard "
                   "deployment (default: one process per node, for debugging)")
    r.add_argument("--executor", choices=("events", "single"), default=None,
                   help="the executor every node process spins on (default: events, rclpy's "
                   "EventsExecutor; single: the SingleThreadedExecutor)")
    r.add_argument("--timing", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: sim_plant waits for each setpoint, every node on sim time "
                   "(deterministic); realtime: sim_plant steps on the wall clock, every node on "
                   "the system clock, as on hardware")
    r.add_argument("--mavlink-listen-port", type=_udp_port, default=14580,
                   help="sim_mavlink: UDP port the plant's PX4-like peer listens on (default "
                   "14580, PX4 SITL's; pick another to run beside a PX4 SITL)")
    r.add_argument("--px4-build", help="px4_sitl: PX4 SITL build dir with bin/px4 and etc/ "
                   "(default: $PX4_SITL_BUILD)")
    r.add_argument("--platform-speed", type=float, help="px4_sitl: the pad's speed along the "
                   "scenario's path [m/s] (default: the scenario's)")
    r.add_argument("--settle", type=float, default=10.0, help="px4_sitl: mocap fed to EKF2 "
                   "this long before the take-off request [s] (default 10; PX4 needs >= 8)")
    r.add_argument("--stale-timeout", type=float, default=0.3, help="px4_sitl: freshness "
                   "timeout of every hop [s] (guidance's failsafe pose_timeout twice that); "
                   "0 keeps the shipped 0.1 s (default 0.3)")
    r.add_argument("--mavlink-send-port", type=_udp_port, default=14540,
                   help="sim_mavlink: UDP port the peer sends to, where px4_bridge listens "
                   "(default 14540, PX4 SITL's)")

    b = sub.add_parser("bench", help="benchmarks that print figures",
                       description="Benchmarks that print figures (not timed tests).")
    b.add_argument("what", choices=("mpc", "mission", "graph", "lockstep", "plumbing"),
                   help="mpc: controller step and QP timings; mission: sim-seconds per "
                   "wall-second of the ROS-free runner; graph: the onboard nodes in real time "
                   "against sim_plant, CPU and memory per node, latency, setpoint rate and "
                   "jitter, as processes and composed; lockstep: the lockstep graph in one "
                   "executor, sim-seconds per wall-second; plumbing: CPU per message "
                   "received, written and per timer tick on this machine, and the floor they "
                   "put under the composed graph")
    b.add_argument("--config", action="append", choices=("processes/single",
                   "processes/events", "composed/single", "composed/events",
                   "composed/events/dds", "processes/events/mavlink",
                   "composed/events/mavlink", "events/intra", "events/dds",
                   "single/intra"),
                   help="graph: which deployments to fly, lockstep: events/intra, "
                   "events/dds, single/intra (repeatable; graph default: "
                   "processes/events, composed/events, composed/events/dds and the two "
                   "/mavlink ones). composed: in-process delivery between the nodes "
                   "(/dds: through the middleware); /mavlink: px4_bridge in the graph, "
                   "SET_ATTITUDE_TARGET over UDP to the plant's PX4-like peer")
    b.add_argument("--steps", type=int, default=3000, help="closed-loop steps per block (>= 3000)")
    b.add_argument("--plot", help="graph: write the CPU and latency figure to this PNG")
    b.add_argument("--logs", help="graph: keep every process's output in this folder "
                   "(<logs>/<run number>_<config>/<process>.log)")
    b.add_argument("--json", help="write the figures to this JSON file")

    r = sub.add_parser("record", help="record topics into a rosbag2-compatible MCAP bag "
                       "(ros2 bag record stand-in)",
                       description="Run the recorder node until Ctrl-C or --duration: raw "
                       "subscriptions, log time = receive time on the node clock, a bag folder "
                       "with <name>_0.mcap and metadata.yaml that ros2 bag and Foxglove open.")
    r.add_argument("--out", required=True, help="bag folder to create (must not exist)")
    r.add_argument("--topic", action="append", help="topic, glob pattern ('mpc/*') or "
                   "topic:pkg/msg/Type (repeatable; default: the pipeline's topics)")
    r.add_argument("--duration", type=float, help="stop after this many seconds [s; wall]")
    r.add_argument("--use-sim-time", action="store_true", help="log times from /clock")

    pl = sub.add_parser("replay", help="republish a bag with its original timing "
                        "(ros2 bag play stand-in)",
                        description="Run the replayer node: every message of the bag published "
                        "raw at its original time scaled by --rate, optionally with /clock.")
    pl.add_argument("bag", help="bag folder (metadata.yaml + .mcap) or .mcap file")
    pl.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1.0)")
    pl.add_argument("--topic", action="append", help="replay only this topic (repeatable)")
    pl.add_argument("--clock", action="store_true", help="publish /clock from the log times")
    pl.add_argument("--loop", action="store_true", help="start over at the end (until Ctrl-C)")
    pl.add_argument("--delay", type=float, default=0.0, help="wait before playing [s]")

    i = sub.add_parser("bag-info", help="what ros2 bag info prints, for a bag folder or .mcap",
                       description="Duration, start and end, messages and type per topic, from "
                       "metadata.yaml, checked against the MCAP summary.")
    i.add_argument("bag", help="bag folder (metadata.yaml + .mcap) or .mcap file")
    pb = sub.add_parser("plot", help="the mission figure from a recorded bag (sim, SITL or "
                        "hardware), with the touchdown error and relative speed",
                        description="Positions of UAV, platform and reference, tilt, modes and "
                        "a top-down view with the touchdown marked, from any bag recorded by "
                        "the graph (truth topics used when the bag has them).")
    pb.add_argument("bag", help="bag folder (metadata.yaml + .mcap) or .mcap file")
    pb.add_argument("-o", "--out", help="PNG to write (default: BAG.png)")
    pb.add_argument("--namespace", default=None, help="the graph's namespace (default: the "
                    "one of the bag's guidance/mode)")
    pa = sub.add_parser("params", help="every node parameter with unit and range: print a "
                        "node's complete params file, or regenerate/check the shipped ones",
                        description="Params files and docs/parameters.md from the parameter "
                        "declarations. With NODE: print that node's complete params file with "
                        "the defaults. --write regenerates config/*.yaml (keeping their values "
                        "and notes) and docs/parameters.md; --check exits 1 if any is stale.")
    pa.add_argument("node", nargs="?", help="node name (mocap_bridge, target_estimator, "
                    "guidance, mpc_controller, px4_bridge, sim_plant, recorder, replayer)")
    pa.add_argument("--write", action="store_true", help="regenerate the shipped files")
    pa.add_argument("--check", action="store_true", help="exit 1 if a shipped file is stale")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from mpc_landing.core.flight.config import ConfigError

    try:
        return _dispatch(args)
    except (ConfigError, FileNotFoundError) as exc:
        # Bad input (a scenario key, a params file, a number out of range): one clear line
        # naming what was wrong, no traceback.
        print(f"mpc-landing {args.command}: error: {exc}", file=sys.stderr)
        return 2


#: Subcommand -> (module under mpc_landing, function(args) -> exit code); imported lazily so
#: `--help` and the light commands never load rclpy or the solvers.
_HANDLERS = {
    "mpc-demo": ("cli.demo", "main"),
    "mission": ("cli.missions", "mission_main"),
    "eval": ("cli.missions", "eval_main"),
    "compare": ("cli.missions", "compare_main"),
    "robustness": ("cli.robustness", "robustness_main"),
    "identify": ("cli.robustness", "identify_main"),
    "faults": ("cli.missions", "faults_main"),
    "run": ("cli.orchestrate", "cli_main"),
    "bench": ("cli.bench", "cli_main"),
    "record": ("nodes.recorder", "run_cli"),
    "replay": ("nodes.replayer", "run_cli"),
    "bag-info": ("io.bag", "info_main"),
    "params": ("cli.params", "cli_main"),
    "plot": ("cli.plot_bag", "cli_main"),
}


def _dispatch(args) -> int:
    import importlib

    module, func = _HANDLERS[args.command]
    return getattr(importlib.import_module(f"mpc_landing.{module}"), func)(args)


if __name__ == "__main__":
    sys.exit(main())
