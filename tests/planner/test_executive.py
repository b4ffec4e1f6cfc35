"""The planner's executive as a message handler: the mission protocol and its bad inputs.

Fed hand-made messages over the ground-truth map of paper_fig10: the initial look-around,
a plan once the state is consistent, a failed action retried and then dropped, unreachable
groups dropped with a reason, late inputs waited for, the trip home and the summary.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from services.bus import codec, schema, stamps
from services.bus.zenoh_bus import Meta, Received
from services.planner.executive import MAX_FAILURES
from services.planner.node import build_handler
from sim.scenario import load_scenario
from sim.world import World

SCENARIO = load_scenario("paper_fig10")
S = 10**9


@pytest.fixture(scope="module")
def grid_msg():
    with World(SCENARIO, texture_px=32) as world:
        gt = world.ground_truth_occupancy(0.05)
    data = np.where(gt.data < 0, 100, gt.data).astype(np.int8)  # outside the room: walls
    info = codec.make("nav_msgs/msg/MapMetaData", resolution=0.05, width=data.shape[1],
                      height=data.shape[0], origin=codec.make(
                          "geometry_msgs/msg/Pose", position=codec.make(
                              "geometry_msgs/msg/Point", x=gt.origin_m[0], y=gt.origin_m[1]),
                          orientation=codec.make("geometry_msgs/msg/Quaternion", w=1.0)))
    return codec.make(schema.MAP.type, info=info, data=data.ravel())


def rx(topic: schema.Topic, msg) -> Received:
    return Received(topic, msg, Meta(topic.name, "", 0, 0))


def status(cid: int, state: int, t_ns: int, xy, reason: str = "", duration_s: float = 1.0):
    return rx(schema.ROBOT_STATUS, codec.make(
        schema.ROBOT_STATUS.type, header=stamps.header(t_ns), command_id=cid, state=state,
        reason=reason, last_sensor_stamp=stamps.from_ns(t_ns), duration_s=duration_s,
        pose_x_m=xy[0], pose_y_m=xy[1]))


def point(x: float, y: float, z: float = 0.0):
    return codec.make("geometry_msgs/msg/Point", x=x, y=y, z=z)


def regions(t_ns: int, entries=((6.5, 3.8),), area_m2: float = 6.7):
    region = codec.make("eis_msgs/msg/Region", id=1, area_m2=area_m2, centroid=point(5.5, 4.4),
                        entry_points=[point(*e) for e in entries or ()])
    return rx(schema.REGIONS, codec.make(
        schema.REGIONS.type, last_scan_stamp=stamps.from_ns(t_ns), unknown_area_m2=area_m2,
        regions=[region] if entries is not None else []))


def candidates(t_ns: int, states=None, positions=None):
    positions = positions or {"A-1": (3.9, 0.7), "C-1": (4.8, 0.8), "B-1": (2.8, 4.9)}
    states = states or {}
    cands = [codec.make("eis_msgs/msg/Candidate", id=cid, class_name=cid[0],
                        position=point(x, y, 0.9), state=states.get(cid, 0),
                        orientation_belief=np.full(8, 1 / 8))
             for cid, (x, y) in positions.items()]
    return rx(schema.CANDIDATES, codec.make(
        schema.CANDIDATES.type, last_image_stamp=stamps.from_ns(t_ns), candidates=cands))


def grid_at(grid_msg, t_ns: int):
    msg = codec.decode(codec.encode(grid_msg), schema.MAP.type)
    msg.info.map_load_time = stamps.from_ns(t_ns)
    return rx(schema.MAP, msg)


def commands(outputs) -> list:
    return [o.msg for o in outputs if o.topic is schema.ROBOT_COMMAND]


def consistent(ex, grid_msg, t_ns: int, **kw) -> list:
    outs = list(ex.handle(grid_at(grid_msg, t_ns)))
    outs += ex.handle(regions(t_ns, **kw.get("regions", {})))
    outs += ex.handle(candidates(t_ns, **kw.get("candidates", {})))
    return outs


START = SCENARIO.robot.start_m


def test_look_around_then_plan_once_consistent(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    first = commands(ex.start())
    assert [c.action for c in first] == ["look_around"] and len(first[0].pan_rad) >= 3
    assert not ex.handle(status(1, 2, 5 * S, START))  # done, but nothing consistent yet
    outs = list(ex.handle(grid_at(grid_msg, 5 * S)))
    outs += ex.handle(regions(5 * S))
    assert not outs  # still waiting for the candidates
    outs = ex.handle(candidates(4 * S))  # older than the action: not consistent
    assert not outs
    outs = ex.handle(candidates(5 * S))
    plans = [o.msg for o in outs if o.topic is schema.PLAN]
    assert len(plans) == 1 and plans[0].groups
    values = sorted(g.value for g in plans[0].groups)
    assert values[:2] == [50.0, 110.0]  # B; A & C (Table III)
    cmd = commands(outs)[0]
    assert cmd.action == "move" and cmd.planning_charge_s > 0
    assert len(cmd.path_x_m) == len(cmd.path_y_m) >= 1


def test_failed_action_retried_then_group_dropped(grid_msg) -> None:
    """Every move refused: each refusal is planned around (no retry walks the refused
    segment again), and a group is dropped after MAX_FAILURES of its moves failed."""
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    outs = consistent(ex, grid_msg, 5 * S)
    first = commands(outs)[0]
    group = ex.in_flight.group_id
    t, sent = 6 * S, {}
    for _ in range(4 * MAX_FAILURES):
        if ex.in_flight is None or ex.in_flight.group_id == "home":
            break
        step = ex.in_flight
        path = tuple(zip(step.fields["path_x_m"], step.fields["path_y_m"], strict=True))
        assert path not in sent.get(step.group_id, []), "a refused path was sent again"
        sent.setdefault(step.group_id, []).append(path)
        outs = list(ex.handle(status(ex.in_flight_id, 3, t, START, reason="blocked")))
        outs += consistent(ex, grid_msg, t)
        t += S
    dropped = [g for g, n in ex.failures.items() if n == MAX_FAILURES]
    assert dropped and max(ex.failures.values()) == MAX_FAILURES
    for g in dropped:
        assert set(g.split(":", 1)[1].split("+")) <= ex.excluded
        assert all(g not in p["groups"] for p in ex.plans[-1:])
    assert group in sent and first.command_id < ex.next_id - 1


def test_unreachable_region_and_viewpoints_are_dropped(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    # the region's only entry point lies outside the room; B lies inside a wall
    outs = consistent(ex, grid_msg, 5 * S, regions={"entries": ((20.0, 20.0),)},
                      candidates={"positions": {"A-1": (3.9, 0.7), "C-1": (4.8, 0.8),
                                                "B-1": (-3.0, -3.0)}})
    plan = [o.msg for o in outs if o.topic is schema.PLAN][0]
    ids = [g.id for g in plan.groups]
    assert not any(i.startswith("region:") for i in ids)
    assert not any("B-1" in i for i in ids)
    assert ex.plans[0]["group_values"]  # planned with what remained


def test_late_inputs_are_waited_for_and_logged(grid_msg, caplog) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    ex.handle(grid_at(grid_msg, 5 * S))
    ex.handle(regions(5 * S))
    beats = [c for c in commands(ex.tick(0.0))]
    assert not beats  # no action in flight: no heartbeat
    ex.tick(1.0)
    with caplog.at_level("WARNING"):
        ex.tick(20.0)
    assert "still waiting" in caplog.text
    assert commands(ex.handle(candidates(5 * S)))  # once they arrive, it plans


def test_heartbeats_while_acting_and_summary_at_home(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "hard", "--t-limit", "1"])
    ex.start()
    assert [c.action for c in commands(ex.tick(0.5))] == ["heartbeat"]
    ex.handle(status(1, 2, 5 * S, START))
    # a deadline already past: what is left would end too late; the robot is home: summary
    outs = consistent(ex, grid_msg, 5 * S, candidates={"states": {"A-1": 1}})
    summaries = [o.msg for o in outs if o.topic is schema.SUMMARY]
    assert len(summaries) == 1
    doc = json.loads(summaries[0].json)
    assert doc["stop_reason"] == ("deadline: obj:B-1, obj:C-1, region:R1 would not end "
                                  "before t_limit")
    assert [v["class"] for v in doc["verified"]] == ["A"]
    assert sorted(c["class"] for c in doc["candidates"]) == ["B", "C"]
    assert doc["plans"] and math.isclose(doc["total_time_s"], 0.0)
    assert ex.finished and not ex.handle(status(9, 2, 6 * S, START))


# A and C verified, no B seen yet: nothing to verify, and both expected Bs (Table I) may be
# in the unknown region, so its t_obs (eq. (3)) leaves time for a second look
NO_OPEN_CANDIDATES = {"states": {"A-1": 1, "C-1": 1},
                      "positions": {"A-1": (3.9, 0.7), "C-1": (4.8, 0.8)}}


def _to_region_observation(ex, grid_msg, entries):
    """Run the executive until it has observed the region once; returns the next time."""
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    outs = consistent(ex, grid_msg, 5 * S, regions={"entries": entries},
                      candidates=NO_OPEN_CANDIDATES)
    move = commands(outs)[0]
    assert move.action == "move" and ex.in_flight.group_id.startswith("region:")
    at = (move.path_x_m[-1], move.path_y_m[-1])
    outs = list(ex.handle(status(ex.in_flight_id, 2, 6 * S, at)))
    outs += consistent(ex, grid_msg, 6 * S, regions={"entries": entries},
                       candidates=NO_OPEN_CANDIDATES)
    observe = commands(outs)[0]
    assert observe.action == "observe"
    return at


def test_a_region_is_observed_again_until_mapped(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    first_entry = (6.5, 3.0)
    at = _to_region_observation(ex, grid_msg, (first_entry,))
    assert math.dist(at, first_entry) < 0.1
    plans_before = len(ex.plans)
    # still unknown, now seen from another entry point: look again, without re-planning
    outs = list(ex.handle(status(ex.in_flight_id, 2, 7 * S, at)))
    outs += consistent(ex, grid_msg, 7 * S, regions={"entries": ((6.5, 4.0),), "area_m2": 3.0},
                       candidates=NO_OPEN_CANDIDATES)
    assert len(ex.plans) == plans_before
    follow = commands(outs)[0]
    assert follow.action == "move" and math.dist(
        (follow.path_x_m[-1], follow.path_y_m[-1]), (6.5, 4.0)) < 0.1
    assert [s.action for s in ex.queue] == ["observe"]
    # once the region is gone from the map, the executive plans again (and goes home)
    at2 = (follow.path_x_m[-1], follow.path_y_m[-1])
    ex.handle(status(ex.in_flight_id, 2, 8 * S, at2))
    consistent(ex, grid_msg, 8 * S, regions={"entries": ((6.5, 4.0),), "area_m2": 3.0},
               candidates=NO_OPEN_CANDIDATES)
    outs = list(ex.handle(status(ex.in_flight_id, 2, 9 * S, at2)))
    outs += consistent(ex, grid_msg, 9 * S, regions={"entries": None},
                       candidates=NO_OPEN_CANDIDATES)
    assert len(ex.plans) == plans_before + 1
    assert [c.action for c in commands(outs)] == ["move"] and ex.finishing


def test_a_region_is_observed_again_from_an_entry_that_sees_its_centre(grid_msg) -> None:
    """The closet's south-east entry sees only its east wall (W3): the executive walks on to
    the one at its doorway, which has the region's centre (5.5, 4.4) in view."""
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    at = _to_region_observation(ex, grid_msg, ((6.5, 3.0),))
    behind_wall, at_door = (6.5, 3.6), (6.5, 4.9)
    assert ex.world.centre_in_view([behind_wall, at_door], (5.5, 4.4)) == (False, True)
    outs = list(ex.handle(status(ex.in_flight_id, 2, 7 * S, at)))
    outs += consistent(ex, grid_msg, 7 * S, regions={"entries": (behind_wall, at_door),
                                                    "area_m2": 3.0},
                       candidates=NO_OPEN_CANDIDATES)
    follow = commands(outs)[0]
    assert follow.action == "move"
    assert math.dist((follow.path_x_m[-1], follow.path_y_m[-1]), at_door) < 0.1


