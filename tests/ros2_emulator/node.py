"""A ROS 2 robot driver emulated over Zenoh: what robot_io's ros2 backend talks to in tests.

``python -m tests.ros2_emulator [--key-format rmw_zenoh|bridge] [--domain 1] [--namespace NS]
[--type-hash jazzy|humble|foreign|RIHS01_...] [--rate-hz 50] [--start-pose X,Y,YAW] ...``

Publishes, like a robot's drivers on rmw_zenoh (CDR payload, 33-byte attachment, key
``<domain>/<topic>/<pkg>::msg::dds_::<Type>_/<hash>``, liveliness tokens of its entities) or
behind zenoh-bridge-ros2dds (key = topic name, no attachment): ``/odom`` and ``/tf``
(odom -> base_link) at ``--rate-hz`` from a unicycle model, ``/scan`` (analytic ray casting in
a 6 x 4 m room with a box), ``/camera/image_raw`` (rgb8), ``/camera/depth`` (32FC1) and
``/camera/camera_info``. Obeys ``/cmd_vel`` (geometry_msgs/Twist) on one exact key, as an
rmw_zenoh subscriber does (samples without a valid attachment are dropped and counted), and
stops after ``--cmd-timeout-s`` without a command, like most drivers. The odom frame is the
room's frame, stamps are the wall clock plus ``--clock-offset-s``.

Test hooks (plain Zenoh keys, JSON payloads):
- ``emu/truth`` (published every tick): ground-truth pose, velocity, command counters.
- ``emu/cmd`` (published per accepted command): ``{"wall_ns", "v", "w"}``.
- ``emu/control`` (subscribed): faults to inject, ``{"op": ...}`` with op one of
  ``jump`` (odometry offset += dx_m, dy_m), ``silence`` (stream, s: stop publishing it),
  ``stale`` (stream, s, count: stamp the next messages s seconds in the past), ``backstep``
  (stream, s: stamp the next message s before the previous one), ``drop_cmd_sub`` /
  ``restore_cmd_sub`` (undeclare / redeclare the cmd_vel subscriber and its token).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import math
import sys
import threading
import time
from dataclasses import dataclass, field

import zenoh

from services.bus import codec, stamps
from services.bus.lifecycle import setup_logging, stop_on_signals
from services.bus.tf_buffer import Pose2D, quaternion, transform_stamped
from services.bus.zenoh_bus import BusConfig, gid_for, pack_attachment, unpack_attachment
from tests.ros2_emulator import world

log = logging.getLogger("ros2_emulator")

HUMBLE_HASH = "TypeHashNotSupported"
TWIST = "geometry_msgs/msg/Twist"
STREAMS = {  # stream -> (topic, type)
    "odom": ("/odom", "nav_msgs/msg/Odometry"),
    "tf": ("/tf", "tf2_msgs/msg/TFMessage"),
    "scan": ("/scan", "sensor_msgs/msg/LaserScan"),
    "image": ("/camera/image_raw", "sensor_msgs/msg/Image"),
    "depth": ("/camera/depth", "sensor_msgs/msg/Image"),
    "camera_info": ("/camera/camera_info", "sensor_msgs/msg/CameraInfo"),
}
SCAN_FOV_RAD = math.radians(270.0)
RANGE_MAX_M = 10.0
ROBOT_RADIUS_M = 0.2
HFOV_RAD = math.radians(60.0)
CAMERA_Z_M = 1.0


def type_hash(variant: str, type_name: str) -> str:
    """The hash segment the emulator uses for ``type_name``."""
    if variant == "jazzy":
        return codec.type_hash(type_name)
    if variant == "humble":
        return HUMBLE_HASH
    if variant == "foreign":
        return "RIHS01_" + hashlib.sha256(f"foreign:{type_name}".encode()).hexdigest()
    return variant


def topic_key(args: argparse.Namespace, topic: str, type_name: str) -> str:
    """The key of one of the emulator's topics."""
    name = "/".join(p for p in (args.namespace.strip("/"), topic.strip("/")) if p)
    if args.key_format == "bridge":
        return name
    dds = codec.dds_type_name(type_name)
    return f"{args.domain}/{name}/{dds}/{type_hash(args.type_hash, type_name)}"


def token_key(args: argparse.Namespace, zid: str, eid: int, kind: str, topic: str,
              type_name: str) -> str:
    """An rmw_zenoh (Jazzy layout) liveliness token of one publisher or subscription."""
    ns = args.namespace.strip("/")
    full = "/" + "/".join(p for p in (ns, topic.strip("/")) if p)
    return "/".join([
        "@ros2_lv", str(args.domain), zid, "0", str(eid), kind, "%",
        "%" + ns.replace("/", "%") if ns else "%", "robot_driver", full.replace("/", "%"),
        codec.dds_type_name(type_name), type_hash(args.type_hash, type_name), "1:2:1,10:,:,:,,",
    ])


