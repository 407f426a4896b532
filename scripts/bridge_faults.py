"""The link faults of docs/px4_link.md on the sim_mavlink graph (processes, about real time,
the profile's UDP ports 14580/14540): what follows a node's death in flight.

    .venv/bin/python scripts/bridge_faults.py controller   # mpc_controller SIGKILLed in TRACKING
    .venv/bin/python scripts/bridge_faults.py bridge       # px4_bridge SIGKILLed in TRACKING,
                                                           # started again after --gap s

Prints the bridge's, the PX4-like peer's, the guidance's and the orchestrator's lines. A
measurement, not a test: wall-clock pacing, one run.
"""

from __future__ import annotations

import argparse
import io
import signal
import subprocess
import sys
import threading
import time

from mpc_landing.cli import orchestrate

KEYS = ("px4_bridge", "MAVLink peer", "touchdown", "->", "---", "orchestrator")


class _Buffer(io.StringIO):
    """Collects the nodes' prefixed lines (orchestrate._pump writes here)."""

    def __init__(self):
        super().__init__()
        self.lock = threading.Lock()

    def write(self, s):
        with self.lock:
            return super().write(s)

    def text(self) -> str:
        with self.lock:
            return self.getvalue()


def _wait(buf: _Buffer, needle: str, after: str = "", limit_s: float = 120.0) -> bool:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        if needle in buf.text().split(after)[-1] if after else needle in buf.text():
            return True
        time.sleep(0.02)
    return False


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("fault", choices=("controller", "bridge"))
    ap.add_argument("--gap", type=float, default=1.5, help="bridge: seconds before the restart")
    args = ap.parse_args()
    buf = _Buffer()
    stdout, sys.stdout = sys.stdout, buf
    nodes = orchestrate.start("sim_mavlink", overrides=orchestrate.sim_overrides("default"))
    try:
        if not _wait(buf, "-> TRACKING"):
            raise RuntimeError("never reached TRACKING")
        victim = [n for n in nodes if n.name == ("mpc_controller" if args.fault == "controller"
                                                 else "px4_bridge")][0]
        victim.proc.send_signal(signal.SIGKILL)
        victim.proc.wait()
        buf.write(f"--- {victim.name} SIGKILLed in TRACKING\n")
        if args.fault == "bridge":
            time.sleep(args.gap)
            proc = subprocess.Popen(victim.cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True, start_new_session=True)
            threading.Thread(target=orchestrate._pump, args=("px4_bridge#2", proc.stdout, buf),
                             daemon=True).start()
            nodes[nodes.index(victim)] = orchestrate.NodeProcess("px4_bridge#2", proc,
                                                                 victim.cmd)
            buf.write(f"--- px4_bridge started again after {args.gap:g} s\n")
        _wait(buf, "disarmed", after="---", limit_s=90.0)
        time.sleep(0.5)
    finally:
        codes = orchestrate.stop(nodes)
        sys.stdout = stdout
    for line in buf.text().splitlines():
        if any(k in line for k in KEYS) and "arm request" not in line:
            print(line[:240])
    print("exit codes:", codes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
