"""The mpc-landing command: help for every subcommand, and the JSON each one promises."""

import json
import subprocess
import sys

import pytest

from mpc_landing.cli.main import build_parser, main

SUBCOMMANDS = ("mpc-demo", "mission", "eval", "compare", "bench", "faults", "robustness", "identify")


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_every_subcommand_has_help(sub, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args([sub, "--help"])
    assert exc.value.code == 0
    assert len(capsys.readouterr().out) > 100


def test_installed_console_script_lists_subcommands():
    exe = __import__("pathlib").Path(sys.prefix) / "bin" / "mpc-landing"
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    for sub in SUBCOMMANDS:
        assert sub in out.stdout


def test_mission_json_keys(tmp_path, capsys):
    path = tmp_path / "m.json"
    assert main(["mission", "--scenario", "default", "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    for key in ("landed", "touchdown_error_m", "mission_time_s", "time_to_land_after_detection_s",
                "modes", "max_tilt_deg"):
        assert key in data
    assert data["landed"] is True and data["modes"][0] == [0.0, "IDLE"]
    out = capsys.readouterr().out
    assert "PATROL -> TRACKING" in out and "LANDED" in out


def test_eval_json_keys(tmp_path):
    path = tmp_path / "e.json"
    assert main(["eval", "--scenario", "default", "--seeds", "2", "--jobs", "1", "--json", str(path),
                 "--out", str(tmp_path / "out")]) == 0
    s = json.loads(path.read_text())["scenarios"]["default"]
    for key in ("runs", "success_rate", "success_ci95", "touchdown_error_m",
                "relative_touchdown_speed_mps", "time_to_land_s", "failures"):
        assert key in s
    assert s["runs"] == 2 and set(s["touchdown_error_m"]) == {"median", "p95", "max"}


def test_bad_scenario_is_a_clear_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nplatform:\n  trajectory:\n    type: circle\n    speed: -1.0\n")
    exe = __import__("pathlib").Path(sys.prefix) / "bin" / "mpc-landing"
    out = subprocess.run([str(exe), "mission", "--scenario", str(bad)], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2
    assert "speed" in out.stderr and "Traceback" not in out.stderr


def test_faults_json_and_table(tmp_path, capsys):
    path = tmp_path / "f.json"
    assert main(["faults", "--fault", "QP raises 2 s", "--jobs", "1", "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    (r,) = data["faults"]
    for key in ("fault", "outcome", "max_tilt_deg", "touchdown_speed_mps", "pad_distance_m",
                "reason", "safe", "problems", "transitions"):
        assert key in r
    assert r["safe"] is True and r["outcome"] == "landed on the pad"
    out = capsys.readouterr().out
    assert "QP raises 2 s" in out and "1/1 faults ended safely" in out
    assert main(["faults", "--fault", "no such fault"]) == 2


@pytest.mark.parametrize("what,config,kind", [("graph", "events/intra", "graph"),
                                              ("lockstep", "composed/events", "lockstep")])
def test_bench_refuses_a_configuration_of_the_other_benchmark(what, config, kind, capsys):
    # One --config list serves both; a name of the other benchmark is named, not ignored.
    assert main(["bench", what, "--config", config]) == 2
    out = capsys.readouterr().out
    assert f"--config {config} is not a {kind} configuration" in out


@pytest.mark.parametrize("argv,named", [(["mpc", "--plot", "x.png"], "--plot"),
                                        (["plumbing", "--config", "composed/events"], "--config"),
                                        (["mission", "--steps", "5000"], "--steps"),
                                        (["lockstep", "--logs", "L"], "--logs")])
def test_bench_refuses_options_of_another_benchmark(argv, named, capsys):
    assert main(["bench", *argv]) == 2
    out = capsys.readouterr().out
    assert f"{named} does not apply to this benchmark" in out


def test_plot_budget_draws_every_deployment(tmp_path):
    from mpc_landing.cli.plots import plot_budget

    lat = {"sent_to_published": {"p50": 1.8, "p99": 5.7, "max": 9.0, "n": 800}}
    res = {"ros_free": {"cpu_s_per_sim_s": 0.09},
           "runs": [{"config": "composed/events", "end_mode": "LANDED",
                     "nodes": {"onboard": {"cpu_percent": 29.6}, "sim_plant": {"cpu_percent": 25}},
                     "latency_ms": lat},
                    {"config": "processes/events/mavlink", "end_mode": "LANDED",
                     "nodes": {"guidance": {"cpu_percent": 18.7}, "px4_bridge": {"cpu_percent": 19}},
                     "latency_ms": dict(lat, sent_to_wire={"p50": 7.7, "p99": 16.3})}]}
    out = tmp_path / "budget.png"
    plot_budget(res, str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_mission_plot_has_every_guidance_mode_on_its_axis(tmp_path):
    """The mission figure's mode axis lists every Mode (it had no FAILSAFE_*: the plot of a
    mission that failed safe raised ValueError after the mission had flown), and a log
    through the failsafe modes draws."""
    from types import SimpleNamespace

    from mpc_landing.cli.plots import MODE_ORDER, plot_mission
    from mpc_landing.core.flight.types import Mode

    assert set(MODE_ORDER) == {m.value for m in Mode}
    modes = ["TAKEOFF"] * 3 + ["LANDING"] * 3 + ["FAILSAFE_DESCEND"] * 2 + ["FAILSAFE_HOLD"] * 2
    n = len(modes)
    log = SimpleNamespace(t=[0.02 * k for k in range(n)], uav=[[0.0, 0.0, 1.0]] * n,
                          platform=[[0.0, 0.0, 0.3]] * n, reference=[[0.0, 0.0, 1.0]] * n,
                          target=[[0.0, 0.0, 0.3]] * n, mode=modes, tilt_deg=[1.0] * n,
                          detected=[True] * n, thrust=[0.5] * n)
    res = SimpleNamespace(scenario="default", controller="mpc", seed=0, landed=False,
                          failure="failsafe", touchdown_error_m=None,
                          relative_touchdown_speed_mps=None)
    out = tmp_path / "mission.png"
    plot_mission(log, res, str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
