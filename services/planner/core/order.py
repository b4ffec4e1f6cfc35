"""The observation-order problem (Sec. IV-C, eq. (2)) as plain arrays.

A plan is a sequence of distinct groups; its time is
    t_start[G1] + sum_i t_obs[Gi] + sum_i t_between[Gi, Gi+1] + t_goal[Gk]
(the empty plan: t_start_goal, i.e. go home now), its value V is the sum of the groups'
values (eq. (7)), and U = V - L(elapsed + time) (eq. (2); the deadline counts from mission
start). t_obs does not depend on the order; t_between[g, h] is the shortest travel between an
entry point of g and one of h (so which entry points are used depends on the neighbours).

Tie-breaking, shared by every search: maximise U (ties within 1e-9 relative), then the
shortest time, then the fewest groups, then the lexicographically smallest sequence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .losses import Loss


@dataclass(frozen=True)
class OrderProblem:
    """Arrays of the order problem for N groups (times in seconds)."""

    values: np.ndarray
    t_obs_s: np.ndarray
    t_from_start_s: np.ndarray
    t_to_goal_s: np.ndarray
    t_between_s: np.ndarray
    t_start_goal_s: float
    elapsed_s: float
    loss: Loss

    @property
    def n(self) -> int:
        return int(self.values.shape[0])

    def route_time(self, seq) -> float:
        """Planned time of a sequence of group indices."""
        if len(seq) == 0:
            return float(self.t_start_goal_s)
        t = float(self.t_from_start_s[seq[0]]) + float(self.t_to_goal_s[seq[-1]])
        for a, b in zip(seq[:-1], seq[1:], strict=True):
            t += float(self.t_between_s[a, b])
        return t + float(sum(self.t_obs_s[g] for g in seq))

    def evaluate(self, seq) -> tuple[float, float, float, float]:
        """(V, time, L, U) of a sequence."""
        v = float(sum(self.values[g] for g in seq))
        t = self.route_time(seq)
        loss = self.loss(self.elapsed_s + t)
        return v, t, loss, (v - loss if math.isfinite(loss) else -math.inf)

    def node_matrix(self) -> np.ndarray:
        """(N+2, N+2) travel times with node N = start and N+1 = goal."""
        n = self.n
        d = np.full((n + 2, n + 2), np.inf)
        d[:n, :n] = self.t_between_s
        d[n, :n] = self.t_from_start_s
        d[:n, n + 1] = self.t_to_goal_s
        d[n, n + 1] = self.t_start_goal_s
        return d


def u_close(a: float, b: float) -> bool:
    """U values equal for tie-breaking (both -inf, or within 1e-9 relative)."""
    if a == b:
        return True
    if not (math.isfinite(a) and math.isfinite(b)):
        return False
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def is_better(u1: float, t1: float, seq1, u2: float, t2: float, seq2) -> bool:
    """The shared tie-breaking order (module docstring): is plan 1 better than plan 2?"""
    if not u_close(u1, u2):
        return u1 > u2
    if abs(t1 - t2) > 1e-9 * max(1.0, abs(t1), abs(t2)):
        return t1 < t2
    if len(seq1) != len(seq2):
        return len(seq1) < len(seq2)
    return tuple(seq1) < tuple(seq2)
