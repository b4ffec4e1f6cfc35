"""The PyBullet backend's sensor stream: one scan per instant, a pose before every reading.

A dwell's last step takes the LRF's scan at its rate; the capture at the end of that dwell
(look-around, observe) must not add a second scan of the same stamp: the mapper publishes a
map after every tenth scan claiming every scan up to its stamp, and with two scans of one
stamp two different maps claimed the same, so what the planner planned on depended on
which came first (a paper_fig10 run under L3 ended at 57.8 s or 57.1 s).
"""

from __future__ import annotations

import numpy as np

from services.robot_io.backend import CameraEvent, Command, PoseEvent, ScanEvent
from services.robot_io.pybullet_backend import PyBulletBackend


def _events(commands: list[Command]) -> list[object]:
    backend = PyBulletBackend.from_scenario("paper_fig10")
    try:
        out: list[object] = list(backend.advance(0.0))
        for cmd in commands:
            assert backend.check(cmd) is None
            out += list(backend.execute(cmd, lambda: False))
        return out
    finally:
        backend.close()


def test_one_scan_per_stamp_and_a_pose_before_every_reading() -> None:
    events = _events([
        Command(1, "look_around", pan_rad=(-0.6, 0.0, 0.6)),
        Command(2, "move", path_xy_m=np.array([[1.6, 2.75], [2.2, 2.75]])),
        Command(3, "observe", yaw_rad=0.3, pan_rad=(-0.7, 0.0, 0.7)),
        Command(4, "verify", yaw_rad=0.0, pan_rad=(0.0,)),
    ])
    scans = [e.stamp_ns for e in events if isinstance(e, ScanEvent)]
    images = [e.stamp_ns for e in events if isinstance(e, CameraEvent)]
    assert len(scans) > 50 and len(images) >= 3 + 3 + 1
    assert len(set(scans)) == len(scans) and scans == sorted(scans)
    poses = {e.stamp_ns for e in events if isinstance(e, PoseEvent)}
    assert set(scans) <= poses and set(images) <= poses
    # every capture still has its scan: the look-around's and observation's images each
    # share their stamp with a scan (the verify image alone has none)
    assert len(set(images) & set(scans)) >= 6


def test_frames_on_the_move_keep_the_walking_rate_after_a_capture() -> None:
    """A capture counts as the camera's frame: the next one while turning or walking comes a
    walking period later, not at the first step (a second frame of the same view 0.1 s
    after it, above the declared rate)."""
    backend = PyBulletBackend.from_scenario("paper_fig10")
    period_ns = round(1e9 / backend.scenario.sensors.camera.rate_walking_hz)
    backend.close()
    events = _events([
        Command(1, "look_around", pan_rad=(-0.6, 0.0, 0.6)),
        Command(2, "move", path_xy_m=np.array([[1.6, 2.75], [3.2, 2.75], [3.2, 3.6]])),
        Command(3, "observe", yaw_rad=0.3, pan_rad=(-0.7, 0.7)),
        Command(4, "move", path_xy_m=np.array([[2.0, 2.75]])),
    ])
    images = [e.stamp_ns for e in events if isinstance(e, CameraEvent)]
    moving = {e.stamp_ns for e in events if isinstance(e, PoseEvent) and e.velocity_m_s > 0}
    on_the_move = [k for k in range(1, len(images)) if images[k] in moving]
    assert len(images) >= 1 + 3 + 2 + 2 and len(on_the_move) >= 2
    gaps = [images[k] - images[k - 1] for k in on_the_move]  # since the frame before, any
    assert min(gaps) >= period_ns - 1_000_000, gaps
