"""``mpc-landing run --profile px4_sitl``: the onboard graph against a real PX4 SITL (SIH).

Started, in this order (all on the wall / system clock, as on hardware):

1. PX4 SITL with SIH, GPS-less with mocap into EKF2: ``<build>/bin/px4 -d -w <fresh dir>
   <build>/etc`` with PX4_SIM_MODEL=sihsim_quadx, PX4_SIMULATOR=sihsim and the EKF2
   parameters of :data:`PX4_SITL_PARAMS` as PX4_PARAM_* (docs/px4_sitl.md). The build
   comes from ``--px4-build DIR`` or the environment's ``PX4_SITL_BUILD``
   (``scripts/build_px4_sitl.sh`` makes one). A fresh ``-w`` directory per run: PX4 keeps its
   parameters there.
2. ``sih_bridge`` (the SIH stand-in: mocap, the pad, ODOMETRY to EKF2 over the display link).
3. The onboard nodes with px4_bridge on PX4's offboard port (``udpin:127.0.0.1:14540``).

Guidance does not start by itself (``autostart: false``): the take-off is requested on
``guidance/start`` once PX4's heartbeat is seen and mocap has been fed to EKF2 for
``settle_s`` (>= 8 s: before that PX4 refuses to arm, "heading estimate not stable").
At mission end the outcome is judged against the stand-in's truth (``sim/touchdown``):
touchdown error, relative speed, max tilt, time to land, and the PX4 failsafes seen (PX4
armed and out of OFFBOARD after it had been in OFFBOARD); one line ``px4_sitl result:
{json}`` carries them for scripts (test/test_px4_sitl.py).
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import tempfile
import threading
import time

from mpc_landing.cli import orchestrate as orch

#: PX4 parameters of the run (PX4_PARAM_<name> in the environment): no GPS, the mocap pose as
#: external vision (position + yaw), vision height reference, no magnetometer (PX4.md).
PX4_SITL_PARAMS = {"SENS_EN_GPSSIM": 0, "EKF2_GPS_CTRL": 0, "EKF2_EV_CTRL": 11,
                   "EKF2_HGT_REF": 3, "EKF2_MAG_TYPE": 5}
#: Mocap fed to EKF2 this long before the take-off request [s] (PX4.md: >= 8 s).
SETTLE_S = 10.0

# --- vehicle values of PX4 SIH's quadx -----------------------------------------------------
# TODO(robust): these belong in config/vehicles/px4_sih.yaml, selected by `--vehicle px4_sih`;
# until that lands they are the profile's own overrides, here and nowhere else.
# Fitted from a SIH flight (PX4.md, "The attitude loop the MPC meets"): hover thrust 0.49,
# attitude setpoint -> PX4 attitude: first-order tau 0.13-0.16 s after 0.13-0.15 s of dead
# time; SIH's body origin is at ground contact (gear height 0).
PX4_SIH_VEHICLE = {"hover_thrust": 0.49, "tau_attitude_s": 0.15, "input_delay_s": 0.15,
                   "gear_height_m": 0.0}


def vehicle_overrides(v: dict = PX4_SIH_VEHICLE) -> dict[str, list[str]]:
    """The vehicle values as per-node parameter overrides."""
    return {
        "mpc_controller": [f"mpc.hover_thrust:={v['hover_thrust']}",
                           f"mpc.tau_attitude_s:={v['tau_attitude_s']}",
                           f"mpc.input_delay_s:={v['input_delay_s']}",
                           f"mpc.failsafe.tau_attitude_s:={v['tau_attitude_s']}",
                           f"mpc.failsafe.input_delay_s:={v['input_delay_s']}"],
        "px4_bridge": [f"hover_thrust:={v['hover_thrust']}"],
        "guidance": [f"guidance.gear_height:={v['gear_height_m']}"],
    }


# Freshness timeouts relaxed to 0.3 s at every hop, guidance's pose_timeout (failsafe descent)
# to 0.6 s (measured here: the mocap stamp's age at arrival p99 0.22 s, max 0.25 s) (issue 8: the shipped 0.1 s, measured
# from the mocap stamp, starve the pipeline in real time on a loaded machine). Another
# developer ("bridge") reworks freshness; --stale-timeout S sets another value, 0 keeps the
# shipped ones.
RELAXED_TIMEOUT_S = 0.3


def timeout_overrides(t: float = RELAXED_TIMEOUT_S) -> dict[str, list[str]]:
    return {"guidance": [f"stale_timeout_s:={t}", f"target_timeout_s:={t}",
                         f"guidance.pose_timeout:={2 * t}"],
            "mpc_controller": [f"stale_timeout_s:={t}", f"mpc.failsafe.stale_timeout_s:={t}"],
            "px4_bridge": [f"stale_timeout_s:={t}"],
            "mocap_bridge": [f"mocap.max_age:={t}"]}


def merge(*dicts: dict[str, list[str]]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for d in dicts:
        for node, items in d.items():
            out.setdefault(node, []).extend(items)
    return out


def profile_overrides(scenario: str, platform_speed: float | None,
                      stale_timeout_s: float | None = RELAXED_TIMEOUT_S) -> dict[str, list[str]]:
    """Every override the px4_sitl profile sets: the stand-in's pad, guidance waiting for
    the take-off request, px4_bridge on PX4's offboard port, the vehicle, the timeouts
    (``stale_timeout_s`` at every hop, None: the shipped ones)."""
    from mpc_landing.core.sim.scenarios import load_scenario

    load_scenario(scenario)             # fails here, naming the key, if the file is bad
    standin = [f"scenario:={scenario}"]
    if platform_speed is not None:
        standin.append(f"platform_speed:={float(platform_speed)}")
    base = {"sih_bridge": standin,
            "guidance": ["autostart:=false"],
            # sih_bridge feeds EKF2 over SIH's display link: px4_bridge's own ODOMETRY
            # forwarding (for hardware) would give EKF2 every pose twice.
            "px4_bridge": [f"url:=udpin:127.0.0.1:{orch.MAVLINK_SEND_PORT}",
                           "target_system:=1", "target_component:=1",
                           "odometry.enabled:=false"]}
    parts = [base, vehicle_overrides()]
    if stale_timeout_s is not None:
        if not 0.005 <= stale_timeout_s <= 1.0:
            raise ValueError(f"stale timeout: expected in [0.005, 1] s, got {stale_timeout_s}")
        parts.append(timeout_overrides(stale_timeout_s))
    return merge(*parts)


# --- PX4 ------------------------------------------------------------------------------------

def px4_build_dir(arg: str | None) -> pathlib.Path:
    """The PX4 SITL build (``--px4-build`` or ``PX4_SITL_BUILD``); ValueError saying what is
    missing."""
    raw = arg or os.environ.get("PX4_SITL_BUILD", "")
    if not raw:
        raise ValueError("profile px4_sitl needs a PX4 SITL build: --px4-build DIR or "
                         "PX4_SITL_BUILD=DIR (scripts/build_px4_sitl.sh, docs/px4_sitl.md)")
    build = pathlib.Path(raw).expanduser().resolve()
    for need in ("bin/px4", "etc/init.d-posix/rcS"):
        if not (build / need).exists():
            raise ValueError(f"PX4 SITL build {build}: no {need} (build it with "
                             f"scripts/build_px4_sitl.sh SRC {build})")
    return build


def px4_command(build: pathlib.Path, workdir: str) -> tuple[list[str], dict[str, str]]:
    """PX4 SITL's command line and environment for a GPS-less SIH run in ``workdir``."""
    env = dict(os.environ)
    env.update(PX4_SIM_MODEL="sihsim_quadx", PX4_SIMULATOR="sihsim")
    env.update({f"PX4_PARAM_{k}": str(v) for k, v in PX4_SITL_PARAMS.items()})
    return [str(build / "bin" / "px4"), "-d", "-w", workdir, str(build / "etc")], env


