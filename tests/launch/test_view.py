"""The live view: `eis up --view` serves the running stack to the Foxglove app.

A Foxglove WebSocket client (``tests/foxglove_client.py``, written from the protocol's spec)
connects to a whole mission run with ``--view`` under the hub's access control, gets one
channel per contract topic (schema encoding ``ros2msg`` with the topic's definition, message
encoding ``cdr``) and decodes live messages of every topic the stack publishes, byte for byte
those the recorder stored (no re-encoding); meanwhile, as the operator, the test reads the
ROS 2 graph of the real stack (rmw_zenoh tokens, ``tests/bus/test_ros2_graph.py``). Also: a
viewer that starts late still shows the last map; the derived channels (robot path, plan
markers, deadline) and the committed layout, which draws only what the viewer serves.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh
from websockets.exceptions import ConnectionClosed

from services.bus import codec, schema, stamps
from services.bus.mcap_io import read_metadata, read_recording
from services.bus.tf_buffer import Pose2D, transform_stamped
from services.bus.zenoh_bus import Bus, BusConfig
from services.viewer import derived, layout
from services.viewer.node import DEADLINE_TOPIC, PATH_TOPIC, PLAN_TOPIC
from tests.bus.sample_messages import sample
from tests.bus.test_ros2_graph import graph_problems, wait_for_graph
from tests.conftest import Procs, free_tcp_port
from tests.foxglove_client import FoxgloveClient

ROOT = Path(__file__).resolve().parents[2]
VIEWER_CHANNELS = {PATH_TOPIC, PLAN_TOPIC, DEADLINE_TOPIC}
START_S = 120.0  # bounds on waiting, never assertions
MISSION_S = 600.0


def _connect(url: str, alive: Callable[[], bool] = lambda: True) -> FoxgloveClient:
    deadline = time.monotonic() + START_S
    while True:
        try:
            return FoxgloveClient(url).__enter__()
        except OSError:
            if time.monotonic() > deadline or not alive():
                raise
            time.sleep(0.3)


@pytest.fixture(scope="module")
def viewed_mission(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    """One paper_fig10 mission (`eis up --view`, authenticated), watched over Foxglove; the
    ROS graph read as the operator once the first plan is out; an e-stop release sent (so
    /robot/estop carries a message)."""
    base = tmp_path_factory.mktemp("viewed")
    out, log_path = base / "run", base / "eis-up.log"
    port = free_tcp_port()
    with open(log_path, "w") as log_file:
        proc = subprocess.Popen(
            [sys.executable, "-m", "services.cli", "up", "--port", "0", "--quiet", "--view",
             "--view-port", str(port), "--out", str(out)],
            stdout=log_file, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    fox, seen = None, {}
    try:
        fox = _connect(f"ws://127.0.0.1:{port}", lambda: proc.poll() is None)
        seen = _watch(fox, proc, out)
        proc.wait(timeout=MISSION_S)
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(30)
        if fox is not None:
            fox.__exit__()
    yield {"out": out, "fox": fox, "returncode": proc.returncode,
           "output": log_path.read_text(), **seen}


def _watch(fox: FoxgloveClient, proc: subprocess.Popen, out: Path) -> dict:
    """Follow the mission over Foxglove until `eis up` ends; read the graph on the way."""
    fox.poll(1.0)
    fox.subscribe_all()
    seen: dict = {}
    deadline = time.monotonic() + MISSION_S
    while proc.poll() is None and time.monotonic() < deadline:
        try:
            fox.poll(0.5)
        except ConnectionClosed:  # the viewer stopped with the stack
            break
        if "tokens" not in seen and schema.PLAN.name in fox.messages:
            seen["tokens"] = _graph_as_operator(out)
            seen["estop"] = subprocess.run(
                [sys.executable, "-m", "services.cli", "estop", "off", "--auth",
                 str(out / "access")], capture_output=True, text=True, timeout=60, cwd=ROOT)
    return seen


def _graph_as_operator(out: Path) -> list:
    endpoint = (out / "access" / "endpoint").read_text().strip()
    config = BusConfig(connect=(endpoint,), mode="client", user=schema.OPERATOR,
                       password_file=str(out / "access" / "operator.password"))
    with zenoh.open(config.zenoh_config()) as session:
        return wait_for_graph(session, lambda ts: not graph_problems(
            ts, "jazzy", every_reader=False))


def test_the_mission_ran_with_the_view(viewed_mission: dict) -> None:
    assert viewed_mission["returncode"] == 0, viewed_mission["output"][-3000:]
    assert "live view: open https://app.foxglove.dev/" in viewed_mission["output"]
    for name in ("summary.png", "timeline.png", "recording.mcap"):
        assert (viewed_mission["out"] / name).exists()
    assert viewed_mission["estop"].returncode == 0, viewed_mission["estop"].stderr


def test_every_contract_topic_is_advertised_as_ros2msg_and_cdr(viewed_mission: dict) -> None:
    fox = viewed_mission["fox"]
    assert "time" in fox.server_info["capabilities"] and fox.times  # /clock as server time
    channels = fox.by_topic()
    assert set(channels) == {t.name for t in schema.TOPICS} | VIEWER_CHANNELS
    for topic in schema.TOPICS:
        channel = channels[topic.name]
        assert (channel["schemaName"], channel["schemaEncoding"], channel["encoding"]) == (
            topic.type, "ros2msg", "cdr")
        assert channel["schema"] == codec.msgdef(topic.type)


def test_live_messages_of_every_topic_decode_and_are_the_recorded_bytes(
        viewed_mission: dict) -> None:
    fox = viewed_mission["fox"]
    recorded: dict[str, set[bytes]] = {}
    for rec in read_recording(viewed_mission["out"] / "recording.mcap"):
        recorded.setdefault(rec.topic.name, set()).add(rec.payload)
    # the planner declares /planner/markers but never publishes on it (services/planner)
    assert set(recorded) == {t.name for t in schema.TOPICS} - {schema.PLANNER_MARKERS.name}
    for name, payloads in recorded.items():
        live = [payload for _, payload in fox.messages.get(name, [])]
        assert live, f"nothing live on {name}"
        assert set(live) <= payloads, f"{name}: the viewer sent bytes nobody published"
        for payload in live:
            codec.decode(payload, schema.topic(name).type)


def test_the_view_draws_the_path_the_plan_and_the_deadline(viewed_mission: dict) -> None:
    fox = viewed_mission["fox"]
    path = codec.decode(fox.messages[PATH_TOPIC][-1][1], "nav_msgs/msg/Path")
    assert len(path.poses) > 10 and path.header.frame_id == "map"
    markers = codec.decode(fox.messages[PLAN_TOPIC][0][1], "visualization_msgs/msg/MarkerArray")
    assert markers.markers[0].action == derived.DELETE_ALL
    gauge = [json.loads(p) for _, p in fox.messages[DEADLINE_TOPIC]]
    assert {g["t_limit_s"] for g in gauge} == {60.0}
    assert gauge[-1]["elapsed_s"] > gauge[0]["elapsed_s"] >= 0.0


def test_the_stack_is_in_the_ros2_graph(viewed_mission: dict) -> None:
    tokens = viewed_mission["tokens"]
    assert not graph_problems(tokens, "jazzy", every_reader=False)
    nodes = sorted(t.node for t in tokens if t.entity == "NN")
    assert nodes == sorted((*schema.SERVICES, schema.VIEWER, schema.OPERATOR))


def test_the_recording_has_the_rosbag2_record(viewed_mission: dict) -> None:
    record = read_metadata(viewed_mission["out"] / "recording.mcap")["rosbag2"]
    assert record["ROS_DISTRO"] == "jazzy" and "topics_with_message_count" in (
        record["serialized_metadata"])


def test_a_late_viewer_shows_the_last_map(procs: Procs, zenoh_hub: str) -> None:
    """The map was published before the viewer started: its client still gets it, from the
    mapper's cache through the viewer's latched copy."""
    port = free_tcp_port()
    with Bus(BusConfig(connect=(zenoh_hub,)), "mapper") as mapper:
        grid = sample(schema.MAP)
        mapper.publish(schema.MAP, grid)
        viewer = procs.eis("service", "viewer", "--port", str(port), "--t-limit", "60")
        assert not mapper.wait_for_nodes([schema.VIEWER], START_S), procs.output(viewer)
        fox = _connect(f"ws://127.0.0.1:{port}", lambda: viewer.poll() is None)
        try:
            fox.poll(0.5)
            fox.subscribe_all()
            deadline = time.monotonic() + START_S
            while schema.MAP.name not in fox.messages and time.monotonic() < deadline:
                fox.poll(0.2)
        finally:
            fox.__exit__()
    assert [p for _, p in fox.messages[schema.MAP.name]][:1] == [codec.encode(grid)]


def test_the_robot_path_follows_map_odom_base() -> None:
    path = derived.RobotPath()

    def tf(x_m: float, stamp_s: float) -> object:
        ns = stamps.seconds_to_ns(stamp_s)
        return codec.make("tf2_msgs/msg/TFMessage", transforms=[
            transform_stamped("map", "odom", ns, Pose2D(1.0, 0.0, 0.0)),
            transform_stamped("odom", "base_link", ns, Pose2D(x_m, 0.0, 0.0))])

    grew = [path.add_tf(tf(x, t)) for t, x in enumerate((0.0, 0.01, 0.2, 0.21, 0.5))]
    assert grew == [True, False, True, False, True]  # a pose every PATH_STEP_M
    msg = path.message()
    assert [round(p.pose.position.x, 3) for p in msg.poses] == [1.0, 1.2, 1.5]


def test_plan_markers_and_deadline_come_from_the_plan() -> None:
    group = codec.make("eis_msgs/msg/PlanGroup", id="obj:B-1",
                       target=codec.make("geometry_msgs/msg/Point", x=2.0, y=3.0))
    plan = codec.make("eis_msgs/msg/Plan", header=stamps.header(stamps.seconds_to_ns(20.0)),
                      elapsed_s=5.0, time_s=30.0, loss="hard", groups=[group])
    markers = derived.plan_markers(plan, Pose2D(0.0, 0.0, 0.0)).markers
    assert [m.type for m in markers[1:]] == [derived.LINE_STRIP, derived.SPHERE, derived.TEXT]
    assert [(p.x, p.y) for p in markers[1].points] == [(0.0, 0.0), (2.0, 3.0)]
    assert markers[3].text == "1 obj:B-1"
    gauge = derived.Deadline(60.0)
    gauge.on_plan(plan)
    gauge.on_clock(stamps.seconds_to_ns(35.0))
    assert gauge.message() == {"elapsed_s": 20.0, "t_limit_s": 60.0, "remaining_s": 40.0,
                               "fraction": 20.0 / 60.0, "plan_end_s": 35.0, "loss": "hard"}


def test_the_committed_layout_is_current_and_draws_what_the_viewer_serves() -> None:
    assert layout.LAYOUT_FILE.read_text() == layout.layout_text(), (
        "rerun python -m services.viewer.layout")
    out = subprocess.run([sys.executable, "-m", "services.viewer.layout", "--check"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stdout
    text = layout.LAYOUT_FILE.read_text()
    panels = {p["panelType"] for p in _panels(json.loads(text)["content"])}
    assert {"ThreeDee", "Image", "Gauge", "RawMessages"} <= panels
    served = {t.name for t in schema.TOPICS} | VIEWER_CHANNELS
    drawn = _topics(json.loads(text)["content"])
    assert drawn <= served and {schema.MAP.name, schema.SCAN.name, schema.IMAGE.name,
                                schema.PERCEPTION_MARKERS.name, PLAN_TOPIC, PATH_TOPIC,
                                DEADLINE_TOPIC, schema.CANDIDATES.name} <= drawn


def _panels(node: dict) -> list[dict]:
    if node.get("type") == "panel":
        return [node]
    children = [i["content"] for i in node.get("items", []) + node.get("tabs", [])]
    return [p for child in children for p in _panels(child)]


def _topics(node: dict) -> set[str]:
    """Every topic a layout's panels name (3D topics, image, calibration, message paths)."""
    found: set[str] = set()
    for panel in _panels(node):
        config = panel.get("config") or {}
        found |= set((config.get("topics") or {}).keys())
        mode = config.get("imageMode") or {}
        found |= {mode[k] for k in ("imageTopic", "calibrationTopic") if k in mode}
        for key in ("path", "topicPath"):
            if key in config:
                found.add(config[key].split(".", 1)[0])
    return found

