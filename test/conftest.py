"""Test isolation: each test process gets its own ROS domain, discovery kept on localhost,
so runs in parallel on one machine never see each other's topics."""

import os

os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")

# CI runs the property tests with a fixed seed so a landing never depends on luck; locally
# hypothesis explores new examples every run.
from hypothesis import settings  # noqa: E402

settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")
