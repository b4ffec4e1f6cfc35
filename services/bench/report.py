"""results.csv, the final table (stdout and report.md) and the report's plots.

"% of oracle" is a ratio of means: the mean over rooms of a planner's U divided by the mean
over the same rooms of the oracle's U (rooms whose oracle row failed are left out of both).
Crashed and timed-out runs count with U = 0 in every mean of U.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

COLUMNS: tuple[str, ...] = (
    "room", "seed", "planner", "loss", "t_limit", "total_time_s", "overshoot_s", "value",
    "loss_value", "utility", "true_objects", "verified", "missed", "ghosts",
    "false_verifications", "unknown_area_m2", "stop_reason", "wall_s", "sim_per_wall",
    "status", "error", "killed", "kill_at", "restarts", "serving_after_s",
)
WALL_COLUMNS: tuple[str, ...] = ("wall_s", "sim_per_wall", "serving_after_s")
PLANNERS = ("eis", "greedy", "oracle")
LOSSES = ("none", "soft", "hard")
COLOURS = {"eis": "tab:blue", "greedy": "tab:orange", "oracle": "tab:green"}


def write_csv(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """One row per run, columns in COLUMNS order."""
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: row.get(k, "") for k in COLUMNS})


def read_csv(path: Path) -> list[dict[str, str]]:
    """results.csv back as string dicts."""
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _mean(values: Sequence[float]) -> float:
    vals = [float(v) for v in values if not math.isnan(float(v))]
    return float(np.mean(vals)) if vals else math.nan


def percent_of_oracle(rows: Sequence[dict[str, Any]], planner: str, loss: str) -> float:
    """100 * mean U of planner / mean U of the oracle over rooms with an ok oracle row."""
    oracle = {r["room"]: float(r["utility"]) for r in rows if r["planner"] == "oracle"
              and r["loss"] == loss and r["status"] == "ok"}
    mine = [float(r["utility"]) for r in rows if r["planner"] == planner and r["loss"] == loss
            and r["room"] in oracle]
    base = [oracle[r["room"]] for r in rows if r["planner"] == planner and r["loss"] == loss
            and r["room"] in oracle]
    if not mine or _mean(base) <= 0:
        return math.nan
    return 100.0 * _mean(mine) / _mean(base)


def table(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The final table: one entry per (loss, planner) present in rows."""
    out = []
    for loss in LOSSES:
        for planner in PLANNERS:
            sel = [r for r in rows if r["loss"] == loss and r["planner"] == planner]
            if not sel:
                continue
            ok = [r for r in sel if r["status"] == "ok"]
            late = [r for r in ok if loss == "hard" and math.isinf(float(r["loss_value"]))]
            out.append({
                "loss": loss, "planner": planner, "runs": len(sel),
                "overshoots": len(late) if loss == "hard" else None,
                "max_overshoot_s": max((float(r["overshoot_s"]) for r in late), default=0.0)
                if loss == "hard" else None,
                "mean_U": _mean([r["utility"] for r in sel]),
                "pct_oracle": percent_of_oracle(rows, planner, loss)
                if planner != "oracle" else 100.0,
                "verified": sum(int(r["verified"]) for r in sel),
                "true_objects": sum(int(r["true_objects"]) for r in sel),
                "missed": sum(int(r["missed"]) for r in sel),
                "ghosts": sum(int(r["ghosts"]) for r in sel),
                "false_ver": sum(int(r["false_verifications"]) for r in sel),
                "mean_unknown_m2": _mean([r["unknown_area_m2"] for r in ok]),
                "mean_sim_per_wall": _mean([r["sim_per_wall"] for r in ok]),
                "crashes": len(sel) - len(ok),
                "max_total_s": max((t for r in ok
                                    if not math.isnan(t := float(r.get("total_time_s", "nan")))),
                                   default=math.nan) if planner != "oracle" else None,
                "restarts": sum(int(r.get("restarts") or 0) for r in sel),
            })
    return out


HEADERS = ("loss", "planner", "runs", "overshoots (hard)", "max over s", "mean U", "% oracle",
           "verified/true", "missed", "ghosts", "false ver", "unknown m2", "sim/wall",
           "crashed", "max total s", "restarts")


def _cells(t: dict[str, Any]) -> list[str]:
    def num(x: float | None, fmt: str) -> str:
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)

    return [t["loss"], t["planner"], str(t["runs"]), num(t["overshoots"], "d"),
            num(t["max_overshoot_s"], ".1f"), num(t["mean_U"], ".1f"),
            num(t["pct_oracle"], ".0f"), f"{t['verified']}/{t['true_objects']}",
            str(t["missed"]), str(t["ghosts"]), str(t["false_ver"]),
            num(t["mean_unknown_m2"], ".2f"), num(t["mean_sim_per_wall"], ".1f"),
            str(t["crashes"]), num(t["max_total_s"], ".1f"), str(t["restarts"])]


