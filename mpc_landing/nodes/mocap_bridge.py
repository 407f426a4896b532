"""mocap_bridge: motion capture -> the 50 Hz vehicle state and the virtual downward camera.

A thin wrapper over :class:`core.mocap.MocapProcessor` (one per rigid body) and
:class:`core.mocap.CameraModel`, wired exactly as ``core.mission.MissionRunner`` composes them.

Topics (names relative; ``<uav_body>``, ``<platform_body>`` are parameters):

| | topic | type | frame / meaning |
|---|---|---|---|
| sub | ``mocap/<uav_body>/pose`` (``mocap_source`` ``topics``) | geometry_msgs/PoseStamped | mocap frame (Y-up if ``mocap.y_up``), any rate (100-240 Hz) |
| sub | ``mocap/<platform_body>/pose`` | geometry_msgs/PoseStamped | same |
| sub | or ``/vrpn_mocap/<body>/pose``, ``/rigid_bodies`` (mocap4r2), ``/poses`` (motion_capture_tracking) | see :mod:`core.flight.mocap_sources` | the driver's layout, bodies by name; best effort by default |
| pub | ``uav/pose`` | geometry_msgs/PoseStamped | ``frame_id`` (``map``, Z-up), body FLU; 50 Hz, stamp = the mocap sample's |
| pub | ``uav/twist`` | geometry_msgs/TwistStamped | linear velocity [m/s; map] (filtered difference), angular 0; same stamp |
| pub | ``platform/pose`` | geometry_msgs/PoseStamped | pad centre [m; map], 50 Hz *only while the camera cone sees it* |
| pub | ``/diagnostics`` | diagnostic_msgs/DiagnosticArray, "mocap_bridge: uav|platform|camera" | per body: accepted, outputs, rejections by reason; camera: detections and why not |

Parameters (:class:`core.flight.node_params.MocapBridgeParams`; ``mocap.*`` and
``camera.*`` are the core's ``MocapConfig`` and ``CameraConfig``, read-only; units and ranges
in ``docs/parameters.md`` and ``config/mocap_bridge.yaml``). Node level: ``uav_body``,
``platform_body`` (the mocap rigid-body names), ``mocap_source`` and ``mocap_topic`` (which
driver's topics, :mod:`core.flight.mocap_sources`), ``frame_id``, ``mocap_best_effort``
(default true: ``qos.sensor_qos()``, which receives from best-effort and reliable
publishers), ``detection_seed``, ``diagnostics_period_s``.

Each mocap sample goes to its body's processor with the node clock as ``t_now`` (stale and
future stamps). A rejected sample (NaN, bad quaternion, time going back, stale, frozen,
jump) is counted by reason and never published. Every platform output is checked against
the newest UAV output with the camera model; without a UAV pose accepted within
``mocap.max_age`` nothing is "seen".
"""

from __future__ import annotations

import collections
import importlib

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.exceptions import NameValidationException

from mpc_landing.core.flight.health import Health, Level, Report, prefixed
from mpc_landing.core.flight.mocap import CameraModel, MocapProcessor
from mpc_landing.core.flight.mocap_sources import find_body, mocap_source, topic_for
from mpc_landing.core.flight.node_params import MocapBridgeParams
from mpc_landing.core.flight.types import PoseSample
from mpc_landing.nodes import conversions as conv
from mpc_landing.nodes.diagnostics import DiagnosticsPublisher
from mpc_landing.nodes.intra import IntraNode
from mpc_landing.nodes.params import StartupError, declare
from mpc_landing.nodes.qos import pipeline_qos, sensor_qos
from mpc_landing.nodes.runtime import run_node
from mpc_landing.nodes.throttle import throttled


