"""Order search: exhaustive (the paper's reference), exact subset DP, and anytime.

Exact DP (Held-Karp over subsets). U is not additive when L is nonlinear, but V depends only
on the set of groups and L is monotone non-decreasing, so for a fixed set the best order is
the one of minimum total time. The DP therefore keeps, for every (subset, last group), the
minimum time of a route from the start covering the subset and ending at that group; adding
the return to the goal gives the minimum time per subset, and the best plan is the best
subset under U. O(2^N N^2) time, 2^N N memory: N <= 18.

Anytime (any N): greedy best-U insertion, then local search (insert, remove, swap in/out,
relocate segments of 1-3 groups, 2-opt), then iterated local search with seeded random
perturbations for ``max_iters`` rounds, keeping the best plan so far. Deterministic given the
Generator. It also returns an upper bound on U: the route time of any set S is at least
c0 + sum_{g in S} w_g (every node has one edge in and one out; half the cheapest in + out per
node), so U(S) <= V(S) - L(elapsed + c0 + W(S)); over S this is bounded by a fractional
knapsack in (V, w), evaluated per segment of its breakpoints (V at the segment's end, L at
its start: both monotone), with every segment split in 8.
"""

from __future__ import annotations

import itertools
import math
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
        i = int(near[np.argmin(t[near])])  # first minimum: lexicographically smallest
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
    parent = np.full((size, n), -1, dtype=np.int16)
    bits = 1 << np.arange(n)
    best[bits, np.arange(n)] = problem.t_from_start_s + problem.t_obs_s
    masks = np.arange(size)
    pop = np.zeros(size, dtype=np.int16)
    for b in range(n):
        pop += ((masks >> b) & 1).astype(np.int16)
    between = np.where(np.isfinite(problem.t_between_s), problem.t_between_s, np.inf)
    for k in range(2, n + 1):
        layer = masks[pop == k]
        for h in range(n):
            sel = layer[(layer >> h) & 1 == 1]
            prev = sel ^ (1 << h)
            cand = best[prev] + between[:, h][None, :]
            arg = np.argmin(cand, axis=1)
            best[sel, h] = cand[np.arange(sel.size), arg] + problem.t_obs_s[h]
            parent[sel, h] = arg
    total = best + problem.t_to_goal_s[None, :]
    last = np.argmin(total, axis=1)
    t_set = total[masks, last]
    t_set[0] = problem.t_start_goal_s
    v_set = np.zeros(size)
    for b in range(n):
        v_set += np.where((masks >> b) & 1, problem.values[b], 0.0)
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
    tmin = float(np.min(t_near))
    near = near[t_near <= tmin + 1e-9 * max(1.0, abs(tmin))]
    near = near[pop[near] == pop[near].min()]
    seqs = [_reconstruct(int(m), int(last[m]), parent) for m in near]
    seq = min(seqs, key=lambda s: (problem.route_time(s), tuple(s)))
    return _result(problem, seq, "exact_dp", True)


def _reconstruct(mask: int, last: int, parent: np.ndarray) -> list[int]:
    seq = []
    while mask:
        seq.append(last)
        p = int(parent[mask, last])
        mask ^= 1 << last
        last = p
    return seq[::-1]


