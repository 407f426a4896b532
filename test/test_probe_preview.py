"""scripts/probe_preview.py, the probe of what knowing the platform's motion ahead buys:
its bad arguments are named, its estimate is the simulator's truth with the acceleration
the given lead ahead, its guidance settings apply, and the mission it flies lands."""

import importlib.util
import pathlib

import numpy as np
import pytest

SCRIPT = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "probe_preview.py"


@pytest.fixture(scope="module")
def probe():
    spec = importlib.util.spec_from_file_location("probe_preview", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("argv, named", [
    (["--lead", "soon"], "'soon' is neither 'none' nor a number"),
    (["--lead", "3"], "3.0 s is outside [0, 2] s"),
    (["--guidance", "touchdown_gate_error"], "'touchdown_gate_error' is not KEY=VALUE"),
    (["--guidance", "touchdown_gate_error=small"], "touchdown_gate_error: 'small' is not a number"),
    (["--seeds", "0"], "--seeds: 0 is not a positive count"),
])
def test_bad_arguments_are_named(probe, capsys, argv, named):
    with pytest.raises(SystemExit) as exc:
        probe.main(argv)
    assert exc.value.code == 2
    assert named in capsys.readouterr().err


def test_unknown_or_out_of_range_guidance_keys_are_named(probe):
    with pytest.raises(SystemExit, match="unexpected keyword argument 'no_such_key'"):
        probe.make_runner("default", 0, None, {"no_such_key": 1.0})
    with pytest.raises(SystemExit, match=r"touchdown_gate_error: -1 is outside the allowed range"):
        probe.make_runner("default", 0, None, {"touchdown_gate_error": -1.0})


def test_the_estimate_is_the_truth_with_the_acceleration_lead_ahead_and_the_mission_lands(probe):
    lead = 0.3
    runner, distances = probe.make_runner("default", 0, lead, {"touchdown_gate_error": 0.02})
    assert runner.guidance.cfg.touchdown_gate_error == 0.02
    assert runner.guidance_config.touchdown_gate_error == 0.02
    oracle = runner.estimator.update
    checked = []

    def update(t, measurement):
        est = oracle(t, measurement)
        if est.detected:
            now = runner.sim.truth()
            np.testing.assert_array_equal(est.position, now.platform.position)
            np.testing.assert_array_equal(est.velocity, now.platform.velocity)
            ahead = runner.sim.platform_state(now.t + lead).acceleration
            np.testing.assert_array_equal(est.acceleration, ahead)
            checked.append(now.t)
        return est

    runner.estimator.update = update
    res = runner.run()
    assert len(checked) > 100
    assert res.landed, res.failure
    assert res.touchdown_error_m < 0.05
    # The distances of the low LANDING: within the pad's reach, ending at the touchdown's.
    assert len(distances) > 10
    assert max(distances) < 0.5
    assert distances[-1] == pytest.approx(res.touchdown_error_m, abs=0.02)


def test_no_lead_flies_the_shipped_estimator(probe):
    from mpc_landing.core.evaluation.mission import MissionRunner
    from mpc_landing.core.sim.scenarios import load_scenario

    res, rms = probe.fly("default", 0, None, {})
    sc, _ = load_scenario("default").with_overrides(seed=0).realize()
    plain = MissionRunner(sc).run()
    assert res.landed and plain.landed
    assert res.touchdown_error_m == plain.touchdown_error_m
    assert res.relative_touchdown_speed_mps == plain.relative_touchdown_speed_mps
    assert res.mission_time_s == plain.mission_time_s
    assert 0.0 < rms < 0.5
