"""Inner-loop identification: known lags and delays recovered from simulated traces and bags."""

import json
import math

import numpy as np
import pytest

from mpc_landing.core.evaluation.identify import (
    STEP_SEQUENCE,
    fit_fopdt,
    identify_attitude,
    step_test_trace,
)
from mpc_landing.core.flight import frames
from mpc_landing.core.flight.types import AttitudeThrustSetpoint
from mpc_landing.core.flight.vehicle import load_vehicle
from mpc_landing.core.sim.linear_plant import LinearPlant, LinearPlantParams


def light_plant_trace(tau_s, delay_s, noise_deg=0.0, seed=0):
    """The light plant (exact first-order lag + pure delay) flown through STEP_SEQUENCE:
    setpoints at 50 Hz, attitude sampled at 100 Hz."""
    plant = LinearPlant(LinearPlantParams(tau_s=tau_s, delay_s=delay_s), position=(0, 0, 2))
    rng = np.random.default_rng(seed)
    t_sp, r_sp, p_sp, t_m, r_m, p_m = [], [], [], [], [], []
    k = 0
    for dur, r, p in STEP_SEQUENCE:
        for _ in range(int(round(dur / 0.02))):
            t = 0.02 * k
            q = frames.quat_from_euler(math.radians(r), math.radians(p), 0.0)
            plant.send(AttitudeThrustSetpoint(t, q, 0.5))
            t_sp.append(t)
            r_sp.append(math.radians(r))
            p_sp.append(math.radians(p))
            for _ in range(2):
                roll, pitch, _ = frames.euler_from_quat(plant.state().orientation)
                t_m.append(plant.t)
                r_m.append(roll + rng.normal(0, math.radians(noise_deg)))
                p_m.append(pitch + rng.normal(0, math.radians(noise_deg)))
                plant.step(0.01)
            k += 1
    return tuple(np.array(a) for a in (t_sp, r_sp, p_sp, t_m, r_m, p_m))


@pytest.mark.parametrize("tau_s, delay_s", [(0.15, 0.15), (0.3, 0.06), (0.08, 0.2)])
def test_known_lag_and_delay_are_recovered(tau_s, delay_s):
    fit = identify_attitude(*light_plant_trace(tau_s, delay_s))
    for f in (fit.roll, fit.pitch, fit.joint):
        assert f.tau_s == pytest.approx(tau_s, abs=0.003)
        assert f.delay_s == pytest.approx(delay_s, abs=0.0021)    # the plant's 2 ms step
        assert f.gain == pytest.approx(1.0, abs=0.01)
        assert f.r2 > 0.999 and f.nrmse < 0.02


def test_noise_lowers_the_fit_quality_not_the_estimate():
    fit = identify_attitude(*light_plant_trace(0.15, 0.15, noise_deg=0.5)).joint
    assert fit.tau_s == pytest.approx(0.15, abs=0.01)
    assert fit.delay_s == pytest.approx(0.15, abs=0.006)
    # 0.5 deg of noise on a ~3 deg signal: R2 clearly below the noise-free 0.999.
    assert 0.9 < fit.r2 < 0.99
    assert math.degrees(fit.rms_rad) == pytest.approx(0.5, rel=0.1)


def test_the_link_delay_adds_to_the_simulated_vehicle_s_dead_time_exactly():
    """The PX4-like loop of the full simulator: a first-order-plus-dead-time fit is good
    (R2 > 0.99), and 50 ms more link is 50 ms more dead time with the same lag."""
    base = step_test_trace().identify().joint
    later = step_test_trace(link_delay_s=0.05).identify().joint
    assert base.r2 > 0.99 and later.r2 > 0.99
    assert later.delay_s - base.delay_s == pytest.approx(0.05, abs=0.0021)
    assert later.tau_s == pytest.approx(base.tau_s, abs=0.003)
    # The simulator's loop (attitude P 5/s + rate loop + motors): tau + delay ~ 1 / 5 s.
    assert base.tau_s + base.delay_s == pytest.approx(0.2, abs=0.01)