def format_table(entries: Sequence[dict[str, Any]]) -> str:
    """The table as aligned plain text."""
    lines = [list(HEADERS), *(_cells(t) for t in entries)]
    widths = [max(len(line[i]) for line in lines) for i in range(len(HEADERS))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True))
                     for line in lines)


KILL_HEADERS = ("room", "planner", "loss", "killed", "at", "restarts", "serving after s",
                "status", "verified", "total s")


def kill_rows(rows: Sequence[dict[str, Any]]) -> list[list[str]]:
    """One line per mission run (the oracle's rows aside): its kill and how the run ended."""
    def num(x: Any, fmt: str) -> str:
        try:
            value = float(x)
        except (TypeError, ValueError):
            return "-"
        return "-" if math.isnan(value) else format(value, fmt)

    return [[str(r["room"]), str(r["planner"]), str(r["loss"]), str(r.get("killed") or "-"),
             str(r.get("kill_at") or "-"), str(r.get("restarts") or 0),
             num(r.get("serving_after_s"), ".1f"), str(r["status"]), str(r["verified"]),
             num(r["total_time_s"], ".1f")] for r in rows if r["planner"] != "oracle"]


def format_kills(rows: Sequence[dict[str, Any]]) -> str:
    """The kills of a sweep as aligned plain text."""
    lines = [list(KILL_HEADERS), *kill_rows(rows)]
    widths = [max(len(line[i]) for line in lines) for i in range(len(KILL_HEADERS))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True))
                     for line in lines)


def markdown_table(entries: Sequence[dict[str, Any]]) -> str:
    """The table as a Markdown table."""
    lines = ["| " + " | ".join(HEADERS) + " |", "|" + "---|" * len(HEADERS)]
    lines += ["| " + " | ".join(_cells(t)) + " |" for t in entries]
    return "\n".join(lines)


def _losses_planners(rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[str]]:
    losses = [lo for lo in LOSSES if any(r["loss"] == lo for r in rows)]
    planners = [p for p in PLANNERS if any(r["planner"] == p for r in rows)]
    return losses, planners


def _utilities(rows: Sequence[dict[str, Any]], planner: str, loss: str) -> np.ndarray:
    return np.array([float(r["utility"]) for r in rows
                     if r["planner"] == planner and r["loss"] == loss], dtype=float)


def plot_utility(rows: Sequence[dict[str, Any]], png: Path, plt: Any) -> None:
    """Bars: mean utility per loss and planner, with the standard error."""
    losses, planners = _losses_planners(rows)
    fig, ax = plt.subplots(figsize=(6.5, 4), dpi=110)
    width = 0.8 / max(1, len(planners))
    for k, p in enumerate(planners):
        u = [_utilities(rows, p, lo) for lo in losses]
        means = [v.mean() if v.size else np.nan for v in u]
        errs = [v.std(ddof=1) / np.sqrt(v.size) if v.size > 1 else 0.0 for v in u]
        xs = np.arange(len(losses)) + (k - (len(planners) - 1) / 2) * width
        ax.bar(xs, means, width, yerr=errs, capsize=3, label=p, color=COLOURS[p])
    ax.set_xticks(np.arange(len(losses)), losses)
    ax.set_xlabel("loss")
    ax.set_ylabel("mean utility U (± s.e.)")
    ax.set_title(f"Mean utility per loss ({len({r['room'] for r in rows})} rooms)")
    ax.legend()
    _save(fig, png, plt)


def plot_percent(rows: Sequence[dict[str, Any]], png: Path, plt: Any) -> None:
    """Bars: eis and greedy as % of the oracle (ratio of mean U) per loss."""
    losses, planners = _losses_planners(rows)
    planners = [p for p in planners if p != "oracle"]
    fig, ax = plt.subplots(figsize=(6.5, 4), dpi=110)
    width = 0.8 / max(1, len(planners))
    for k, p in enumerate(planners):
        pct = [percent_of_oracle(rows, p, lo) for lo in losses]
        xs = np.arange(len(losses)) + (k - (len(planners) - 1) / 2) * width
        ax.bar(xs, pct, width, label=p, color=COLOURS[p])
    ax.axhline(100.0, color=COLOURS["oracle"], ls="--", label="oracle")
    ax.set_xticks(np.arange(len(losses)), losses)
    ax.set_xlabel("loss")
    ax.set_ylabel("mean U / mean oracle U [%]")
    ax.set_title("Share of the oracle's utility")
    ax.legend()
    _save(fig, png, plt)


