"""Monte Carlo evaluation: randomize blocks, rows and statistics, runs file and resume,
sweeps, stamps, tables, and the same results serially, on a process pool and on Dask."""

import csv
import json
import math
import os
import pathlib

import numpy as np
import pytest

from mpc_landing.core.evaluation import batch as B
from mpc_landing.core.evaluation.mission import MissionConfig, run_mission
from mpc_landing.core.flight.config import ConfigError
from mpc_landing.core.sim.randomize import Distribution, draw_values, parse_block
from mpc_landing.core.sim.scenarios import (
    list_scenarios,
    load_scenario,
    scenario_from_mapping,
)
from mpc_landing.core.sim.simulator import build_trajectory

#: A mission that is over in 4 simulated seconds (take-off, no landing): cheap and still
#: deterministic, with every random stream in use.
SHORT = {"time_limit_s": 4.0}


def _short(name="default"):
    return load_scenario(name).with_overrides(SHORT)


# --- randomize ---------------------------------------------------------------------------------

def test_same_file_and_seed_give_the_same_run_bit_for_bit():
    sc = load_scenario("default").with_overrides(seed=5)
    a, da = sc.realize()
    b, db = load_scenario("default").with_overrides(seed=5).realize()
    assert da == db and a == b and not a.randomize
    ra, _ = run_mission(a)
    rb, _ = run_mission(b)
    assert ra == rb                                  # every field, floats bit for bit
    c, dc = sc.with_overrides(seed=6).realize()
    assert all(dc[k] != da[k] for k in da)            # another seed: every value drawn anew
    # Values applied where they belong, inside the distributions.
    assert a.uav.start_position[0] == da["uav.start_position[0]"]
    assert a.plant.thrust_scale == da["plant.thrust_scale"]
    assert a.platform.start_phase_s == da["platform.start_phase_s"]
    assert 0.2 <= da["uav.start_position[0]"] <= 0.8 and 0.93 <= da["plant.thrust_scale"] <= 1.03


def test_adding_a_randomized_key_leaves_the_others_draws_unchanged():
    one = parse_block({"link.delay_s": {"uniform": [0.01, 0.05]}})
    two = parse_block({"link.delay_s": {"uniform": [0.01, 0.05]},
                       "mocap.pos_noise_std_m": {"uniform": [0.0, 0.01]}})
    assert draw_values(one, 3)["link.delay_s"] == draw_values(two, 3)["link.delay_s"]


def test_distributions_stay_in_bounds_with_the_asked_moments():
    rng = np.random.default_rng(0)
    u = Distribution.from_spec("u", {"uniform": [-2.0, 1.0]})
    x = np.array([u.draw(rng) for _ in range(4000)])
    assert x.min() >= -2.0 and x.max() <= 1.0 and abs(x.mean() + 0.5) < 0.05
    n = Distribution.from_spec("n", {"normal": [0.98, 0.02], "within": [0.93, 1.03]})
    y = np.array([n.draw(rng) for _ in range(4000)])
    assert y.min() >= 0.93 and y.max() <= 1.03
    # Truncated at -2.5 and +2.5 sigma: mean 0.98 (symmetric), std 0.02 * 0.9569.
    assert abs(y.mean() - 0.98) < 0.002 and abs(y.std() - 0.02 * 0.9569) < 0.001
    c = Distribution.from_spec("c", {"choice": [0.0, 0.1, [1, 2]], "weights": [3, 1, 0]})
    z = [c.draw(rng) for _ in range(4000)]
    assert [1, 2] not in z and abs(z.count(0.1) / 4000 - 0.25) < 0.03


