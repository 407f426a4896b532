"""The composed onboard process: the four flight nodes on one executor, as `ros2 run
mpc_landing onboard` builds them, fly the default mission against sim_plant in lockstep."""

import json

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import Vector3Stamped
from rclpy.parameter import Parameter
from ros_helpers import private_context
from std_msgs.msg import String

from mpc_landing.core.evaluation.mission import camera_params, guidance_params
from mpc_landing.core.flight.config import config_dir
from mpc_landing.core.sim.scenarios import load_scenario
from mpc_landing.nodes import intra, onboard
from mpc_landing.nodes.qos import latched_qos, pipeline_qos
from mpc_landing.nodes.sim_plant import SimPlant

FILES = ("sim_plant", "mocap_bridge", "target_estimator", "guidance", "mpc_controller")


def _fly_composed(executor_kind: str, transport: str = "intra",
                  sim_limit_s: float = 40.0) -> dict:
    args = ["--ros-args"]
    for n in FILES:
        args += ["--params-file", str(config_dir() / f"{n}.yaml")]
    scenario = load_scenario("default")
    sim_time = [Parameter("use_sim_time", value=True)]
    camera = [Parameter(k, value=v) for k, v in camera_params(scenario).items()]
    guidance = [Parameter(k, value=v) for k, v in guidance_params(scenario).items()]
    with private_context(args) as ctx:
        plant = SimPlant(context=ctx)
        nodes = onboard.compose(onboard.FLIGHT_NODES, context=ctx, parameter_overrides=sim_time,
                                per_node={"mocap_bridge": camera, "guidance": guidance},
                                transport=transport)
        bus = intra.bus_of(ctx)
        routes = dict(bus.routes) if bus is not None else {}
        assert [n.get_name() for n in nodes] == ["mocap_bridge", "target_estimator",
                                                 "guidance", "mpc_controller"]
        # One tick for the estimator and guidance (same rate, same clock).
        assert nodes[1].tick_timer is nodes[2].tick_timer
        est_ticks = []
        orig = nodes[1]._on_timer
        nodes[1]._on_timer = lambda: (est_ticks.append(nodes[1].now_s()), orig())[1]
        probe = rclpy.create_node("probe", context=ctx)
        modes, touchdowns, thrusts = [], [], []
        # A plain node, outside the bus: what a recorder or `ros2 topic echo` sees.
        probe.create_subscription(Vector3Stamped, "mpc/thrust_setpoint",
                                  lambda m: thrusts.append(m.vector.z), pipeline_qos())
        probe.create_subscription(String, "guidance/mode", lambda m: modes.append(m.data),
                                  latched_qos())
        probe.create_subscription(String, "sim/touchdown",
                                  lambda m: touchdowns.append(json.loads(m.data)), latched_qos())
        ex = onboard.make_executor(executor_kind, context=ctx)
        for n in [plant, *nodes, probe]:
            ex.add_node(n)
        try:
            # Bounded by sim time (lockstep), never by the wall clock.
            while plant.sim_time_ns * 1e-9 < sim_limit_s and not (
                    modes and modes[-1] in ("LANDED", "ABORT")):
                ex.spin_once(timeout_sec=0.05)
        finally:
            ex.shutdown()
            for n in [plant, *nodes, probe]:
                n.destroy_node()
            counts = bus.counts() if bus is not None else {}
            intra.disable(ctx)
    return {"modes": modes, "touchdowns": touchdowns, "routes": routes, "counts": counts,
            "thrusts": thrusts, "est_ticks": est_ticks,
            "ticks_on_state": nodes[2].counts["ticks_on_state"],
            "steps_state": nodes[3].counts["steps_state"]}


@pytest.mark.parametrize("kind,transport", [("events", "intra"), ("single", "intra"),
                                            ("events", "dds")])
def test_composed_flight_nodes_land_the_default_mission(kind, transport):
    r = _fly_composed(kind, transport)
    assert r["modes"][-1] == "LANDED", r["modes"]
    # The shared tick ran the estimator at its 50 Hz on sim time (a tick per 20 ms).
    gaps = np.diff(r["est_ticks"])
    assert len(gaps) > 400 and np.median(gaps) == pytest.approx(0.02, abs=1e-6)
    if transport == "intra":
        # In flight the tick runs in the controller's state step (the runner's order):
        # once per state step, none on the timer meanwhile.
        assert r["ticks_on_state"] == r["steps_state"] > 400
    else:
        assert r["ticks_on_state"] == 0          # through DDS: its own timer
    if transport == "intra":
        # Every hop between the flight nodes in-process; the plant and probe stay outside.
        assert {"/uav/pose", "/uav/twist", "/target/pose", "/guidance/reference/pose",
                "/guidance/arm", "/mpc/thrust_setpoint"} <= set(r["routes"])
        assert "/mocap/uav/pose" not in r["routes"] and "/clock" not in r["routes"]
        delivered, written = r["counts"]["/mpc/thrust_setpoint"]
        assert delivered > 400            # guidance heard the controller at 50 Hz
        assert written > 400              # and so did the probe, over the middleware
        assert len(r["thrusts"]) > 400
    else:
        assert r["routes"] == {}
    td = r["touchdowns"][0]
    assert td["surface"] == "pad"
    assert (td["horizontal_offset"][0] ** 2 + td["horizontal_offset"][1] ** 2) ** 0.5 < 0.05
    assert td["relative_speed"] < 0.5


def test_unknown_executor_is_refused():
    with pytest.raises(ValueError, match="executor"):
        onboard.make_executor("multi")


def test_arguments_split_from_ros_arguments():
    from rclpy.utilities import remove_ros_args

    argv = ["--px4-bridge", "--executor", "single", "--ros-args", "-r", "__ns:=/veh1"]
    opts = onboard.parse_args(remove_ros_args(args=argv))
    assert opts.px4_bridge and opts.executor == "single"
    assert [c.__name__ for c in onboard.node_classes(True)][-1] == "Px4Bridge"


def test_composed_process_exits_0_on_sigint():
    """SIGINT ends the composed process cleanly (the EventsExecutor's own spin() would not)."""
    import os
    import signal
    import subprocess
    import sys

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "mpc_landing.nodes.onboard", "--ros-args", "--params-file",
           str(config_dir() / "mpc_controller.yaml")]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env=env)
    try:
        # Wait for the last node to be up (a line, not a time), then interrupt.
        for line in p.stdout:
            if "waiting for uav/pose" in line or "MPC 'default'" in line:
                break
        p.send_signal(signal.SIGINT)
        assert p.wait(timeout=60) == 0
    finally:
        if p.poll() is None:
            p.kill()
