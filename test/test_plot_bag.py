"""`mpc-landing plot BAG`: a synthetic bag with known motion gives the known touchdown
error and relative speed, from the plant's event when present, from the poses otherwise;
bad bags get one line and exit 2."""

import json
import math

import pytest
from geometry_msgs.msg import PoseStamped, QuaternionStamped
from rclpy.serialization import serialize_message
from std_msgs.msg import String

from mpc_landing.cli import plot_bag
from mpc_landing.cli.main import main as cli_main
from mpc_landing.io import bag

DT = 0.02
V_UAV = (0.5, 0.0, -0.4)        # UAV velocity [m/s; map]
V_PAD = (0.3, 0.1, 0.0)          # platform velocity [m/s; map]
T_LANDED = 2.0                   # guidance switches to LANDED [s]


def _pose(t, p0, v, tilt_rad=0.0):
    m = PoseStamped()
    m.header.frame_id = "map"
    m.header.stamp.sec, ns = divmod(int(round((100.0 + t) * 1e9)), 10**9)
    m.header.stamp.nanosec = ns
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (p + vi * t for p, vi in zip(p0, v))
    m.pose.orientation.x = math.sin(tilt_rad / 2)         # roll about x
    m.pose.orientation.w = math.cos(tilt_rad / 2)
    return m


def _write(folder, namespace="", touchdown=None):
    w = bag.BagWriter(str(folder))
    ns = namespace
    for name, type_name in ((f"{ns}/uav/pose", "geometry_msgs/msg/PoseStamped"),
                            (f"{ns}/platform/pose", "geometry_msgs/msg/PoseStamped"),
                            (f"{ns}/guidance/mode", "std_msgs/msg/String"),
                            (f"{ns}/mpc/attitude_setpoint", "geometry_msgs/msg/QuaternionStamped"),
                            (f"{ns}/sim/touchdown", "std_msgs/msg/String")):
        w.add_topic(name, type_name, [bag.QosProfile()])
    for k in range(int(2.5 / DT)):
        t = k * DT
        log = int(round((100.0 + t) * 1e9))
        w.write(f"{ns}/uav/pose", serialize_message(_pose(t, (0.0, 0.0, 1.0), V_UAV,
                                                          math.radians(10))), log, log)
        w.write(f"{ns}/platform/pose", serialize_message(_pose(t, (0.2, 0.1, 0.2), V_PAD)),
                log, log)
        sp = QuaternionStamped()
        sp.header = _pose(t, (0, 0, 0), (0, 0, 0)).header
        sp.quaternion.y, sp.quaternion.w = math.sin(math.radians(20) / 2), math.cos(
            math.radians(20) / 2)
        w.write(f"{ns}/mpc/attitude_setpoint", serialize_message(sp), log, log)
    for t, mode in ((0.0, "TAKEOFF"), (1.0, "LANDING"), (T_LANDED, "LANDED")):
        log = int(round((100.0 + t) * 1e9))
        w.write(f"{ns}/guidance/mode", serialize_message(String(data=mode)), log, log)
    if touchdown is not None:
        log = int(round((100.0 + touchdown["t"]) * 1e9))
        w.write(f"{ns}/sim/touchdown", serialize_message(String(data=json.dumps(touchdown))),
                log, log)
    w.close()


def test_touchdown_from_the_poses_at_landed(tmp_path):
    _write(tmp_path / "b")
    f = plot_bag.read_flight(str(tmp_path / "b"))
    td = f.touchdown
    assert td.source == "poses at LANDED" and td.t == pytest.approx(T_LANDED, abs=1e-6)
    # Positions at t = 2: UAV (1.0, 0, 0.2), pad (0.8, 0.3, 0.2).
    assert td.error_m == pytest.approx(math.hypot(0.2, -0.3), abs=1e-6)
    rel = [a - b for a, b in zip(V_UAV, V_PAD)]
    assert td.relative_speed_mps == pytest.approx(math.sqrt(sum(r * r for r in rel)), abs=1e-6)
    assert f.tilt_deg(f.uav_quat) == pytest.approx(10.0, abs=1e-6)
    assert f.tilt_deg(f.setpoint_quat) == pytest.approx(20.0, abs=1e-6)
    assert f.uav_source == "uav/pose (mocap)" and [m for _, m in f.modes][-1] == "LANDED"


def test_touchdown_from_the_plant_event_and_a_namespace(tmp_path, capsys):
    event = {"index": 1, "t": 101.9, "surface": "pad", "position": [0.95, 0.0, 0.25],
             "relative_velocity": [0.1, 0.0, -0.2], "relative_speed": 0.2236,
             "horizontal_offset": [0.03, -0.04], "offset_pad": [0.03, -0.04, 0.0], "tilt": 0.1}
    _write(tmp_path / "b", namespace="/veh1", touchdown=event)
    png = tmp_path / "fig.png"
    assert cli_main(["plot", str(tmp_path / "b"), "-o", str(png)]) == 0
    out = capsys.readouterr().out
    assert "error 5.0 cm, relative speed 0.22 m/s (sim truth)" in out
    assert "t = 1.90 s on the pad" in out
    assert png.stat().st_size > 10_000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_bags_are_one_line_and_exit_2(tmp_path, capsys):
    assert cli_main(["plot", str(tmp_path / "missing")]) == 2
    assert "no such bag" in capsys.readouterr().err
    w = bag.BagWriter(str(tmp_path / "empty"))
    w.add_topic("/guidance/mode", "std_msgs/msg/String", [bag.QosProfile()])
    w.close()
    assert cli_main(["plot", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert "no /uav/pose" in err and "nothing to plot" in err