@pytest.mark.parametrize("block, message", [
    ({"link.delay": {"uniform": [0.0, 0.1]}}, "randomize.link.delay: unknown key"),
    ({"link.delay_s": {"uniform": [0.0, 2.0]}}, "randomize.link.delay_s: the value 2.0 it can "
                                                "draw is refused: link.delay_s: 2"),
    ({"uav.start_position[0]": {"uniform": [0.0, 9.0]}}, "outside the arena"),
    ({"uav.start_position[3]": {"uniform": [0.0, 1.0]}}, "index 3 out of range"),
    ({"link.delay_s": {"normal": [0.02, 0.01]}}, "randomize.link.delay_s.within: required"),
    ({"link.delay_s": {"uniform": [0.05, 0.01]}}, "expected lo < hi"),
    ({"link.delay_s": {"gauss": [0.05, 0.01]}}, "expected exactly one of uniform, normal"),
    ({"link.delay_s": {"uniform": [0.0, 0.1], "within": [0, 1]}}, "unknown key for a uniform"),
    ({"link.delay_s": {"choice": [0.01, 0.02], "weights": [1]}}, "weights: expected 2"),
    ({"seed": {"choice": [1, 2]}}, "randomize.seed: cannot be randomized"),
    ({"detection.axis": {"choice": ["body", "up"]}}, "detection.axis: expected 'body'"),
])
def test_bad_randomize_blocks_are_refused_naming_the_key(tmp_path, block, message):
    data = load_scenario("default").to_dict()
    data["randomize"] = block
    path = tmp_path / "bad.yaml"
    import yaml
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    text = str(exc.value)
    assert text.startswith("bad.yaml: randomize.") and message in text, text
    assert text.count("\n") == 0


@pytest.mark.parametrize("name", list_scenarios())
def test_shipped_scenarios_randomize_what_a_lab_does_not_control(name):
    sc = load_scenario(name)
    keys = dict(sc.randomize)
    for k in ("uav.start_position[0]", "uav.start_yaw_deg", "platform.start_phase_s",
              "link.delay_s", "link.jitter_s", "mocap.pos_noise_std_m", "plant.thrust_scale",
              "disturbance.accel[0]", "disturbance.gust_std", "detection.dropout_prob"):
        assert k in keys, k
    assert scenario_from_mapping(sc.to_dict()) == sc          # the block round-trips
    assert sc.nominal().randomize == () and sc.realize()[0].randomize == ()


def test_start_phase_is_a_time_shift_of_the_path():
    sc = load_scenario("line_1p0").nominal()
    base = build_trajectory(sc.platform, sc.seed)
    shifted = build_trajectory(sc.with_overrides(platform__start_phase_s=7.5).platform, sc.seed)
    for t in (0.0, 1.3, 20.0):
        assert shifted.xy(t) == base.xy(t + 7.5)


# --- rows, statistics, tables ------------------------------------------------------------------

def _row(scenario, seed, landed, err, v, cause="", t=20.0):
    return {"job": seed, "scenario": scenario, "base_scenario": scenario, "seed": seed,
            "controller": "mpc", "landed": landed, "outcome": "landed" if landed else cause,
            "cause": cause, "touchdown_error_m": err, "relative_touchdown_speed_mps": v,
            "mission_time_s": t if landed else None, "time_to_land_after_detection_s": None,
            "max_tilt_deg": 20.0, "sim_time_s": 30.0, "draw:link.delay_s": 0.01 * seed}


def test_summary_counts_every_run_and_the_worst_case_over_all():
    rows = [_row("a", 0, True, 0.01, 0.2), _row("a", 1, True, 0.03, 0.1),
            _row("a", 2, False, 0.30, 0.9, "fell_off_pad"),
            _row("a", 3, False, None, None, "timeout"), _row("a", 4, False, None, 0.5, "timeout"),
            _row("b", 0, True, 0.02, 0.3)]
    s = B.summarize(rows, total=True)
    a = s["a"]
    assert (a["runs"], a["landed"], a["success_rate"]) == (5, 2, 0.4)
    assert a["success_ci95"] == [round(x, 4) for x in B.wilson_interval(2, 5)]
    assert a["touchdown_error_m"] == {"median": 0.02, "p95": 0.029, "max": 0.03}  # landed only
    assert a["relative_touchdown_speed_mps"]["max"] == 0.2
    assert a["worst_all_runs"] == {"touchdown_error_m": 0.30, "relative_touchdown_speed_mps": 0.9,
                                   "runs_without_pad_touchdown": 2}
    assert a["failures"] == {"timeout": 2, "fell_off_pad": 1}     # most frequent first
    assert s["ALL"]["runs"] == 6 and s["ALL"]["landed"] == 3
    table = B.format_table(s)
    assert "fell_off_pad 1" in table and "30.0cm" in table and "[11.8, 76.9]" in table


