"""The whole graph headless: sim_plant (lockstep), mocap_bridge, target_estimator, guidance
and mpc_controller spun in ONE executor with their shipped params files, on sim time. The
default mission must land on the moving pad, as the ROS-free runner does.

Deterministic at any machine speed: the plant's wall clock is the test's (ros_helpers.
DrivenWall), so its watchdog steps only when the graph has nothing left to do (before arming
and after the disarm, when nobody sends setpoints), never because an answer was slow. How
fast the graph runs is printed, never asserted (that is `mpc-landing bench`'s business)."""

import json
import math
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_helpers import DrivenWall, private_context, spin_ready
from std_msgs.msg import String

from mpc_landing.core.evaluation.mission import (
    camera_params,
    guidance_params,
    run_mission,
)
from mpc_landing.core.flight.config import config_dir
from mpc_landing.core.sim.scenarios import load_scenario
from mpc_landing.nodes.guidance import GuidanceNode
from mpc_landing.nodes.mocap_bridge import MocapBridge
from mpc_landing.nodes.mpc_controller import MpcController
from mpc_landing.nodes.qos import latched_qos
from mpc_landing.nodes.sim_plant import SimPlant
from mpc_landing.nodes.target_estimator import TargetEstimatorNode

NODES = ("sim_plant", "mocap_bridge", "target_estimator", "guidance", "mpc_controller")


def _graph_args():
    args = ["--ros-args"]
    for n in NODES:
        args += ["--params-file", str(config_dir() / f"{n}.yaml")]
    return args


@pytest.fixture(scope="module")
def graph_run():
    return fly_graph("default")


def fly_graph(scenario_name: str, sim_limit_s: float = 60.0) -> dict:
    """Spin the five nodes in one executor until the mission ends (or ``sim_limit_s`` [s] of
    sim time pass); what happened."""
    scenario = load_scenario(scenario_name)
    sim_time = [Parameter("use_sim_time", value=True)]
    camera = [Parameter(k, value=v) for k, v in camera_params(scenario).items()]
    # The scenario's arena and camera for the guidance, as `mpc-landing run` passes them.
    guidance = [Parameter(k, value=v) for k, v in guidance_params(scenario).items()]
    with private_context(_graph_args()) as ctx:
        nodes = [SimPlant(context=ctx),
                 MocapBridge(context=ctx, parameter_overrides=sim_time + camera),
                 TargetEstimatorNode(context=ctx, parameter_overrides=sim_time),
                 GuidanceNode(context=ctx, parameter_overrides=sim_time + guidance),
                 MpcController(context=ctx, parameter_overrides=sim_time)]
        probe = rclpy.create_node("probe", context=ctx)
        modes, mode_times, touchdowns = [], [], []

        def on_mode(m):
            modes.append(m.data)
            mode_times.append(nodes[0].sim_time_ns * 1e-9)    # the plant's sim time [s]

        probe.create_subscription(String, "guidance/mode", on_mode, latched_qos())
        probe.create_subscription(String, "sim/touchdown", lambda m: touchdowns.append(json.loads(m.data)),
                                  latched_qos())
        ex = SingleThreadedExecutor(context=ctx)
        for n in nodes + [probe]:
            ex.add_node(n)
        plant = nodes[0]
        wall = DrivenWall(plant)

        def done():
            return bool(modes and modes[-1] in ("LANDED", "ABORT")) or \
                plant.sim_time_ns * 1e-9 >= sim_limit_s

        t0 = time.monotonic()
        try:
            while not done():
                # The graph runs on by itself while the controller answers each /clock;
                # when it falls idle (nobody streams), watchdog_s of wall time passes.
                if not spin_ready(ex, until=done) and not done():
                    wall.t += plant.pacer.watchdog_s * 1.05
                    wall.tick()
            wall_s = time.monotonic() - t0
            counts = dict(nodes[4].counts)
            steps = dict(plant.pacer.steps)
        finally:
            ex.shutdown()
            for n in nodes + [probe]:
                n.destroy_node()
    sim_s = plant.sim_time_ns * 1e-9
    td = [(round(d["t"], 2), round(math.hypot(*d["horizontal_offset"][:2]), 4)) for d in touchdowns]
    print(f"graph: touchdowns (t [s], offset [m]) {td}; {sim_s:.2f} s of sim time in "
          f"{wall_s:.2f} s wall ({sim_s / wall_s:.1f}x, not asserted); plant steps {steps}")
    return {"modes": modes, "mode_times": mode_times, "touchdowns": touchdowns,
            "counts": counts, "steps": steps}


def test_graph_lands_on_the_moving_pad(graph_run):
    r = graph_run
    assert r["modes"][-1] == "LANDED", r["modes"]
    for m in ("TAKEOFF", "PATROL", "TRACKING", "LANDING"):
        assert m in r["modes"]
    td = r["touchdowns"][0]
    assert td["surface"] == "pad"
    offset = (td["horizontal_offset"][0] ** 2 + td["horizontal_offset"][1] ** 2) ** 0.5
    assert offset < 0.05
    assert td["relative_speed"] < 0.5
    assert r["counts"]["published"] > 200 and r["counts"].get("invalid_input", 0) == 0
    # Lockstep: from the first setpoint to the disarm, every step was a setpoint's.
    # (trigger state: a step per mocap sample; a timer step only when none came for 1.5
    # periods, e.g. before the first sample: those may share a plant step with the next.)
    assert r["steps"]["setpoint"] >= r["counts"]["published"] - 1 - r["counts"]["steps_timer"]
    assert r["counts"]["steps_timer"] <= 5 and r["counts"]["steps_state"] >= 600


def test_graph_matches_the_ros_free_runner(graph_run):
    """What is measured ROS-free is what flies: same scenario, same params files, same
    outcome. Measured (seventh session, the gentle touchdown): graph touchdown at 15.17 s,
    1.3 cm, 0.14 m/s; ROS-free motors off at 15.84 s, 0.8 cm, 0.10 m/s (message order and
    arming latency differ slightly)."""
    res, _ = run_mission("default", "mpc")
    assert res.landed
    td = graph_run["touchdowns"][0]
    offset = (td["horizontal_offset"][0] ** 2 + td["horizontal_offset"][1] ** 2) ** 0.5
    # LANDED (motors off) against LANDED: within a second of sim time.
    assert graph_run["modes"][-1] == "LANDED"
    assert abs(graph_run["mode_times"][-1] - res.modes[-1][0]) < 1.0, (
        graph_run["mode_times"][-1], res.modes[-1][0])
    # 3.3 cm apart with the robust flight default (its slower re-centring makes the touchdown
    # point more sensitive to the message timing); 0.1 cm with the former one.
    assert abs(offset - res.touchdown_error_m) < 0.04
