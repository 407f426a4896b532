"""Every node's parameters as ROS sees them: descriptors with the declared ranges, bad and
unknown overrides refused at declaration, and the executables refusing bad params files
with one line and exit code 2."""

import pathlib
import subprocess
import sys

import pytest
import rclpy
import yaml
from rclpy.parameter import Parameter
from ros_helpers import private_context

from mpc_landing.cli.params import NODES
from mpc_landing.core.flight.schema import walk
from mpc_landing.nodes.guidance import GuidanceNode
from mpc_landing.nodes.params import StartupError, declare
from mpc_landing.nodes.runtime import check_ros_args, ros_args

ROOT = pathlib.Path(__file__).resolve().parents[1]
GUIDANCE_YAML = ROOT / "config" / "guidance.yaml"


def _declared(node_name, root, args=()):
    """A plain node named like the real one, with ``root`` declared on it."""
    with private_context(["--ros-args", *args]) as ctx:
        node = rclpy.create_node(node_name, context=ctx)
        try:
            values, obj = declare(node, root)
            descriptors = {e.name: node.describe_parameter(e.name) for e in walk(root)}
            return values, obj, descriptors
        finally:
            node.destroy_node()


@pytest.mark.parametrize("node", sorted(NODES))
def test_every_parameter_has_a_descriptor_with_its_range(node):
    root = NODES[node]
    values, obj, descriptors = _declared(node, root)
    assert obj == root()
    for e in walk(root):
        d, spec = descriptors[e.name], e.spec
        assert d.read_only == spec.read_only, e.name
        if spec.unit:
            assert d.description.startswith(f"[{spec.unit}] "), e.name
        if spec.kind == "float":
            (r,) = d.floating_point_range
            assert (r.from_value, r.to_value) == (float(spec.lo), float(spec.hi)), e.name
        elif spec.kind == "int":
            (r,) = d.integer_range
            assert (r.from_value, r.to_value) == (spec.lo, spec.hi), e.name
        else:
            assert not d.floating_point_range and not d.integer_range
        if spec.kind == "floats":
            assert "each in" in d.additional_constraints, e.name
        if spec.choices:
            assert d.additional_constraints.startswith("one of "), e.name


def _first_bounded_float(root):
    return next(e for e in walk(root) if e.spec.kind == "float")


@pytest.mark.parametrize("node", sorted(NODES))
def test_an_out_of_range_override_fails_at_declaration_naming_the_range(node):
    e = _first_bounded_float(NODES[node])
    bad = float(e.spec.hi) * 10.0 + 1.0
    with pytest.raises(StartupError, match=rf"parameter '{e.name}': .*allowed range "
                                           rf"[\[(]{float(e.spec.lo)!r}, {float(e.spec.hi)!r}"):
        _declared(node, NODES[node], ["-p", f"{e.name}:={bad!r}"])


@pytest.mark.parametrize("node", sorted(NODES))
def test_an_override_naming_no_parameter_is_refused(node):
    e = _first_bounded_float(NODES[node])
    typo = e.name[:-1] + e.name[-1] * 2
    with pytest.raises(StartupError, match=rf"parameter '{typo}': not a parameter of {node} "
                                           rf"\(did you mean {e.name}\?\)"):
        _declared(node, NODES[node], ["-p", f"{typo}:=1.0"])