def test_a_refused_entry_point_is_not_used_again(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    entries = ((6.5, 3.0), (6.6, 4.2))
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    outs = consistent(ex, grid_msg, 5 * S, regions={"entries": entries},
                      candidates=NO_OPEN_CANDIDATES)
    first = commands(outs)[0]
    first_target = (first.path_x_m[-1], first.path_y_m[-1])
    outs = list(ex.handle(status(ex.in_flight_id, 3, 6 * S, START, reason="refused")))
    outs += consistent(ex, grid_msg, 6 * S, regions={"entries": entries},
                       candidates=NO_OPEN_CANDIDATES)
    second = commands(outs)[0]
    assert second.action == "move"
    second_target = (second.path_x_m[-1], second.path_y_m[-1])
    assert math.dist(first_target, second_target) > 0.5  # the other entry point


def test_found_objects_count_candidates_and_verified_not_rejected() -> None:
    """What eq. (9) no longer expects in the unknown regions (world_model.found_by_class)."""
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.handle(candidates(1 * S, states={"A-1": 1, "C-1": 2}))  # A verified, C rejected
    assert ex.world.found_by_class() == {"A": 1, "B": 1, "C": 0}


def estop(engaged: bool):
    return rx(schema.ESTOP, codec.make(schema.ESTOP.type, data=engaged))


def test_an_estop_pauses_without_failures_and_release_resumes(grid_msg) -> None:
    """The operator's e-stop fails the running action; that counts against no group, nothing
    is sent while it is held, and on release the planner plans again from where it is."""
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    consistent(ex, grid_msg, 5 * S)
    for t in (6, 8, 10):  # three e-stops in a row: more than MAX_FAILURES failures
        assert not ex.handle(estop(True))
        outs = list(ex.handle(status(ex.in_flight_id, 3, t * S, START, reason="e-stop engaged")))
        outs += consistent(ex, grid_msg, t * S)
        assert not commands(outs) and ex.in_flight is None  # paused
        assert not ex.tick(1.0) and not ex.tick(50.0)  # held, not yet timed out
        outs = list(ex.handle(estop(False)))
        assert commands(outs), "no command after the release"
        plans = [o.msg for o in outs if o.topic is schema.PLAN]
        # planned again at the release, from where the robot stands (the learned leg price
        # may reorder equally valued groups), and the first planned group is the one sent
        assert plans and plans[-1].groups[0].id == ex.in_flight.group_id
    assert not ex.failures and not ex.excluded


def test_an_estop_held_too_long_ends_the_mission_stopped(grid_msg) -> None:
    from services.planner.executive import ESTOP_TIMEOUT_S

    ex = build_handler(["--scenario", "paper_fig10", "--loss", "hard"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    consistent(ex, grid_msg, 5 * S)
    ex.handle(estop(True))
    ex.handle(status(ex.in_flight_id, 3, 6 * S, START, reason="e-stop engaged"))
    consistent(ex, grid_msg, 6 * S)
    assert not ex.tick(100.0)
    outs = ex.tick(100.0 + ESTOP_TIMEOUT_S)
    summaries = [o.msg for o in outs if o.topic is schema.SUMMARY]
    assert len(summaries) == 1 and json.loads(summaries[0].json)["stop_reason"] == "e-stop"
    assert ex.finished and not commands(outs)
