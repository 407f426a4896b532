"""Where mocap_bridge reads the rigid bodies: the topic naming of the common ROS 2 mocap
drivers (ROS-free: names and message layouts only; the node subscribes).

Frames: whatever the driver publishes (its own world frame, Z-up for all four unless the
vendor software is set to Y-up: then ``mocap.y_up``); positions [m], orientations body ->
mocap frame.

| source | topic (default) | message | body | frame counter |
|---|---|---|---|---|
| ``topics`` | ``mocap/<body>/pose`` (relative: follows the namespace) | geometry_msgs/PoseStamped | one topic per body | none |
| ``vrpn_mocap`` | ``/vrpn_mocap/<body>/pose`` (vrpn_mocap's ``client`` node, one per tracker) | geometry_msgs/PoseStamped | one topic per body | none |
| ``mocap4r2`` | ``/rigid_bodies`` (MOCAP4ROS2 drivers: OptiTrack, Vicon, Qualisys ...) | mocap4r2_msgs/RigidBodies | ``rigidbodies[i].rigid_body_name`` | ``frame_number`` |
| ``motion_capture_tracking`` | ``/poses`` (IMRCLab's driver: Vicon, Qualisys, OptiTrack, VRPN, NOKOV ...) | motion_capture_tracking_interfaces/NamedPoseArray | ``poses[i].name`` | none |

``mocap_topic`` overrides the default (``{body}`` is replaced by the body's name). The two
array sources need their interface package installed next to the project (it is not a
dependency: a ROS 2 workspace with the driver has it); without it the node refuses to start,
naming the package.

QoS: the subscription is best effort by default (``mocap_best_effort``): a best-effort
subscriber receives from reliable and best-effort publishers alike, a reliable one only from
reliable publishers (vrpn_mocap and motion_capture_tracking publish best effort or
configurable; sim_plant publishes reliable).
"""

from __future__ import annotations

from dataclasses import dataclass

#: The source kinds, in the order of the table above.
SOURCES = ("topics", "vrpn_mocap", "mocap4r2", "motion_capture_tracking")


@dataclass(frozen=True)
class MocapSource:
    """One driver's layout.

    kind: a :data:`SOURCES` name; topic: the default topic, ``{body}`` replaced per body
    (per-body sources) or the one topic of all bodies (array sources); msg_module,
    msg_type: the ROS message (``geometry_msgs.msg``, ``PoseStamped``); array_field,
    name_field: the array of bodies in the message and each element's name field (None for a
    per-body source); frame_field: the message's frame counter field, or None.
    """

    kind: str
    topic: str
    msg_module: str
    msg_type: str
    array_field: str | None = None
    name_field: str | None = None
    frame_field: str | None = None

    @property
    def per_body(self) -> bool:
        """One PoseStamped topic per body (else one array message with every body)."""
        return self.array_field is None

    @property
    def package(self) -> str:
        """The ROS package that defines the message (``mocap4r2_msgs``)."""
        return self.msg_module.split(".")[0]


_LAYOUTS = {
    "topics": MocapSource("topics", "mocap/{body}/pose", "geometry_msgs.msg", "PoseStamped"),
    "vrpn_mocap": MocapSource("vrpn_mocap", "/vrpn_mocap/{body}/pose", "geometry_msgs.msg",
                              "PoseStamped"),
    "mocap4r2": MocapSource("mocap4r2", "/rigid_bodies", "mocap4r2_msgs.msg", "RigidBodies",
                            array_field="rigidbodies", name_field="rigid_body_name",
                            frame_field="frame_number"),
    "motion_capture_tracking": MocapSource(
        "motion_capture_tracking", "/poses", "motion_capture_tracking_interfaces.msg",
        "NamedPoseArray", array_field="poses", name_field="name"),
}


def mocap_source(kind: str) -> MocapSource:
    """The layout of source ``kind``; ValueError naming the known ones."""
    try:
        return _LAYOUTS[kind]
    except KeyError:
        raise ValueError(f"mocap source '{kind}' is not one of {', '.join(SOURCES)}") from None


def topic_for(source: MocapSource, body: str, override: str = "") -> str:
    """The topic to subscribe for ``body`` (per-body sources) or for all bodies (array
    sources): ``override`` if given, else the source's default, ``{body}`` replaced."""
    template = override or source.topic
    return template.replace("{body}", body)


def find_body(elements, name_field: str, body: str):
    """The element of an array message whose ``name_field`` equals ``body``, or None."""
    for el in elements:
        if getattr(el, name_field) == body:
            return el
    return None