def _params_file(tmp_path, edit):
    data = yaml.safe_load(GUIDANCE_YAML.read_text())
    edit(data["/**/guidance"]["ros__parameters"])
    path = tmp_path / "guidance.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.parametrize("edit,message", [
    (lambda p: p["guidance"].__setitem__("hac_rad", 0.2),
     r"parameter 'guidance.hac_rad': not a parameter of guidance \(did you mean "
     r"guidance.hacc_rad\?\)"),
    (lambda p: p.__setitem__("stale_timeout_s", "0.03"),
     r"parameter 'stale_timeout_s': expected a float, got '0.03'"),
    (lambda p: p.__setitem__("rate_hz", 50),
     r"parameter 'rate_hz': expected a float, got 50 \(ROS parameters are typed: write 50.0\)"),
    (lambda p: p["guidance"].__setitem__("descent_speed", 50.0),
     r"parameter 'guidance.descent_speed': 50.0 is outside the allowed range \(0.0, 3.0\]"),
    (lambda p: p["guidance"].__setitem__("touchdown_height", 5.0),
     r"parameter 'guidance.touchdown_height': .*allowed range \(0.0, 0.3\]"),
    (lambda p: p["guidance"].__setitem__("hacc_rad", 0.0),       # the open end: the core's
     r"parameter 'guidance.hacc_rad': 0 is outside the allowed range \(0, 2\]"),
])
def test_the_guidance_node_refuses_a_bad_params_file_naming_the_key(tmp_path, edit, message):
    with private_context(["--ros-args", "--params-file", _params_file(tmp_path, edit)]) as ctx:
        with pytest.raises(StartupError, match=message):
            GuidanceNode(context=ctx)


def test_a_live_parameter_is_checked_against_its_declaration():
    with private_context(["--ros-args", "--params-file", str(GUIDANCE_YAML)]) as ctx:
        node = GuidanceNode(context=ctx)
        try:
            bad, = node.set_parameters([Parameter("stale_timeout_s", value=0.001)])
            ok, = node.set_parameters([Parameter("stale_timeout_s", value=0.2)])
            assert not bad.successful and ok.successful and node.params["stale_timeout_s"] == 0.2
        finally:
            node.destroy_node()


def test_ros_args_are_read_like_rcl_reads_them():
    argv = ["exe", "--flag", "--ros-args", "--params-file", "a.yaml", "-p", "x:=1", "-r",
            "__ns:=/u", "--", "--params-file", "not_ros.yaml", "--ros-args", "--param", "y:=2",
            "--params-file", "b.yaml"]
    assert ros_args(argv) == (["a.yaml", "b.yaml"], ["x:=1", "y:=2"])
    with pytest.raises(StartupError, match=r"-p guidanc:rate_hz:=5.0: 'guidanc' is no node"):
        check_ros_args(["--ros-args", "-p", "guidanc:rate_hz:=5.0"])
    check_ros_args(["--ros-args", "-p", "guidance:rate_hz:=5.0", "--params-file",
                    str(GUIDANCE_YAML)])


# --- the installed executables ---------------------------------------------------------------

def _exe(name):
    exe = pathlib.Path(sys.prefix) / "lib" / "mpc_landing" / name
    assert exe.exists(), "package not installed into this environment (scripts/setup_env.sh)"
    return str(exe)


def _run(argv):
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    out = proc.stdout + proc.stderr
    return proc.returncode, out


def _assert_one_line(code, out, message):
    assert code == 2, out
    assert message in out and "Traceback" not in out, out
    fatal = [line for line in out.splitlines() if "FATAL" in line]
    assert len(fatal) == 1 and message in fatal[0], out


@pytest.mark.parametrize("content,message", [
    ({"guidanc": {"ros__parameters": {"rate_hz": 50.0}}}, "guidanc: unknown node block"),
    ("guidance: {ros__parameters: [\n", "not valid YAML"),
    ("", "empty params file"),
    ({"guidance": {"rate_hz": 50.0}}, "expected only 'ros__parameters:'"),
    (None, "cannot be read"),
])
def test_executable_refuses_a_bad_params_file_with_one_line(tmp_path, content, message):
    path = tmp_path / "p.yaml"
    if content is not None:
        path.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    code, out = _run([_exe("guidance"), "--ros-args", "--params-file", str(path)])
    _assert_one_line(code, out, message)


@pytest.mark.parametrize("node", sorted(NODES))
def test_every_executable_refuses_an_unknown_override(node):
    code, out = _run([_exe(node), "--ros-args", "-p", "no_such_parameter:=1.0"])
    _assert_one_line(code, out, f"parameter 'no_such_parameter': not a parameter of {node}")
