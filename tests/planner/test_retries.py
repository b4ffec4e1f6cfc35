"""What the planner does after the robot or the camera said no, and in which order it collects.

- A verification that failed from a view is not planned from the same view again (the image
  would be the same): a viewpoint within 10 deg and 15 % of the distance of a failed view has
  P = 0 for that candidate.
- Paths stay inside the room prior's outline (the robot refuses poses outside it) although the
  LRF maps free floor through the doorway.
- A refused move is planned around: no path or viewpoint uses the cells within the robot's
  refuse radius of the segment it refused.
- Under a deadline the chosen groups are collected in the order that secures value earliest
  (same set, same U: it still ends before t_limit); no deadline: the minimum-time order.
- The learned time margin also feeds the soft loss.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from services.bus import codec, schema
from services.perception.core.appearance import AppearanceModel
from services.planner.core import OrderProblem, loss_l1, loss_l2, loss_l3
from services.planner.core.recognition import same_view_mask
from services.planner.core.search import early_value_order, exact_dp
from services.planner.node import build_handler
from services.planner.world_model import WorldModel
from tests.planner.test_executive import (
    START,
    S,
    commands,
    consistent,
    status,
)
from tests.planner.test_executive import grid_msg as grid_msg  # noqa: F401 (fixture)

from .helpers import random_order_problem


def test_same_view_is_within_ten_degrees_and_fifteen_percent() -> None:
    obj = np.array([0.0, 0.0])
    failed = [(2.0, 0.0)]
    ang = math.radians(9.0)
    vps = np.array([[2.0, 0.0], [2.25, 0.0], [1.75, 0.0], [2 * math.cos(ang), 2 * math.sin(ang)],
                    [2.4, 0.0], [1.5, 0.0], [2 * math.cos(0.3), 2 * math.sin(0.3)], [-2.0, 0.0]])
    assert same_view_mask(vps, obj, failed).tolist() == [True, True, True, True,
                                                         False, False, False, False]
    assert not same_view_mask(vps, obj, []).any()


def _verify_cycle(ex, grid_msg, t_s: int, cands: dict) -> tuple:
    """Walk the in-flight move to its end, run the verify, and plan again; returns (the
    viewpoint verified from, the verify command, the outputs of the next plan)."""
    move = ex.in_flight
    assert move.action == "move"
    end = (move.fields["path_x_m"][-1], move.fields["path_y_m"][-1])
    outs = list(ex.handle(status(ex.in_flight_id, 2, t_s * S, end)))
    outs += consistent(ex, grid_msg, t_s * S, regions={"entries": None}, candidates=cands)
    verify = commands(outs)[0]
    assert verify.action == "verify"
    outs = list(ex.handle(status(ex.in_flight_id, 2, (t_s + 2) * S, end)))
    outs += consistent(ex, grid_msg, (t_s + 2) * S, regions={"entries": None}, candidates=cands)
    return end, verify, outs


def test_a_failed_verification_view_is_not_planned_again(grid_msg) -> None:
    cands = {"positions": {"B-1": (2.8, 4.9)}}
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    consistent(ex, grid_msg, 5 * S, regions={"entries": None}, candidates=cands)
    views = []
    t_s = 6
    for _ in range(3):  # B stays a candidate after every verification
        end, verify, outs = _verify_cycle(ex, grid_msg, t_s, cands)
        assert verify.target_id == "B-1"
        views.append(end)
        t_s += 4
        nxt = commands(outs)[0]
        assert nxt.action == "move" and len(nxt.path_x_m)
        new_vp = np.array([[nxt.path_x_m[-1], nxt.path_y_m[-1]]])
        assert not same_view_mask(new_vp, np.array([2.8, 4.9]), views)[0], views
    assert ex.failed_views["B-1"] == views


def _room_map(outside_free: bool) -> tuple:
    """A 4 x 4 m room (outline 0.5..4.5) on a 5 x 5 m grid, its left wall open 1.5..3.5 (a
    wide doorway), a partition from the left wall to x = 2.5 at y 2.4..2.6; the grid outside
    the walls free (what the LRF maps through a doorway) or unknown."""
    res, n = 0.05, 100
    xs = (np.arange(n) + 0.5) * res
    gx, gy = np.meshgrid(xs, xs)
    data = np.full((n, n), 0 if outside_free else -1, dtype=np.int8)
    inside = (gx > 0.5) & (gx < 4.5) & (gy > 0.5) & (gy < 4.5)
    data[inside] = 0
    wall = ((np.abs(gx - 0.45) < 0.05) | (np.abs(gx - 4.55) < 0.05)) & (gy > 0.4) & (gy < 4.6)
    wall |= ((np.abs(gy - 0.45) < 0.05) | (np.abs(gy - 4.55) < 0.05)) & (gx > 0.4) & (gx < 4.6)
    wall &= ~((np.abs(gx - 0.45) < 0.05) & (gy > 1.5) & (gy < 3.5))
    wall |= (gx > 0.5) & (gx < 2.5) & (gy > 2.4) & (gy < 2.6)
    data[wall] = 100
    info = codec.make("nav_msgs/msg/MapMetaData", resolution=res, width=n, height=n,
                      origin=codec.make("geometry_msgs/msg/Pose",
                                        position=codec.make("geometry_msgs/msg/Point"),
                                        orientation=codec.make("geometry_msgs/msg/Quaternion",
                                                               w=1.0)))
    return codec.make(schema.MAP.type, info=info, data=data.ravel())


OUTLINE = ((0.5, 0.5), (4.5, 0.5), (4.5, 4.5), (0.5, 4.5))


def _world(outline) -> WorldModel:
    world = WorldModel(0.3, 1.4, {}, AppearanceModel.load(), room_outline_m=outline,
                       refuse_radius_m=0.2)
    world.update("/map", _room_map(outside_free=True))
    return world


def test_paths_stay_inside_the_room_outline() -> None:
    a, b = (1.0, 2.0), (1.0, 3.0)
    through_door = _world(())
    path = through_door.walk_path(a, b)
    assert path is not None and np.min(path[:, 0]) < 0.5  # without the prior: out and back in
    world = _world(OUTLINE)
    path = world.walk_path(a, b)
    assert path is not None
    seq = np.vstack([np.asarray([a]), path])
    samples = np.concatenate([np.linspace(p, q, 20)
                              for p, q in zip(seq[:-1], seq[1:], strict=True)])
    assert np.all((samples > 0.5) & (samples < 4.5)), path  # around the partition's end
    assert np.max(path[:, 0]) > 2.5


def _clearance_m(world: WorldModel, start, path: np.ndarray) -> float:
    """The smallest distance from the walked segments to an occupied cell centre."""
    occ = world.field().map
    iy, ix = np.nonzero(occ.data >= 50)
    cells = occ.geometry.cell_centres(ix, iy)
    seq = np.vstack([np.asarray([start]), path])
    samples = np.concatenate([np.linspace(p, q, 40)
                              for p, q in zip(seq[:-1], seq[1:], strict=True)])
    return float(np.min(np.linalg.norm(samples[:, None] - cells[None], axis=-1)))


def _distance_to_segment_m(samples: np.ndarray, a, b) -> np.ndarray:
    a_, b_ = np.asarray(a, float), np.asarray(b, float)
    t = np.clip(((samples - a_) @ (b_ - a_)) / float((b_ - a_) @ (b_ - a_)), 0.0, 1.0)
    return np.linalg.norm(samples - (a_ + t[:, None] * (b_ - a_)), axis=1)


def test_a_refused_segment_is_walked_around() -> None:
    world = _world(OUTLINE)
    a, b = (1.5, 2.0), (1.5, 3.0)  # around the partition's end at x = 2.5
    first = world.walk_path(a, b)
    seq = np.vstack([np.asarray([a]), first])
    k = int(np.argmax(seq[1:, 0]))  # the leg that rounds the partition's end
    refused = (tuple(seq[k]), tuple(seq[k + 1]))
    world.refuse(*refused, robot_xy=a)
    again = world.walk_path(a, b)
    assert again is not None
    seq = np.vstack([np.asarray([a]), again])
    samples = np.concatenate([np.linspace(p, q, 40)
                              for p, q in zip(seq[:-1], seq[1:], strict=True)])
    far = _distance_to_segment_m(samples, *refused) > world.refuse_radius_m - 0.05
    near_start = np.linalg.norm(samples - np.asarray(a), axis=1) < 0.1
    assert np.all(far | near_start)


def test_the_executive_plans_around_a_refused_waypoint(grid_msg) -> None:
    ex = build_handler(["--scenario", "paper_fig10", "--loss", "none"])
    ex.start()
    ex.handle(status(1, 2, 5 * S, START))
    consistent(ex, grid_msg, 5 * S)
    move = ex.in_flight
    path = np.column_stack([move.fields["path_x_m"], move.fields["path_y_m"]])
    k = len(path) - 1
    reason = f"segment to waypoint {k} {path[k].round(3).tolist()} passes 0.15 m from x"
    outs = list(ex.handle(status(ex.in_flight_id, 3, 6 * S, START, reason=reason)))
    outs += consistent(ex, grid_msg, 6 * S)
    nxt = commands(outs)[0]
    assert nxt.action == "move" and len(nxt.path_x_m)
    a = START if k == 0 else path[k - 1]
    assert ex.world.refused_m[0][:2] == (tuple(map(float, a)), tuple(map(float, path[k])))
    end = np.array([[nxt.path_x_m[-1], nxt.path_y_m[-1]]])
    assert _distance_to_segment_m(end, a, path[k])[0] > ex.world.refuse_radius_m - 0.05


def _brute_early(problem: OrderProblem, res) -> list[int]:
    """early_value_order by its definition, over every order of the chosen set."""
    slack = problem.loss.t_limit_s - problem.elapsed_s - res.time_s
    cap = res.time_s + slack
    best = None
    for perm in itertools.permutations(res.sequence):
        t, weighted = problem.t_from_start_s[perm[0]] + problem.t_obs_s[perm[0]], 0.0
        weighted += problem.values[perm[0]] * t
        for a, b in zip(perm[:-1], perm[1:], strict=True):
            t += problem.t_between_s[a, b] + problem.t_obs_s[b]
            weighted += problem.values[b] * t
        total = t + problem.t_to_goal_s[perm[-1]]
        if total < cap and (best is None or (weighted, total) < best[:2]):
            best = (weighted, total, list(perm))
    return best[2]


@pytest.mark.parametrize("seed", range(12))
def test_early_value_order_against_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    loss = loss_l3(300.0) if seed % 2 else loss_l2(300.0, 0.05)
    problem = random_order_problem(6, rng, loss)
    res = exact_dp(problem)
    out = early_value_order(problem, res)
    assert sorted(out.sequence) == sorted(res.sequence)
    assert out.utility == pytest.approx(res.utility)
    if len(res.sequence) >= 2:
        assert out.sequence == _brute_early(problem, res)
        assert problem.elapsed_s + out.time_s <= 300.0


def test_a_sure_candidate_goes_before_a_region_under_a_deadline() -> None:
    # the region (value 40) lies by the start, the candidate (value 100) by the goal: the
    # minimum-time tour maps the region first and verifies the candidate last; under the
    # deadline, with slack to spare, the candidate is taken first
    values = np.array([100.0, 40.0])
    t_obs = np.array([2.0, 10.0])
    t_from_start = np.array([10.0, 2.0])
    t_to_goal = np.array([2.0, 10.0])
    between = np.array([[0.0, 9.0], [9.0, 0.0]])

    def problem(loss) -> OrderProblem:
        return OrderProblem(values, t_obs, t_from_start, t_to_goal, between, 3.0, 5.0, loss)

    for loss, first in ((loss_l1(), 1), (loss_l2(80.0, 0.1), 0), (loss_l3(80.0), 0)):
        res = exact_dp(problem(loss))
        assert res.sequence == [1, 0] and res.time_s == pytest.approx(25.0)
        out = early_value_order(problem(loss), res)
        assert out.sequence[0] == first, loss
        assert out.utility == pytest.approx(res.utility)
    # only 15 s of slack: the candidate-first tour (41 s) would end past t_limit
    res = exact_dp(problem(loss_l3(45.0)))
    assert early_value_order(problem(loss_l3(45.0)), res).sequence == res.sequence


def test_the_learned_margin_feeds_the_soft_loss(grid_msg) -> None:
    ratios = {}
    for loss in ("soft", "none"):
        ex = build_handler(["--scenario", "paper_fig10", "--loss", loss])
        ex.start()
        ex.handle(status(1, 2, 5 * S, START))
        consistent(ex, grid_msg, 5 * S)
        step = ex.in_flight
        assert step.action == "move" and math.isfinite(step.estimate_s)
        end = (step.fields["path_x_m"][-1], step.fields["path_y_m"][-1])
        took_s = 2.0 * step.estimate_s + step.charge_s  # twice the declared model's time
        ex.handle(status(ex.in_flight_id, 2, 20 * S, end, duration_s=took_s))
        ratios[loss] = ex._scale()
    assert ratios == {"soft": pytest.approx(2.0), "none": 1.0}
