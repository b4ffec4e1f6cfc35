"""Orientation belief on simulator renders: three views at <= 2 m put >= 0.8 of the belief
on the true 45-degree bin (paper Fig. 4), for every class, in >= 90% of seeded trials."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.perception.core.boxgeom import bin_of_yaw

from .sim_helpers import SimRig


@pytest.fixture(scope="module")
def rig():
    r = SimRig("paper_fig10")
    yield r
    r.close()


@pytest.fixture(scope="module")
def core(rig):
    return rig.new_core()


def _clear_views(rig, obj, rng, n, r_lo=1.0, r_hi=2.0):
    """n viewpoints around obj, inside the room (0.35 m from walls, outside the closet),
    whose line of sight passes no other box closer than 0.4 m."""
    from sim.geometry import point_in_polygon, point_segment_distance_m

    outline = rig.scenario.room.outline_m
    others = [o for o in rig.world.object_poses() if o.id != obj.id]
    c = np.asarray(obj.center_m[:2])
    out = []
    while len(out) < n:
        a, r = rng.uniform(0, 2 * math.pi), rng.uniform(r_lo, r_hi)
        xy = c + r * np.array([math.cos(a), math.sin(a)])
        if not point_in_polygon(tuple(xy), outline):
            continue
        if min(xy[0], xy[1], 7.0 - xy[0], 5.5 - xy[1]) < 0.35:
            continue
        if 4.0 < xy[0] < 6.0 and xy[1] > 3.0:  # the closet
            continue
        if any(point_segment_distance_m(o.center_m[:2], tuple(xy), tuple(c)) < 0.4
               for o in others):
            continue
        if out and min(abs(math.remainder(a - b, 2 * math.pi)) for b, _ in out) < 0.35:
            continue  # views at least 20 deg apart
        out.append((a, xy))
    return [xy for _, xy in out]


def run_trials(rig, core, n_trials: int, seed: int) -> dict[str, list[float]]:
    """Belief mass on the true bin after three views, per class, over seeded trials."""
    rng = np.random.default_rng(seed)
    result: dict[str, list[float]] = {}
    for obj in rig.world.object_poses():
        masses = []
        for _ in range(n_trials):
            yaw = float(rng.uniform(-math.pi, math.pi))
            rig.set_yaw(obj.body_id, obj.center_m, yaw)
            core.reset()
            for k, xy in enumerate(_clear_views(rig, obj, rng, 3)):
                rig.look_at(core, xy, np.asarray(obj.center_m[:2]), float(k), rng)
            tr = [t for t in core.candidates() if t.class_name == obj.class_name
                  and np.linalg.norm(t.position_m[:2] - np.asarray(obj.center_m[:2])) < 0.3]
            masses.append(float(tr[0].belief[int(bin_of_yaw(yaw))]) if len(tr) == 1 else 0.0)
        rig.set_yaw(obj.body_id, obj.center_m, obj.yaw_rad)
        result[obj.class_name] = masses
    return result


def test_orientation_converges_fast_variant(rig, core):
    res = run_trials(rig, core, n_trials=1, seed=30)
    for name, masses in res.items():
        assert masses[0] >= 0.8, (name, masses)


@pytest.mark.slow  # CI's 20-minute budget: run with -m slow
def test_orientation_converges_in_90_percent_of_trials(rig, core):
    res = run_trials(rig, core, n_trials=12, seed=31)
    for name, masses in res.items():
        rate = np.mean(np.asarray(masses) >= 0.8)
        print(f"\n  class {name}: belief >= 0.8 on the true bin in {rate:.0%} of trials "
              f"(masses {np.round(masses, 2).tolist()})")
        assert rate >= 0.9, (name, masses)
