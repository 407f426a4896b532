"""Packaging: the ROS-free core really is ROS-free, and the ros2-run layout is complete."""

import ast
import os
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_core_imports_with_ros_unimportable():
    base = ROOT / "mpc_landing"
    core = sorted(".".join(p.relative_to(base).with_suffix("").parts)
                  for p in (base / "core").rglob("*.py") if p.stem != "__init__")
    code = f"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        root = name.split('.')[0]
        if root in ('rclpy', 'rosidl_runtime_py', 'builtin_interfaces') or root.endswith('_msgs'):
            raise ImportError('ROS import from the core: ' + name)
sys.meta_path.insert(0, Block())
import importlib
for m in {core!r}:
    importlib.import_module('mpc_landing.' + m)
print(len({core!r}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip()) == len(core) >= 25


def _setup_nodes():
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES":
            return ast.literal_eval(node.value)
    raise AssertionError("NODES not found in setup.py")


def test_every_node_has_a_ros2_run_shim_and_is_installed():
    nodes = _setup_nodes()
    assert "mpc_controller" in nodes
    for name, target in nodes.items():
        module = target.split(":")[0]
        shim = ROOT / "resource" / "lib" / name
        assert shim.exists() and os.access(shim, os.X_OK), shim
        assert f"-m {module}" in shim.read_text()
        installed = pathlib.Path(sys.prefix) / "lib" / "mpc_landing" / name
        assert installed.exists() and os.access(installed, os.X_OK), installed
    marker = pathlib.Path(sys.prefix) / "share" / "ament_index" / "resource_index" / "packages" / "mpc_landing"
    assert marker.exists()
    assert (pathlib.Path(sys.prefix) / "share" / "mpc_landing" / "config" / "mpc_controller.yaml").exists()


def test_package_xml_declares_the_runtime_dependencies():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    deps = {e.text for e in root if e.tag in ("exec_depend", "depend")}
    setup = (ROOT / "setup.py").read_text()
    pairs = {"numpy": "python3-numpy", "scipy": "python3-scipy", "pyyaml": "python3-yaml",
             "proxsuite": "python3-proxsuite-pip", "daqp": "python3-daqp-pip",
             "filterpy": "python3-filterpy-pip", "pymavlink": "python3-pymavlink",
             "mcap": "python3-mcap-pip", "mcap-ros2-support": "python3-mcap-ros2-support-pip",
             "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm"}
    for pip_name, rosdep in pairs.items():
        assert f'"{pip_name}>=' in setup, pip_name
        assert rosdep in deps, rosdep
    for msg in ("rclpy", "geometry_msgs", "std_msgs", "diagnostic_msgs", "rosgraph_msgs"):
        assert msg in deps
    assert root.find("export/build_type").text == "ament_python"
