"""The shipped params files: complete (every setting of the core appears), loadable, and
the mpc_controller node declares every MPC setting."""

import dataclasses

import pytest

from mpc_landing.core.evaluation.mission import MissionConfig
from mpc_landing.core.flight.config import config_dir, load_yaml
from mpc_landing.core.flight.estimator import EstimatorConfig
from mpc_landing.core.flight.guidance_config import GuidanceConfig
from mpc_landing.core.flight.mocap import CameraConfig, MocapConfig
from mpc_landing.core.flight.mpc import MPCSettings, ObserverSettings, load_settings
from mpc_landing.core.flight.state_monitor import FailsafeSettings


def _block(filename, key):
    data = load_yaml(config_dir() / filename)
    (node, body), = data.items()
    assert node == filename.split(".")[0].replace("_paper", "")
    return body["ros__parameters"][key]


@pytest.mark.parametrize("filename,key,cls", [
    ("guidance.yaml", "guidance", GuidanceConfig),
    ("target_estimator.yaml", "estimator", EstimatorConfig),
    ("mocap_bridge.yaml", "mocap", MocapConfig),
    ("mocap_bridge.yaml", "camera", CameraConfig),
    ("mpc_controller.yaml", "mpc", MPCSettings),
    ("mpc_controller_paper.yaml", "mpc", MPCSettings),
])
def test_every_field_is_in_the_shipped_file(filename, key, cls):
    block = _block(filename, key)
    skip = {"du_max"}          # optional, no value means none
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in block and f.name not in skip]
    assert not missing, f"{filename}: {key} lacks {missing}"
    if cls is MPCSettings and block["observer"].get("enabled"):
        assert set(block["observer"]) == {f.name for f in dataclasses.fields(ObserverSettings)}
    if cls is MPCSettings:
        assert set(block["failsafe"]) == {f.name for f in dataclasses.fields(FailsafeSettings)}


def test_shipped_files_load():
    cfg = MissionConfig.shipped()
    assert cfg.camera.marker_radius_m == 0.1 and cfg.guidance.patrol_alternate
    assert load_settings("default").name == "default" and load_settings("paper").name == "paper"


def test_node_declares_every_mpc_setting():
    from mpc_landing.nodes.mpc_controller import PARAMS
    declared = {p.name for p in PARAMS}
    for f in dataclasses.fields(MPCSettings):
        if f.name == "du_max":
            continue
        if f.name in ("observer", "failsafe"):
            sub = ObserverSettings if f.name == "observer" else FailsafeSettings
            for g in dataclasses.fields(sub):
                assert f"mpc.{f.name}.{g.name}" in declared, g.name
        else:
            assert f"mpc.{f.name}" in declared, f.name
