"""robot_io with the PyBullet backend, as a service on the bus (lockstep clock).

Bad commands fail with a reason and do not move the robot; a move of D metres takes
D / v_robot of sim time and ends at the goal; stop halts at once; the watchdog stops a robot
left without commands; two lockstep runs with the same seed publish identical messages.
"""

from __future__ import annotations

import math
import time

import pytest

from services.bus import schema, stamps
from sim.scenario import load_scenario
from tests.robot_io.harness import RobotIoUnderTest

SCENARIO = load_scenario("paper_fig10")
START = SCENARIO.robot.start_m
V = SCENARIO.robot.v_robot_m_s


def _at_start(status: object) -> bool:
    return math.hypot(status.pose_x_m - START[0], status.pose_y_m - START[1]) < 1e-6


def test_move_takes_distance_over_speed(zenoh_hub: str) -> None:
    with RobotIoUnderTest(zenoh_hub, "--scenario", "paper_fig10") as rio:
        goal = (START[0] + 1.5, START[1])
        cid = rio.command("move", path_x_m=[goal[0]], path_y_m=[goal[1]])
        done = rio.wait_done(cid)
        assert done.state == 2, done.reason
        assert done.duration_s == pytest.approx(1.5 / V, abs=1e-6)
        assert (done.pose_x_m, done.pose_y_m) == pytest.approx(goal, abs=1e-9)
        states = [s.state for s in rio.statuses(cid)]
        assert states == [0, 1, 2]  # accepted, running, done
        scans = rio.received["/scan"]
        assert len(scans) >= int(1.5 / V * SCENARIO.sensors.lrf.rate_hz)  # LRF ran while walking
        assert stamps.to_ns(done.last_sensor_stamp) == stamps.to_ns(scans[-1].msg.header.stamp)
        assert stamps.to_ns(done.last_scan_stamp) == stamps.to_ns(scans[-1].msg.header.stamp)
        images = rio.received["/camera/image_raw"]
        assert images and stamps.to_ns(done.last_image_stamp) == stamps.to_ns(
            images[-1].msg.header.stamp)


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        ({"action": "move", "path_x_m": [float("nan")], "path_y_m": [1.0]}, "not finite"),
        ({"action": "move", "path_x_m": [20.0], "path_y_m": [2.0]}, "outside the room"),
        ({"action": "move", "path_x_m": [1.0, 2.0], "path_y_m": [2.75]}, "malformed"),
        ({"action": "move", "path_x_m": [], "path_y_m": []}, "empty"),
        ({"action": "fly"}, "unknown action"),
        ({"action": "look_around", "pan_rad": [float("inf")]}, "pan_rad"),
    ],
)
def test_bad_commands_fail_without_motion(zenoh_hub: str, fields: dict, reason: str) -> None:
    with RobotIoUnderTest(zenoh_hub, "--scenario", "paper_fig10") as rio:
        action = fields.pop("action")
        cid = rio.command(action, **fields)
        status = rio.wait_done(cid)
        assert status.state == 3 and reason in status.reason
        assert not rio.received["/scan"]  # nothing moved, nothing sensed
        ok = rio.wait_done(rio.command("observe"))  # and the service keeps serving
        assert ok.state == 2 and _at_start(ok)


def test_path_through_a_wall_is_refused(zenoh_hub: str) -> None:
    wall = SCENARIO.walls[0]  # the partition
    mid = ((wall.from_m[0] + wall.to_m[0]) / 2, (wall.from_m[1] + wall.to_m[1]) / 2)
    beyond = (2 * mid[0] - START[0], 2 * mid[1] - START[1])
    with RobotIoUnderTest(zenoh_hub, "--scenario", "paper_fig10") as rio:
        cid = rio.command("move", path_x_m=[START[0], beyond[0]], path_y_m=[START[1], beyond[1]])
        status = rio.wait_done(cid)
        assert status.state == 3, status.reason
        assert _at_start(status)


def test_busy_and_stop(zenoh_hub: str) -> None:
    with RobotIoUnderTest(zenoh_hub, "--scenario", "paper_fig10") as rio:
        legs = [(START[0] + 4.0, START[1]), START] * 5  # 40 m: far longer than the stop takes
        walk_s = 4.0 * len(legs) / V
        long_move = rio.command("move", path_x_m=[x for x, _ in legs],
                                path_y_m=[y for _, y in legs])
        busy = rio.command("observe")
        stop = rio.command("stop")
        moved = rio.wait_done(long_move)
        assert rio.wait_done(busy).reason.startswith("busy")
        assert rio.wait_done(stop).state == 2
        assert moved.state == 3 and "stopped by command" in moved.reason
        assert moved.duration_s < walk_s / 2  # halted early in the walk


