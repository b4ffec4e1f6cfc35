"""Look-up tables for eq. (1) (Sec. IV-B): repeated evaluation is a dictionary hit.

The paper indexes its tables by start position, goal position, viewpoint pattern and object
orientation. Here a table is a ``ChainSolver`` keyed by everything that determines t*
except the start: the recognition probabilities of the usable viewpoints (object class and
orientation belief), the travel times between them (the viewpoint pattern: which of the 24
are usable, and the free space around the object), and the exit / give-up costs (the goal).
Keys are rounded (1e-12 for probabilities, 1e-9 s for times), so two objects of the same
class and belief in free space share one table: the relative geometry is identical. Entries
for a given start are cached too. The values are exactly those of the recurrence (within the
solver's certified eps_s), so the tables are exact, not interpolated.

``precompute_free_space`` fills the tables the paper would build offline: for every class and
orientation bin (plus the uniform belief), the full 24-point pattern in free space, t* from
every entry point to every entry point (8 x 8).
"""

from __future__ import annotations

import math

import numpy as np

from .recognition import N_BINS, PRecogByBin, combine_belief, uniform_belief
from .verification import ChainSolution, ChainSolver
from .viewpoints import DEFAULT_RING_FRACTIONS, outer_ring_indices, viewpoint_offsets


def _key(*arrays, scale: tuple[float, ...]) -> bytes:
    """The arrays rounded to their scales (non-finite: +-1e300), with their sizes, as bytes:
    one vectorised rounding over all of them (this runs for every eq. (1) look-up)."""
    flat = [np.asarray(a, dtype=float).ravel() for a in arrays]
    sizes = tuple(f.size for f in flat)
    div = _DIVISORS.get((scale, sizes))
    if div is None:
        div = np.repeat(np.asarray(scale, dtype=float), sizes)
        if len(_DIVISORS) < 256:  # a handful of (call site, pattern size) pairs in practice
            _DIVISORS[(scale, sizes)] = div
    arr = np.concatenate(flat) / div
    q = np.rint(arr)  # np.round's own kernel at 0 decimals (half to even), without its wrapper
    if not math.isfinite(q.sum()):  # rare (a sum of finite values this size is finite):
        q = np.where(np.isfinite(arr), q, np.sign(arr) * 1e300)  # only then the where
    return np.array(sizes, dtype=np.int64).tobytes() + q.tobytes()


_DIVISORS: dict[tuple, np.ndarray] = {}  # _key's per-element scales by (scales, sizes)


class VerificationTables:
    """Cache of eq. (1) solvers and solutions; keep one per planner (across replans)."""

    def __init__(self, eps_s: float = 1e-6, max_nodes: int = 20_000) -> None:
        self.eps_s = float(eps_s)
        self.max_nodes = int(max_nodes)
        self._solvers: dict[bytes, ChainSolver] = {}
        self._solutions: dict[tuple[bytes, bytes], ChainSolution] = {}
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._solutions)

    def solver(self, p, c_vv, exit_s, give_up_s, t_verify_s: float) -> tuple[bytes, ChainSolver]:
        """The table (solver) for a pattern, orientation belief and goal."""
        key = _key(p, c_vv, exit_s, give_up_s, [t_verify_s, self.eps_s],
                   scale=(1e-12, 1e-9, 1e-9, 1e-9, 1e-12))
        s = self._solvers.get(key)
        if s is None:
            s = ChainSolver(p, c_vv, exit_s, give_up_s, t_verify_s, self.eps_s, self.max_nodes)
            self._solvers[key] = s
        return key, s

    def t_star(self, p, c_vv, c_start, exit_s, give_up_s, give_up_start_s: float,
               t_verify_s: float) -> ChainSolution:
        """Look up (or compute and store) one t* value with its policy."""
        key, s = self.solver(p, c_vv, exit_s, give_up_s, t_verify_s)
        return self.solution(key, s, c_start, give_up_start_s)

    def solution(self, key: bytes, solver: ChainSolver, c_start, give_up_start_s: float
                 ) -> ChainSolution:
        """t* of a table (``solver`` and its ``key``) from one start, looked up or solved."""
        skey = _key(c_start, [give_up_start_s], scale=(1e-9, 1e-9))
        sol = self._solutions.get((key, skey))
        if sol is None:
            self.misses += 1
            sol = solver.solve(c_start, give_up_start_s)
            self._solutions[(key, skey)] = sol
        else:
            self.hits += 1
        return sol

    def eq1(self, p, c_vv, c_start, c_goal, c_start_goal_s: float, t_verify_s: float
            ) -> ChainSolution:
        """Eq. (1) for one candidate: exit and give-up both go to the subgoal."""
        return self.t_star(p, c_vv, c_start, c_goal, c_goal, c_start_goal_s, t_verify_s)


def free_space_pattern(max_range_m: float, v_robot_m_s: float,
                       ring_fractions: tuple[float, ...] = DEFAULT_RING_FRACTIONS
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (24, 2) and Euclidean travel times (24, 24) of S_obs in free space."""
    off = viewpoint_offsets(max_range_m, ring_fractions)
    d = np.linalg.norm(off[:, None, :] - off[None, :, :], axis=-1)
    return off, d / v_robot_m_s


def entry_to_entry_table(
    tables: VerificationTables, p: np.ndarray, c_vv: np.ndarray, t_verify_s: float,
    n_rings: int = 3,
) -> np.ndarray:
    """(8, 8) t*(entry_i -> entry_j) over the full pattern (start and goal on the outer ring)."""
    outer = outer_ring_indices(n_rings)
    out = np.empty((outer.size, outer.size))
    for j, g in enumerate(outer):
        c_goal = c_vv[:, g]
        for i, s in enumerate(outer):
            out[i, j] = tables.eq1(p, c_vv, c_vv[s], c_goal, float(c_vv[s, g]),
                                   t_verify_s).expected_time_s
    return out


def precompute_free_space(
    tables: VerificationTables, p_recog_by_bin: PRecogByBin, classes: dict,
    v_robot_m_s: float, t_verify_s: float,
    ring_fractions: tuple[float, ...] = DEFAULT_RING_FRACTIONS,
) -> dict[tuple[str, int], np.ndarray]:
    """Offline tables: {(class, bin or -1 for uniform): (8, 8) entry-to-entry t*}."""
    out: dict[tuple[str, int], np.ndarray] = {}
    for name, prior in classes.items():
        off, c_vv = free_space_pattern(prior.max_range_m, v_robot_m_s, ring_fractions)
        by_bin = np.asarray(p_recog_by_bin(off, np.zeros(2), name), dtype=float)
        beliefs = [(-1, uniform_belief())] + [(o, np.eye(N_BINS)[o]) for o in range(N_BINS)]
        for o, b in beliefs:
            p = combine_belief(by_bin, b)
            out[(name, o)] = entry_to_entry_table(tables, p, c_vv, t_verify_s,
                                                  len(ring_fractions))
    return out
