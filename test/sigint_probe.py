"""Probe nodes for test_shutdown.py, run as ``python sigint_probe.py <kind> <dir>``: each
writes marker files into <dir> at the moments a test wants to send SIGINT, and waits there
for a ``go`` file (at most 20 s), so the signal lands exactly in that phase.

kinds: ``busy`` (a 1 kHz timer publishing and a subscription, the RCLError race),
``slow_init`` (SIGINT during construction), ``slow_destroy`` (SIGINT during destroy_node,
which then publishes: it needs a valid context), ``hung_destroy`` (destroy_node never
returns, the interpreter lock free: the teardown watchdog's exit 3), ``gil_destroy``
(destroy_node stuck in one C call that holds the interpreter lock: faulthandler's
backstop, exit 1).
"""

import pathlib
import re
import sys
import time

from rclpy.node import Node
from std_msgs.msg import Int32

from mpc_landing.nodes.runtime import run_node

KIND, DIR = sys.argv[1], pathlib.Path(sys.argv[2])


def mark(name: str) -> None:
    (DIR / name).write_text("")


def wait_go(name: str = "go") -> None:
    deadline = time.monotonic() + 20.0
    while not (DIR / name).exists() and time.monotonic() < deadline:
        time.sleep(0.005)


class Probe(Node):
    NODE_NAME = "sigint_probe"
    TEARDOWN_LIMIT_S = 1.0

    def __init__(self):
        if KIND == "slow_init":
            mark("in_init")
            wait_go()
        super().__init__(self.NODE_NAME)
        self.pub = self.create_publisher(Int32, "probe", 10)
        self.create_subscription(Int32, "probe", lambda m: None, 10)
        self.n = 0
        self.create_timer(0.001, self._tick)
        mark("spinning")

    def _tick(self):
        self.n += 1
        if self.n == 1:
            mark("ticked")                     # the executor is spinning
        self.pub.publish(Int32(data=self.n))   # RCLError if the context went away under us

    def destroy_node(self):
        if KIND == "hung_destroy":
            mark("in_destroy")
            time.sleep(120.0)
        if KIND == "gil_destroy":
            mark("in_destroy")
            re.match(r"(a|aa)+$", "a" * 80 + "b")   # exponential backtracking, lock held
        if KIND == "slow_destroy":
            mark("in_destroy")
            wait_go()
            self.pub.publish(Int32(data=-1))   # still a valid context here
            mark("published_in_destroy")
        super().destroy_node()
        mark("destroyed")


if __name__ == "__main__":
    # argv: kind, dir[, executor]; the probe's own two are not node arguments.
    extra = ["--executor", sys.argv[3]] if len(sys.argv) > 3 else []
    if extra:
        print(f"executor {sys.argv[3]}", flush=True)
    raise SystemExit(run_node(Probe, sys.argv[:1] + extra))
