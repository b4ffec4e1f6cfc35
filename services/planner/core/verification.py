"""Eq. (1): minimum expected time to verify one object candidate.

The recurrence of the paper, with travel times in place of dist / v_robot:

    t*(Y, R) = min_{X in R} [ c(Y, X) + t_verify + P(X) * exit(X)
                              + (1 - P(X)) * t*(X, R - {X}) ]
    t*(Y, {}) = give_up(Y)

For eq. (1) itself exit(X) = give_up(X) = c(X, X_g): after a success the robot goes to the
subgoal; when every viewpoint failed it goes there too (the recurrence's base case, which the
paper leaves implicit). The parallel strategy (``group_verification``) reuses the same
recurrence with another exit cost.

Solvers:
- ``solve_dp``: direct evaluation over all subsets (Held-Karp style, numpy), exponential in
  memory, used as the reference for up to ~16 viewpoints.
- ``solve_bnb``: exact depth-first branch and bound over the same recurrence, with memoisation
  on (position, remaining set) and an admissible lower bound (below). It is exact up to an
  absolute tolerance ``eps_s`` (certified: the value returned is within eps_s of t*), which
  makes 24 viewpoints tractable because a branch reached with probability q only matters
  through q times its cost. A node budget bounds the work; if it is hit the result is still a
  feasible policy's expected time and ``gap_s`` certifies its distance to the optimum.

Lower bound (admissible): any policy visits a sequence X_1..X_k of R. Its expected cost is
sum_k Q_{k-1} (c(X_{k-1}, X_k) + t_v + P_k exit_k) + Q_n give_up(X_n), with Q the product of
failure probabilities. c(X_{k-1}, X_k) >= w(X_k) := the smallest travel time into X_k from any
other point; Q_n is the same for every order; and min over orders of sum_k Q_{k-1} a_k is
attained by sorting a_k / P_k ascending (the classic sequential-testing exchange argument).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

INF = math.inf
BIG_S = 1e9  # stands in for an unreachable travel time inside the search


@dataclass(frozen=True)
class ChainProblem:
    """One instance of the recurrence; all times in seconds, indices into the viewpoints.

    p: (n,) success probability per viewpoint; c_vv: (n, n) travel time between viewpoints;
    c_start: (n,) travel time from the start; exit_s: (n,) cost after a success at a viewpoint;
    give_up_s: (n,) cost when no viewpoint is left; give_up_start_s: cost if n == 0.
    """

    p: np.ndarray
    c_vv: np.ndarray
    c_start: np.ndarray
    exit_s: np.ndarray
    give_up_s: np.ndarray
    give_up_start_s: float
    t_verify_s: float

    @property
    def n(self) -> int:
        return int(self.p.shape[0])


def make_eq1_problem(
    p: np.ndarray,
    c_vv: np.ndarray,
    c_start: np.ndarray,
    c_goal: np.ndarray,
    c_start_goal_s: float,
    t_verify_s: float,
) -> ChainProblem:
    """Eq. (1) for one candidate: exit and give-up both go to the subgoal X_g."""
    c_goal = np.asarray(c_goal, dtype=float)
    return ChainProblem(
        p=np.clip(np.asarray(p, dtype=float), 0.0, 1.0),
        c_vv=np.asarray(c_vv, dtype=float),
        c_start=np.asarray(c_start, dtype=float),
        exit_s=c_goal,
        give_up_s=c_goal,
        give_up_start_s=float(c_start_goal_s),
        t_verify_s=float(t_verify_s),
    )


@dataclass
class ChainSolution:
    """Expected time, the policy (viewpoint order to try) and its certificate."""

    expected_time_s: float
    sequence: list[int]
    exact: bool
    gap_s: float
    nodes: int = 0
    meta: dict = field(default_factory=dict)

    @property
    def first(self) -> int | None:
        """Index of the first viewpoint to visit (the action to execute next)."""
        return self.sequence[0] if self.sequence else None


def policy_cost(prob: ChainProblem, sequence: list[int]) -> float:
    """Expected time of trying ``sequence`` until a success, then giving up to the goal.

    An eq. (1) policy tries every viewpoint (or stops at one with P = 1); a shorter sequence
    is a policy that gives up early, which eq. (1) does not allow.
    """
    if not sequence:
        return prob.give_up_start_s
    total, reach = 0.0, 1.0
    prev = None
    for x in sequence:
        move = prob.c_start[x] if prev is None else prob.c_vv[prev, x]
        total += reach * (move + prob.t_verify_s + prob.p[x] * prob.exit_s[x])
        reach *= 1.0 - prob.p[x]
        prev = x
    return total + reach * prob.give_up_s[prev]


def solve_recursive(prob: ChainProblem) -> float:
    """Literal memoised recursion of eq. (1) (reference for tiny sets, n <= ~10)."""
    n = prob.n
    memo: dict[tuple[int, int], float] = {}

    def t_star(y: int, rem: int) -> float:
        if rem == 0:
            return prob.give_up_start_s if y < 0 else float(prob.give_up_s[y])
        key = (y, rem)
        if key in memo:
            return memo[key]
        best = INF
        for x in range(n):
            if rem >> x & 1:
                move = prob.c_start[x] if y < 0 else prob.c_vv[y, x]
                v = (move + prob.t_verify_s + prob.p[x] * prob.exit_s[x]
                     + (1.0 - prob.p[x]) * t_star(x, rem & ~(1 << x)))
                best = min(best, v)
        memo[key] = best
        return best

    return t_star(-1, (1 << n) - 1)


def solve_dp(prob: ChainProblem) -> ChainSolution:
    """Exact subset DP of the recurrence (reference; memory 2^n * n floats, n <= 18)."""
    n = prob.n
    if n == 0:
        return ChainSolution(prob.give_up_start_s, [], True, 0.0)
    if n > 18:
        raise ValueError(f"solve_dp: n={n} viewpoints is too many for the subset DP (max 18)")
    full = (1 << n) - 1
    # val[mask, y] = t*(y, mask) for y not in mask.
    val = np.full((1 << n, n), INF)
    val[0, :] = prob.give_up_s
    masks = np.arange(1 << n)
    pop = np.array([bin(m).count("1") for m in range(1 << n)])
    imm = prob.t_verify_s + prob.p * prob.exit_s
    fail = 1.0 - prob.p
    c_vv = np.where(np.isfinite(prob.c_vv), prob.c_vv, INF)
    for k in range(1, n + 1):
        layer = masks[pop == k]
        best = np.full((layer.size, n), INF)
        for x in range(n):
            sel = layer[(layer >> x) & 1 == 1]
            if sel.size == 0:
                continue
            rest = val[sel ^ (1 << x), x]
            with np.errstate(invalid="ignore"):
                cand = c_vv[:, x][None, :] + imm[x] + fail[x] * rest[:, None]
            cand = np.where(np.isnan(cand), INF, cand)
            idx = np.searchsorted(layer, sel)
            best[idx] = np.minimum(best[idx], cand)
        val[layer] = best
    # Root from the start, then recover the policy greedily from the table.
    seq: list[int] = []
    rem, y = full, -1
    total = None
    while rem:
        best_v, best_x = INF, -1
        for x in range(n):
            if rem >> x & 1:
                move = prob.c_start[x] if y < 0 else prob.c_vv[y, x]
                v = move + imm[x] + fail[x] * val[rem & ~(1 << x), x]
                if v < best_v:
                    best_v, best_x = v, x
        if total is None:
            total = best_v
        if best_x < 0:
            break
        seq.append(best_x)
        if prob.p[best_x] >= 1.0:
            break
        rem &= ~(1 << best_x)
        y = best_x
    return ChainSolution(float(total), seq, True, 0.0)


class _Bounds:
    """Static pieces of the admissible lower bound (see the module docstring).

    w(X) is the smallest travel time into X from another viewpoint: valid below the root
    (every predecessor there is a viewpoint); the root uses the actual start costs.
    """

    def __init__(self, p: np.ndarray, c_vv: np.ndarray, exit_s: np.ndarray,
                 give_up_s: np.ndarray, t_verify_s: float) -> None:
        n = p.shape[0]
        c = np.where(np.isfinite(c_vv), c_vv, INF).copy()
        np.fill_diagonal(c, INF)
        into = c.min(axis=0) if n > 1 else np.zeros(n)
        into = np.where(np.isfinite(into), into, 0.0)
        a = into + t_verify_s + p * exit_s
        ratio = np.where(p > 0, a / np.maximum(p, 1e-300), INF)
        self.order = np.lexsort((np.arange(n), a, ratio)).tolist()
        self.a = a.tolist()
        self.p = p.tolist()
        self.give_up = np.asarray(give_up_s, dtype=float).tolist()
        # (bit, a, 1 - P, give-up) in the static order: lb's loop reads one tuple per step
        self._items = [(1 << x, self.a[x], 1.0 - self.p[x], self.give_up[x])
                       for x in self.order]

    def child_lbs(self, rem: int) -> dict[int, float]:
        """``{bit: lb(rem - bit)}`` for every viewpoint bit in ``rem``, in one pass.

        The same floating-point operations as calling :meth:`lb` on each child: a child's
        sum shares the parent's prefix up to the removed viewpoint, so the running state
        there is taken once and only the suffix is summed again (half the steps of m calls).
        """
        items = [it for it in self._items if rem & it[0]]
        out: dict[int, float] = {}
        total, q, gmin = 0.0, 1.0, INF
        last = len(items) - 1
        for k, (bit, a, fail, give_up) in enumerate(items):
            if last == 0:
                out[bit] = 0.0
                break
            out[bit] = _bound_sum(items[k + 1:], total, q, gmin)
            total += q * a
            q *= fail
            if give_up < gmin:
                gmin = give_up
        return out

    def lb(self, rem: int) -> float:
        """Lower bound on t*(y, rem) for any viewpoint y."""
        if rem == 0:
            return 0.0
        return _bound_sum([it for it in self._items if rem & it[0]], 0.0, 1.0, INF)


def _bound_sum(items: list[tuple[int, float, float, float]], total: float, q: float,
               gmin: float) -> float:
    """The bound's sum over ``items`` (static order) continued from the running state: the
    sum so far, the probability all before failed, the smallest give-up cost so far."""
    for _bit, a, fail, give_up in items:
        total += q * a
        q *= fail
        if give_up < gmin:
            gmin = give_up
    if q > 0.0:
        total += q * gmin
    return total


class ChainSolver:
    """Branch and bound for the recurrence, exact within eps_s (certified).

    One solver holds everything but the start (P, viewpoint travel times, exit and give-up
    costs, i.e. object, orientation belief, viewpoint pattern and goal), and memoises
    t*(X, R) for viewpoints X: solving from many starts (``solve``) reuses the subtrees.

    Tolerance bookkeeping: a node asked for tolerance tol prunes children whose bound is
    within tol/2 of the incumbent and asks each child for (tol/2)/(1 - P(X)) (the child's
    error is weighted by its failure probability), so the root error is <= eps_s. A node
    whose feasible static-order policy is within tol of its lower bound returns that policy
    at once: this is what collapses the tree at improbable depths. ``max_nodes`` caps the
    work per solver; past it nodes return the static-order policy and the result carries a
    certified gap against the root lower bound instead.
    """

    def __init__(self, p, c_vv, exit_s, give_up_s, t_verify_s: float,
                 eps_s: float = 1e-6, max_nodes: int = 20_000) -> None:
        p = np.asarray(p, dtype=float)
        self.p_arr = np.clip(np.where(np.isfinite(p), p, 0.0), 0.0, 1.0)
        self.n = int(self.p_arr.shape[0])
        self.c_vv = _finite_costs(np.asarray(c_vv, dtype=float).reshape(self.n, self.n))
        self.exit_arr = _finite_costs(np.asarray(exit_s, dtype=float))
        self.give_up_arr = _finite_costs(np.asarray(give_up_s, dtype=float))
        self.t_verify_s = float(t_verify_s)
        self.eps_s = float(eps_s)
        self.max_nodes = int(max_nodes)
        self.bounds = _Bounds(self.p_arr, self.c_vv, self.exit_arr, self.give_up_arr,
                              self.t_verify_s)
        self.fail = [1.0 - v for v in self.bounds.p]
        self.exit_list = self.exit_arr.tolist()
        self.imm = [self.t_verify_s + p_x * e_x
                    for p_x, e_x in zip(self.bounds.p, self.exit_list, strict=True)]
        self.c_rows = self.c_vv.tolist()  # Python floats: the search reads them one by one
        # memo[(y, rem)] = (value, first, tol, static): value within tol of t*(y, rem); static:
        # the value is that of trying rem in the bound's static order.
        self.memo: dict[tuple[int, int], tuple[float, int, float, bool]] = {}
        self.lb_memo: dict[tuple[int, int], float] = {}
        self.lb_cache: dict[int, float] = {}
        self.child_lbs_cache: dict[int, dict[int, float]] = {}
        self.nodes = 0
        self.truncated = False

    def _lb(self, rem: int) -> float:
        v = self.lb_cache.get(rem)
        if v is None:
            v = self.bounds.lb(rem)
            self.lb_cache[rem] = v
        return v

    def _static_policy(self, row, prev: int, rem: int, give_up_start: float):
        total, reach, first = 0.0, 1.0, -1
        for x in self.bounds.order:
            if rem >> x & 1:
                move = row[x] if first < 0 else self.c_rows[prev][x]
                if first < 0:
                    first = x
                total += reach * (move + self.imm[x])
                reach *= self.fail[x]
                prev = x
                if reach == 0.0:
                    return total, first
        end = self.bounds.give_up[prev] if first >= 0 else give_up_start
        return total + reach * end, first

    def _search(self, y: int, rem: int, ub: float, tol: float) -> tuple[float, int, bool]:
        """(value, first, ok): ok -> value within tol of t*(y, rem); else a bound >= ub."""
        if rem == 0:
            return self.bounds.give_up[y], -1, True
        key = (y, rem)
        hit = self.memo.get(key)
        if hit is not None and hit[2] <= tol:
            return hit[0], hit[1], True
        known_lb = self.lb_memo.get(key, -INF)
        if known_lb >= ub:
            return known_lb, -1, False
        node_lb = self._lb(rem)
        if node_lb >= ub:
            return node_lb, -1, False
        row = self.c_rows[y]
        sp_cost, sp_first = self._static_policy(row, y, rem, 0.0)
        if sp_cost - node_lb <= tol:
            self.memo[key] = (sp_cost, sp_first, sp_cost - node_lb, True)
            return sp_cost, sp_first, True
        self.nodes += 1
        if self.nodes > self.max_nodes:
            self.truncated = True
            return sp_cost, sp_first, True
        best, best_x, ok_any = self._expand(row, rem, ub, tol, 0.0)
        if best < ub:
            if hit is None or hit[2] > tol:
                self.memo[key] = (best, best_x, tol, False)
            return best, best_x, True
        lb_memo_v = max(known_lb, ok_any)
        self.lb_memo[key] = lb_memo_v
        return ok_any, -1, False

    def _expand(self, row, rem: int, ub: float, tol: float, _unused: float):
        """Children of a node, best first; returns (best, best_x, lower bound if none < ub)."""
        fail, imm = self.fail, self.imm
        lbs = self.child_lbs_cache.get(rem)
        if lbs is None:
            lbs = self.bounds.child_lbs(rem)
            self.child_lbs_cache[rem] = lbs
            cache = self.lb_cache
            for bit, v in lbs.items():
                cache.setdefault(rem & ~bit, v)
        children = []
        for x in range(self.n):
            if rem >> x & 1:
                bit = 1 << x
                base = row[x] + imm[x]
                lbc = base + (fail[x] * lbs[bit] if fail[x] > 0.0 else 0.0)
                children.append((lbc, x, base, rem & ~bit))
        children.sort()
        half = 0.5 * tol
        best, best_x, lower = INF, -1, INF
        for lbc, x, base, r2 in children:
            thr = min(best, ub)
            if lbc >= thr - half:
                lower = min(lower, lbc)
                break
            if fail[x] == 0.0:
                val, ok = base, True
            else:
                cv, _, ok = self._search(x, r2, (thr - base) / fail[x], half / fail[x])
                val = base + fail[x] * cv
            if ok and val < best:
                best, best_x = val, x
            elif not ok:
                lower = min(lower, val)
        return best, best_x, min(best, lower)

    def _policy_cost(self, row: list[float], sequence: list[int], give_up_start_s: float
                     ) -> float:
        """:func:`policy_cost` on the solver's Python floats (the same operations, so the
        same number, without a numpy scalar per step)."""
        if not sequence:
            return give_up_start_s
        p, exit_s, t_v = self.bounds.p, self.exit_list, self.t_verify_s
        total, reach, prev = 0.0, 1.0, -1
        for x in sequence:
            move = row[x] if prev < 0 else self.c_rows[prev][x]
            total += reach * (move + t_v + p[x] * exit_s[x])
            reach *= 1.0 - p[x]
            prev = x
        return total + reach * self.bounds.give_up[prev]

    def solve(self, c_start, give_up_start_s: float) -> ChainSolution:
        """t* from a start with travel times c_start (n,) to the viewpoints."""
        n = self.n
        if n == 0:
            return ChainSolution(float(give_up_start_s), [], True, 0.0)
        row = _finite_costs(np.asarray(c_start, dtype=float).reshape(n)).tolist()
        give_up_start_s = _finite_cost(float(give_up_start_s))
        full = (1 << n) - 1
        nodes0 = self.nodes
        truncated0 = self.truncated
        self.truncated = False
        best, best_x, _ = self._expand(row, full, INF, self.eps_s, 0.0)
        seq = [] if best_x < 0 else [best_x]
        if best_x >= 0 and self.fail[best_x] > 0.0:
            y, rem = best_x, full & ~(1 << best_x)
            while rem:
                hit = self.memo.get((y, rem))
                if hit is None or hit[1] < 0 or hit[3]:
                    seq.extend(x for x in self.bounds.order if rem >> x & 1)
                    break
                x = hit[1]
                seq.append(x)
                if self.fail[x] == 0.0:
                    break
                rem &= ~(1 << x)
                y = x
        seq = _trim(seq, self.fail)
        cost = self._policy_cost(row, seq, give_up_start_s)
        truncated = self.truncated
        self.truncated = truncated0 or truncated
        if truncated:
            root_lb = min(row[x] + self.imm[x] + self.fail[x] * self._lb(full & ~(1 << x))
                          for x in range(n))
            gap = max(cost - root_lb, 0.0)
        else:
            gap = max(cost - best, 0.0) + self.eps_s
        if cost >= BIG_S / 10:
            cost, gap = INF, 0.0
        return ChainSolution(float(cost), seq, not truncated, float(gap),
                             nodes=self.nodes - nodes0, meta={"search_value_s": best})


def _finite_costs(a: np.ndarray) -> np.ndarray:
    """Unreachable (non-finite or negative) travel becomes BIG_S: the search stays finite.

    NaN and negatives fail ``a >= 0``; +inf, and any time beyond BIG_S (as unreachable as
    it), is capped at BIG_S: two numpy calls, for a solver's every matrix and row."""
    return np.minimum(np.where(a >= 0, a, BIG_S), BIG_S)


def _finite_cost(t: float) -> float:
    """:func:`_finite_costs` of one number, without an array."""
    return min(t, BIG_S) if t >= 0 else BIG_S


def solve_bnb(prob: ChainProblem, eps_s: float = 1e-6, max_nodes: int = 20_000
              ) -> ChainSolution:
    """Solve one ChainProblem with a fresh ChainSolver."""
    solver = ChainSolver(prob.p, prob.c_vv, prob.exit_s, prob.give_up_s, prob.t_verify_s,
                         eps_s=eps_s, max_nodes=max_nodes)
    return solver.solve(prob.c_start, prob.give_up_start_s)


def _trim(seq: list[int], fail: list[float]) -> list[int]:
    """Drop viewpoints after one that always succeeds (never reached)."""
    out = []
    for x in seq:
        out.append(x)
        if fail[x] == 0.0:
            break
    return out
