"""Order search: exhaustive (the paper's reference), exact subset DP, and anytime.

Exact DP (Held-Karp over subsets). U is not additive when L is nonlinear, but V depends only
on the set of groups and L is monotone non-decreasing, so for a fixed set the best order is
the one of minimum total time. The DP therefore keeps, for every (subset, last group), the
minimum time of a route from the start covering the subset and ending at that group; adding
the return to the goal gives the minimum time per subset, and the best plan is the best
subset under U. O(2^N N^2) time, 2^N N memory: N <= 18. Ties within rounding (order's
tie-break) are settled on the sequence, never on the last bits of a sum, which differ
between CPUs: every tied route of the tied subsets is rebuilt from the table
(``_tied_routes``) and the lexicographically smallest wins.

Anytime (any N): greedy insertion by U gained per second, best-improvement local search
(insert, remove, swap in/out in place or onto the best other edge; then, where those are
stuck, 2-opt, exchange, relocation of 1-3 groups either way round), then iterated local
search: seeded random kicks (drop a run or random groups, double bridge), a greedy repair
that may not re-insert what the kick dropped, and local search again, keeping the best plan.

Budget (``SearchBudget``): primarily deterministic work, ``max_work`` units (one per
candidate move evaluated plus ``CALL_WORK`` per vectorised evaluation; checked between
moves), plus ``max_iters`` kick rounds; a wall-clock cap only through a clock the caller
injects (the core reads none). Same problem, Generator seed and work budget => same
result; a time cap makes the result depend on the machine.

Upper bound and early exit. Every travel edge counts half at each of its ends, so a
non-empty plan S takes at least c0 + W(S), W(S) = sum_{g in S} w_g: c0 is half the
start's cheapest edge to a group plus half the goal's cheapest from one, and w_g is t_obs
plus half the cheapest in + out edges of g from two *different* neighbours (a route never
enters and leaves a group through the same one). Hence U(S) <= V(S) - L(elapsed + c0 +
W(S)), and the bound is the max over S of the right-hand side (and U of the empty plan),
from a 0/1 knapsack DP over the w_g rounded *down* to 1/2^14 of the time range: rounding
down only lowers W(S) and L is monotone, so it stays an upper bound. The earlier, looser
fractional knapsack over half the cheapest in + out edges is also valid; ``upper_bound`` is
the smaller of the two. The search stops as soon as ub - U <= 1e-9 |ub| ("certified",
checked after each local search, so the plan is also locally optimal in time): this
certifies the best U, not the tie-break on time (a shorter route of the same U may exist).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .order import OrderProblem, is_better, u_close

MAX_DP_GROUPS = 18
EARLY_VALUE_MAX_GROUPS = 8  # orders enumerated by early_value_order (8! = 40320)
KEEP_SLACK_FRACTION = 0.0


@dataclass
class SearchResult:
    """Best sequence found, its evaluation, and what the search certifies."""

    sequence: list[int]
    value: float
    time_s: float
    loss: float
    utility: float
    method: str
    exact: bool
    upper_bound: float
    meta: dict = field(default_factory=dict)


def _result(problem: OrderProblem, seq, method: str, exact: bool, ub: float | None = None,
            **meta) -> SearchResult:
    v, t, loss, u = problem.evaluate(list(seq))
    return SearchResult(list(map(int, seq)), v, t, loss, u, method, exact,
                        u if ub is None else max(ub, u), meta)


def brute_force(problem: OrderProblem) -> SearchResult:
    """Every subset in every order (the paper's exhaustive search), vectorised per length."""
    n = problem.n
    best_seq: tuple = ()
    _, best_t, _, best_u = problem.evaluate([])
    for k in range(1, n + 1):
        perms = np.fromiter(itertools.chain.from_iterable(itertools.permutations(range(n), k)),
                            dtype=np.int16).reshape(-1, k)
        t = problem.t_from_start_s[perms[:, 0]] + problem.t_to_goal_s[perms[:, -1]]
        t = t + problem.t_obs_s[perms].sum(axis=1)
        for j in range(k - 1):
            t = t + problem.t_between_s[perms[:, j], perms[:, j + 1]]
        v = problem.values[perms].sum(axis=1)
        loss = problem.loss.vec(problem.elapsed_s + t)
        u = np.where(np.isfinite(loss), v - np.where(np.isfinite(loss), loss, 0.0), -np.inf)
        top = np.max(u)
        if math.isfinite(top):
            near = np.flatnonzero(u >= top - 1e-9 * max(1.0, abs(top)))
        else:
            near = np.arange(u.size)
        near = near[t[near] <= _tie_ceiling(float(np.min(t[near])))]
        i = int(near[0])  # permutations come in lexicographic order
        cand = tuple(int(g) for g in perms[i])
        if is_better(float(u[i]), float(t[i]), cand, best_u, best_t, best_seq):
            best_seq, best_t, best_u = cand, float(t[i]), float(u[i])
    return _result(problem, best_seq, "brute_force", True)


def exact_dp(problem: OrderProblem) -> SearchResult:
    """Held-Karp DP over subsets (module docstring)."""
    n = problem.n
    if n == 0:
        return _result(problem, [], "exact_dp", True)
    if n > MAX_DP_GROUPS:
        raise ValueError(f"exact_dp: {n} groups > {MAX_DP_GROUPS}; use anytime")
    size = 1 << n
    best = np.full((size, n), np.inf)
    bits = 1 << np.arange(n)
    best[bits, np.arange(n)] = problem.t_from_start_s + problem.t_obs_s
    masks = np.arange(size)
    holds = (masks[:, None] >> np.arange(n)[None, :]) & 1 == 1  # holds[m, h]: h in m
    pop = holds.sum(axis=1, dtype=np.int16)
    between = np.where(np.isfinite(problem.t_between_s), problem.t_between_s, np.inf)
    into = np.ascontiguousarray(between.T)[None]  # into[0, h, j]: from group j to group h
    for k in range(2, n + 1):
        layer = masks[pop == k]
        if layer.size * n * n <= DP_SMALL_LAYER_CELLS:  # every last group h in one step
            prev = layer[:, None] ^ bits[None, :]  # the subset before h (when it holds h)
            reach = np.min(best[prev] + into, axis=2) + problem.t_obs_s[None, :]
            best[layer] = np.where(holds[layer], reach, np.inf)
            continue
        for h in range(n):  # large layers: only the subsets that hold h (the same sums)
            sel = layer[(layer >> h) & 1 == 1]
            prev = sel ^ (1 << h)
            cand = best[prev] + between[:, h][None, :]
            best[sel, h] = np.min(cand, axis=1) + problem.t_obs_s[h]
    total = best + problem.t_to_goal_s[None, :]
    last = np.argmin(total, axis=1)
    t_set = total[masks, last]
    t_set[0] = problem.t_start_goal_s
    # the values of each subset added in group order, as one running sum (the same floats
    # as adding them group by group)
    v_set = np.cumsum(np.where(holds, problem.values[None, :], 0.0), axis=1)[:, -1]
    loss = problem.loss.vec(problem.elapsed_s + t_set)
    u_set = np.where(np.isfinite(loss), v_set - np.where(np.isfinite(loss), loss, 0.0), -np.inf)
    finite = np.isfinite(t_set)
    u_set = np.where(finite, u_set, -np.inf)
    top = float(np.max(u_set))
    if math.isfinite(top):
        near = np.flatnonzero(u_set >= top - 1e-9 * max(1.0, abs(top)))
    else:
        near = np.arange(size)
    t_near = t_set[near]
    ceiling = _tie_ceiling(float(np.min(t_near)))
    near = near[t_near <= ceiling]
    near = near[pop[near] == pop[near].min()]
    if near[0] == 0:  # the empty plan (going home now) is the best
        return _result(problem, [], "exact_dp", True)
    tol = ceiling - float(np.min(t_near))
    seqs = [s for m in near for h in np.flatnonzero(total[m] <= ceiling)
            for s in _tied_routes(int(m), int(h), best, between, problem.t_obs_s, tol)]
    times = [problem.route_time(s) for s in seqs]
    ceiling = _tie_ceiling(min(times))
    seq = min(s for s, t in zip(seqs, times, strict=True) if t <= ceiling)
    return _result(problem, seq, "exact_dp", True)


DP_SMALL_LAYER_CELLS = 1 << 14
"""exact_dp takes a layer of subsets whose (subset, last, previous) cells are at most this
in one step, a quarter of them wasted on subsets without the last group; larger layers it
takes one last group at a time. Measured with ``python benchmarks/planner.py``: one step
per layer is the faster up to about this size (numpy's per-call cost dominates below)."""

TIED_ROUTES_CAP = 64  # routes of one (subset, last group) enumerated as ties, at most


def _tie_ceiling(t_min_s: float) -> float:
    """Times up to this are ties of ``t_min_s`` (``order.is_better``'s 1e-9 relative)."""
    return t_min_s + 1e-9 * max(1.0, abs(t_min_s))


def _tied_routes(mask: int, last: int, best: np.ndarray, between: np.ndarray,
                 t_obs_s: np.ndarray, tol_s: float) -> list[list[int]]:
    """Every minimum-time route over ``mask`` ending at ``last``, up to ``tol_s``.

    A route and its mirror image, or two groups at one spot, take times that differ only
    in the last bits, and those bits differ between CPUs (numpy's SIMD kernels); the DP's
    argmin alone would let them choose the plan. All of the tied routes are returned
    (at most ``TIED_ROUTES_CAP``) for the caller's tie-break on the sequence itself."""
    out: list[list[int]] = []

    def walk(m: int, h: int, suffix: list[int]) -> None:
        if len(out) >= TIED_ROUTES_CAP:
            return
        prev = m ^ (1 << h)
        if prev == 0:
            out.append([h, *suffix])
            return
        arrive = best[prev] + between[:, h] + t_obs_s[h]
        for p in np.flatnonzero(arrive <= best[m, h] + tol_s):
            if (prev >> int(p)) & 1:
                walk(prev, int(p), [h, *suffix])

    walk(mask, last, [])
    return out


CERTIFY_REL_TOL = 1e-9  # ub - U <= this * max(1, |ub|) certifies U optimal (as u_close)
BOUND_BINS = 1 << 14  # knapsack bound: its time range in this many bins (resolution)
# Work units of the anytime search: one per candidate move evaluated plus CALL_WORK per
# vectorised neighbourhood evaluation, its fixed numpy cost (fitted on CPU time at 20-100
# groups: a least-squares fit over 12 runs gave 0.20 ms a call + 0.03 us a move), so
# that work tracks time at every size (a 20-group move set costs more per move than 60's).
CALL_WORK = 6_000
# Default work budget, measured with ``python benchmarks/anytime.py --sweep 4e6,5e6,6e6,8e6``
# (60 groups, seeds 7-16, L2 and L3, 3 Generator seeds: 60 runs each; gap to the best of
# them and of 2 runs with 10x this budget; 2 cores at load average ~8 from other jobs):
#   4M: gap mean 0.29%, max 2.3% (3 runs > 1%); cpu mean 173 ms, wall mean 416 ms max 842
#   5M: gap mean 0.23%, max 1.8% (2 runs > 1%); cpu mean 212 ms, wall mean 534 ms max 1203
#   6M: gap mean 0.14%, max 0.7% (none > 1%);  cpu mean 260 ms, wall mean 675 ms max 1199
#   8M: gap mean 0.12%, max 0.7% (none > 1%);  cpu mean 341 ms, wall mean 939 ms max 1714
# 6M is the smallest with no run > 1%; on an idle core it takes about its cpu time. Without
# a deadline the bound certifies the first local search (~0.5M, tens of ms).
DEFAULT_MAX_WORK = 6_000_000


@dataclass(frozen=True)
class SearchBudget:
    """How much the anytime search may do; it stops at the first limit reached.

    ``max_work``: work units (``CALL_WORK``; deterministic, the primary budget).
    ``time_s`` with ``clock``: a wall-clock safety cap in seconds of ``clock()`` (e.g.
    ``time.perf_counter``, injected by the caller: the core reads no clock of its own); a
    time-capped result depends on the machine's speed."""

    max_work: int = DEFAULT_MAX_WORK
    time_s: float | None = None
    clock: Callable[[], float] | None = None

    def __post_init__(self) -> None:
        if self.max_work < 0:
            raise ValueError("SearchBudget: max_work must be >= 0")
        if self.time_s is not None and self.clock is None:
            raise ValueError("SearchBudget: time_s needs a clock (the core reads none itself)")


def certified(upper: float, utility: float) -> bool:
    """The bound proves ``utility`` optimal in U (not in the time tie-break)."""
    if upper == utility:
        return True
    if not (math.isfinite(upper) and math.isfinite(utility)):
        return False
    return upper - utility <= CERTIFY_REL_TOL * max(1.0, abs(upper))


def _finite_or_zero(x: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(x), x, 0.0)  # no edge: claim nothing (0 stays a lower bound)


def node_weights(problem: OrderProblem) -> tuple[float, np.ndarray]:
    """(c0, w): every non-empty plan S takes at least c0 + sum_{g in S} w_g seconds.

    Each travel edge counts half at each end: the start's edge to a group and the goal's edge
    from one give c0; a group its t_obs plus half its cheapest in + out edges from two
    *different* neighbours (a route never enters and leaves a group via the same one)."""
    n = problem.n
    d = problem.node_matrix()
    into = d[:n + 1, :n].copy()  # into[a, j]: from group a (or a = n, the start) to group j
    outof = d[:n, list(range(n)) + [n + 1]].copy()  # outof[j, b]: to group b (b = n: goal)
    np.fill_diagonal(into, np.inf)
    np.fill_diagonal(outof, np.inf)
    cols = np.arange(n)
    ia = np.argsort(into, axis=0, kind="stable")[:2]
    ob = np.argsort(outof, axis=1, kind="stable")[:, :2].T
    in1, in2 = into[ia[0], cols], into[ia[1], cols]
    out1, out2 = outof[cols, ob[0]], outof[cols, ob[1]]
    clash = (ia[0] == ob[0]) & (ia[0] < n)  # both cheapest edges via the same group
    pair = np.where(clash, np.minimum(in1 + out2, in2 + out1), in1 + out1)
    c0 = 0.5 * float(_finite_or_zero(np.array([into[n].min(), outof[:, n].min()])).sum())
    return c0, problem.t_obs_s + 0.5 * _finite_or_zero(pair)


def knapsack_bound(problem: OrderProblem, bins: int = BOUND_BINS) -> float:
    """Upper bound on U: a 0/1 knapsack DP in (V, w) over ``node_weights`` rounded down.

    U(S) <= V(S) - L(elapsed + c0 + W(S)); rounding every w_g down to a multiple of the bin
    only lowers W(S), so, the loss being monotone, the DP's best V per rounded weight minus
    the loss at that weight bounds every plan (module docstring)."""
    _, _, _, u_empty = problem.evaluate([])
    if problem.n == 0:
        return u_empty
    loss = problem.loss
    c0, w = node_weights(problem)
    v = problem.values
    # w <= 0 (only with zero or negative times): taking it never lengthens the route, so
    # count its value if positive and its weight always; v <= 0 < w never raises the bound.
    base = w <= 0
    item = (v > 0) & (w > 0)
    v_base = float(np.maximum(v[base], 0.0).sum())
    t_base_s = problem.elapsed_s + c0 + float(w[base].sum())
    wi, vi = w[item], v[item]
    span_s = float(wi.sum())
    if loss.kind == "hard":  # no weight past the deadline can be finite
        span_s = min(span_s, max(loss.t_limit_s - t_base_s, 0.0))
    best_v = np.zeros(bins + 1)  # best V over sets of rounded weight <= index
    step_s = span_s / bins if span_s > 0.0 else 0.0  # no span: no item fits (or none left)
    if step_s > 0.0:
        for wk, vk in zip(np.floor(wi / step_s).astype(np.int64), vi, strict=True):
            if wk == 0:
                best_v += vk
            elif wk <= bins:  # heavier ones fit under no finite loss
                best_v[wk:] = np.maximum(best_v[wk:], best_v[:bins + 1 - wk] + vk)
    # L is monotone: on a run of equal best V the smallest weight is the best one.
    starts = np.concatenate([[0], np.flatnonzero(np.diff(best_v) > 0) + 1])
    lv = loss.vec(t_base_s + step_s * starts)
    ok = np.isfinite(lv)
    top = float(np.max(best_v[starts][ok] - lv[ok])) if np.any(ok) else -math.inf
    return max(u_empty, v_base + top)


def fractional_bound(problem: OrderProblem, splits: int = 8) -> float:
    """The earlier, looser bound: a fractional knapsack over w_g = t_obs + half the cheapest
    in + out edges, per segment of its breakpoints (V at the end, L at the start), every
    segment split in ``splits``. Kept as a second valid bound and as the reference."""
    n = problem.n
    _, _, _, u_empty = problem.evaluate([])
    if n == 0:
        return u_empty
    dd = problem.node_matrix()
    np.fill_diagonal(dd, np.inf)
    min_in = _finite_or_zero(dd[:, :n + 2].min(axis=0))
    min_out = _finite_or_zero(dd.min(axis=1))
    c0 = 0.5 * (min_out[n] + min_in[n + 1])
    w = problem.t_obs_s + 0.5 * (min_in[:n] + min_out[:n])
    keep = problem.values > 0  # groups of non-positive value never raise the bound
    w, v = w[keep], problem.values[keep]
    loss = problem.loss
    if w.size == 0:
        return max(u_empty, -loss(problem.elapsed_s + c0))
    order = np.lexsort((w, -v / np.maximum(w, 1e-12)))
    cw = np.concatenate([[0.0], np.cumsum(w[order])])
    cv = np.concatenate([[0.0], np.cumsum(v[order])])
    edges = np.linspace(cw[:-1], cw[1:], splits + 1, axis=1)  # (segments, splits + 1)
    fv = np.interp(edges[:, 1:], cw, cv)
    lv = loss.vec(problem.elapsed_s + c0 + edges[:, :-1])
    ok = np.isfinite(lv)
    return max(u_empty, float(np.max(fv[ok] - lv[ok])) if np.any(ok) else -math.inf)


def upper_bound(problem: OrderProblem) -> float:
    """An upper bound on the best U over all plans: the smaller of the two valid bounds."""
    return min(knapsack_bound(problem), fractional_bound(problem))


@dataclass(frozen=True)
class _OrderIndex:
    """Order moves of a route of m groups as flat indices into its (m+2)^2 position matrix
    D[i, j] = d[nodes[i], nodes[j]] (1-D gathers: several times faster than 2-D ones)."""

    two_i: np.ndarray  # 2-opt: reverse seq[i:j], j >= i + 2
    two_j: np.ndarray
    two_add: tuple[np.ndarray, np.ndarray]
    x_i: np.ndarray  # exchange seq[i] and seq[j], j >= i + 2
    x_j: np.ndarray
    x_add: tuple[np.ndarray, ...]
    r_i: np.ndarray  # relocate seq[i:i + ln] to route edge k (k not touching it)
    r_ln: np.ndarray
    r_k: np.ndarray
    r_cut: np.ndarray
    r_fwd: tuple[np.ndarray, np.ndarray]
    r_two: np.ndarray  # segments of 2-3, also moved reversed
    r_rev: tuple[np.ndarray, np.ndarray]

    @classmethod
    def build(cls, m: int) -> _OrderIndex:
        w = m + 2
        ii, jj = np.meshgrid(np.arange(m), np.arange(m + 1), indexing="ij")
        ok = jj >= ii + 2
        ti, tj = ii[ok], jj[ok]
        ok = ok & (jj < m)
        xi, xj = ii[ok], jj[ok]
        parts = []
        for ln in (1, 2, 3):
            i, k = np.meshgrid(np.arange(max(m - ln + 1, 0)), np.arange(m + 1), indexing="ij")
            keep = (k < i) | (k > i + ln)
            parts.append(np.stack([i[keep], np.full(int(keep.sum()), ln), k[keep]]))
        ri, rl, rk = np.concatenate(parts, axis=1)
        a, b, x, y = ri + 1, ri + rl, rk, rk + 1
        two = np.flatnonzero(rl >= 2)
        return cls(ti, tj, (ti * w + tj, (ti + 1) * w + tj + 1), xi, xj,
                   (xi * w + xj + 1, (xj + 1) * w + xi + 2, xj * w + xi + 1,
                    (xi + 1) * w + xj + 2), ri, rl, rk, ri * w + ri + rl + 1,
                   (x * w + a, b * w + y), two, ((x * w + b)[two], (a * w + y)[two]))


class _Anytime:
    """Iterated local search over (set, order) with vectorised move evaluation."""

    def __init__(self, problem: OrderProblem, rng: np.random.Generator,
                 budget: SearchBudget, t0_s: float) -> None:
        self.p = problem
        self.rng = rng
        self.n = problem.n
        self.d = problem.node_matrix()
        self.s, self.g = self.n, self.n + 1
        self.budget = budget
        self.t0_s = t0_s  # clock() when the search began (0 without a time cap)
        self.evals = 0  # candidate moves evaluated
        self.work = 0  # evals + CALL_WORK per vectorised evaluation
        self._index: dict[int, _OrderIndex] = {}

    def out_of_budget(self) -> str | None:
        """Why the search must stop now, if it must."""
        b = self.budget
        if self.work >= b.max_work:
            return "work budget"
        if b.time_s is not None and b.clock is not None and b.clock() - self.t0_s >= b.time_s:
            return "time budget"
        return None

    def key(self, seq: list[int]) -> tuple[float, float]:
        """(U, time) as OrderProblem.evaluate, vectorised (summed in another order)."""
        nodes = [self.s, *seq, self.g]
        t = float(self.d[nodes[:-1], nodes[1:]].sum() + self.p.t_obs_s[seq].sum())
        loss = self.p.loss(self.p.elapsed_s + t)
        return (float(self.p.values[seq].sum()) - loss if math.isfinite(loss) else -math.inf), t

    def better(self, a: tuple, sa: list[int], b: tuple, sb: list[int]) -> bool:
        return is_better(a[0], a[1], sa, b[0], b[1], sb)

    def _u(self, v: np.ndarray, t: np.ndarray) -> np.ndarray:
        loss = self.p.loss.vec(self.p.elapsed_s + t)
        u = v - loss
        u[~(np.isfinite(loss) & np.isfinite(t))] = -np.inf
        return u

    def indices(self, m: int) -> _OrderIndex:
        if m not in self._index:
            self._index[m] = _OrderIndex.build(m)
        return self._index[m]

    def unvisited(self, seq: list[int]) -> np.ndarray:
        out = np.ones(self.n, dtype=bool)
        out[seq] = False
        return out.nonzero()[0]

    def insert_dt(self, nodes: np.ndarray, e: np.ndarray, out: np.ndarray) -> np.ndarray:
        """(m + 1, len(out)): time added by inserting out[j] on route edge k."""
        d, t_obs = self.d, self.p.t_obs_s
        return d[nodes[:-1, None], out] + t_obs[out] + d[out[:, None], nodes[1:]].T - e[:, None]

    def set_moves(self, seq: list[int], nodes: np.ndarray, e: np.ndarray) -> list[tuple]:
        """Insert an unvisited group, remove one, swap one in for one out (in its place or
        on the best other edge): (dv, dt, tag)."""
        p, d = self.p, self.d
        sq = nodes[1:-1]
        out = self.unvisited(seq)
        rm_dt = d[nodes[:-2], nodes[2:]] - e[:-1] - e[1:] - p.t_obs_s[sq]
        moves: list[tuple] = [(-p.values[sq], rm_dt, ("rm", None))] if sq.size else []
        if not out.size:
            return moves
        to_out = d[nodes[:-1, None], out] + p.t_obs_s[out]  # (m + 1, out): nodes[k] -> out
        from_out = d[out[:, None], nodes[1:]].T  # (m + 1, out): out -> nodes[k + 1]
        ins = to_out + from_out - e[:, None]  # insert out[j] on edge k (before nodes[k + 1])
        moves.append((p.values[out][None].repeat(ins.shape[0], axis=0), ins, ("ins", out)))
        if not sq.size:
            return moves
        dv = p.values[out][None] - p.values[sq][:, None]
        dt = to_out[:-1] + from_out[1:] - (e[:-1] + e[1:] + p.t_obs_s[sq])[:, None]
        moves.append((dv, dt, ("swap", out)))
        if sq.size >= 2:  # remove seq[i], insert out[j] on its best edge k not in {i, i + 1}
            top = ins.argsort(axis=0, kind="stable")[:3]  # (3, out)
            i = np.arange(sq.size)[:, None, None]
            first = ((top[None] != i) & (top[None] != i + 1)).argmax(axis=1)  # (m, out)
            k = top[first, np.arange(out.size)[None]]
            dt = rm_dt[:, None] + ins[k, np.arange(out.size)[None]]
            moves.append((dv, dt, ("move", (out, k))))
        return moves

    def order_moves(self, nodes: np.ndarray, e: np.ndarray, full: bool) -> list[tuple]:
        """2-opt; with ``full`` instead exchange of two groups and relocation of 1-3 groups
        (either way round)."""
        m = nodes.size - 2
        if m < 2:
            return []
        ix = self.indices(m)
        dm = self.d[nodes[:, None], nodes[None, :]].ravel()
        back = dm[np.arange(1, m + 2) * (m + 2) + np.arange(m + 1)]
        back[0] = back[-1] = 0.0  # start/goal edges never lie inside a reversed segment
        fwd_c, bwd_c = np.zeros(m + 2), np.zeros(m + 2)
        e.cumsum(out=fwd_c[1:])
        back.cumsum(out=bwd_c[1:])
        if not full:
            oi, oj = ix.two_i, ix.two_j
            inner = (bwd_c[oj] - bwd_c[oi + 1]) - (fwd_c[oj] - fwd_c[oi + 1])
            dt = dm[ix.two_add[0]] + dm[ix.two_add[1]] - e[oi] - e[oj] + inner
            return [(None, dt, ("2opt", (oi, oj)))]
        moves = []
        if ix.x_i.size:
            xi, xj = ix.x_i, ix.x_j
            dt = (dm[ix.x_add[0]] + dm[ix.x_add[1]] + dm[ix.x_add[2]] + dm[ix.x_add[3]]
                  - e[xi] - e[xi + 1] - e[xj] - e[xj + 1])
            moves.append((None, dt, ("xchg", (xi, xj))))
        ri, rl, rk, two = ix.r_i, ix.r_ln, ix.r_k, ix.r_two
        cut = dm[ix.r_cut] - e[ri] - e[ri + rl] - e[rk]
        moves.append((None, cut + dm[ix.r_fwd[0]] + dm[ix.r_fwd[1]],
                      ("reloc", (ri, rl, rk, False))))
        inner = ((bwd_c[ri + rl] - bwd_c[ri + 1]) - (fwd_c[ri + rl] - fwd_c[ri + 1]))[two]
        dt = cut[two] + dm[ix.r_rev[0]] + dm[ix.r_rev[1]] + inner
        moves.append((None, dt, ("reloc", (ri[two], rl[two], rk[two], True))))
        return moves

    def best_move(self, seq: list[int], key: tuple[float, float], full: bool
                  ) -> tuple[list[int], tuple[float, float]] | None:
        """The best neighbour under the shared tie-breaking and its key, if it improves on
        ``seq`` (whose key is ``key``): set moves and 2-opt, or (``full``) the costlier
        exchange and relocation moves."""
        p = self.p
        nodes = np.array([self.s] + seq + [self.g])
        e = self.d[nodes[:-1], nodes[1:]]
        sq = np.array(seq, dtype=int)
        t0 = float(e.sum() + p.t_obs_s[sq].sum()) if seq else float(p.t_start_goal_s)
        v0 = float(p.values[sq].sum()) if seq else 0.0
        moves = self.order_moves(nodes, e, full)
        if not full:
            moves = self.set_moves(seq, nodes, e) + moves
        if not moves:
            return None
        sizes = [mv[1].size for mv in moves]
        ends = np.cumsum(sizes)
        dt = np.concatenate([mv[1].ravel() for mv in moves])
        self.evals += dt.size
        self.work += dt.size + CALL_WORK
        t_new = t0 + dt
        if full:  # order moves keep the set, hence V
            u_new = self._u(np.full(dt.size, v0), t_new)
        else:
            dv = np.concatenate([mv[0].ravel() if mv[0] is not None else np.zeros(mv[1].size)
                                 for mv in moves])
            u_new = self._u(v0 + dv, t_new)
        top = float(u_new.max())
        near = (u_new >= top - 1e-9 * max(1.0, abs(top))) if math.isfinite(top) else \
            ~np.isnan(t_new)
        flat = int(np.where(near, t_new, np.inf).argmin())  # first of the shortest near top
        which = int(np.searchsorted(ends, flat, side="right"))
        local = flat - (int(ends[which - 1]) if which else 0)
        cand = self._apply(seq, moves[which], local)
        cand_key = self.key(cand)
        if self.better(cand_key, cand, key, seq):
            return cand, cand_key
        return None

    @staticmethod
    def _apply(seq: list[int], move: tuple, flat: int) -> list[int]:
        """The sequence after move ``flat`` (index into its dt array) of a move family."""
        _, dt, (kind, arg) = move
        if kind == "ins":
            pos, j = divmod(flat, dt.shape[1])
            return seq[:pos] + [int(arg[j])] + seq[pos:]
        if kind == "rm":
            return seq[:flat] + seq[flat + 1:]
        if kind == "swap":
            i, j = divmod(flat, dt.shape[1])
            return seq[:i] + [int(arg[j])] + seq[i + 1:]
        if kind == "move":
            i, j = divmod(flat, dt.shape[1])
            h, k = [int(arg[0][j])], int(arg[1][i, j])
            if k < i:
                return seq[:k] + h + seq[k:i] + seq[i + 1:]
            return seq[:i] + seq[i + 1:k] + h + seq[k:]
        if kind == "2opt":
            i, j = int(arg[0][flat]), int(arg[1][flat])
            return seq[:i] + seq[i:j][::-1] + seq[j:]
        if kind == "xchg":
            i, j = int(arg[0][flat]), int(arg[1][flat])
            out = list(seq)
            out[i], out[j] = out[j], out[i]
            return out
        i, ln, k = int(arg[0][flat]), int(arg[1][flat]), int(arg[2][flat])
        seg = seq[i:i + ln][::-1] if arg[3] else seq[i:i + ln]
        if k < i:
            return seq[:k] + seg + seq[k:i] + seq[i + ln:]
        return seq[:i] + seq[i + ln:k] + seg + seq[k:]

    def local_search(self, seq: list[int]) -> tuple[list[int], tuple, str | None]:
        """Best-improvement descent, the costly moves only where the cheap ones are stuck;
        stops early (with its reason) when out of budget."""
        key = self.key(seq)
        while (stop := self.out_of_budget()) is None:
            nxt = self.best_move(seq, key, False)
            if nxt is None and (stop := self.out_of_budget()) is None:
                nxt = self.best_move(seq, key, True)
            if nxt is None:
                break
            seq, key = nxt
        return seq, key, stop

    def construct(self, seq: list[int], tabu: tuple[int, ...] = ()) -> list[int]:
        """Greedy insertion into ``seq`` (never of a ``tabu`` group) by U gained per second
        added (the U-best move alone fills a deadline with far, valuable groups first)."""
        p = self.p
        while (out := self.unvisited(list(seq) + list(tabu))).size and \
                self.out_of_budget() is None:
            nodes = np.array([self.s] + seq + [self.g])
            e = self.d[nodes[:-1], nodes[1:]]
            v0 = float(p.values[seq].sum())
            t0 = float(e.sum() + p.t_obs_s[seq].sum()) if seq else float(p.t_start_goal_s)
            u0 = self._u(np.array([v0]), np.array([t0]))[0]
            if not math.isfinite(u0):
                break
            dt = self.insert_dt(nodes, e, out)
            self.evals += dt.size
            self.work += dt.size + CALL_WORK
            gain = self._u(v0 + p.values[out][None].repeat(dt.shape[0], axis=0), t0 + dt) - u0
            if not np.any(gain > 0):
                break
            rate = np.where(gain > 0, gain / np.maximum(dt, 1e-9), -np.inf)
            pos, j = divmod(int(rate.argmax()), out.size)
            seq = seq[:pos] + [int(out[j])] + seq[pos:]
        return seq

    def perturb(self, seq: list[int]) -> tuple[list[int], tuple[int, ...]]:
        """A random kick and the groups it removed (kept out of the greedy repair, which
        would otherwise mostly put them back): drop a random run of up to a quarter of the
        route or (half the time) random groups, maybe add an unvisited one, and maybe apply
        a double bridge."""
        rng, seq = self.rng, list(seq)
        m = len(seq)
        if m and rng.random() < 0.5:
            ln, i = int(rng.integers(1, max(2, m // 4 + 1))), int(rng.integers(m))
            kept = seq[:i] + seq[i + ln:]
        else:
            kept = list(seq)
            if kept and rng.random() < 0.5:
                for _ in range(min(int(rng.integers(1, max(2, m // 3 + 1))), m)):
                    kept.pop(int(rng.integers(len(kept))))
            out = [g for g in range(self.n) if g not in kept]
            if out and rng.random() < 0.7:
                kept.insert(int(rng.integers(len(kept) + 1)), out[int(rng.integers(len(out)))])
        if len(kept) >= 4 and rng.random() < 0.5:  # double bridge
            a, b, c = sorted(int(x) for x in rng.choice(np.arange(1, len(kept)), 3,
                                                        replace=False))
            kept = kept[:a] + kept[c:] + kept[b:c] + kept[a:b]
        return kept, tuple(sorted(set(seq) - set(kept)))


def anytime(problem: OrderProblem, rng: np.random.Generator, max_iters: int = 200, *,
            budget: SearchBudget | None = None) -> SearchResult:
    """Greedy insertion + local search + iterated local search (module docstring).

    Stops at the first of: the bound certifies the best U ("certified", checked after each
    local search), ``max_iters`` perturbation rounds ("iterations"), ``budget.max_work``
    ("work budget"), ``budget.time_s`` ("time budget"); ``meta['stop']`` says which."""
    budget = budget if budget is not None else SearchBudget()
    t0_s = budget.clock() if budget.time_s is not None and budget.clock is not None else 0.0
    ub = upper_bound(problem)
    if problem.n == 0:
        return _result(problem, [], "anytime", True, ub, evaluations=0, work=0, iterations=0,
                       stop="certified")
    a = _Anytime(problem, rng, budget, t0_s)
    best, best_k, stop = a.local_search(a.construct([]))
    cur, cur_k = best, best_k
    iters = 0
    while stop is None:
        if certified(ub, best_k[0]):
            stop = "certified"
        elif iters >= max_iters:
            stop = "iterations"
        else:
            cand, k, stop = a.local_search(a.construct(*a.perturb(cur)))
            iters += 1
            if a.better(k, cand, cur_k, cur) or rng.random() < 0.05:
                cur, cur_k = cand, k
            if a.better(k, cand, best_k, best):
                best, best_k = cand, k
    if certified(ub, best_k[0]):
        stop = "certified"
    res = _result(problem, best, "anytime", False, ub, evaluations=a.evals, work=a.work,
                  iterations=iters, stop=stop)
    res.exact = bool(math.isfinite(res.utility) and certified(ub, res.utility))
    return res


def solve_order(problem: OrderProblem, method: str = "auto",
                rng: np.random.Generator | None = None, max_iters: int = 200, *,
                budget: SearchBudget | None = None) -> SearchResult:
    """auto: exact DP up to 18 groups, anytime beyond; or 'brute_force'/'exact_dp'/'anytime'.

    ``max_iters`` and ``budget`` apply to the anytime search only."""
    if method == "brute_force":
        return brute_force(problem)
    if method == "exact_dp" or (method == "auto" and problem.n <= MAX_DP_GROUPS):
        return exact_dp(problem)
    if method in ("anytime", "auto"):
        return anytime(problem, rng if rng is not None else np.random.default_rng(0), max_iters,
                       budget=budget)
    raise ValueError(f"unknown search method {method!r}")


def early_value_order(problem: OrderProblem, res: SearchResult,
                      keep_slack_fraction: float = KEEP_SLACK_FRACTION) -> SearchResult:
    """The order of the chosen groups that collects their value earliest, at the same U.

    For a fixed set of groups U is the same for every order whose end stays before t_limit
    (the loss is 0 there, soft or hard), so the minimum-time order is only one of many
    equally good ones, and it often leaves a sure candidate for last behind regions whose
    value is only expected. The plan is re-planned after every group and its estimates are
    uncertain: value planned late is value at risk, and when time runs out the deadline
    guard drops the groups planned last. So among the orders of the chosen set that still
    end before t_limit (keeping ``keep_slack_fraction`` of the minimum-time order's slack;
    default none: U is what the plan promises), this one minimises the value-weighted
    completion time sum_g V_g t_end(g) (ties within rounding: shorter, then
    lexicographically smaller). Without a deadline, or without slack, the candidates are
    the orders that take no longer than ``res`` (up to rounding; one that changes U is not
    taken): for the exact DP's minimum-time order, its ties, such as the mirror image that
    every plan made at home has (start = goal), told apart by when they collect their value
    and not by the last bits of their sums. One group, or more than
    ``EARLY_VALUE_MAX_GROUPS``: ``res`` unchanged."""
    seq = list(res.sequence)
    if not (2 <= len(seq) <= EARLY_VALUE_MAX_GROUPS) or not math.isfinite(res.utility):
        return res
    loss = problem.loss
    slack_s = loss.t_limit_s - problem.elapsed_s - res.time_s \
        if loss.kind in ("soft", "hard") else 0.0
    perms = np.array(list(itertools.permutations(sorted(seq))), dtype=np.int64)  # lex order
    t = problem.t_from_start_s[perms[:, 0]] + problem.t_obs_s[perms[:, 0]]
    weighted = problem.values[perms[:, 0]] * t
    for j in range(1, len(seq)):
        t = t + problem.t_between_s[perms[:, j - 1], perms[:, j]] + problem.t_obs_s[perms[:, j]]
        weighted = weighted + problem.values[perms[:, j]] * t
    total = t + problem.t_to_goal_s[perms[:, -1]]
    if slack_s > 0.0:
        ok = np.isfinite(total) & (total < res.time_s + (1.0 - keep_slack_fraction) * slack_s)
    else:
        ok = np.isfinite(total) & (total <= _tie_ceiling(res.time_s))
    if not np.any(ok):
        return res
    idx = np.flatnonzero(ok)
    idx = idx[weighted[idx] <= _tie_ceiling(float(np.min(weighted[idx])))]
    idx = idx[total[idx] <= _tie_ceiling(float(np.min(total[idx])))]
    best = [int(g) for g in perms[idx[0]]]  # ties within rounding: the first in lex order
    if best == seq:
        return res
    out = _result(problem, best, res.method, res.exact, res.upper_bound, **res.meta)
    if not u_close(out.utility, res.utility):  # same set, same time or no loss: cannot be
        return res
    out.meta["reordered_from"] = seq
    return out