class MocapBridge(IntraNode):
    """Wires the mocap subscriptions to two :class:`MocapProcessor` and the camera model."""

    NODE_NAME = "mocap_bridge"

    def __init__(self, **kwargs):
        super().__init__(self.NODE_NAME, **kwargs)
        self.params, root = declare(self, MocapBridgeParams)
        self.mocap_cfg = root.mocap
        self.camera_cfg = root.camera
        p = self.params
        self.frame_id = p["frame_id"]
        self.uav_proc = MocapProcessor(self.mocap_cfg, "uav")
        self.pad_proc = MocapProcessor(self.mocap_cfg, "platform")
        # Always seeded: the generator is only drawn from when dropout_probability > 0.
        self.camera = CameraModel(self.camera_cfg,
                                  rng=np.random.default_rng(p["detection_seed"]))
        self._uav: PoseSample | None = None           # newest UAV output (what uav/pose said)
        #: Camera verdicts on platform outputs: 'detected' or the core's reason for not.
        self.camera_counts: collections.Counter = collections.Counter()
        self._last_view = "no platform output yet"     # the newest camera verdict
        #: Array-source messages without our body (not tracked this frame, a wrong name).
        self.counts_missing: collections.Counter = collections.Counter()

        mocap_qos = sensor_qos() if p["mocap_best_effort"] else pipeline_qos()
        qos = pipeline_qos()
        self.source = mocap_source(p["mocap_source"])
        if self.source.per_body:
            self.mocap_topics = []
            for param in ("uav_body", "platform_body"):
                topic = topic_for(self.source, p[param], p["mocap_topic"])
                callback = self._on_uav if param == "uav_body" else self._on_platform
                try:
                    self.create_subscription(PoseStamped, topic, callback, mocap_qos)
                except NameValidationException as exc:
                    raise StartupError(f"parameter '{param}': '{p[param]}' does not give a "
                                       f"valid topic name {topic!r} ({exc})") from None
                self.mocap_topics.append(topic)
        else:
            src = self.source
            try:
                msg_type = getattr(importlib.import_module(src.msg_module), src.msg_type)
            except (ImportError, AttributeError):
                raise StartupError(
                    f"parameter 'mocap_source': '{src.kind}' needs the ROS package "
                    f"{src.package} ({src.msg_type}), which is not installed: source the "
                    f"driver's workspace or choose another source") from None
            topic = topic_for(src, "", p["mocap_topic"])
            try:
                self.create_subscription(msg_type, topic, self._on_array, mocap_qos)
            except NameValidationException as exc:
                raise StartupError(f"parameter 'mocap_topic': {topic!r} is not a valid topic "
                                   f"name ({exc})") from None
            self.mocap_topics = [topic]
        self.pub_pose = self.create_publisher(PoseStamped, "uav/pose", qos)
        self.pub_twist = self.create_publisher(TwistStamped, "uav/twist", qos)
        self.pub_platform = self.create_publisher(PoseStamped, "platform/pose", qos)
        self.diag = DiagnosticsPublisher(self)
        self._health = {"uav": Health(), "platform": Health()}
        self.create_timer(p["diagnostics_period_s"], self._publish_diagnostics)
        self.get_logger().info(
            f"mocap ({self.source.kind}: {', '.join(self.mocap_topics)}, "
            f"{'best effort' if p['mocap_best_effort'] else 'reliable'}) "
            f"bodies '{p['uav_body']}' (UAV), '{p['platform_body']}' (platform) -> "
            f"{self.mocap_cfg.output_rate_hz:g} Hz in '{self.frame_id}'"
            f"{', Y-up input' if self.mocap_cfg.y_up else ''}; camera cone "
            f"{self.camera_cfg.half_angle_deg:g} deg, range {self.camera_cfg.max_range:g} m")

    def _now(self) -> float:
        return self.now_s()

    def _push(self, proc: MocapProcessor, msg: PoseStamped, frame: int | None = None):
        """The processor's 50 Hz output due at this sample, or None (rejected / off grid)."""
        s = conv.pose_from_msg(msg)
        res = proc.push(s.t, s.position, s.orientation, t_now=self._now(), frame=frame)
        if not res.accepted:
            throttled(self).warn(f"mocap sample rejected ({res.reason}): {res.detail}", 1.0)
            return None
        return res.output

    def _on_array(self, msg) -> None:
        """An array source's message (mocap4r2 RigidBodies, NamedPoseArray): each of our
        two bodies, by name, as a PoseStamped under the message's stamp (and frame
        counter, when the source has one)."""
        src = self.source
        frame = None if src.frame_field is None else int(getattr(msg, src.frame_field))
        elements = getattr(msg, src.array_field)
        for param, handler in (("uav_body", self._on_uav), ("platform_body", self._on_platform)):
            el = find_body(elements, src.name_field, self.params[param])
            if el is None:
                self.counts_missing[param] += 1
                continue
            handler(PoseStamped(header=msg.header, pose=el.pose), frame)

    def _on_uav(self, msg: PoseStamped, frame: int | None = None) -> None:
        out = self._push(self.uav_proc, msg, frame)
        if out is None:
            return
        self._uav = out.pose
        self.pub_pose.publish(conv.pose_to_msg(out.pose, self.frame_id))
        self.pub_twist.publish(conv.twist_to_msg(out.twist, self.frame_id))

    def _on_platform(self, msg: PoseStamped, frame: int | None = None) -> None:
        out = self._push(self.pad_proc, msg, frame)
        if out is None:
            return
        # The camera rides on the UAV: without a current UAV pose nothing can be "seen".
        if self._uav is None or self.uav_proc.is_stale(self._now()):
            self.camera_counts["no_uav_pose"] += 1
            self._last_view = "no current UAV pose"
            return
        detection = self.camera.detect(self._uav, out.pose.position)
        if not detection.detected:
            self.camera_counts[detection.reason] += 1
            self._last_view = f"not seen: {detection.reason}"
            return
        self.camera_counts["detected"] += 1
        self._last_view = "platform in view"
        self.pub_platform.publish(conv.pose_to_msg(out.pose, self.frame_id))

    def _body_status(self, proc: MocapProcessor, body: str, now: float) -> Report:
        stale = proc.is_stale(now)
        # WARN while the body is not tracked or samples were rejected since the last report.
        level, grown = self._health[proc.name].level(prefixed("rejected", proc.rejected),
                                                     degraded=stale)
        last = proc.last_reason
        message = ("no sample within max_age" if stale else "tracking") + (
            f"; last rejection: {last}" if last else "")
        values = {"body": body, "source": self.source.kind, "accepted": proc.accepted,
                  "outputs": proc.outputs,
                  "not_in_array": self.counts_missing[f"{proc.name}_body"],
                  "rejected_total": proc.rejected_total,
                  **{f"rejected.{k}": v for k, v in proc.rejected.items()}}
        return Report(proc.name, level, message, values)

    def _publish_diagnostics(self) -> None:
        now = self._now()
        p = self.params
        statuses = [self._body_status(self.uav_proc, p["uav_body"], now),
                    self._body_status(self.pad_proc, p["platform_body"], now)]
        statuses.append(Report("camera", Level.OK, self._last_view,
                               prefixed("count", self.camera_counts)))
        self.diag.publish(statuses)


def main(args=None) -> int:
    return run_node(MocapBridge, args)


if __name__ == "__main__":
    raise SystemExit(main())
