"""Plan results: plain dataclasses, JSON-serialisable through ``to_dict``."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field


def json_safe(x):
    """Replace non-finite floats by 'inf' / '-inf' / 'nan' strings, recursively."""
    if isinstance(x, float):
        if math.isfinite(x):
            return x
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if hasattr(x, "item") and callable(x.item):  # numpy scalar
        return json_safe(x.item())
    return x


@dataclass
class GroupSummary:
    """One observation group: what it is worth and how long observing it takes."""

    id: str
    kind: str  # "objects" or "region"
    members: list[str]
    value: float
    t_obs_s: float
    strategy: str = ""
    entry_points_m: list[list[float]] = field(default_factory=list)
    detail: dict = field(default_factory=dict)


@dataclass
class PlanStep:
    """A group in the plan with its value, move and observation times, cumulative time."""

    group_id: str
    kind: str
    value: float
    t_mov_s: float
    t_obs_s: float
    t_cum_s: float


@dataclass
class NextAction:
    """What to execute now: a viewpoint to verify from, a region to observe, or go home."""

    kind: str  # "verify", "observe_region", "go_home", "none"
    group_id: str = ""
    target_m: list[float] = field(default_factory=list)
    expected_time_s: float = 0.0


@dataclass
class Plan:
    """An ordered plan and its evaluation under one loss (eq. (2))."""

    steps: list[PlanStep]
    t_return_s: float
    total_value: float
    total_time_s: float
    loss_value: float
    utility: float
    loss: dict
    elapsed_s: float = 0.0
    method: str = ""
    exact: bool = True
    upper_bound: float = math.nan
    next_action: NextAction = field(default_factory=lambda: NextAction("none"))
    groups: list[GroupSummary] = field(default_factory=list)
    dropped: list[dict] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)

    @property
    def group_ids(self) -> list[str]:
        return [s.group_id for s in self.steps]

    def to_dict(self) -> dict:
        return json_safe(asdict(self))
