"""The parameter schema, ROS-free: declarations, validation, params files read strictly,
and the command line refusing bad input with one line and exit code 2."""

import dataclasses
import pathlib

import pytest
import yaml

from mpc_landing.cli.main import main
from mpc_landing.core.flight.config import ConfigError, from_mapping
from mpc_landing.core.flight.guidance_config import GuidanceConfig
from mpc_landing.core.flight.mpc import MPCSettings, load_settings
from mpc_landing.core.flight.node_params import (
    GuidanceParams,
    MocapBridgeParams,
    MpcControllerParams,
    Px4BridgeParams,
)
from mpc_landing.core.flight.params_file import block_applies, load_node_params
from mpc_landing.core.flight.schema import param, specs, validate, walk
from mpc_landing.core.sim.scenarios import load_scenario
from mpc_landing.core.sim.sim_plant_params import SimPlantParams

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHIPPED_MPC = ROOT / "config" / "mpc_controller.yaml"
SHIPPED_GUIDANCE = ROOT / "config" / "guidance.yaml"


@dataclasses.dataclass(frozen=True)
class Demo:
    speed: float = param(0.5, "m/s", "a speed", "(0, 3]")
    count: int = param(3, "-", "a count", "[1, 10]")
    mode: str = param("a", "", "a mode", choices=("a", "b"))
    xy: tuple[float, ...] = param((0.0, 0.0), "m", "a point", "[-1, 1]", sizes=(0, 2))
    on: bool = param(True, "", "a switch")

    def __post_init__(self):
        validate(self)


def test_declaration_carries_range_kind_and_text():
    s = dict(specs(Demo))
    assert (s["speed"].lo, s["speed"].hi, s["speed"].lo_open, s["speed"].hi_open) == (0, 3, True,
                                                                                      False)
    assert [s[k].kind for k in ("speed", "count", "mode", "xy", "on")] == [
        "float", "int", "str", "floats", "bool"]
    assert s["speed"].range_text() == "(0, 3]" and s["count"].range_text() == "[1, 10]"
    assert s["xy"].constraint_text() == "0 or 2 values; each in [-1, 1]"
    assert s["mode"].constraint_text() == "one of a, b"
    names = [e.name for e in walk(MpcControllerParams)]
    i = names.index("mpc.name")                   # the nested block flattens in field order
    assert names[i:i + 2] == ["mpc.name", "mpc.model"] and names[i - 1] == "frame_id"


@pytest.mark.parametrize("changes,message", [
    ({"speed": 0.0}, r"speed: 0 is outside the allowed range \(0, 3\]"),
    ({"speed": 3.5}, r"speed: 3.5 is outside"),
    ({"speed": "0.03"}, r"speed: expected a number, got '0.03'"),
    ({"speed": True}, r"speed: expected a number, got True"),
    ({"count": 2.5}, r"count: expected an integer, got 2.5"),
    ({"count": "3"}, r"count: expected an integer, got '3'"),
    ({"count": 11}, r"count: 11 is outside the allowed range \[1, 10\]"),
    ({"mode": "c"}, r"mode: 'c' is not one of a, b"),
    ({"xy": (1.0,)}, r"xy: expected 0 or 2 values, got 1"),
    ({"xy": (0.0, 2.0)}, r"xy\[1\]: 2 is outside the allowed range \[-1, 1\]"),
    ({"xy": "0, 0"}, r"xy: expected a list of numbers"),
    ({"on": 1}, r"on: expected true or false, got 1"),
])
def test_validation_names_the_key_and_the_allowed_range(changes, message):
    with pytest.raises(ConfigError, match=message):
        Demo(**changes)


def test_validation_normalises_numbers_and_lists():
    d = Demo(speed=1, count=4.0, xy=[0.5, -0.5])
    assert type(d.speed) is float and type(d.count) is int and d.xy == (0.5, -0.5)


@pytest.mark.parametrize("changes,key", [
    ({"descent_speed": 50.0}, "descent_speed"), ({"touchdown_height": 5.0}, "touchdown_height"),
    ({"hacc_rad": 3.0}, "hacc_rad"), ({"vz_track": 10.0}, "vz_track"),
    ({"flare_speed": 1.0}, "flare_speed"),   # above descent_speed: a rule between fields
])
def test_ranges_are_physical_not_just_signs(changes, key):
    with pytest.raises(ConfigError, match=rf"^{key}: "):
        GuidanceConfig(**changes)