def upper_bound(problem: OrderProblem, splits: int = 8) -> float:
    """An upper bound on the best U over all plans (module docstring)."""
    n = problem.n
    _, _, _, u_empty = problem.evaluate([])
    if n == 0:
        return u_empty
    d = problem.node_matrix()
    dd = d.copy()
    np.fill_diagonal(dd, np.inf)
    min_in = dd[:, :n + 2].min(axis=0)
    min_out = dd.min(axis=1)
    min_in = np.where(np.isfinite(min_in), min_in, 0.0)
    min_out = np.where(np.isfinite(min_out), min_out, 0.0)
    c0 = 0.5 * (min_out[n] + min_in[n + 1])
    w = problem.t_obs_s + 0.5 * (min_in[:n] + min_out[:n])
    v = problem.values
    keep = v > 0  # groups of non-positive value never raise the bound
    w, v = w[keep], v[keep]
    best = u_empty
    loss = problem.loss
    if w.size == 0:
        return max(best, -loss(problem.elapsed_s + c0))
    order = np.lexsort((w, -v / np.maximum(w, 1e-12)))
    cw = np.concatenate([[0.0], np.cumsum(w[order])])
    cv = np.concatenate([[0.0], np.cumsum(v[order])])
    for i in range(cw.size - 1):
        edges = np.linspace(cw[i], cw[i + 1], splits + 1)
        fv = np.interp(edges, cw, cv)
        for j in range(splits):
            lv = loss(problem.elapsed_s + c0 + edges[j])
            if math.isfinite(lv):
                best = max(best, float(fv[j + 1]) - lv)
    return best