@dataclass
class Faults:
    """Injected faults (set from the control channel, read by the publishing loop)."""

    odom_offset: list[float] = field(default_factory=lambda: [0.0, 0.0])
    silent_until: dict[str, float] = field(default_factory=dict)
    stale: dict[str, tuple[float, int]] = field(default_factory=dict)
    backstep: dict[str, float] = field(default_factory=dict)


class Emulator:
    """The emulated driver (see the module docstring)."""

    def __init__(self, args: argparse.Namespace, session: zenoh.Session) -> None:
        self.args = args
        self.session = session
        self.room = world.Room()
        x, y, yaw = (float(v) for v in args.start_pose.split(","))
        self.pose = (x, y, yaw)
        self.cmd = (0.0, 0.0)
        self.cmd_mono = -math.inf
        self.cmd_ok = 0
        self.cmd_rejected = 0
        self.faults = Faults()
        self.lock = threading.Lock()
        self.seq: dict[str, int] = {}
        self.last_stamp: dict[str, int] = {}
        self.zid = str(session.zid())
        self.pubs = {
            s: session.declare_publisher(topic_key(args, t, ty)) for s, (t, ty) in STREAMS.items()
        }
        self.tokens: list[object] = []
        if args.key_format == "rmw_zenoh" and not args.no_liveliness:
            node = f"@ros2_lv/{args.domain}/{self.zid}/0/0/NN/%/%/robot_driver"
            self.tokens.append(session.liveliness().declare_token(node))
            for eid, (topic, ty) in enumerate(STREAMS.values(), start=1):
                self.tokens.append(session.liveliness().declare_token(
                    token_key(args, self.zid, eid, "MP", topic, ty)))
        self.cmd_sub: object | None = None
        self.cmd_token: object | None = None
        self.declare_cmd_sub()
        self.truth_pub = session.declare_publisher("emu/truth")
        self.cmd_pub = session.declare_publisher("emu/cmd")
        self.control_sub = session.declare_subscriber("emu/control", self.on_control)

    # --- cmd_vel ---------------------------------------------------------------------------
    def declare_cmd_sub(self) -> None:
        key = topic_key(self.args, "/cmd_vel", TWIST)
        self.cmd_sub = self.session.declare_subscriber(key, self.on_cmd)
        if self.args.key_format == "rmw_zenoh" and not self.args.no_liveliness:
            self.cmd_token = self.session.liveliness().declare_token(
                token_key(self.args, self.zid, 99, "MS", "/cmd_vel", TWIST))
        log.info("cmd_vel subscriber on %s", key)

    def drop_cmd_sub(self) -> None:
        for obj in (self.cmd_sub, self.cmd_token):
            if obj is not None:
                obj.undeclare()  # type: ignore[attr-defined]
        self.cmd_sub = self.cmd_token = None
        log.info("cmd_vel subscriber dropped")

    def on_cmd(self, sample: zenoh.Sample) -> None:
        if self.args.key_format == "rmw_zenoh":  # rmw_zenoh drops samples without attachment
            try:
                if sample.attachment is None:
                    raise ValueError("no attachment")
                unpack_attachment(sample.attachment.to_bytes())
            except ValueError:
                with self.lock:
                    self.cmd_rejected += 1
                return
        try:
            msg = codec.decode(sample.payload.to_bytes(), TWIST)
            v, w = float(msg.linear.x), float(msg.angular.z)
            if not (math.isfinite(v) and math.isfinite(w)):
                raise ValueError("non-finite twist")
        except (codec.CodecError, ValueError):
            with self.lock:
                self.cmd_rejected += 1
            return
        with self.lock:
            self.cmd = (v, w)
            self.cmd_mono = time.monotonic()
            self.cmd_ok += 1
        self.cmd_pub.put(json.dumps({"wall_ns": time.time_ns(), "v": v, "w": w}))

    # --- control ---------------------------------------------------------------------------
    def on_control(self, sample: zenoh.Sample) -> None:
        try:
            op = json.loads(sample.payload.to_bytes())
            kind = op["op"]
        except (ValueError, KeyError, TypeError):
            log.error("bad control message %r", sample.payload.to_bytes()[:100])
            return
        log.info("control: %s", op)
        f = self.faults
        with self.lock:
            if kind == "jump":
                f.odom_offset[0] += float(op.get("dx_m", 0.0))
                f.odom_offset[1] += float(op.get("dy_m", 0.0))
            elif kind == "silence":
                f.silent_until[op["stream"]] = time.monotonic() + float(op["s"])
            elif kind == "stale":
                f.stale[op["stream"]] = (float(op["s"]), int(op.get("count", 1)))
            elif kind == "backstep":
                f.backstep[op["stream"]] = float(op["s"])
        if kind == "drop_cmd_sub":
            self.drop_cmd_sub()
        elif kind == "restore_cmd_sub":
            self.declare_cmd_sub()

    # --- publishing --------------------------------------------------------------------------
    def stamp_for(self, stream: str, now_ns: int) -> int | None:
        """The stamp of the next message of ``stream`` (None: silenced), faults applied."""
        f = self.faults
        with self.lock:
            if f.silent_until.get(stream, -1.0) > time.monotonic():
                return None
            stamp = now_ns
            if stream in f.stale:
                s, count = f.stale[stream]
                stamp -= round(s * 1e9)
                if count <= 1:
                    del f.stale[stream]
                else:
                    f.stale[stream] = (s, count - 1)
            elif stream in f.backstep:
                stamp = self.last_stamp.get(stream, now_ns) - round(f.backstep.pop(stream) * 1e9)
        self.last_stamp[stream] = max(stamp, self.last_stamp.get(stream, 0))
        return stamp

    def put(self, stream: str, msg: object, stamp_ns: int) -> None:
        payload = codec.encode(msg)
        if self.args.key_format == "bridge" or self.args.no_attachment:
            self.pubs[stream].put(payload)
            return
        seq = self.seq[stream] = self.seq.get(stream, 0) + 1
        gid = gid_for("ros2_emulator", stream)
        self.pubs[stream].put(payload, attachment=pack_attachment(seq, stamp_ns, gid))

    def publish_odom(self, now_ns: int, v: float, w: float) -> None:
        x, y, yaw = self.pose
        with self.lock:
            ox, oy = self.faults.odom_offset
        odom_pose = Pose2D(x + ox, y + oy, yaw)
        stamp = self.stamp_for("odom", now_ns)
        if stamp is not None:
            msg = codec.make(
                "nav_msgs/msg/Odometry",
                header=stamps.header(stamp, "odom"),
                child_frame_id="base_link",
                pose=codec.make("geometry_msgs/msg/PoseWithCovariance", pose=codec.make(
                    "geometry_msgs/msg/Pose",
                    position=codec.make("geometry_msgs/msg/Point", x=odom_pose.x_m,
                                        y=odom_pose.y_m),
                    orientation=quaternion(yaw))),
                twist=codec.make("geometry_msgs/msg/TwistWithCovariance", twist=codec.make(
                    "geometry_msgs/msg/Twist",
                    linear=codec.make("geometry_msgs/msg/Vector3", x=v),
                    angular=codec.make("geometry_msgs/msg/Vector3", z=w))),
            )
            self.put("odom", msg, stamp)
        stamp = self.stamp_for("tf", now_ns)
        if stamp is not None:
            tf = codec.make("tf2_msgs/msg/TFMessage", transforms=[
                transform_stamped("odom", "base_link", stamp, odom_pose)])
            self.put("tf", tf, stamp)

    def publish_scan(self, now_ns: int) -> None:
        stamp = self.stamp_for("scan", now_ns)
        if stamp is None:
            return
        beams = self.args.beams
        inc = SCAN_FOV_RAD / (beams - 1)
        ranges = world.scan(self.room, self.pose, -SCAN_FOV_RAD / 2, inc, beams, RANGE_MAX_M)
        msg = codec.make(
            "sensor_msgs/msg/LaserScan",
            header=stamps.header(stamp, "laser"),
            angle_min=-SCAN_FOV_RAD / 2,
            angle_max=-SCAN_FOV_RAD / 2 + (beams - 1) * inc,
            angle_increment=inc,
            scan_time=1.0 / self.args.scan_hz,
            range_min=0.05,
            range_max=RANGE_MAX_M,
            ranges=ranges,
        )
        self.put("scan", msg, stamp)

    def publish_camera(self, now_ns: int) -> None:
        w, h = (int(v) for v in self.args.image_size.split("x"))
        rgb, depth = world.render(self.room, self.pose, w, h, HFOV_RAD, CAMERA_Z_M)
        f = w / 2 / math.tan(HFOV_RAD / 2)
        stamp = self.stamp_for("image", now_ns)
        if stamp is not None:
            img = codec.make("sensor_msgs/msg/Image", header=stamps.header(stamp, "camera"),
                             height=h, width=w, encoding="rgb8", step=w * 3, data=rgb.ravel())
            self.put("image", img, stamp)
        stamp = self.stamp_for("depth", now_ns)
        if stamp is not None:
            d = codec.make("sensor_msgs/msg/Image", header=stamps.header(stamp, "camera"),
                           height=h, width=w, encoding="32FC1", step=w * 4,
                           data=depth.astype("<f4").view("uint8").ravel())
            self.put("depth", d, stamp)
        stamp = self.stamp_for("camera_info", now_ns)
        if stamp is not None:
            info = codec.make(
                "sensor_msgs/msg/CameraInfo", header=stamps.header(stamp, "camera"),
                height=h, width=w, distortion_model="plumb_bob", d=[0.0] * 5,
                k=[f, 0, w / 2, 0, f, h / 2, 0, 0, 1], r=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                p=[f, 0, w / 2, 0, 0, f, h / 2, 0, 0, 0, 1, 0])
            self.put("camera_info", info, stamp)

    # --- the loop ------------------------------------------------------------------------------
    def run(self, stop: threading.Event) -> None:
        args = self.args
        period = 1.0 / args.rate_hz
        scan_every = max(1, round(args.rate_hz / args.scan_hz))
        image_every = max(1, round(args.rate_hz / args.image_hz)) if args.image_hz > 0 else 0
        offset_ns = round(args.clock_offset_s * 1e9)
        tick = 0
        last = next_t = time.monotonic()
        print(json.dumps({"ready": True, "zid": self.zid}), flush=True)
        while not stop.is_set():
            now = time.monotonic()
            dt = min(now - last, 0.1)
            last = now
            with self.lock:
                fresh = now - self.cmd_mono <= args.cmd_timeout_s
                v, w = self.cmd if fresh else (0.0, 0.0)
            nxt = world.unicycle_step(self.pose, v, w, dt)
            if not self.room.blocked(nxt[0], nxt[1], ROBOT_RADIUS_M):
                self.pose = nxt
            else:
                v, w = 0.0, w  # bumped: the wheels slip, turning still works
                self.pose = (self.pose[0], self.pose[1], nxt[2])
            now_ns = time.time_ns() + offset_ns
            self.publish_odom(now_ns, v, w)
            if tick % scan_every == 0:
                self.publish_scan(now_ns)
            if image_every and tick % image_every == 0:
                self.publish_camera(now_ns)
            with self.lock:
                truth = {"wall_ns": time.time_ns(), "x_m": self.pose[0], "y_m": self.pose[1],
                         "yaw_rad": self.pose[2], "v": v, "w": w, "cmd_ok": self.cmd_ok,
                         "cmd_rejected": self.cmd_rejected}
            self.truth_pub.put(json.dumps(truth))
            tick += 1
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            else:
                next_t = time.monotonic()


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="ros2_emulator", description=__doc__.splitlines()[0])
    p.add_argument("--connect", default=None, help="Zenoh endpoint (default $EIS_CONNECT)")
    p.add_argument("--key-format", choices=("rmw_zenoh", "bridge"), default="rmw_zenoh")
    p.add_argument("--domain", type=int, default=1, help="ROS domain id of the robot side")
    p.add_argument("--namespace", default="", help="prefix of every topic, e.g. /robot0")
    p.add_argument("--type-hash", default="jazzy", help="jazzy | humble | foreign | RIHS01_...")
    p.add_argument("--no-attachment", action="store_true", help="publish without attachments")
    p.add_argument("--no-liveliness", action="store_true", help="declare no liveliness tokens")
    p.add_argument("--rate-hz", type=float, default=50.0, help="odometry / tf / model rate")
    p.add_argument("--scan-hz", type=float, default=10.0)
    p.add_argument("--image-hz", type=float, default=5.0, help="0: no camera")
    p.add_argument("--image-size", default="160x120")
    p.add_argument("--beams", type=int, default=271)
    p.add_argument("--start-pose", default="1.0,1.0,0.0", help="x,y,yaw in the room frame")
    p.add_argument("--cmd-timeout-s", type=float, default=0.5)
    p.add_argument("--clock-offset-s", type=float, default=0.0, help="robot clock - wall clock")
    return p.parse_args(argv)


def main(argv: list[str]) -> int:
    args = parse_args(argv)
    setup_logging("ros2_emulator")
    stop = stop_on_signals()
    config = BusConfig.from_env(connect=args.connect)
    with zenoh.open(config.zenoh_config()) as session:
        emulator = Emulator(args, session)
        emulator.run(stop)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
