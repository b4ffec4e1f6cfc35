"""Random rooms: valid, deterministic, buildable, objects clear of walls, start free."""

from __future__ import annotations

import numpy as np
import pytest

from sim import geometry as geo
from sim.random_room import approach_problems, free_space, random_scenario
from sim.robot import SimRobot
from sim.world import World


@pytest.mark.parametrize("seed", range(8))
def test_random_rooms_are_valid(seed):
    s = random_scenario(np.random.default_rng(seed), n_distractors=seed % 3)
    assert len(s.objects) == 3 and len(s.distractors) == seed % 3
    assert approach_problems(s) == []
    walls = s.wall_segments()
    for o in list(s.objects) + list(s.distractors):
        assert geo.point_in_polygon(o.position_m, s.room.outline_m)
        cls = o.class_name if hasattr(o, "class_name") else o.colour_of
        half_diag = float(np.hypot(*s.classes[cls].size_m[:2])) / 2
        for w in walls:
            d = geo.point_segment_distance_m(o.position_m, w.from_m, w.to_m)
            assert d > half_diag + w.thickness_m / 2 - 1e-9
    free, origin = free_space(s)
    sx, sy = s.robot.start_m
    assert free[int((sy - origin[1]) / 0.05), int((sx - origin[0]) / 0.05)]


def test_deterministic_for_a_seed():
    a = random_scenario(np.random.default_rng(11), n_distractors=2)
    b = random_scenario(np.random.default_rng(11), n_distractors=2)
    c = random_scenario(np.random.default_rng(12), n_distractors=2)
    assert a == b and a != c


def test_random_room_builds_and_robot_is_free():
    s = random_scenario(np.random.default_rng(3))
    with World(s) as w:
        r = SimRobot(w, np.random.default_rng(0))
        assert r.pose_problem(s.robot.start_m) is None
        assert np.all(r.scan() > 0.3)


def test_bad_arguments():
    with pytest.raises(TypeError):
        random_scenario(3)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        random_scenario(np.random.default_rng(0), n_objects=-1)