def test_a_named_cause_is_used_when_the_result_has_one():
    """The mission names its failure (a 5 s mission never sees the pad: never_detected);
    a result object with its own ``cause`` attribute has that counted instead."""
    res, _ = run_mission(_short())
    assert not res.landed and res.failure == "never_detected"
    job = B.Job(0, "default", _short(), 1)
    assert B.mission_row(job, res, {})["cause"] == "never_detected"

    class WithCause:
        def __init__(self, r):
            self.__dict__.update(r.__dict__)
            self.cause = "target_lost"
    row = B.mission_row(job, WithCause(res), {})
    assert row["cause"] == "target_lost" and row["outcome"] == "never_detected"
    assert B.summarize([WithCause(res)])["default"]["failures"] == {"target_lost": 1}


def test_tables_load_in_pandas_with_every_value(tmp_path):
    pd = pytest.importorskip("pandas")
    rows = [_row("a", 0, True, 0.01, 0.2), _row("a", 3, False, None, None, "timeout")]
    rows[1]["draw:uav.start_position"] = [0.1, 0.2, 0.0]
    B.write_csv(rows, tmp_path / "r.csv")
    df = pd.read_csv(tmp_path / "r.csv")
    assert list(df.columns) == B.table_columns(rows)
    assert df["touchdown_error_m"].tolist()[0] == 0.01 and math.isnan(df["touchdown_error_m"][1])
    assert json.loads(df["draw:uav.start_position"][1]) == [0.1, 0.2, 0.0]
    pytest.importorskip("pyarrow")
    B.write_parquet(rows, tmp_path / "r.parquet")
    pq = pd.read_parquet(tmp_path / "r.parquet")
    assert pq["draw:link.delay_s"].tolist() == [0.0, 0.03]
    assert pq["landed"].tolist() == [True, False] and pq["cause"].tolist() == ["", "timeout"]


# --- plan, sweeps, stamps ----------------------------------------------------------------------

def test_a_two_key_sweep_is_a_grid_of_fixed_values():
    jobs = B.plan(["default"], [0, 1], [("link.delay_s", [0.02, 0.06]), ("speed", [0.3, 0.5])])
    assert len(jobs) == 8 and [j.index for j in jobs] == list(range(8))
    cells = {j.cell: j for j in jobs}
    assert list(cells) == ["default@delay_s=0.02,speed=0.3", "default@delay_s=0.02,speed=0.5",
                           "default@delay_s=0.06,speed=0.3", "default@delay_s=0.06,speed=0.5"]
    sc = cells["default@delay_s=0.06,speed=0.5"].scenario
    assert sc.link.delay_s == 0.06 and sc.platform.trajectory.speed == 0.5
    keys = dict(sc.randomize)
    assert "link.delay_s" not in keys and "link.jitter_s" in keys   # swept = no longer drawn
    with pytest.raises(ConfigError, match="link.delay_s: 3 is outside"):
        B.plan(["default"], [0], [("link.delay_s", [3])])
    assert B.parse_set("uav.start=ground,pad") == ("uav.start", ["ground", "pad"])
    with pytest.raises(ConfigError, match="expected KEY=V1,V2"):
        B.parse_set("link.delay_s")


