"""Test isolation (docs/testing.md): each test process claims a ROS domain of its own, with
discovery kept on localhost, so test runs in parallel on one machine, a graph the user is
running (on the ROS_DOMAIN_ID they exported) and a PX4 SITL never see each other's topics."""

import fcntl
import os
import tempfile

#: Domain ids whose DDS ports stay out of Linux's ephemeral range (32768-60999) with Fast
#: DDS: 0-101 and 215-232. 0 is left out (every unconfigured ROS graph's domain), and the
#: ids people tend to export for their own graphs (100 and up) come last.
DOMAINS = (*range(1, 100), *range(215, 233), 100, 101)


def _claim_domain(avoid: str | None) -> tuple[int, object]:
    """The first free domain id from a pid-dependent start, held by an exclusive lock on a
    file in the temp dir for this process's lifetime (released by the OS at exit)."""
    start = os.getpid() % 99
    for i in range(len(DOMAINS)):
        domain = DOMAINS[(start + i) % 99] if i < 99 else DOMAINS[i]
        if str(domain) == avoid:
            continue
        lock = open(os.path.join(tempfile.gettempdir(),
                                 f"mpc_landing_test_ros_domain_{domain}.lock"), "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        return domain, lock
    raise RuntimeError(f"all {len(DOMAINS)} ROS domains are claimed by other test runs")


# Overrides an exported ROS_DOMAIN_ID on purpose: the user's own graph lives there.
_USER_DOMAIN = os.environ.get("ROS_DOMAIN_ID")
ROS_DOMAIN, _DOMAIN_LOCK = _claim_domain(_USER_DOMAIN)
os.environ["ROS_DOMAIN_ID"] = str(ROS_DOMAIN)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={ROS_DOMAIN} (claimed for this run"
            + (f"; the exported {_USER_DOMAIN} is left alone" if _USER_DOMAIN else "")
            + "), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")


# Hypothesis measures wall time too: no per-example deadline and no "too slow" health check,
# so a busy machine cannot fail a property test. CI runs them with a fixed seed so a landing
# never depends on luck; locally hypothesis explores new examples every run.
from hypothesis import HealthCheck, settings  # noqa: E402

_NO_WALL_CLOCK = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("local", **_NO_WALL_CLOCK)
settings.register_profile("ci", derandomize=True, **_NO_WALL_CLOCK)
settings.load_profile("ci" if os.environ.get("CI") else "local")


def pytest_unconfigure(config):
    """The domain is held until the run ends; closing the lock then releases it (and spares
    the interpreter's unclosed-file warning at exit)."""
    _DOMAIN_LOCK.close()
