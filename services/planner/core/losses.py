"""Loss functions representing deadlines (Sec. IV-C-4, eqs. (4)-(6)) and tabulated ones.

The argument is the mission time at which the plan ends: elapsed_s + planned time, so the
deadline counts from mission start. Every loss is monotone non-decreasing in t, which the
order search relies on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Loss:
    """A deadline loss. kind: 'none' (L1), 'soft' (L2), 'hard' (L3) or 'table'."""

    kind: str = "none"
    t_limit_s: float = math.inf
    k_limit: float = 0.0
    table: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("none", "soft", "hard", "table"):
            raise ValueError(f"unknown loss kind {self.kind!r}")
        if self.kind in ("soft", "hard") and not math.isfinite(self.t_limit_s):
            raise ValueError(f"loss {self.kind}: t_limit_s must be finite")
        if self.kind == "soft" and not (math.isfinite(self.k_limit) and self.k_limit >= 0):
            raise ValueError("loss soft: k_limit must be finite and >= 0")
        if self.kind == "table":
            t = np.array([p[0] for p in self.table], dtype=float)
            v = np.array([p[1] for p in self.table], dtype=float)
            if t.size == 0 or np.any(~np.isfinite(t)) or np.any(np.isnan(v)):
                raise ValueError("loss table: needs finite (t, loss) pairs")
            if np.any(np.diff(t) <= 0) or np.any(np.diff(v) < 0):
                raise ValueError("loss table: t must increase and loss must not decrease")

    @property
    def name(self) -> str:
        return {"none": "L1", "soft": "L2", "hard": "L3", "table": "Ltable"}[self.kind]

    def __call__(self, t_s: float) -> float:
        """Loss at mission time t_s (NaN -> inf: an unknown time never looks free)."""
        t = float(t_s)
        if math.isnan(t):
            return math.inf
        if self.kind == "none":
            return 0.0
        if self.kind == "soft":
            return 0.0 if t < self.t_limit_s else self.k_limit * (t - self.t_limit_s) ** 2
        if self.kind == "hard":
            return 0.0 if t < self.t_limit_s else math.inf
        ts = [p[0] for p in self.table]
        vs = [p[1] for p in self.table]
        if t <= ts[0]:
            return float(vs[0])
        if t >= ts[-1]:
            if len(ts) == 1:
                return float(vs[-1])
            slope = (vs[-1] - vs[-2]) / (ts[-1] - ts[-2])
            return float(vs[-1] + slope * (t - ts[-1]))
        return float(np.interp(t, ts, vs))

    def vec(self, t_s: np.ndarray) -> np.ndarray:
        """Vectorised loss."""
        t = np.asarray(t_s, dtype=float)
        if self.kind == "none":
            out = np.zeros_like(t)
        elif self.kind == "soft":
            out = np.where(t < self.t_limit_s, 0.0, self.k_limit * (t - self.t_limit_s) ** 2)
        elif self.kind == "hard":
            out = np.where(t < self.t_limit_s, 0.0, np.inf)
        else:
            out = np.array([self(v) for v in t.reshape(-1)]).reshape(t.shape)
        return np.where(np.isnan(t), np.inf, out)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "name": self.name, "t_limit_s": _num(self.t_limit_s),
                "k_limit": self.k_limit, "table": [list(p) for p in self.table]}


def _num(x: float) -> float | str:
    return x if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def loss_l1() -> Loss:
    """Eq. (4): no deadline."""
    return Loss("none")


def loss_l2(t_limit_s: float, k_limit: float) -> Loss:
    """Eq. (5): soft deadline, quadratic past t_limit."""
    return Loss("soft", t_limit_s=t_limit_s, k_limit=k_limit)


def loss_l3(t_limit_s: float) -> Loss:
    """Eq. (6): hard deadline, infinite past t_limit."""
    return Loss("hard", t_limit_s=t_limit_s)


def loss_table(points: list[tuple[float, float]]) -> Loss:
    """Any monotone loss as a piecewise-linear table [(t, loss), ...] (extrapolated)."""
    return Loss("table", table=tuple((float(a), float(b)) for a, b in points))


def make_loss(name: str, t_limit_s: float = math.inf, k_limit: float = 0.0) -> Loss:
    """Loss by CLI name: L1/none, L2/soft, L3/hard."""
    key = name.strip().lower()
    if key in ("l1", "none"):
        return loss_l1()
    if key in ("l2", "soft"):
        return loss_l2(t_limit_s, k_limit)
    if key in ("l3", "hard"):
        return loss_l3(t_limit_s)
    raise ValueError(f"unknown loss {name!r} (L1/none, L2/soft, L3/hard)")