def plot_overshoot(rows: Sequence[dict[str, Any]], png: Path, plt: Any) -> None:
    """Histogram of overshoot_s under the hard loss (finished runs of eis and greedy)."""
    fig, ax = plt.subplots(figsize=(6.5, 4), dpi=110)
    data, labels = [], []
    for p in ("eis", "greedy"):
        v = [float(r["overshoot_s"]) for r in rows if r["planner"] == p
             and r["loss"] == "hard" and r["status"] == "ok"]
        if v:
            data.append(v)
            late = sum(1 for r in rows if r["planner"] == p and r["loss"] == "hard"
                       and r["status"] == "ok" and math.isinf(float(r["loss_value"])))
            labels.append(f"{p} ({late}/{len(v)} late)")
    if data:
        top = max(max(max(d) for d in data), 1.0)
        ax.hist(data, bins=np.linspace(0.0, top, 16), label=labels,
                color=[COLOURS[lb.split()[0]] for lb in labels])
        ax.legend()
    ax.set_xlabel("overshoot past t_limit [s] (0 = in time)")
    ax.set_ylabel("runs")
    ax.set_title("Overshoot under the hard deadline")
    _save(fig, png, plt)


def plot_times(rows: Sequence[dict[str, Any]], png: Path, plt: Any) -> None:
    """Per loss: each run's total time (y) per room (x), with t_limit as a dashed line."""
    losses, planners = _losses_planners(rows)
    rooms = list(dict.fromkeys(r["room"] for r in rows))
    fig, axes = plt.subplots(1, len(losses), figsize=(4.2 * len(losses), 3.8), dpi=110,
                             squeeze=False, sharey=True)
    for ax, lo in zip(axes[0], losses, strict=True):
        for k, p in enumerate(planners):
            sel = [r for r in rows if r["planner"] == p and r["loss"] == lo]
            xs = [rooms.index(r["room"]) + (k - 1) * 0.15 for r in sel]
            ax.plot(xs, [float(r["total_time_s"]) for r in sel], "o", ms=4, label=p,
                    color=COLOURS[p], alpha=0.8)
        t_limits = {float(r["t_limit"]) for r in rows if r["loss"] == lo}
        for t in t_limits:
            ax.axhline(t, color="k", ls="--", lw=1)
        ax.set_title(f"loss {lo} (dashed: t_limit)")
        ax.set_xticks(range(len(rooms)), rooms, rotation=90 if len(rooms) > 6 else 0,
                      fontsize=7 if len(rooms) > 6 else 9)
        ax.set_xlabel("room")
    axes[0][0].set_ylabel("total time [s]")
    axes[0][-1].legend(fontsize=8)
    _save(fig, png, plt)


def _save(fig: Any, png: Path, plt: Any) -> None:
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)


PLOTS = (("utility_by_loss.png", plot_utility, "Mean utility per loss"),
         ("percent_of_oracle.png", plot_percent, "Share of the oracle's utility"),
         ("overshoot_hard.png", plot_overshoot, "Overshoot under the hard deadline"),
         ("time_vs_limit.png", plot_times, "Total time against t_limit"))


def write_report(rows: Sequence[dict[str, Any]], out_dir: Path, command: str,
                 wall_s: float) -> Path:
    """DIR/report.md with the plots (PNGs beside it) and the final table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    parts = ["# eis bench rooms", "", f"Command: `{command}`", "",
             f"{len({r['room'] for r in rows})} rooms, {len(rows)} rows, "
             f"sweep wall time {wall_s:.0f} s. Columns and definitions: README.md, "
             "\"Benchmarks on generated rooms\"; rows in `results.csv`.", "",
             "% of oracle = mean over rooms of the planner's U / mean over the same rooms of "
             "the oracle's U (ratio of means); crashed runs count as U = 0.", ""]
    for name, plot, title in PLOTS:
        plot(rows, out_dir / name, plt)
        parts += [f"## {title}", "", f"![{title}]({name})", ""]
    parts += ["## Table", "", markdown_table(table(rows)), ""]
    if any(r.get("killed") or int(r.get("restarts") or 0) for r in rows):
        parts += ["## Kills and restarts", "",
                  "| " + " | ".join(KILL_HEADERS) + " |", "|" + "---|" * len(KILL_HEADERS)]
        parts += ["| " + " | ".join(line) + " |" for line in kill_rows(rows)]
        parts.append("")
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        parts += ["## Failed runs", ""]
        parts += [f"- {r['room']} {r['planner']} {r['loss']}: {r['status']}: {r['error']}"
                  for r in bad]
        parts.append("")
    path = out_dir / "report.md"
    path.write_text("\n".join(parts))
    return path
