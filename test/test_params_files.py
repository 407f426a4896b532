"""The shipped params files and docs/parameters.md are what the declarations give (so they
cannot drift), every node parameter has a physical range and a complete description, and a
generated file reads back as the node's defaults."""

import pathlib

import pytest

from mpc_landing.cli import params as gen
from mpc_landing.core.evaluation.mission import MissionConfig
from mpc_landing.core.flight.mpc import MPCSettings, load_settings
from mpc_landing.core.flight.params_file import load_node_params
from mpc_landing.core.flight.schema import walk

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("path", sorted(gen.generated(ROOT)), ids=lambda p: p.name)
def test_shipped_file_is_what_the_declarations_give(path):
    expected = gen.generated(ROOT)[path]
    assert path.read_text() == expected, f"{path} is stale: run `mpc-landing params --write`"


def test_shipped_blocks_apply_under_any_namespace():
    """`/**/<node>` keys: mpc-landing run --namespace /veh1 keeps the files."""
    import yaml

    for path in sorted((ROOT / "config").glob("*.yaml")):
        (key,) = yaml.safe_load(path.read_text())
        assert key == "/**/" + path.stem.replace("_paper", ""), path.name


def test_check_command_passes_and_template_command_prints(capsys):
    from mpc_landing.cli.main import main

    assert main(["params", "--check"]) == 0
    assert main(["params", "sim_plant"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# sim_plant: ") and "  ros__parameters:\n    scenario: default" in out
    assert main(["params", "no_such_node"]) == 2


def test_a_stale_comment_or_missing_key_is_regenerated(tmp_path):
    text = (ROOT / "config" / "guidance.yaml").read_text()
    edited = text.replace("# [m/s] descent speed", "# [m/s] descent spd").replace(
        "      hacc_rad:", "      # a note of mine\n      hacc_rad:")
    edited = "\n".join(line for line in edited.splitlines() if "touchdown_push:" not in line)
    path = tmp_path / "guidance.yaml"
    path.write_text(edited + "\n")
    out = gen.regenerate(path, "guidance")
    assert "# [m/s] descent speed [PX4 MPC_LAND_SPEED = 0.7]" in out     # comment restored
    assert "      # a note of mine\n      hacc_rad: 0.2" in out            # note kept
    assert "      touchdown_push: 0.25 " in out                           # key completed
    assert out.replace("      # a note of mine\n", "") == text


@pytest.mark.parametrize("node", sorted(gen.NODES))
def test_every_parameter_is_declared_with_a_physical_range_and_a_full_description(node):
    for e in walk(gen.NODES[node]):
        spec = e.spec
        assert spec.description and "..." not in spec.description, e.name
        if spec.kind in ("int", "float", "floats"):
            assert spec.unit, f"{node} {e.name}: a number needs a unit ('-' if none)"
            assert spec.lo is not None and spec.hi is not None, f"{node} {e.name}: unbounded"
        if spec.kind == "floats":
            assert spec.sizes, f"{node} {e.name}: a list needs its length"


@pytest.mark.parametrize("node", sorted(gen.NODES))
def test_a_template_reads_back_as_the_defaults(tmp_path, node):
    path = tmp_path / f"{node}.yaml"
    path.write_text(gen.render_params_file(node))
    assert load_node_params(path, gen.NODES[node], node) == gen.NODES[node]()
    assert gen.regenerate(path, node) == path.read_text()


def test_every_generated_line_comments_its_key():
    for path, text in gen.generated(ROOT).items():
        if path.suffix != ".yaml":
            continue
        for line in text.splitlines():
            body = line.strip()
            if body and not body.startswith("#") and not body.endswith(":"):
                assert "  # " in line, f"{path.name}: {line!r} has no comment"


def test_shipped_files_load():
    cfg = MissionConfig.shipped()
    assert cfg.camera.marker_radius_m == 0.1 and cfg.guidance.patrol_alternate
    assert cfg.guidance.flare_speed == 0.15 and cfg.estimator.model == "ca"
    default, paper = load_settings("default"), load_settings("paper")
    assert default.name == "default" and paper.name == "paper"
    # The flight default is the dataclass default; the paper's the printed design.
    assert default.u_max == MPCSettings().u_max == (0.5, 45.0, 45.0, 180.0)
    assert paper.u_min == (-0.5, -45.0, -45.0, -180.0) and paper.du_max is None
    assert (paper.n_p, paper.w_du, paper.observer.enabled) == (10, (0.8, 0.5, 0.1, 0.1), False)
