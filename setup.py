"""mpc_landing: ament_python package, also installable with plain pip into a venv.

colcon: setup.cfg puts the console scripts in lib/mpc_landing, as `ros2 run` expects.
pip: setup.cfg's script dir is ignored, so the small executables in resource/lib are
installed into <prefix>/lib/mpc_landing as data files; with AMENT_PREFIX_PATH set to the
venv, `ros2 run mpc_landing <node>` finds them through the ament index marker.
"""

import glob
import os

from setuptools import find_packages, setup

PACKAGE = "mpc_landing"

#: One entry point per node: `ros2 run mpc_landing <name>`.
NODES = {
    "mpc_controller": "mpc_landing.nodes.mpc_controller:main",
    "mocap_bridge": "mpc_landing.nodes.mocap_bridge:main",
    "target_estimator": "mpc_landing.nodes.target_estimator:main",
    "guidance": "mpc_landing.nodes.guidance:main",
    "sim_plant": "mpc_landing.nodes.sim_plant:main",
    "recorder": "mpc_landing.nodes.recorder:main",
    "replayer": "mpc_landing.nodes.replayer:main",
    "px4_bridge": "mpc_landing.nodes.px4_bridge:main",
    "onboard": "mpc_landing.nodes.onboard:main",
    "sih_bridge": "mpc_landing.nodes.sih_bridge:main",
}


def config_files():
    """Every YAML under config/, keeping the folder layout under share/mpc_landing/."""
    out = {}
    for path in glob.glob("config/**/*.yaml", recursive=True):
        out.setdefault(os.path.join("share", PACKAGE, os.path.dirname(path)), []).append(path)
    return sorted(out.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("lib/" + PACKAGE, sorted(glob.glob("resource/lib/*"))),
        *config_files(),
    ],
    python_requires=">=3.10",
    install_requires=[
        "ros-jazzy-rclpy==7.1.6",
        "ros-jazzy-common-interfaces==5.3.6",
        "ros-jazzy-rmw-fastrtps-cpp==8.4.3",
        "numpy>=1.24",
        "scipy>=1.10",
        "pyyaml>=6.0",
        "proxsuite>=0.6",
        "daqp>=0.6",
        "filterpy>=1.4.5",
        "pymavlink>=2.4.40",
        "mcap>=1.1",
        "mcap-ros2-support>=0.5",
        "matplotlib>=3.7",
        "tqdm>=4.60",
    ],
    # cluster: `eval --scheduler` on a Dask distributed cluster; parquet: the per-run table
    # as Parquet besides CSV (pyarrow is ~40 MB, nothing onboard needs it). Both optional:
    # a plain install runs every batch on a local process pool and writes CSV.
    extras_require={"test": ["pytest>=7", "hypothesis>=6.80", "ruff>=0.6", "import-linter>=2.0",
                             "colcon-common-extensions>=0.3", "pandas>=2.0"],
                    "cluster": ["distributed>=2024.1"],
                    "parquet": ["pyarrow>=14"]},
    zip_safe=True,
    maintainer="mpc_landing developers",
    maintainer_email="mpc-landing@example.org",
    description="Landing a PX4 quadrotor on a moving platform with linear MPC (ROS 2 Jazzy).",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [f"{name} = {target}" for name, target in NODES.items()]
        + ["mpc-landing = mpc_landing.cli.main:main"],
    },
)