def start_px4(build: pathlib.Path) -> orch.NodeProcess:
    workdir = tempfile.mkdtemp(prefix="px4_sitl_")
    cmd, env = px4_command(build, workdir)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, cwd=workdir, start_new_session=True,
                            stdin=subprocess.DEVNULL)
    threading.Thread(target=orch._pump, args=("px4", proc.stdout, sys.stdout),
                     daemon=True).start()
    print(f"[orchestrator] PX4 SITL (SIH) started in {workdir}", flush=True)
    return orch.NodeProcess("px4", proc, cmd)


# --- watching the run -----------------------------------------------------------------------

class SitlMonitor(orch._ModeMonitor):
    """The orchestrator's monitor plus what judging a SITL run needs: the first mocap pose,
    the stand-in's touchdowns, PX4 failsafes, and a client for ``guidance/start``."""

    def __init__(self, namespace: str):
        super().__init__(namespace)
        from geometry_msgs.msg import PoseStamped
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        from mpc_landing.nodes.qos import latched_qos, pipeline_qos

        self.first_mocap: float | None = None
        self.touchdowns: list[dict] = []
        self.failsafes: list[str] = []
        self._was_offboard = False
        self._last_mode = None
        self.node.create_subscription(PoseStamped, "mocap/uav/pose", self._on_mocap,
                                      pipeline_qos())
        self.node.create_subscription(String, "sim/touchdown", self._on_touchdown,
                                      latched_qos())
        self.start_client = self.node.create_client(Trigger, "guidance/start")
        self._trigger = Trigger

    def _on_mocap(self, msg) -> None:
        if self.first_mocap is None:
            self.first_mocap = time.monotonic()

    def _on_touchdown(self, msg) -> None:
        try:
            self.touchdowns.append(json.loads(msg.data))
        except ValueError:
            pass

    def _on_px4(self, msg) -> None:
        super()._on_px4(msg)
        px4 = self.px4
        if px4 is None:
            return
        if px4.armed and px4.mode == "OFFBOARD":
            self._was_offboard = True
        elif px4.armed and self._was_offboard and px4.mode != self._last_mode:
            self.failsafes.append(px4.mode)
        self._last_mode = px4.mode

    def request_start(self, timeout_s: float = 5.0) -> str:
        """Call ``guidance/start``; its answer."""
        deadline = time.monotonic() + timeout_s
        while not self.start_client.service_is_ready():
            if time.monotonic() > deadline:
                return "guidance/start not available"
            self.spin_once(0.1)
        fut = self.start_client.call_async(self._trigger.Request())
        while not fut.done():
            if time.monotonic() > deadline:
                return "guidance/start did not answer"
            self.spin_once(0.1)
        res = fut.result()
        return f"{'ok' if res.success else 'refused'}: {res.message}"