def test_an_unexcited_or_short_trace_is_refused_with_a_reason():
    t = np.arange(0, 5, 0.02)
    with pytest.raises(ValueError, match="setpoint hardly moves"):
        fit_fopdt(t, np.zeros_like(t), t, np.zeros_like(t))
    with pytest.raises(ValueError, match="too little overlap"):
        fit_fopdt(t[:20], np.sin(t[:20]), t[:20], np.sin(t[:20]))
    with pytest.raises(ValueError, match="3 times but 2 values"):
        fit_fopdt([0, 1, 2], [0, 1], [0, 1, 2], [0, 1, 2])
    with pytest.raises(ValueError, match="grid_s"):
        fit_fopdt(t, np.sin(t), t, np.sin(t), grid_s=0.5)


def test_only_one_excited_axis_gives_that_axis_and_the_joint_fit_of_it():
    t_sp, r_sp, p_sp, t_m, r_m, p_m = light_plant_trace(0.2, 0.1)
    fit = identify_attitude(t_sp, r_sp, np.zeros_like(p_sp), t_m, r_m, np.zeros_like(p_m))
    assert fit.pitch is None
    assert fit.joint == fit.roll
    assert fit.roll.tau_s == pytest.approx(0.2, abs=0.003)


# --- the command on a bag ----------------------------------------------------------------

def write_bag(path, trace):
    """mpc/attitude_setpoint (QuaternionStamped) and uav/pose (PoseStamped), stamped."""
    from geometry_msgs.msg import PoseStamped, QuaternionStamped
    from rclpy.serialization import serialize_message

    from mpc_landing.io import bag

    t_sp, r_sp, p_sp, t_m, r_m, p_m = trace
    w = bag.BagWriter(path)
    w.add_topic("/mpc/attitude_setpoint", "geometry_msgs/msg/QuaternionStamped")
    w.add_topic("/uav/pose", "geometry_msgs/msg/PoseStamped")
    t0 = 100.0              # the clock does not start at 0

    def stamp(msg, t):
        ns = int(round((t0 + t) * 1e9))
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.header.frame_id = "map"
        return ns

    events = []
    for t, r, p in zip(t_sp, r_sp, p_sp):
        m = QuaternionStamped()
        ns = stamp(m, t)
        q = frames.quat_from_euler(r, p, 0.3)
        m.quaternion.w, m.quaternion.x, m.quaternion.y, m.quaternion.z = map(float, q)
        events.append((ns + 2_000_000, "/mpc/attitude_setpoint", serialize_message(m)))
    for t, r, p in zip(t_m, r_m, p_m):
        m = PoseStamped()
        ns = stamp(m, t)
        q = frames.quat_from_euler(r, p, 0.3)
        o = m.pose.orientation
        o.w, o.x, o.y, o.z = map(float, q)
        m.pose.position.z = 2.0
        # Received 8 ms after capture: the fit must use the stamps, not the log times.
        events.append((ns + 8_000_000, "/uav/pose", serialize_message(m)))
    for ns, topic, data in sorted(events):
        w.write(topic, data, ns)
    w.close()


def test_identify_command_fits_a_bag_and_writes_the_vehicle_file(tmp_path, capsys):
    from mpc_landing.cli.main import main

    write_bag(tmp_path / "steps", light_plant_trace(0.18, 0.12))
    vehicle = tmp_path / "quad.yaml"
    out_json = tmp_path / "fit.json"
    assert main(["identify", str(tmp_path / "steps"), "--write-vehicle", str(vehicle),
                 "--json", str(out_json)]) == 0
    text = capsys.readouterr().out
    assert "mpc/attitude_setpoint -> uav/pose" in text
    data = json.loads(out_json.read_text())
    assert data["joint"]["tau_s"] == pytest.approx(0.18, abs=0.003)
    assert data["joint"]["delay_s"] == pytest.approx(0.12, abs=0.0021)
    assert data["joint"]["r2"] > 0.999
    v = load_vehicle(vehicle)                       # created from the template, valid
    assert v.attitude_tau_s == pytest.approx(0.18, abs=0.003)
    assert v.attitude_delay_s == pytest.approx(0.12, abs=0.0021)
    assert v.hover_thrust == load_vehicle("config/vehicles/template.yaml").hover_thrust
    assert "# Inner loop" in vehicle.read_text()    # the template's comments are kept


def test_identify_command_names_a_missing_topic(tmp_path, capsys):
    from mpc_landing.cli.main import main

    write_bag(tmp_path / "steps", light_plant_trace(0.18, 0.12))
    assert main(["identify", str(tmp_path / "steps"), "--attitude-topic", "px4/attitude"]) == 2
    err = capsys.readouterr().err
    assert "no topic 'px4/attitude'" in err and "uav/pose" in err
