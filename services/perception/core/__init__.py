"""Pure perception core: colour candidates, tracking, SIFT verification, appearance model,
orientation belief and P_recog (paper Sec. III). No Zenoh, no clock, no global state.

Per image the perception node calls ``PerceptionCore.process_frame``; the planner calls
``p_recog`` / ``p_recog_by_bin`` with the candidate's published orientation belief and the
shipped ``AppearanceModel.load()``.

The names below are imported on first use (PEP 562), so a process that needs one submodule
(the planner: ``appearance`` and ``recognition``) does not load the whole pipeline (OpenCV,
the tracker's filter, SciPy's optimisers) with it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from services.lazy import lazy_exports

if TYPE_CHECKING:
    from .appearance import AppearanceModel
    from .camera import CameraPose, Intrinsics
    from .images import InputError
    from .pipeline import FrameResult, Observation, PerceptionConfig, PerceptionCore
    from .recognition import p_recog, p_recog_at_yaw, p_recog_by_bin
    from .tracker import CANDIDATE, REJECTED, VERIFIED, Track

# exported name -> the submodule that defines it
_EXPORTS: dict[str, str] = {
    "AppearanceModel": "appearance",
    "CameraPose": "camera",
    "Intrinsics": "camera",
    "InputError": "images",
    "FrameResult": "pipeline",
    "Observation": "pipeline",
    "PerceptionConfig": "pipeline",
    "PerceptionCore": "pipeline",
    "p_recog": "recognition",
    "p_recog_at_yaw": "recognition",
    "p_recog_by_bin": "recognition",
    "CANDIDATE": "tracker",
    "REJECTED": "tracker",
    "VERIFIED": "tracker",
    "Track": "tracker",
}


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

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