def test_a_quoted_number_is_refused_where_it_used_to_crash_later():
    with pytest.raises(ConfigError, match=r"guidance.hacc_rad: expected a number, got '0.2'"):
        from_mapping(GuidanceParams, {"guidance": {"hacc_rad": "0.2"}})
    with pytest.raises(ConfigError, match=r"mpc.input_delay_s: expected a number, got '0.03'"):
        from_mapping(MpcControllerParams, {"mpc": {"input_delay_s": "0.03"}})


def test_rules_between_parameters_live_in_the_root_classes():
    with pytest.raises(ConfigError, match=r"rate_hz: 100 Hz does not match mpc.ts_s = 0.02 s"):
        MpcControllerParams(rate_hz=100.0)
    with pytest.raises(ConfigError, match="platform_body: 'uav' is the same rigid body"):
        MocapBridgeParams(platform_body="uav")
    with pytest.raises(ConfigError, match="publish_clock: lockstep needs /clock"):
        SimPlantParams(publish_clock=False)
    with pytest.raises(ConfigError, match="url: 'bogus' is not"):
        Px4BridgeParams(url="bogus")
    assert Px4BridgeParams(low_thrust=0.02).session().low_thrust == 0.02


def test_mpc_input_limits_keep_the_controllers_units():
    s = MPCSettings()
    assert (s.u_max, s.u_min, s.du_max) == ((0.5, 45.0, 45.0, 180.0),
                                            (-0.5, -45.0, -45.0, -180.0), None)
    moved = dataclasses.replace(s, thrust_step_max_g=0.05, angle_step_max_deg=(2.0, 2.0, 10.0))
    assert moved.du_max == (0.05, 2.0, 2.0, 10.0)
    with pytest.raises(ConfigError, match=r"angle_max_deg\[0\]: 90 is outside .*\(0, 89\]"):
        MPCSettings(angle_max_deg=(90.0, 45.0, 180.0))


# --- params files ---------------------------------------------------------------------------

@pytest.mark.parametrize("fqn,applies", [
    # What rclpy applies, measured: a file with all of these blocks given to node 'talker'.
    ("/talker", {"talker", "/talker", "/**/talker", "/**", "/*"}),
    ("/ns/talker", {"/**", "/**/talker", "/*/talker", "/ns/talker", "ns/talker"}),
    ("/a/b/talker", {"/**", "/**/talker"}),
])
def test_block_names_match_as_rcl_matches_them(fqn, applies):
    blocks = ["talker", "/talker", "/**/talker", "/*/talker", "/ns/talker", "/**", "ns/talker",
              "/*"]
    assert {b for b in blocks if block_applies(b, fqn)} == applies


def _write(tmp_path, data, name="bad.yaml"):
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def _guidance(**section):
    return {"guidance": {"ros__parameters": {"rate_hz": 50.0, "guidance": section}}}


@pytest.mark.parametrize("data,message", [
    (_guidance(hac_rad=0.2), r"guidance.hac_rad: unknown key \(allowed: .*did you mean hacc_rad"),
    ({"guidance": {"ros__parameters": {"rate_hzz": 50.0}}}, r"rate_hzz: unknown key"),
    ({"guidanc": {"ros__parameters": {"rate_hz": 50.0}}}, r"guidanc: unknown node block"),
    ({"mpc_controller": {"ros__parameters": {}}}, r"no block for node /guidance"),
    (_guidance(hacc_rad="0.2"), r"guidance.hacc_rad: expected a number, got '0.2'"),
    (_guidance(hacc_rad=1), r"guidance.hacc_rad: expected a float, got 1 .*write 1.0"),
    (_guidance(geofence_min=[-4, -4.0, -0.2]), r"guidance.geofence_min: expected a float"),
    (_guidance(descent_speed=50.0), r"guidance.descent_speed: 50 is outside .*\(0, 3\]"),
    ({"guidance": {"rate_hz": 50.0}}, r"guidance: expected only 'ros__parameters:'"),
    ({"guidance": {"ros__parameters": [1, 2]}}, r"guidance: expected only 'ros__parameters:'"),
    ("", r"empty params file"),
    ("guidance: [unclosed\n", r"not valid YAML"),
    ("- a\n- b\n", r"expected a mapping at top level"),
])
def test_bad_params_files_are_refused_naming_file_and_key(tmp_path, data, message):
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError, match=message) as err:
        load_node_params(path, GuidanceParams, "guidance")
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


