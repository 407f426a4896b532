"""The throttled logger of the nodes: rclpy's throttle semantics (first message of a call
site logged, then at most one per period) without its per-call inspect cost."""

from mpc_landing.nodes.throttle import ThrottledLogger, throttled


class FakeLogger:
    def __init__(self):
        self.lines = []

    def info(self, m):
        self.lines.append(("info", m))

    def warning(self, m):
        self.lines.append(("warn", m))

    def error(self, m):
        self.lines.append(("error", m))


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_one_call_site_logs_once_per_period_and_each_site_has_its_own_period():
    log, clock = FakeLogger(), Clock()
    th = ThrottledLogger(log, clock)
    printed = []
    for i in range(250):                       # 5 s at 50 Hz
        printed.append(th.warn(f"stale {i}", 1.0))
        th.error("other site", 2.0)
        clock.t += 0.02
    warns = [m for k, m in log.lines if k == "warn"]
    errors = [m for k, m in log.lines if k == "error"]
    # The first message is logged, then one per full second: t = 0, 1, 2, 3, 4 (+/- a step).
    assert warns[0] == "stale 0"
    assert len(warns) == 5, warns
    assert sum(printed) == 5
    assert len(errors) == 3                    # t = 0, 2, 4
    # Each logged message is the one of the call that was let through, not an old one.
    idx = [int(m.split()[1]) for m in warns]
    assert all(49 <= b - a <= 51 for a, b in zip(idx, idx[1:])), idx


def test_a_period_of_zero_logs_every_call_and_info_goes_to_info():
    log, clock = FakeLogger(), Clock()
    th = ThrottledLogger(log, clock)
    for _ in range(3):
        th.info("every", 0.0)
    assert log.lines == [("info", "every")] * 3


def test_throttled_is_made_once_per_node():
    class Node:
        def __init__(self):
            self.logger = FakeLogger()

        def get_logger(self):
            return self.logger

    node = Node()
    assert throttled(node) is throttled(node)
    throttled(node).warn("x", 1.0)
    throttled(node).warn("x", 1.0)             # a second call site: logged too
    assert node.logger.lines == [("warn", "x"), ("warn", "x")]


def test_every_severity_through_a_real_rclpy_logger():
    """rclpy keys a logger's state by the calling line and refuses a second severity from
    one line: each severity must call it from its own line (a shared emit line raised
    "Logger severity cannot be changed between calls" in the node tests)."""
    from rclpy.logging import get_logger

    th = ThrottledLogger(get_logger("test_throttle"), Clock())
    assert th.info("i", 0.0) and th.warn("w", 0.0) and th.error("e", 0.0)
    assert th.warn("w again", 0.0) and th.info("i again", 0.0)