def test_sweep_grid_counts_success_per_cell():
    from mpc_landing.cli.plots import sweep_grid

    rows = []
    for k, (x, y, landed) in enumerate([(0.3, 0.02, True), (0.3, 0.02, False), (0.5, 0.02, True),
                                        (0.3, 0.06, False)]):
        rows.append(_row("c", k, landed, 0.01, 0.1) | {"set:speed": x, "set:link.delay_s": y})
    xs, ys, rate, n = sweep_grid(rows, "speed", "link.delay_s")
    assert xs == [0.3, 0.5] and ys == [0.02, 0.06]
    np.testing.assert_array_equal(n, [[2, 1], [1, 0]])
    assert rate[0, 0] == 0.5 and rate[0, 1] == 1.0 and rate[1, 0] == 0.0 and np.isnan(rate[1, 1])


def test_stamp_changes_with_every_configuration_and_not_otherwise():
    import dataclasses

    from mpc_landing.core.flight.mpc import load_settings

    jobs = B.plan(["default"], [0, 1])
    spec = B.RunSpec("mpc", MissionConfig.shipped())
    a = B.batch_stamp(jobs, spec, [0, 1])
    assert B.batch_stamp(B.plan(["default"], [0, 1]), B.RunSpec("mpc", MissionConfig.shipped()),
                         [0, 1]) == a
    tuned = dataclasses.replace(load_settings("default"), n_p=30)
    b = B.batch_stamp(jobs, B.RunSpec("mpc", MissionConfig.shipped(), tuned), [0, 1])
    assert b["batch"] != a["batch"] and b["config_hashes"]["controller"] != \
        a["config_hashes"]["controller"]
    assert b["config_hashes"]["guidance"] == a["config_hashes"]["guidance"]
    c = B.batch_stamp(B.plan(["default"], [1, 2]), spec, [1, 2])
    assert c["config_hashes"]["seeds"] != a["config_hashes"]["seeds"]
    d = B.batch_stamp(B.plan([load_scenario("default").with_overrides(link__delay_s=0.03)],
                             [0, 1]), spec, [0, 1])
    assert d["config_hashes"]["scenarios"]["default"] != a["config_hashes"]["scenarios"]["default"]
    assert a["package_version"] and a["seeds"] == {"first": 0, "last": 1, "count": 2,
                                                   "contiguous": True}
    text = B.format_stamp(a)
    assert a["batch"] in text and a["config_hashes"]["guidance"][:8] in text
    assert a["config_hashes"]["code"][:8] in text
    if a["git"]:
        assert a["git"]["commit"][:10] in text


# --- execution: serial, pool, Dask, lost workers, resume ----------------------------------------

def _jobs(seeds=(0, 1, 2)):
    return B.plan([_short("default"), _short("circle_0p5")], list(seeds))


def test_pool_gives_the_serial_records():
    jobs = _jobs()
    spec = B.RunSpec("mpc", MissionConfig.shipped())
    serial, missing = B.execute(jobs, spec, workers=1)
    pooled, missing2 = B.execute(jobs, spec, workers=2)
    assert not missing and not missing2 and serial == pooled and len(serial) == 6
    assert serial[4]["row"]["scenario"] == "circle_0p5" and serial[4]["row"]["seed"] == 1


_real_run_job = B.run_job


def _dies_on_job_5(job, spec):
    if job.index == 5:                    # the last one submitted (seed-major order)
        os._exit(7)                       # the worker process is lost mid-batch
    return _real_run_job(job, spec)


