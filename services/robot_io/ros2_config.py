"""Configuration of the ros2 backend from ``EIS_ROS2_*`` environment variables, and its keys.

Every variable is optional; see :data:`ENV_DOC` (printed in the backend's docstring and the
lead's README) for names, defaults and meaning. Parsing is strict: a malformed value raises
``ValueError`` naming the variable, so ``eis service robot_io --backend ros2`` exits with the
reason instead of driving a robot with a half-read configuration.

Key formats on the robot side:

- ``rmw_zenoh``: ``<domain>/<namespace+topic>/<pkg>::msg::dds_::<Type>_/<type hash>``; we
  subscribe to ``<domain>/<topic>/**`` and accept any type hash of the expected type name
  (Jazzy ``RIHS01_<sha256>``, Humble ``TypeHashNotSupported``, anything else); our cmd_vel is
  published on one exact key, with the hash chosen by ``EIS_ROS2_TYPE_HASH``.
- ``bridge`` (zenoh-bridge-ros2dds): the key is the topic name without its leading slash
  (``scan``, ``robot0/cmd_vel``), payload CDR; no type in the key, so samples are decoded as
  the configured type.

Our own contract lives on ``<contract domain>/<topic>/...`` (rmw_zenoh format). A robot using
rmw_zenoh on the same domain with the same topic names (``/scan``, ``/odom``, ``/tf``...) would
mix with it, so that configuration is refused: put the robot on another domain
(``EIS_ROS2_DOMAIN=1`` and ``ROS_DOMAIN_ID=1`` on the robot), under a namespace
(``EIS_ROS2_NAMESPACE=/robot0``), or behind the bridge.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from services.bus import codec, schema
from services.robot_io.path_follower import FollowerParams, MotionLimits

HUMBLE_HASH = "TypeHashNotSupported"  # what rmw_zenoh on Humble puts in its keys
KEY_FORMATS = ("rmw_zenoh", "bridge")
HASH_CHOICES = ("auto", "jazzy", "humble")

# stream name -> accepted ROS 2 types (the first one is what the bridge format decodes as)
STREAM_TYPES: dict[str, tuple[str, ...]] = {
    "scan": ("sensor_msgs/msg/LaserScan",),
    "odom": ("nav_msgs/msg/Odometry",),
    "tf": ("tf2_msgs/msg/TFMessage",),
    "image": ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"),
    "camera_info": ("sensor_msgs/msg/CameraInfo",),
    "depth": ("sensor_msgs/msg/Image",),
}
CMD_VEL_TYPES = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped")

# variable -> (default, meaning); the single source of the backend's documentation
ENV_DOC: dict[str, tuple[str, str]] = {
    "EIS_ROS2_CONNECT": ("(robot_io's --connect)", "Zenoh endpoint(s) of the robot's network"),
    "EIS_ROS2_KEY_FORMAT": ("rmw_zenoh", "rmw_zenoh | bridge (zenoh-bridge-ros2dds)"),
    "EIS_ROS2_DOMAIN": ("0", "the robot's ROS domain id (rmw_zenoh key prefix)"),
    "EIS_ROS2_NAMESPACE": ("", "prefix of every robot topic, e.g. /robot0"),
    "EIS_ROS2_SCAN": ("/scan", "LaserScan topic ('' = none)"),
    "EIS_ROS2_ODOM": ("/odom", "Odometry topic ('' = take odom->base from tf)"),
    "EIS_ROS2_TF": ("/tf", "TFMessage topic: map->odom (and odom->base without odom)"),
    "EIS_ROS2_IMAGE": ("/camera/image_raw", "Image or CompressedImage topic ('' = none)"),
    "EIS_ROS2_IMAGE_TYPE": ("(by key; bridge: by name)", "sensor_msgs/msg/(Compressed)Image"),
    "EIS_ROS2_CAMERA_INFO": ("/camera/camera_info", "CameraInfo topic ('' = none)"),
    "EIS_ROS2_DEPTH": ("", "depth Image registered to the image, 32FC1 m or 16UC1 mm"),
    "EIS_ROS2_CMD_VEL": ("/cmd_vel", "velocity command topic"),
    "EIS_ROS2_CMD_VEL_TYPE": ("geometry_msgs/msg/Twist", "or geometry_msgs/msg/TwistStamped"),
    "EIS_ROS2_TYPE_HASH": (
        "auto",
        "cmd_vel key hash: auto (the robot's subscriber's, from rmw_zenoh liveliness tokens; "
        "else jazzy) | jazzy | humble | a literal RIHS01_<hex>",
    ),
    "EIS_ROS2_MAP_FRAME": ("map", "frame names looked for on the robot's tf"),
    "EIS_ROS2_ODOM_FRAME": ("odom", ""),
    "EIS_ROS2_BASE_FRAME": ("base_link", ""),
    "EIS_ROS2_MAP_TO_ODOM": ("0,0,0", "x,y,yaw of odom in map until the robot's tf gives it"),
    "EIS_ROS2_LASER_X_M": ("0.0", "laser position on the body (republished on /tf)"),
    "EIS_ROS2_LASER_Z_M": ("0.3", ""),
    "EIS_ROS2_CAMERA_Z_M": ("1.0", "camera height (republished on /tf)"),
    "EIS_ROS2_CAMERA_X_M": ("0.0", "camera ahead of base_link"),
    "EIS_ROS2_CAMERA_TILT_RAD": ("0.0", "camera tilt, up positive"),
    "EIS_ROS2_V_MAX_M_S": ("0.3", "speed limit"),
    "EIS_ROS2_W_MAX_RAD_S": ("1.0", "yaw-rate limit"),
    "EIS_ROS2_A_MAX_M_S2": ("0.5", "acceleration limit"),
    "EIS_ROS2_ALPHA_MAX_RAD_S2": ("2.0", "yaw acceleration limit"),
    "EIS_ROS2_LOOKAHEAD_M": ("0.35", "pure-pursuit lookahead distance"),
    "EIS_ROS2_GOAL_TOL_M": ("0.05", "a move is done within this distance of its goal"),
    "EIS_ROS2_YAW_TOL_RAD": ("0.05", "a turn is done within this angle"),
    "EIS_ROS2_CONTROL_HZ": ("20", "rate of cmd_vel while an action runs"),
    "EIS_ROS2_SENSOR_TIMEOUT_S": ("0.5", "stop when odometry is silent this long"),
    "EIS_ROS2_SILENCE_S": ("1.0", "stop when the scan (or image, when needed) is silent"),
    "EIS_ROS2_MAX_AGE_S": ("0.5", "a stamp this far behind the robot's clock is stale"),
    "EIS_ROS2_MAX_ODOM_JUMP_M": ("0.3", "odometry teleport threshold between two samples"),
    "EIS_ROS2_REORDER_S": ("0.1", "sensor events are re-sorted by stamp over this window"),
    "EIS_ROS2_STARTUP_S": ("10", "wait this long for the first odometry at start"),
    "EIS_ROS2_IMAGE_TIMEOUT_S": ("2.0", "wait this long for a camera frame after a turn"),
    "EIS_ROS2_REQUIRE_SUBSCRIBER": ("1", "refuse/stop motion when nothing subscribes cmd_vel"),
    "EIS_ROS2_HALT_REPEATS": ("3", "zero twists published by a halt"),
}


def _get(env: Mapping[str, str], name: str) -> str:
    default = ENV_DOC[name][0]
    return env.get(name, "" if default.startswith("(") else default).strip()


def _float(env: Mapping[str, str], name: str, *, positive: bool = True) -> float:
    raw = _get(env, name)
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{name}={raw!r} is not a number") from None
    if not math.isfinite(value) or (positive and value <= 0):
        raise ValueError(f"{name}={raw!r} must be finite{' and > 0' if positive else ''}")
    return value


def _topic(env: Mapping[str, str], name: str) -> str:
    raw = _get(env, name)
    if raw and (any(c in raw for c in "*?#$ ") or "//" in raw):
        raise ValueError(f"{name}={raw!r} is not a valid ROS topic name")
    return raw


def join_topic(namespace: str, topic: str) -> str:
    """``/ns`` + ``/scan`` -> ``/ns/scan`` (always one leading slash, no trailing one)."""
    parts = [p for p in (namespace.strip("/"), topic.strip("/")) if p]
    return "/" + "/".join(parts)


@dataclass(frozen=True)
class Ros2Config:
    """Everything the ros2 backend reads from the environment (see :data:`ENV_DOC`)."""

    connect: tuple[str, ...]
    contract_domain: int = 0
    key_format: str = "rmw_zenoh"
    domain: int = 0
    namespace: str = ""
    topics: tuple[tuple[str, str], ...] = ()  # (stream, relative topic), configured ones only
    image_type: str = ""  # '' = by key (rmw_zenoh) or by topic name (bridge)
    cmd_vel: str = "/cmd_vel"
    cmd_vel_type: str = "geometry_msgs/msg/Twist"
    type_hash: str = "auto"
    map_frame: str = "map"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    map_to_odom: tuple[float, float, float] = (0.0, 0.0, 0.0)
    laser_x_m: float = 0.0
    laser_z_m: float = 0.3
    camera_z_m: float = 1.0
    camera_x_m: float = 0.0
    camera_tilt_rad: float = 0.0
    limits: MotionLimits = MotionLimits()
    follower: FollowerParams = FollowerParams()
    control_hz: float = 20.0
    sensor_timeout_s: float = 0.5
    silence_s: float = 1.0
    max_age_s: float = 0.5
    max_odom_jump_m: float = 0.3
    reorder_s: float = 0.1
    startup_s: float = 10.0
    image_timeout_s: float = 2.0
    require_subscriber: bool = True
    halt_repeats: int = 3

    def __post_init__(self) -> None:
        if self.key_format not in KEY_FORMATS:
            raise ValueError(f"EIS_ROS2_KEY_FORMAT={self.key_format!r}: one of {KEY_FORMATS}")
        if self.cmd_vel_type not in CMD_VEL_TYPES:
            raise ValueError(f"EIS_ROS2_CMD_VEL_TYPE={self.cmd_vel_type!r}: one of {CMD_VEL_TYPES}")
        if self.image_type and self.image_type not in STREAM_TYPES["image"]:
            raise ValueError(
                f"EIS_ROS2_IMAGE_TYPE={self.image_type!r}: one of {STREAM_TYPES['image']}"
            )
        if not self.cmd_vel:
            raise ValueError("EIS_ROS2_CMD_VEL must name the robot's velocity topic")
        if self.type_hash not in HASH_CHOICES and not (
            self.type_hash.startswith("RIHS01_") or self.type_hash == HUMBLE_HASH
        ):
            raise ValueError(
                f"EIS_ROS2_TYPE_HASH={self.type_hash!r}: one of {HASH_CHOICES} or RIHS01_<hex>"
            )
        if "odom" not in self.streams and "tf" not in self.streams:
            raise ValueError("the robot's pose needs EIS_ROS2_ODOM or EIS_ROS2_TF")
        self._check_collisions()

    @property
    def streams(self) -> dict[str, str]:
        """Configured stream -> relative topic name."""
        return dict(self.topics)

    def robot_topic(self, stream: str) -> str:
        """The full robot-side topic of a stream (``cmd_vel`` included), namespace applied."""
        rel = self.cmd_vel if stream == "cmd_vel" else self.streams[stream]
        return join_topic(self.namespace, rel)

    def _check_collisions(self) -> None:
        if self.key_format != "rmw_zenoh" or self.domain != self.contract_domain:
            return
        ours = {t.name for t in schema.TOPICS}
        for stream in [*self.streams, "cmd_vel"]:
            name = self.robot_topic(stream)
            if name in ours:
                raise ValueError(
                    f"robot topic {name} on domain {self.domain} is robot_io's own {name}: put "
                    "the robot on another domain (EIS_ROS2_DOMAIN=1, ROS_DOMAIN_ID=1 on the "
                    "robot), under a namespace (EIS_ROS2_NAMESPACE=/robot0) or behind the bridge "
                    "(EIS_ROS2_KEY_FORMAT=bridge)"
                )

    # --- keys --------------------------------------------------------------------------
    def subscribe_key(self, stream: str) -> str:
        """The key expression to subscribe to for one stream."""
        name = self.robot_topic(stream).strip("/")
        return f"{self.domain}/{name}/**" if self.key_format == "rmw_zenoh" else name

    def parse_type(self, stream: str, key: str) -> str | None:
        """The ROS 2 type a sample on ``key`` carries, or None if it is not a sample of
        ``stream`` (a longer topic under the same prefix, or another type name)."""
        if self.key_format == "bridge":
            if key != self.subscribe_key(stream):
                return None
            if stream == "image":
                if self.image_type:
                    return self.image_type
                compressed = self.robot_topic(stream).endswith("/compressed")
                return STREAM_TYPES["image"][1 if compressed else 0]
            return STREAM_TYPES[stream][0]
        prefix = self.subscribe_key(stream)[:-2]
        if not key.startswith(prefix):
            return None
        rest = key[len(prefix) :].split("/")
        if len(rest) != 2:
            return None
        for type_name in STREAM_TYPES[stream]:
            if rest[0] == codec.dds_type_name(type_name):
                return type_name
        return None

    def resolve_hash(self, discovered: str | None = None) -> str:
        """The type-hash segment of our cmd_vel key."""
        if self.type_hash == "auto":
            return discovered or codec.type_hash(self.cmd_vel_type)
        if self.type_hash == "jazzy":
            return codec.type_hash(self.cmd_vel_type)
        if self.type_hash == "humble":
            return HUMBLE_HASH
        return self.type_hash

    def cmd_vel_key(self, type_hash: str) -> str:
        """Where our velocity commands go."""
        name = self.robot_topic("cmd_vel").strip("/")
        if self.key_format == "bridge":
            return name
        return f"{self.domain}/{name}/{codec.dds_type_name(self.cmd_vel_type)}/{type_hash}"

    # --- construction ------------------------------------------------------------------
    @classmethod
    def from_env(
        cls, env: Mapping[str, str], connect: tuple[str, ...], contract_domain: int
    ) -> Ros2Config:
        """Read every ``EIS_ROS2_*`` variable (see :data:`ENV_DOC`)."""
        raw_connect = _get(env, "EIS_ROS2_CONNECT")
        topics = []
        for stream, var in (
            ("scan", "EIS_ROS2_SCAN"),
            ("odom", "EIS_ROS2_ODOM"),
            ("tf", "EIS_ROS2_TF"),
            ("image", "EIS_ROS2_IMAGE"),
            ("camera_info", "EIS_ROS2_CAMERA_INFO"),
            ("depth", "EIS_ROS2_DEPTH"),
        ):
            value = _topic(env, var)
            if value:
                topics.append((stream, value))
        try:
            domain = int(_get(env, "EIS_ROS2_DOMAIN"))
        except ValueError:
            raise ValueError(
                f"EIS_ROS2_DOMAIN={_get(env, 'EIS_ROS2_DOMAIN')!r}: an integer"
            ) from None
        if not 0 <= domain <= 232:
            raise ValueError(f"EIS_ROS2_DOMAIN={domain}: a ROS domain id is 0..232")
        m2o_raw = _get(env, "EIS_ROS2_MAP_TO_ODOM")
        try:
            m2o = tuple(float(v) for v in m2o_raw.split(","))
        except ValueError:
            m2o = ()
        if len(m2o) != 3 or not all(math.isfinite(v) for v in m2o):
            raise ValueError(f"EIS_ROS2_MAP_TO_ODOM={m2o_raw!r}: three finite numbers x,y,yaw")
        repeats = _float(env, "EIS_ROS2_HALT_REPEATS")
        return cls(
            connect=tuple(e for e in raw_connect.split(",") if e) if raw_connect else connect,
            contract_domain=contract_domain,
            key_format=_get(env, "EIS_ROS2_KEY_FORMAT"),
            domain=domain,
            namespace=_topic(env, "EIS_ROS2_NAMESPACE"),
            topics=tuple(topics),
            image_type=env.get("EIS_ROS2_IMAGE_TYPE", "").strip(),
            cmd_vel=_topic(env, "EIS_ROS2_CMD_VEL"),
            cmd_vel_type=_get(env, "EIS_ROS2_CMD_VEL_TYPE"),
            type_hash=_get(env, "EIS_ROS2_TYPE_HASH"),
            map_frame=_get(env, "EIS_ROS2_MAP_FRAME"),
            odom_frame=_get(env, "EIS_ROS2_ODOM_FRAME"),
            base_frame=_get(env, "EIS_ROS2_BASE_FRAME"),
            map_to_odom=(m2o[0], m2o[1], m2o[2]),
            laser_x_m=_float(env, "EIS_ROS2_LASER_X_M", positive=False),
            laser_z_m=_float(env, "EIS_ROS2_LASER_Z_M", positive=False),
            camera_z_m=_float(env, "EIS_ROS2_CAMERA_Z_M", positive=False),
            camera_x_m=_float(env, "EIS_ROS2_CAMERA_X_M", positive=False),
            camera_tilt_rad=_float(env, "EIS_ROS2_CAMERA_TILT_RAD", positive=False),
            limits=MotionLimits(
                v_max_m_s=_float(env, "EIS_ROS2_V_MAX_M_S"),
                w_max_rad_s=_float(env, "EIS_ROS2_W_MAX_RAD_S"),
                a_max_m_s2=_float(env, "EIS_ROS2_A_MAX_M_S2"),
                alpha_max_rad_s2=_float(env, "EIS_ROS2_ALPHA_MAX_RAD_S2"),
            ),
            follower=FollowerParams(
                lookahead_m=_float(env, "EIS_ROS2_LOOKAHEAD_M"),
                goal_tol_m=_float(env, "EIS_ROS2_GOAL_TOL_M"),
                yaw_tol_rad=_float(env, "EIS_ROS2_YAW_TOL_RAD"),
            ),
            control_hz=_float(env, "EIS_ROS2_CONTROL_HZ"),
            sensor_timeout_s=_float(env, "EIS_ROS2_SENSOR_TIMEOUT_S"),
            silence_s=_float(env, "EIS_ROS2_SILENCE_S"),
            max_age_s=_float(env, "EIS_ROS2_MAX_AGE_S"),
            max_odom_jump_m=_float(env, "EIS_ROS2_MAX_ODOM_JUMP_M"),
            reorder_s=_float(env, "EIS_ROS2_REORDER_S", positive=False),
            startup_s=_float(env, "EIS_ROS2_STARTUP_S", positive=False),
            image_timeout_s=_float(env, "EIS_ROS2_IMAGE_TIMEOUT_S"),
            require_subscriber=_get(env, "EIS_ROS2_REQUIRE_SUBSCRIBER") not in ("0", "false", "no"),
            halt_repeats=max(1, round(repeats)),
        )


def env_table() -> str:
    """The environment variables as an aligned text table (for docs and ``--help``)."""
    width = max(len(k) for k in ENV_DOC)
    return "\n".join(f"{k:<{width}}  {d:<12} {m}" for k, (d, m) in ENV_DOC.items())