class _Anytime:
    """Iterated local search over (set, order) with vectorised move evaluation."""

    def __init__(self, problem: OrderProblem, rng: np.random.Generator) -> None:
        self.p = problem
        self.rng = rng
        self.n = problem.n
        self.d = problem.node_matrix()
        self.s, self.g = self.n, self.n + 1
        self.evals = 0

    def key(self, seq: list[int]) -> tuple[float, float]:
        _, t, _, u = self.p.evaluate(seq)
        return u, t

    def better(self, a: tuple, sa: list[int], b: tuple, sb: list[int]) -> bool:
        return is_better(a[0], a[1], sa, b[0], b[1], sb)

    def _u(self, v: np.ndarray, t: np.ndarray) -> np.ndarray:
        loss = self.p.loss.vec(self.p.elapsed_s + t)
        ok = np.isfinite(loss) & np.isfinite(t)
        return np.where(ok, v - np.where(ok, loss, 0.0), -np.inf)

    def best_move(self, seq: list[int]) -> list[int] | None:
        """The best neighbour (insert, remove, swap, relocate 1-3, 2-opt), if it improves."""
        p, d = self.p, self.d
        m = len(seq)
        nodes = np.array([self.s] + seq + [self.g])
        e = d[nodes[:-1], nodes[1:]]
        sq = np.array(seq, dtype=int)
        t0 = float(e.sum() + p.t_obs_s[sq].sum()) if m else float(p.t_start_goal_s)
        v0 = float(p.values[sq].sum()) if m else 0.0
        out = np.setdiff1d(np.arange(self.n), sq)
        moves: list[tuple[np.ndarray, np.ndarray, object]] = []
        if out.size:  # insert out[j] before nodes[pos + 1]
            dt = (d[nodes[:-1]][:, out] + p.t_obs_s[out][None] + d[out][:, nodes[1:]].T
                  - e[:, None])
            dv = np.broadcast_to(p.values[out][None], dt.shape)
            moves.append((dv, dt, ("ins", out)))
        if m:
            rm_dt = d[nodes[:-2], nodes[2:]] - e[:-1] - e[1:] - p.t_obs_s[sq]
            moves.append((-p.values[sq], rm_dt, ("rm", None)))
            if out.size:
                dt = (d[nodes[:-2]][:, out] + d[out][:, nodes[2:]].T + p.t_obs_s[out][None]
                      - (e[:-1] + e[1:] + p.t_obs_s[sq])[:, None])
                dv = p.values[out][None] - p.values[sq][:, None]
                moves.append((dv, dt, ("swap", out)))
        if m >= 2:  # 2-opt: reverse seq[i:j], 0 <= i < j - 1 < m
            back = d[nodes[1:], nodes[:-1]].copy()
            back[0] = back[-1] = 0.0  # start/goal edges never lie inside a reversed segment
            fwd_c = np.concatenate([[0.0], np.cumsum(e)])
            bwd_c = np.concatenate([[0.0], np.cumsum(back)])
            ii, jj = np.meshgrid(np.arange(m), np.arange(m + 1), indexing="ij")
            valid = jj >= ii + 2
            ii, jj = ii[valid], jj[valid]
            inner_f = fwd_c[jj] - fwd_c[ii + 1]
            inner_b = bwd_c[jj] - bwd_c[ii + 1]
            dt = (d[nodes[ii], nodes[jj]] + d[nodes[ii + 1], nodes[jj + 1]] - e[ii] - e[jj]
                  + inner_b - inner_f)
            moves.append((np.zeros_like(dt), dt, ("2opt", (ii, jj))))
            for ln in (1, 2, 3):
                for i in range(m - ln + 1):
                    rest = np.concatenate([nodes[:i + 1], nodes[i + ln + 1:]])
                    a, b = seq[i], seq[i + ln - 1]
                    rm = d[nodes[i], nodes[i + ln + 1]] - e[i] - e[i + ln]
                    ins = d[rest[:-1], a] + d[b, rest[1:]] - d[rest[:-1], rest[1:]]
                    dt = rm + ins
                    dt[i] = np.inf  # reinserting in place
                    moves.append((np.zeros_like(dt), dt, ("reloc", (i, ln))))
        best = None
        for dv, dt, tag in moves:
            t_new = t0 + dt
            u_new = self._u(v0 + dv, t_new)
            flat = int(np.lexsort((t_new.ravel(), -u_new.ravel()))[0])
            k = (float(u_new.ravel()[flat]), float(t_new.ravel()[flat]))
            if best is None or is_better(k[0], k[1], (), best[0][0], best[0][1], ()):
                best = (k, tag, flat, dt.shape)
        self.evals += sum(mv[1].size for mv in moves)
        if best is None:
            return None
        _, (kind, arg), flat, shape = best
        if kind == "ins":
            pos, j = divmod(flat, shape[1])
            cand = seq[:pos] + [int(arg[j])] + seq[pos:]
        elif kind == "rm":
            cand = seq[:flat] + seq[flat + 1:]
        elif kind == "swap":
            i, j = divmod(flat, shape[1])
            cand = seq[:i] + [int(arg[j])] + seq[i + 1:]
        elif kind == "2opt":
            i, j = int(arg[0][flat]), int(arg[1][flat])
            cand = seq[:i] + seq[i:j][::-1] + seq[j:]
        else:
            i, ln = arg
            seg, rest = seq[i:i + ln], seq[:i] + seq[i + ln:]
            cand = rest[:flat] + seg + rest[flat:]
        if self.better(self.key(cand), cand, self.key(seq), seq):
            return cand
        return None

    def local_search(self, seq: list[int]) -> tuple[list[int], tuple]:
        while True:
            nxt = self.best_move(seq)
            if nxt is None:
                return seq, self.key(seq)
            seq = nxt

    def perturb(self, seq: list[int]) -> list[int]:
        seq = list(seq)
        if seq and self.rng.random() < 0.5:
            k = int(self.rng.integers(1, max(2, len(seq) // 3 + 1)))
            for _ in range(min(k, len(seq))):
                seq.pop(int(self.rng.integers(len(seq))))
        out = [g for g in range(self.n) if g not in seq]
        if out and self.rng.random() < 0.7:
            g = out[int(self.rng.integers(len(out)))]
            seq.insert(int(self.rng.integers(len(seq) + 1)), g)
        if len(seq) >= 4 and self.rng.random() < 0.5:  # double bridge
            a, b, c = sorted(int(x) for x in self.rng.choice(np.arange(1, len(seq)), 3,
                                                             replace=False))
            seq = seq[:a] + seq[c:] + seq[b:c] + seq[a:b]
        return seq


def anytime(problem: OrderProblem, rng: np.random.Generator, max_iters: int = 200
            ) -> SearchResult:
    """Greedy insertion + local search + iterated local search (module docstring)."""
    n = problem.n
    ub = upper_bound(problem)
    if n == 0:
        return _result(problem, [], "anytime", True, ub)
    a = _Anytime(problem, rng)
    best, best_k = a.local_search([])
    cur, cur_k = best, best_k
    for _ in range(max_iters):
        cand, k = a.local_search(a.perturb(cur))
        if a.better(k, cand, cur_k, cur) or rng.random() < 0.05:
            cur, cur_k = cand, k
        if a.better(k, cand, best_k, best):
            best, best_k = cand, k
    res = _result(problem, best, "anytime", False, ub, evaluations=a.evals,
                  iterations=max_iters)
    res.exact = bool(math.isfinite(res.utility) and ub - res.utility <= 1e-9)
    return res


def solve_order(problem: OrderProblem, method: str = "auto",
                rng: np.random.Generator | None = None, max_iters: int = 200) -> SearchResult:
    """auto: exact DP up to 18 groups, anytime beyond; or 'brute_force'/'exact_dp'/'anytime'."""
    if method == "brute_force":
        return brute_force(problem)
    if method == "exact_dp" or (method == "auto" and problem.n <= MAX_DP_GROUPS):
        return exact_dp(problem)
    if method in ("anytime", "auto"):
        return anytime(problem, rng if rng is not None else np.random.default_rng(0), max_iters)
    raise ValueError(f"unknown search method {method!r}")


def early_value_order(problem: OrderProblem, res: SearchResult,
                      keep_slack_fraction: float = KEEP_SLACK_FRACTION) -> SearchResult:
    """Under a deadline, the order of the chosen groups that collects their value earliest.

    For a fixed set of groups U is the same for every order whose end stays before t_limit
    (the loss is 0 there, soft or hard), so the minimum-time order is only one of many
    equally good ones, and it often leaves a sure candidate for last behind regions whose
    value is only expected. The plan is re-planned after every group and its estimates are
    uncertain: value planned late is value at risk, and when time runs out the deadline
    guard drops the groups planned last. So among the orders of the chosen set that still
    end before t_limit (keeping ``keep_slack_fraction`` of the minimum-time order's slack;
    default none: U is what the plan promises), this one minimises the value-weighted
    completion time sum_g V_g t_end(g) (ties: shorter, then lexicographically smaller). No
    deadline, no slack, one group, or more than ``EARLY_VALUE_MAX_GROUPS``: ``res``
    unchanged."""
    seq = list(res.sequence)
    loss = problem.loss
    if loss.kind not in ("soft", "hard") or not (2 <= len(seq) <= EARLY_VALUE_MAX_GROUPS) \
            or not math.isfinite(res.utility):
        return res
    slack_s = loss.t_limit_s - problem.elapsed_s - res.time_s
    if not slack_s > 0.0:
        return res
    cap_s = res.time_s + (1.0 - keep_slack_fraction) * slack_s
    perms = np.array(list(itertools.permutations(seq)), dtype=np.int64)
    t = problem.t_from_start_s[perms[:, 0]] + problem.t_obs_s[perms[:, 0]]
    weighted = problem.values[perms[:, 0]] * t
    for j in range(1, len(seq)):
        t = t + problem.t_between_s[perms[:, j - 1], perms[:, j]] + problem.t_obs_s[perms[:, j]]
        weighted = weighted + problem.values[perms[:, j]] * t
    total = t + problem.t_to_goal_s[perms[:, -1]]
    ok = np.isfinite(total) & (total < cap_s)
    if not np.any(ok):
        return res
    idx = np.flatnonzero(ok)
    order = np.lexsort((total[idx], weighted[idx]))
    best = [int(g) for g in perms[idx[order[0]]]]
    if best == seq:
        return res
    out = _result(problem, best, res.method, res.exact, res.upper_bound, **res.meta)
    if not u_close(out.utility, res.utility):  # the loss is 0 for both: cannot happen
        return res
    out.meta["reordered_from"] = seq
    return out