def test_a_lost_worker_keeps_the_finished_missions_and_resume_completes(monkeypatch, tmp_path):
    import multiprocessing

    if multiprocessing.get_start_method() != "fork":
        pytest.skip("the lost worker is injected through a forked module")
    jobs = _jobs()
    spec = B.RunSpec("mpc", MissionConfig.shipped())
    header = {"batch": B.batch_stamp(jobs, spec, [0, 1, 2])["batch"], "planned": len(jobs)}
    runs = B.RunsFile.open(tmp_path / "runs.jsonl", header, resume=False)
    monkeypatch.setattr(B, "run_job", _dies_on_job_5)
    done, missing = B.execute(jobs, spec, workers=2, on_record=runs.append)
    runs.close()
    assert 5 in missing and "BrokenProcessPool" in missing[5]
    assert set(done) | set(missing) == set(range(len(jobs))) and not set(done) & set(missing)
    assert len(done) >= 3                 # what finished before the loss is kept
    monkeypatch.setattr(B, "run_job", _real_run_job)
    # Each finished mission was on disk as it finished; a kill mid-write leaves a torn line.
    with open(tmp_path / "runs.jsonl", "a") as f:
        f.write('{"job": 5, "row": {"sce')
    with pytest.raises(ConfigError, match="exists .*add --resume"):
        B.RunsFile.open(tmp_path / "runs.jsonl", header, resume=False)
    with pytest.raises(ConfigError, match=r"holds batch .*\(a different configuration"):
        B.RunsFile.open(tmp_path / "runs.jsonl", header | {"batch": "x"}, resume=True)
    again = B.RunsFile.open(tmp_path / "runs.jsonl", header, resume=True)
    assert set(again.records) == set(done)
    todo = [j for j in jobs if j.index not in again.records]
    B.execute(todo, spec, workers=1, on_record=again.append)
    again.close()
    _, records = B.read_runs(tmp_path / "runs.jsonl")
    serial, _ = B.execute(jobs, spec, workers=1)
    assert records == [serial[i] for i in range(len(jobs))]


