"""The sweep of ``eis bench rooms``: seeds -> room files -> jobs -> rows (local pool or Ray).

Room k of a sweep is ``sim.random_room.generate_room(BENCH_SEEDS[k])`` (or seed0 + k),
written to ``DIR/rooms/<name>.toml``; every (room, planner, loss) is one whole mission
(:mod:`services.bench.run`) and every (room, loss) one analytic oracle row. Rows come back
sorted by (room order, planner, loss) whatever order the missions finish in.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from services.bench import metrics
from services.bench.run import Job, crashed_row, kill_all, run_job
from sim.scenario import Scenario

BENCH_SEEDS: tuple[int, ...] = tuple(range(1000, 1100))
"""The committed rooms of the benchmark: seed k of a sweep is BENCH_SEEDS[k] (100 rooms)."""

PLANNER_ORDER = ("eis", "greedy", "oracle")
LOSS_ORDER = ("none", "soft", "hard")


@dataclass(frozen=True)
class Room:
    """A generated room of the sweep and its scenario file."""

    index: int
    seed: int
    name: str
    path: Path


def sweep_seeds(n: int, seed0: int | None = None) -> list[int]:
    """The first n seeds: BENCH_SEEDS, or seed0, seed0 + 1, ... when seed0 is given."""
    if n < 1:
        raise ValueError("n must be >= 1")
    if seed0 is not None:
        return [seed0 + k for k in range(n)]
    if n > len(BENCH_SEEDS):
        raise ValueError(f"n = {n} > {len(BENCH_SEEDS)} committed seeds: pass --seed0")
    return list(BENCH_SEEDS[:n])


def room_name(seed: int) -> str:
    """The name (and file stem) of the room of a seed."""
    return f"room_s{seed}"


def make_rooms(seeds: Sequence[int], out_dir: Path) -> list[Room]:
    """Generate each seed's room and write it to ``out_dir/rooms/<name>.toml``."""
    from sim.random_room import generate_room
    from sim.scenario_io import write_scenario

    rooms_dir = out_dir / "rooms"
    rooms_dir.mkdir(parents=True, exist_ok=True)
    rooms = []
    for k, seed in enumerate(seeds):
        name = room_name(seed)
        path = rooms_dir / f"{name}.toml"
        write_scenario(generate_room(seed, name=name), path)
        rooms.append(Room(k, seed, name, path))
    return rooms


def make_jobs(rooms: Sequence[Room], planners: Sequence[str], losses: Sequence[str],
              t_limit_s: float, out_dir: Path, timeout_s: float) -> list[Job]:
    """One mission job per (room, planner, loss) with a real planner (not the oracle)."""
    return [
        Job(room=r.name, seed=r.seed, planner=p, loss=loss, t_limit_s=t_limit_s,
            scenario_path=str(r.path), out_dir=str(out_dir / "runs" / f"{r.name}_{p}_{loss}"),
            timeout_s=timeout_s)
        for r in rooms for p in planners if p != "oracle" for loss in losses
    ]


def oracle_row(room: Room, scenario: Scenario, loss: str, t_limit_s: float) -> dict[str, Any]:
    """The oracle baseline's row for one (room, loss): analytic, no simulation."""
    from services.bench.oracle import oracle_utility

    t0_s = time.perf_counter()
    res = oracle_utility(scenario, loss, t_limit_s, scenario.planner.k_limit)
    wall_s = time.perf_counter() - t0_s
    n = len(scenario.objects)
    return {
        "room": room.name, "seed": room.seed, "planner": "oracle", "loss": loss,
        "t_limit": t_limit_s, "total_time_s": float(res.time_s),
        "overshoot_s": max(0.0, float(res.time_s) - t_limit_s), "value": float(res.value),
        "loss_value": float(res.loss_value), "utility": float(res.utility),
        "true_objects": n, "verified": len(res.order), "missed": n - len(res.order),
        "ghosts": 0, "false_verifications": 0, "unknown_area_m2": math.nan,
        "stop_reason": "oracle", "wall_s": wall_s, "sim_per_wall": math.nan,
        "status": "ok", "error": "",
    }


def oracle_rows(rooms: Sequence[Room], losses: Sequence[str], t_limit_s: float
                ) -> list[dict[str, Any]]:
    """Oracle rows for every (room, loss); a failing oracle is a crashed row, not an abort."""
    from sim.scenario import load_scenario

    rows = []
    for room in rooms:
        scenario = load_scenario(room.path)
        for loss in losses:
            try:
                rows.append(oracle_row(room, scenario, loss, t_limit_s))
            except Exception as exc:  # noqa: BLE001 - a baseline's bug must not end a sweep
                row = {"room": room.name, "seed": room.seed, "planner": "oracle", "loss": loss,
                       "t_limit": t_limit_s, **metrics.failed_scores(scenario),
                       "wall_s": math.nan, "sim_per_wall": math.nan, "status": "crashed",
                       "error": f"oracle: {exc!r}"[:400]}
                rows.append(row)
    return rows


def run_local(jobs: Sequence[Job], workers: int, on_done: Callable[[dict], None]
              ) -> list[dict[str, Any]]:
    """Run the jobs, ``workers`` missions at a time, in threads that each wait on a process."""
    rows = []
    pool = ThreadPoolExecutor(max_workers=max(1, workers))
    try:
        futures = {pool.submit(run_job, j): j for j in jobs}
        for fut in as_completed(futures):
            try:
                rows.append(fut.result())
            except Exception as exc:  # noqa: BLE001 - never drop a run
                rows.append(crashed_row(futures[fut], f"runner: {exc!r}"))
            on_done(rows[-1])
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        kill_all()
        raise
    pool.shutdown()
    return rows


def _ray_init(address: str, num_cpus: int | None) -> bool:
    """Connect to Ray at address; "auto" with no cluster running starts a local one.

    Returns whether this call started Ray (so the caller shuts it down).
    """
    import ray

    if ray.is_initialized():
        return False
    if address != "auto":
        ray.init(address=address)
        return True
    try:
        ray.init(address="auto")
    except ConnectionError:
        ray.init(num_cpus=num_cpus)
    return True


def run_ray(jobs: Sequence[Job], address: str, on_done: Callable[[dict], None],
            num_cpus: int | None = None) -> list[dict[str, Any]]:
    """Run each job as a Ray task (``num_cpus=1``) on the cluster at ``address``.

    ``num_cpus`` sizes a local Ray started when ``address`` is "auto" and none is running.
    """
    import ray

    started = _ray_init(address, num_cpus)
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_job)
        refs = {remote.remote(j): j for j in jobs}
        pending, rows = list(refs), []
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                rows.append(ray.get(done[0]))
            except Exception as exc:  # noqa: BLE001 - a lost task is a crashed row
                rows.append(crashed_row(refs[done[0]], f"ray: {exc!r}"))
            on_done(rows[-1])
        return rows
    finally:
        if started:
            ray.shutdown()


def sort_rows(rows: Iterable[dict[str, Any]], rooms: Sequence[Room]) -> list[dict[str, Any]]:
    """Rows in (room order, planner, loss) order, independent of completion order."""
    order = {r.name: r.index for r in rooms}

    def key(row: dict[str, Any]) -> tuple[int, int, int]:
        p, loss = row["planner"], row["loss"]
        return (order[row["room"]],
                PLANNER_ORDER.index(p) if p in PLANNER_ORDER else len(PLANNER_ORDER),
                LOSS_ORDER.index(loss) if loss in LOSS_ORDER else len(LOSS_ORDER))

    return sorted(rows, key=key)