def test_missing_params_file_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match=r"nope.yaml: cannot be read"):
        load_node_params(tmp_path / "nope.yaml", GuidanceParams, "guidance")


def test_wildcard_and_namespaced_blocks_apply_in_order(tmp_path):
    path = _write(tmp_path, {"/**": {"ros__parameters": {"rate_hz": 25.0}},
                             "/**/guidance": {"ros__parameters": {"guidance": {"z_track": 1.5}}},
                             "/uav2/guidance": {"ros__parameters": {"autostart": False}}})
    p = load_node_params(path, GuidanceParams, "guidance", namespace="/uav1")
    assert (p.rate_hz, p.guidance.z_track, p.autostart) == (25.0, 1.5, True)
    assert load_node_params(path, GuidanceParams, "guidance", namespace="/uav2").autostart is False


def test_an_old_mpc_file_names_the_renamed_keys(tmp_path):
    data = yaml.safe_load(SHIPPED_MPC.read_text())
    mpc = data["/**/mpc_controller"]["ros__parameters"]["mpc"]
    del mpc["thrust_max_g"], mpc["angle_max_deg"]
    mpc["u_max"] = [0.5, 45.0, 45.0, 180.0]
    with pytest.raises(ConfigError, match=r"mpc.u_max: unknown key \(renamed: thrust_max_g \+ "
                                          r"angle_max_deg\)"):
        load_settings(str(_write(tmp_path, data)))


def test_empty_scenario_file_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="empty.yaml: empty scenario file"):
        load_scenario(_write(tmp_path, "# nothing here\n", "empty.yaml"))


def test_quoted_number_in_a_scenario_is_refused(tmp_path):
    path = _write(tmp_path, {"platform": {"trajectory": {"type": "line", "speed": "0.5"}}},
                  "quoted.yaml")
    with pytest.raises(ConfigError, match=r"platform.trajectory.speed: expected a number, "
                                          r"got '0.5'"):
        load_scenario(path)


# --- the command line: one line, exit code 2 --------------------------------------------------

def _bad_mpc_files(tmp_path):
    good = yaml.safe_load(SHIPPED_MPC.read_text())

    def edited(edit):
        data = yaml.safe_load(yaml.safe_dump(good))
        edit(data)
        return data

    return {
        "unknown key": (edited(lambda d: d["/**/mpc_controller"]["ros__parameters"]["mpc"].update(
            n_pp=3)), "mpc.n_pp: unknown key"),
        "misspelt block": ({"mpc_controler": good["/**/mpc_controller"]}, "unknown node block"),
        "quoted number": (edited(lambda d: d["/**/mpc_controller"]["ros__parameters"]["mpc"].update(
            input_delay_s="0.03")), "mpc.input_delay_s: expected a number, got '0.03'"),
        "unparsable": ("mpc_controller: {ros__parameters: [\n", "not valid YAML"),
        "empty": ("\n", "empty params file"),
    }


@pytest.mark.parametrize("case", ["unknown key", "misspelt block", "quoted number",
                                  "unparsable", "empty", "missing"])
def test_cli_refuses_a_bad_mpc_config_with_one_line_and_exit_2(tmp_path, capsys, case):
    if case == "missing":
        path, message = tmp_path / "missing.yaml", "missing.yaml: cannot be read"
    else:
        data, message = _bad_mpc_files(tmp_path)[case]
        path = _write(tmp_path, data)
    for argv in (["mission", "--mpc-config", str(path)], ["mpc-demo", "--config", str(path)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1 and "Traceback" not in err, err


def test_cli_refuses_an_empty_scenario_with_exit_2(tmp_path, capsys):
    path = _write(tmp_path, "", "empty.yaml")
    assert main(["mission", "--scenario", str(path)]) == 2
    assert main(["eval", "--scenario", str(path), "--seeds", "1", "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("empty scenario file") == 2 and err.count("\n") == 2