def test_dask_local_cluster_gives_exactly_the_serial_results():
    distributed = pytest.importorskip("distributed", reason="distributed not installed: "
                                      "pip install 'mpc_landing[cluster]'")
    jobs = B.plan(["default", "line_1p0"], [3, 4])            # whole landings
    spec = B.RunSpec("mpc", MissionConfig.shipped())
    serial, _ = B.execute(jobs, spec, workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            assert len(client.scheduler_info()["workers"]) == 2
            got, missing = B.execute(jobs, spec, client=client)
            # The scheduler address (what --scheduler tcp://HOST:8786 names) works as well.
            again, _ = B.execute(jobs[:1], spec, scheduler=cluster.scheduler_address)
    assert not missing and got == serial
    assert again[0] == serial[0]
    assert sum(r["row"]["landed"] for r in got.values()) >= 3


def test_eval_cli_resume_completes_an_interrupted_batch(tmp_path, capsys):
    from mpc_landing.cli.main import main

    path = tmp_path / "sc.yaml"
    import yaml
    path.write_text(yaml.safe_dump(_short().to_dict()))
    args = ["eval", "--scenario", str(path), "--seeds", "3", "--seed-offset", "10", "--jobs", "1",
            "--out", str(tmp_path / "o"), "--set", "link.delay_s=0.02,0.04"]
    assert main(args) == 0                                     # 6 missions (none lands)
    lines = (tmp_path / "o" / "runs.jsonl").read_text().splitlines()
    assert len(lines) == 7
    full = [json.loads(x) for x in lines[1:]]
    # As if interrupted after two missions:
    (tmp_path / "o" / "runs.jsonl").write_text("\n".join(lines[:3]) + "\n")
    assert main(args) == 2                                     # refuses to start over
    assert "add --resume" in capsys.readouterr().err
    assert main(args + ["--resume"]) == 0
    out = capsys.readouterr().out
    assert "resuming" in out and "2 of 6 missions already done" in out
    _, records = B.read_runs(tmp_path / "o" / "runs.jsonl")
    assert sorted(records, key=lambda r: r["job"]) == sorted(full, key=lambda r: r["job"])
    with open(tmp_path / "o" / "runs.csv") as f:
        table = list(csv.DictReader(f))
    assert [int(r["seed"]) for r in table] == [10, 11, 12] * 2
    assert {r["set:link.delay_s"] for r in table} == {"0.02", "0.04"}
    assert all(r["cause"] in ("never_detected", "time_limit") and r["draw:uav.start_yaw_deg"]
               for r in table)                         # 5 s missions: named causes
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["stamp"]["seeds"]["first"] == 10 and summary["missions_finished"] == 6
    assert set(summary["scenarios"]) == {"default@delay_s=0.02", "default@delay_s=0.04", "ALL"}


def test_mission_trace_writes_the_time_series(tmp_path, capsys):
    from mpc_landing.cli.main import main

    trace = tmp_path / "t.csv"
    assert main(["mission", "--scenario", "default", "--seed", "3", "--trace", str(trace),
                 "--json", str(tmp_path / "m.json")]) == 0
    with open(trace) as f:
        rows = list(csv.DictReader(f))
    res = json.loads((tmp_path / "m.json").read_text())
    assert rows[-1]["mode"] == "LANDED" and "uav_z_m" in rows[0] and "platform_x_m" in rows[0]
    dt = float(rows[1]["t_s"]) - float(rows[0]["t_s"])
    assert dt == pytest.approx(0.02) and float(rows[-1]["t_s"]) <= res["sim_time_s"]
    # The same seed's draws as eval's row for seed 3.
    assert res["draws"] == load_scenario("default").with_overrides(seed=3).draws()
    assert "drawn (randomize): detection.dropout_prob" in capsys.readouterr().out


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_sigterm_ends_a_batch_as_ctrl_c_does(tmp_path, jobs):
    """A batch system's time limit sends SIGTERM: the finished missions are kept and
    reported, the rest named missing, exit code 130."""
    import signal
    import subprocess
    import sys
    import time

    import yaml

    path = tmp_path / "sc.yaml"
    path.write_text(yaml.safe_dump(_short().to_dict()))
    exe = os.path.join(sys.prefix, "bin", "mpc-landing")
    runs = tmp_path / "o" / "runs.jsonl"
    p = subprocess.Popen([exe, "eval", "--scenario", str(path), "--seeds", "40", "--jobs", jobs,
                          "--out", str(tmp_path / "o")], stdout=subprocess.PIPE,
                         stderr=subprocess.DEVNULL, text=True)
    # No wall-clock limit: the batch ends by itself (40 short missions), so a batch that
    # finished before two records were written fails here instead of waiting for ever.
    while not (runs.exists() and len(runs.read_text().splitlines()) >= 2):
        assert p.poll() is None, "eval ended before two missions were recorded"
        time.sleep(0.1)
    p.send_signal(signal.SIGTERM)
    out = p.communicate(timeout=120)[0]
    assert p.returncode == 130, out
    kept = len(runs.read_text().splitlines()) - 1
    assert 1 <= kept < 40 and f"PARTIAL (interrupted): {kept} of 40" in out
    assert f"MISSING {40 - kept} missions" in out and "--resume" in out


def test_code_hash_changes_with_the_source_and_not_with_caches(tmp_path):
    """Two builds with the same parameter files share every config hash; the code hash
    tells them apart (a file's bytes or its name), and a __pycache__ does not count."""
    pkg = tmp_path / "mpc_landing"
    (pkg / "core").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "core" / "guidance.py").write_text("FLARE = 0.15\n")
    a = B.code_hash(pkg)
    assert len(a) == 16 and B.code_hash(pkg) == a
    (pkg / "core" / "__pycache__").mkdir()
    (pkg / "core" / "__pycache__" / "guidance.cpython-311.pyc").write_bytes(b"\x00junk")
    assert B.code_hash(pkg) == a
    (pkg / "core" / "guidance.py").write_text("FLARE = 0.08\n")
    b = B.code_hash(pkg)
    assert b != a
    (pkg / "core" / "guidance.py").rename(pkg / "core" / "guidance2.py")
    assert B.code_hash(pkg) not in (a, b)
    # By default the package the code runs from: the directory of mpc_landing/__init__.py
    # (not the repository around it, not its core/).
    import mpc_landing

    pkg_dir = pathlib.Path(mpc_landing.__file__).resolve().parent
    assert B.code_hash() == B.code_hash(pkg_dir)
    assert B.code_hash() != B.code_hash(pkg_dir / "core")


