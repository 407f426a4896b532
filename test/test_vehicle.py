"""Vehicle files: validation, what they set in the nodes and in the simulated mission."""

import pytest

from mpc_landing.core.evaluation.mission import MissionConfig
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.flight.mpc import load_settings
from mpc_landing.core.flight.vehicle import list_vehicles, load_vehicle, vehicle_dir


def test_shipped_vehicles_load_and_px4_sih_has_the_fitted_values():
    assert {"px4_sih", "sim_default"} <= set(list_vehicles())
    v = load_vehicle("px4_sih")
    assert (v.hover_thrust, v.attitude_tau_s, v.attitude_delay_s, v.gear_height_m) == \
        (0.49, 0.15, 0.15, 0.0)
    t = load_vehicle(vehicle_dir() / "template.yaml")
    assert t.arena.max[2] == 2.2


@pytest.mark.parametrize("text, match", [
    ("hover_thrust: 0.5\nhover_thrus: 0.4\n", r"hover_thrus: unknown key .*did you mean hover_thrust"),
    ("attitude_delay_s: 0.8\n", r"attitude_delay_s: 0.8 is outside the allowed range \[0, 0.5\]"),
    ("camera:\n  half_angle_deg: 95\n", r"camera.half_angle_deg: 95"),
    ("arena:\n  min: [0, 0, 0]\n  max: [1, 1, 0]\n", r"arena.min: z = 0 m is not below max"),
    ("gear_height_m: '0.05'\n", r"gear_height_m: expected a number"),
    ("", "empty vehicle file"),
])
def test_a_bad_vehicle_file_is_one_error_naming_the_key(tmp_path, text, match):
    path = tmp_path / "v.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_vehicle(path)


def test_an_unknown_vehicle_name_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="no such shipped vehicle .*px4_sih"):
        load_vehicle("nosuch")


def test_node_overrides_carry_every_vehicle_value_to_its_node():
    v = load_vehicle("px4_sih")
    o = v.node_overrides()
    assert o["mpc_controller"]["mpc.hover_thrust"] == 0.49
    assert o["mpc_controller"]["mpc.tau_attitude_s"] == 0.15
    assert o["mpc_controller"]["mpc.input_delay_s"] == 0.15
    assert o["mpc_controller"]["mpc.failsafe.input_delay_s"] == 0.15
    assert o["px4_bridge"]["hover_thrust"] == 0.49
    assert o["guidance"]["guidance.gear_height"] == 0.0
    assert o["guidance"]["guidance.geofence_reaction_time"] == pytest.approx(0.3)
    # The land detector's thresholds scale with the hover thrust (0.4 / 0.3 at 0.5).
    assert o["guidance"]["guidance.land_thrust_max"] == pytest.approx(0.392)
    assert o["guidance"]["guidance.unknown_surface_thrust_max"] == pytest.approx(0.294)
    assert o["mocap_bridge"]["camera.half_angle_deg"] == 35.0


def test_every_override_is_a_real_parameter_of_its_node_and_in_range():
    """The overrides are valid node parameters: applied to the shipped params classes they
    build (an unknown name or an out-of-range value would raise)."""
    from mpc_landing.core.flight import node_params
    from mpc_landing.core.flight.config import config_dir
    from mpc_landing.core.flight.params_file import load_node_params

    roots = {"mpc_controller": node_params.MpcControllerParams,
             "guidance": node_params.GuidanceParams,
             "mocap_bridge": node_params.MocapBridgeParams}
    import dataclasses
    for node, params in load_vehicle("px4_sih").node_overrides().items():
        if node not in roots:
            continue
        obj = load_node_params(config_dir() / f"{node}.yaml", roots[node], node)
        for dotted, value in params.items():
            *sections, key = dotted.split(".")
            chain = [obj]
            for s in sections:
                chain.append(getattr(chain[-1], s))
            assert hasattr(chain[-1], key), f"{node}: {dotted}"
            new = dataclasses.replace(chain[-1], **{key: tuple(value) if isinstance(value, list)
                                                    else value})
            assert getattr(new, key) == pytest.approx(value)


def test_vehicle_mission_sets_plant_link_controller_and_guidance():
    from mpc_landing.core.evaluation.identify import step_test_trace
    from mpc_landing.core.evaluation.robustness import vehicle_mission
    from mpc_landing.core.sim.scenarios import load_scenario

    v = load_vehicle("px4_sih")
    sc, config, settings = vehicle_mission(load_scenario("default"), v)
    assert sc.plant.hover_thrust == 0.49 and sc.plant.gear_height == 0.0
    assert sc.detection.fov_half_angle_deg == 35.0
    assert settings.hover_thrust == 0.49 and settings.tau_attitude_s == 0.15
    assert settings.failsafe.tau_attitude_s == 0.15
    assert load_settings("default").w_y == settings.w_y        # the tuning stays
    assert config.guidance.gear_height == 0.0
    assert config.guidance.land_thrust_max == pytest.approx(0.392)
    shipped = MissionConfig.shipped()
    assert config.estimator == shipped.estimator
    # The simulated vehicle is the file's inner loop, as identification sees it.
    fit = step_test_trace(sc.plant, link_delay_s=sc.link.delay_s + 0.5 * sc.link.jitter_s
                          ).identify().joint
    assert fit.tau_s == pytest.approx(0.15, abs=0.005)
    assert fit.delay_s == pytest.approx(0.15, abs=0.005)


def test_run_overrides_give_the_nodes_the_vehicle_and_the_plant_a_scenario_file(tmp_path):
    from mpc_landing.cli.robustness import run_overrides
    from mpc_landing.core.sim.scenarios import load_scenario

    base = {"sim_plant": ["scenario:=default", "seed:=3"], "mocap_bridge": ["camera.max_range:=3.0"]}
    out = run_overrides("px4_sih", base, "sim", "default", 3, str(tmp_path))
    assert "mpc.hover_thrust:=0.49" in out["mpc_controller"]
    assert "guidance.geofence_min:=[-4.0, -4.0, -0.2]" in out["guidance"]
    assert out["mocap_bridge"][0] == "camera.max_range:=3.0"   # the vehicle's come after
    path = out["sim_plant"][0].split(":=", 1)[1]
    assert out["sim_plant"][1:] == ["seed:=3"]
    sc = load_scenario(path)
    assert sc.plant.hover_thrust == 0.49 and sc.seed == 3
    assert sc.link.delay_s > load_scenario("default").link.delay_s
    # Not a sim profile: the nodes only.
    assert "sim_plant" not in run_overrides("px4_sih", {}, "hardware", "default")


def test_mission_cli_with_a_vehicle_prints_it_and_refuses_a_bad_one(tmp_path, capsys):
    from mpc_landing.cli.main import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("hover_thrust: 2\n")
    assert main(["mission", "--vehicle", str(bad)]) == 2
    assert "hover_thrust: 2 is outside" in capsys.readouterr().err
