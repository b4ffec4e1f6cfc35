"""Helpers of the simulator-based perception tests: a world, its camera, a fresh core."""

from __future__ import annotations

import math

import numpy as np

from services.perception.core.camera import CameraPose, Intrinsics
from services.perception.core.pipeline import PerceptionCore


class SimRig:
    """A scenario's World + HeadCamera, and the perception core fed by its renders."""

    def __init__(self, scenario: object) -> None:
        """``scenario``: a shipped scenario's name or a parsed ``sim.scenario.Scenario``."""
        from sim.scenario import load_scenario
        from sim.sensors import HeadCamera
        from sim.textures import face_textures
        from sim.world import World

        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.world = World(self.scenario)
        self.camera = HeadCamera(self.scenario.sensors.camera, self.world.client)
        i = self.camera.info
        self.intr = Intrinsics(i.fx, i.fy, i.cx, i.cy, i.width_px, i.height_px)
        self.sizes = {k: c.size_m for k, c in self.scenario.classes.items()}
        self.refs = {k: face_textures(k) for k in self.sizes}

    def new_core(self) -> PerceptionCore:
        return PerceptionCore(self.refs, self.sizes)

    def close(self) -> None:
        self.world.close()

    def frame(self, robot_pose: tuple[float, float, float], pan_rad: float,
              rng: np.random.Generator):
        """Render one view: (rgb, depth, perception CameraPose)."""
        f = self.camera.render(robot_pose, pan_rad, rng=rng)
        return f.rgb, f.depth_m, CameraPose(f.camera_pose.rotation, f.camera_pose.eye_m)

    def look(self, core: PerceptionCore, robot_pose: tuple[float, float, float], pan_rad: float,
             stamp_s: float, rng: np.random.Generator):
        """Render one image and feed it to the core; returns the FrameResult."""
        f = self.camera.render(robot_pose, pan_rad, rng=rng)
        pose = CameraPose(f.camera_pose.rotation, f.camera_pose.eye_m)
        return core.process_frame(stamp_s, f.rgb, "rgb8", f.depth_m, self.intr, pose)

    def look_at(self, core: PerceptionCore, xy: np.ndarray, target_xy: np.ndarray,
                stamp_s: float, rng: np.random.Generator):
        """Stand at xy facing target_xy (pan 0) and look."""
        heading = math.atan2(target_xy[1] - xy[1], target_xy[0] - xy[0])
        return self.look(core, (float(xy[0]), float(xy[1]), heading), 0.0, stamp_s, rng)

    def set_yaw(self, body_id: int, centre_m, yaw_rad: float) -> None:
        import pybullet as pb

        pb.resetBasePositionAndOrientation(body_id, list(centre_m),
                                           pb.getQuaternionFromEuler([0, 0, yaw_rad]),
                                           physicsClientId=self.world.client)


def face_on_viewpoint(obj, dist_m: float, room_outline) -> np.ndarray:
    """Robot position dist_m in front of the side face of ``obj`` that looks into the room
    the most (largest clearance to the outline), on that face's normal."""
    from sim.geometry import point_in_polygon

    best, best_clear = None, -1.0
    c = np.asarray(obj.center_m[:2])
    for k in range(4):
        a = obj.yaw_rad + k * math.pi / 2
        n = np.array([math.cos(a), math.sin(a)])
        xy = c + n * (dist_m + obj.size_m[0] / 2)
        if not point_in_polygon(tuple(xy), room_outline):
            continue
        poly = np.asarray(room_outline)
        clear = float(np.min(np.abs(np.concatenate([xy - poly.min(0), poly.max(0) - xy]))))
        if clear > best_clear:
            best, best_clear = xy, clear
    assert best is not None
    return best