def test_batch_id_changes_with_the_code_hash(monkeypatch):
    jobs = B.plan(["default"], [0, 1])
    spec = B.RunSpec("mpc", MissionConfig.shipped())
    a = B.batch_stamp(jobs, spec, [0, 1])
    assert a["config_hashes"]["code"] == B.code_hash()
    monkeypatch.setattr(B, "code_hash", lambda root=None: "0123456789abcdef")
    b = B.batch_stamp(jobs, spec, [0, 1])
    assert b["config_hashes"]["code"] == "0123456789abcdef" and b["batch"] != a["batch"]
    assert {k: v for k, v in b["config_hashes"].items() if k != "code"} == \
        {k: v for k, v in a["config_hashes"].items() if k != "code"}


@pytest.mark.parametrize("n, ranks", [(20, (17, None)), (71, (63, None)), (72, (64, 72)),
                                      (91, (82, 91)), (1001, (937, 965))])
def test_quantile_interval_ranks_are_the_binomial_extremes(n, ranks):
    """The ranks of the p95's 95 % interval on the values 1..n, checked against scipy's
    binomial: the lower rank's P(B < l) <= 2.5 % and l + 1's is not; likewise above."""
    from scipy.stats import binom

    assert B.quantile_interval(range(1, n + 1)) == ranks
    lo, hi = ranks
    assert binom.cdf(lo - 1, n, 0.95) <= 0.025 < binom.cdf(lo, n, 0.95)
    if hi is None:
        assert binom.sf(n - 1, n, 0.95) > 0.025          # P(B >= n) = 0.95^n
    else:
        assert binom.sf(hi - 1, n, 0.95) <= 0.025 < binom.sf(hi - 2, n, 0.95)


@pytest.mark.parametrize("n", [91, 300])
def test_quantile_interval_covers_the_true_p95_at_least_95_percent_of_the_time(n):
    rng = np.random.default_rng(n)
    hits = 0
    for _ in range(2000):
        lo, hi = B.quantile_interval(rng.uniform(size=n))
        hits += (lo is None or lo <= 0.95) and (hi is None or 0.95 <= hi)
    assert 0.95 <= hits / 2000 < 0.995


def test_quantile_interval_bad_input():
    assert B.quantile_interval([]) == (None, None)
    assert B.quantile_interval([None, None]) == (None, None)
    for q, level in [(0.0, 0.95), (1.0, 0.95), (0.95, 1.0), (math.nan, 0.95)]:
        with pytest.raises(ValueError, match="quantile_interval"):
            B.quantile_interval([1.0, 2.0], q, level)


def test_summary_gives_the_p95_intervals():
    rows = [_row("a", k, True, 0.001 * (k + 1), 0.01 * (k + 1)) for k in range(91)]
    s = B.summarize(rows)["a"]
    assert s["p95_ci95"] == {"touchdown_error_m": [0.082, 0.091],
                             "relative_touchdown_speed_mps": [0.82, 0.91]}
    few = B.summarize(rows[:30])["a"]
    assert few["p95_ci95"]["touchdown_error_m"] == [0.026, None]
    assert "[8.2, 9.1]" in B.format_table(B.summarize(rows))
    table = B.format_table(B.summarize(rows[:30]))
    assert "[2.6, ?]" in table and "[0.26, ?]" in table
    assert "[?, ?]" in B.format_table(B.summarize(rows[:1]))
