"""Pure perception core: colour candidates, tracking, SIFT verification, appearance model,
orientation belief and P_recog (paper Sec. III). No Zenoh, no clock, no global state.

Per image the perception node calls ``PerceptionCore.process_frame``; the planner calls
``p_recog`` / ``p_recog_by_bin`` with the candidate's published orientation belief and the
shipped ``AppearanceModel.load()``.
"""

from .appearance import AppearanceModel
from .camera import CameraPose, Intrinsics
from .images import InputError
from .pipeline import FrameResult, Observation, PerceptionConfig, PerceptionCore
from .recognition import p_recog, p_recog_at_yaw, p_recog_by_bin
from .tracker import CANDIDATE, REJECTED, VERIFIED, Track

__all__ = [
    "CANDIDATE",
    "REJECTED",
    "VERIFIED",
    "AppearanceModel",
    "CameraPose",
    "FrameResult",
    "InputError",
    "Intrinsics",
    "Observation",
    "PerceptionConfig",
    "PerceptionCore",
    "Track",
    "p_recog",
    "p_recog_at_yaw",
    "p_recog_by_bin",
]
