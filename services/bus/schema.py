"""The contract: every topic of the project, defined once (name, ROS 2 type, QoS, who).

Every service, the recorder, the launcher and the replay tool read this table; nothing else
names a topic or its type. Types are ROS 2 names (``pkg/msg/Type``); custom ones live in
``services/bus/msg/*.msg`` as ``eis_msgs/msg/<File>``.

Each topic names its one publishing identity (``owner``: a service, or ``operator`` for the
e-stop) and the identities that read it (the recorder and the viewer read every topic;
``operator`` is also ``eis up`` following the mission). ``services.bus.access`` turns this into
the hub's access control: an identity may put only on the topics it owns and subscribe only to
those it reads.

QoS is what rmw_zenoh announces in its graph tokens and does on the wire
(``services.bus.ros_graph``): maps, regions and camera intrinsics are TRANSIENT_LOCAL (depth 1,
as map_server and camera drivers offer them), so a late joiner gets the last one at once.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Qos:
    """Delivery settings of a topic (mapped onto Zenoh by ``services.bus.zenoh_bus``)."""

    reliable: bool = True
    block: bool = True  # CongestionControl.BLOCK: the sender waits rather than drop (FACTS.md)
    express: bool = False
    # TRANSIENT_LOCAL: the publisher keeps its last ``depth`` samples for late joiners
    # (Zenoh's advanced publisher cache, as rmw_zenoh does); else VOLATILE
    transient_local: bool = False
    depth: int = 10  # history keep-last depth announced in the graph


RELIABLE = Qos()
BEST_EFFORT = Qos(reliable=False, block=False, express=True)
LATCHED = Qos(transient_local=True, depth=1)


# The services of the stack: what `eis up` starts and what compose runs (one source of truth).
# Each is run as `eis service NAME`; robot_io also takes `--backend`.
SERVICES: tuple[str, ...] = ("recorder", "robot_io", "mapper", "perception", "planner")
# The live view for Foxglove: started only on request (`eis up --view`, compose's `viewer`);
# it reads every topic and publishes none.
VIEWER = "viewer"
OPTIONAL_SERVICES: tuple[str, ...] = (VIEWER,)
# The person (or `eis up` on their behalf): sets and releases the e-stop, follows the mission.
OPERATOR = "operator"
# Every identity that may hold credentials on the bus.
IDENTITIES: tuple[str, ...] = (*SERVICES, *OPTIONAL_SERVICES, OPERATOR)
RECORDER = "recorder"


@dataclass(frozen=True)
class Topic:
    """A topic of the contract: its one publisher (``owner``) and its ``readers``."""

    name: str
    type: str
    qos: Qos = RELIABLE
    doc: str = ""
    owner: str = ""  # "" only for topics outside the contract (foreign channels, benchmarks)
    readers: tuple[str, ...] = ()

    @property
    def key_name(self) -> str:
        """The topic name as it appears in a Zenoh key (no leading slash)."""
        return self.name.lstrip("/")


def _t(
    name: str, type_: str, doc: str, owner: str, readers: tuple[str, ...] = (),
    qos: Qos = RELIABLE,
) -> Topic:
    return Topic(name=name, type=type_, qos=qos, doc=doc, owner=owner,
                 readers=(RECORDER, VIEWER, *readers))


_PERCEIVE = ("mapper", "perception")
SCAN = _t("/scan", "sensor_msgs/msg/LaserScan", "LRF scans, frame 'laser'", "robot_io",
          ("mapper",))
IMAGE = _t("/camera/image_raw", "sensor_msgs/msg/Image", "head camera, rgb8", "robot_io",
           ("perception",))
DEPTH = _t("/camera/depth", "sensor_msgs/msg/Image", "depth registered to the image, 32FC1 m",
           "robot_io", ("perception",))
CAMERA_INFO = _t("/camera/camera_info", "sensor_msgs/msg/CameraInfo", "camera intrinsics",
                 "robot_io", ("perception",), qos=LATCHED)
ODOM = _t("/odom", "nav_msgs/msg/Odometry", "odometry, frame odom -> base_link", "robot_io")
TF = _t("/tf", "tf2_msgs/msg/TFMessage", "map->odom->base_link->laser/camera transforms",
        "robot_io", _PERCEIVE)
CLOCK = _t("/clock", "rosgraph_msgs/msg/Clock", "sim time, owned by robot_io", "robot_io")
ROBOT_STATUS = _t("/robot/status", "eis_msgs/msg/RobotStatus", "progress of each command",
                  "robot_io", (*_PERCEIVE, "planner", OPERATOR))
ROBOT_COMMAND = _t("/robot/command", "eis_msgs/msg/RobotCommand", "actions for robot_io",
                   "planner", ("robot_io",))
# the planner reads the e-stop: it pauses while the e-stop is engaged
ESTOP = _t("/robot/estop", "std_msgs/msg/Bool", "emergency stop: true halts the robot",
           OPERATOR, ("robot_io", "planner"))
MAP = _t("/map", "nav_msgs/msg/OccupancyGrid", "free-space grid, stamped with the last scan",
         "mapper", ("planner", OPERATOR), qos=LATCHED)
REGIONS = _t("/mapper/regions", "eis_msgs/msg/RegionArray", "unknown regions + entry points",
             "mapper", ("planner",), qos=LATCHED)
CANDIDATES = _t("/perception/candidates", "eis_msgs/msg/CandidateArray", "object candidates",
                "perception", ("planner",))
PERCEPTION_MARKERS = _t(
    "/perception/markers", "visualization_msgs/msg/MarkerArray", "candidates for Foxglove",
    "perception",
)
PLAN = _t("/planner/plan", "eis_msgs/msg/Plan", "the plan of each planning cycle", "planner",
          (OPERATOR,))
PLANNER_MARKERS = _t("/planner/markers", "visualization_msgs/msg/MarkerArray", "plan drawing",
                     "planner")
SUMMARY = _t("/summary", "eis_msgs/msg/Summary", "the final summary of the mission", "planner",
             (OPERATOR,))

TOPICS: tuple[Topic, ...] = (
    SCAN,
    IMAGE,
    DEPTH,
    CAMERA_INFO,
    ODOM,
    TF,
    CLOCK,
    ROBOT_STATUS,
    ROBOT_COMMAND,
    ESTOP,
    MAP,
    REGIONS,
    CANDIDATES,
    PERCEPTION_MARKERS,
    PLAN,
    PLANNER_MARKERS,
    SUMMARY,
)

BY_NAME: dict[str, Topic] = {t.name: t for t in TOPICS}

# Frames of /tf: map -> odom -> base_link -> laser, camera (x forward, y left, z up; the
# camera frame is rotated by the head's pan about z).
FRAME_MAP, FRAME_ODOM, FRAME_BASE, FRAME_LASER, FRAME_CAMERA = (
    "map",
    "odom",
    "base_link",
    "laser",
    "camera",
)

# Actions of /robot/command (RobotCommand.action).
ACTIONS: tuple[str, ...] = ("move", "look_around", "observe", "verify", "stop", "heartbeat")

def topic(name: str) -> Topic:
    """Return the topic called ``name``; KeyError names the unknown topic."""
    try:
        return BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown topic {name!r}; known: {sorted(BY_NAME)}") from None


def owned_by(identity: str) -> tuple[Topic, ...]:
    """The topics ``identity`` publishes."""
    return tuple(t for t in TOPICS if t.owner == identity)


def read_by(identity: str) -> tuple[Topic, ...]:
    """The topics ``identity`` subscribes to."""
    return tuple(t for t in TOPICS if identity in t.readers)