def summary(monitor: SitlMonitor, outcome: int, why: str) -> dict:
    """The run's figures from the stand-in's first touchdown (the truth, not EKF2)."""
    import math

    td = monitor.touchdowns[0] if monitor.touchdowns else None
    out = {"outcome": "LANDED" if outcome == 0 else "FAILED", "why": why,
           "guidance_mode": monitor.mode, "px4_failsafes": list(monitor.failsafes),
           "touchdowns": len(monitor.touchdowns)}
    if td is not None:
        out.update(surface=td["surface"],
                   touchdown_error_m=math.hypot(*td["horizontal_offset"]),
                   relative_speed_mps=td["relative_speed"],
                   max_tilt_deg=td.get("max_tilt_deg"), time_to_land_s=td.get("time_to_land_s"),
                   tilt_at_touchdown_deg=math.degrees(td["tilt"]))
    return out


def run(args) -> int:
    """Start PX4 SITL, the stand-in and the onboard graph; take off once EKF2 has settled;
    judge the landing. 0 when guidance LANDED and the first touchdown was on the pad."""
    from rclpy.executors import ExternalShutdownException

    build = px4_build_dir(getattr(args, "px4_build", None))
    speed = getattr(args, "platform_speed", None)
    timeout = getattr(args, "stale_timeout", RELAXED_TIMEOUT_S)
    overrides = profile_overrides(args.scenario, speed, timeout if timeout else None)
    settle_s = float(getattr(args, "settle", SETTLE_S))
    nodes = [start_px4(build)]
    monitor = None
    outcome, why = 1, "time limit"
    t_request = None
    try:
        nodes += orch.start("px4_sitl", args.namespace, args.record, overrides,
                            composed=args.composed, timing="realtime")
        monitor = SitlMonitor(args.namespace)
        deadline = time.monotonic() + args.time_limit
        while time.monotonic() < deadline:
            monitor.spin_once(0.1)
            dead = [n for n in nodes if n.proc.poll() is not None]
            if dead:
                why = f"node {dead[0].name} exited with code {dead[0].proc.returncode}"
                print(f"[orchestrator] {why}", flush=True)
                break
            if t_request is None:
                if (monitor.first_mocap is not None and monitor.px4 is not None
                        and monitor.px4.known
                        and time.monotonic() - monitor.first_mocap >= settle_s):
                    t_request = time.monotonic()
                    print(f"[orchestrator] EKF2 fed {settle_s:g} s of mocap: take-off "
                          f"({monitor.request_start()})", flush=True)
                continue
            end = orch.mission_end(monitor.mode, monitor.armed, monitor.px4)
            if end is not None:
                outcome, why, handed = end
                print(f"[orchestrator] {why}", flush=True)
                if handed or (monitor.px4 is not None and monitor.px4.armed):
                    why += orch._wait_for_autopilot(monitor, nodes, deadline)
                time.sleep(0.5)
                monitor.spin_once(0.1)
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        outcome, why = 130, "interrupted"
    finally:
        result = summary(monitor, outcome, why) if monitor is not None else {}
        try:
            if monitor is not None:
                monitor.close()
        except KeyboardInterrupt:
            pass
        codes = orch.stop(nodes)
    if outcome == 0 and result.get("surface") != "pad":
        outcome = 1
        result["outcome"] = "FAILED"
        result["why"] = why + "; the first touchdown was not on the pad"
    print(f"[orchestrator] {why}; exit codes: "
          + ", ".join(f"{k}={v}" for k, v in codes.items()), flush=True)
    if "touchdown_error_m" in result:
        print(f"[orchestrator] touchdown on the {result['surface']}: error "
              f"{result['touchdown_error_m']:.3f} m, relative speed "
              f"{result['relative_speed_mps']:.2f} m/s, max tilt {result['max_tilt_deg']:.1f} "
              f"deg, time to land {result['time_to_land_s']:.1f} s, PX4 failsafes "
              f"{len(result['px4_failsafes'])}", flush=True)
    print("[orchestrator] px4_sitl result: " + json.dumps(result), flush=True)
    return outcome