def test_watchdog_halts_a_robot_left_alone(zenoh_hub: str) -> None:
    args = ("--scenario", "paper_fig10", "--watchdog-s", "0.3", "--hold-s", "0")
    with RobotIoUnderTest(zenoh_hub, *args, heartbeat=False) as rio:
        # 4 m out and back five times: 40 m, far more sim time than robot_io simulates in
        # the watchdog's 0.3 s of wall time on any machine (it ran 6 s of sim in 0.3 s here)
        far = (START[0] + 4.0, START[1])
        legs = [far, START] * 5
        walk_s = 4.0 * len(legs) / V  # without the turns in place at the waypoints
        verdict = rio.wait_done(rio.command("move", path_x_m=[x for x, _ in legs],
                                            path_y_m=[y for _, y in legs]))
        assert verdict.state == 3 and "watchdog" in verdict.reason
        assert verdict.duration_s < walk_s / 2  # halted early in the walk
        assert rio.wait_done(rio.command("observe")).state == 2  # a new command is served


def test_lockstep_holds_the_robot_while_the_commander_is_away(zenoh_hub: str) -> None:
    """A silent commander (a planner being restarted) holds the simulated robot, clock
    stopped; when its heartbeats are back the move ends as it would have: same sim time."""
    args = ("--scenario", "paper_fig10", "--watchdog-s", "0.3", "--hold-s", "30",
            "--camera-walking-hz", "5")  # 32 frames rendered on the way: seconds of wall time
    with RobotIoUnderTest(zenoh_hub, *args) as rio:
        far = (START[0] + 4.0, START[1])
        rio.silent = True
        cid = rio.command("move", path_x_m=[far[0]], path_y_m=[far[1]])
        time.sleep(2.0)  # watchdog 0.3 s: held for most of this
        clock_then = len(rio.received["/clock"])
        time.sleep(0.5)
        assert len(rio.received["/clock"]) == clock_then  # the clock stands still
        assert not [s for s in rio.statuses(cid) if s.state in (2, 3)]
        rio.silent = False
        done = rio.wait_done(cid)
        assert done.state == 2, done.reason
        assert done.duration_s == pytest.approx(4.0 / V, abs=1e-6)
        assert (done.pose_x_m, done.pose_y_m) == pytest.approx(far, abs=1e-9)


def _run_script(endpoint: str) -> dict[str, list[bytes]]:
    with RobotIoUnderTest(endpoint, "--scenario", "paper_fig10", "--seed", "3") as rio:
        for path in ([(2.0, 2.75)], [(2.0, 3.5), (3.0, 3.5)]):
            xs, ys = zip(*path, strict=True)
            assert rio.wait_done(rio.command("move", path_x_m=xs, path_y_m=ys)).state == 2
        assert rio.wait_done(rio.command("look_around", pan_rad=[-1.0, 1.0])).state == 2
        return {
            t.name: rio.payloads(t)
            for t in (
                schema.SCAN,
                schema.IMAGE,
                schema.DEPTH,
                schema.TF,
                schema.ODOM,
                schema.ROBOT_STATUS,
            )
        }


def test_two_lockstep_runs_publish_identical_messages(zenoh_hub: str) -> None:
    first = _run_script(zenoh_hub)
    second = _run_script(zenoh_hub)
    for name, payloads in first.items():
        assert payloads, name
        assert payloads == second[name], f"{name} differs between runs"


def test_realtime_clock_follows_wall_time(zenoh_hub: str) -> None:
    import time

    args = ("--scenario", "paper_fig10", "--clock", "realtime", "--rate", "4")
    with RobotIoUnderTest(zenoh_hub, *args) as rio:
        t0 = time.monotonic()
        done = rio.wait_done(rio.command("move", path_x_m=[START[0] + 3.0], path_y_m=[START[1]]))
        wall_s = time.monotonic() - t0
        assert done.state == 2 and done.duration_s == pytest.approx(3.0 / V)
        # paced: not faster than 4x real time (less the idle catch-up of a few tenths of s)
        assert wall_s >= done.duration_s / 4 - 0.5
        clocks = [stamps.to_ns(r.msg.clock) for r in rio.received["/clock"]]
        assert clocks == sorted(clocks) and clocks[-1] >= stamps.seconds_to_ns(3.0 / V)
