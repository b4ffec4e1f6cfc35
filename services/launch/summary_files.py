"""The mission's files: summary.json, the free-space map (map_server PGM + YAML), summary.png
and timeline.png.

summary.png is drawn like the paper's Fig. 11 right column but in ROS map colours (as
map_server, RViz and Foxglove show a map: free white, occupied black, unknown grey): the
robot's path in red, candidates as green circles, verified objects as blue circles, and the
order of the observations numbered.

timeline.png is drawn like the paper's Fig. 9: mission time against the deadline t_limit,
each action of the robot as a bar (its group above it), when each plan expected to end, and
the value accrued V(t) (the values of the objects verified so far) with the utility
U = V - L(t) the loss makes of it. t_limit and the loss's parameters come from the
recording's ``eis.mission`` metadata and the mission's scenario (as the planner resolved
them); the class values from the scenario, or else from the plans' group values.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FREE_MAX = 25  # occupancy <= this is free (map_server's free_thresh 0.25)
OCCUPIED_MIN = 65  # occupancy >= this is an obstacle (occupied_thresh 0.65)


def grid_array(grid_msg: Any) -> np.ndarray:
    """The (height, width) int8 occupancy of a ``nav_msgs/OccupancyGrid`` (row 0 = min y)."""
    info = grid_msg.info
    return np.asarray(grid_msg.data, dtype=np.int8).reshape(info.height, info.width)


def write_map(out_dir: Path, grid_msg: Any, stem: str = "map") -> dict[str, Any]:
    """Write ``map.pgm`` + ``map.yaml`` (ROS map_server format); returns the summary entry."""
    grid = grid_array(grid_msg)
    info = grid_msg.info
    image = np.full(grid.shape, 205, dtype=np.uint8)  # unknown: map_server's grey
    image[(grid >= 0) & (grid <= FREE_MAX)] = 254
    image[grid >= OCCUPIED_MIN] = 0
    image = np.flipud(image)  # PGM rows run top (max y) to bottom
    pgm = out_dir / f"{stem}.pgm"
    header = f"P5\n{image.shape[1]} {image.shape[0]}\n255\n".encode()
    pgm.write_bytes(header + image.tobytes())
    origin = [float(info.origin.position.x), float(info.origin.position.y), 0.0]
    yaml_text = (
        f"image: {pgm.name}\nresolution: {float(info.resolution)}\n"
        f"origin: [{origin[0]}, {origin[1]}, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.25\n"
    )
    (out_dir / f"{stem}.yaml").write_text(yaml_text)
    return {
        "file": f"{stem}.yaml",
        "image": pgm.name,
        "resolution_m": float(info.resolution),
        "origin_m": origin[:2],
        "width": int(info.width),
        "height": int(info.height),
    }


# ROS map colours (map_server's PGM values / 255): free, occupied, unknown
FREE_RGB, OCCUPIED_RGB, UNKNOWN_RGB = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (205 / 255,) * 3
CANDIDATE_COLOUR, VERIFIED_COLOUR, ORDER_COLOUR = "tab:green", "blue", "darkorange"
OBSERVATIONS = ("look_around", "observe", "verify")
ACTION_COLOURS = {"move": "0.6", "look_around": "tab:cyan", "observe": "tab:green",
                  "verify": "tab:blue", "stop": "tab:red"}


def preload_drawing() -> None:
    """Import what drawing the figures needs (matplotlib's figure, Agg canvas, artists and
    font cache: about 0.4 s of CPU), and draw one small figure, so that the summary files
    do not wait for it after the mission. ``eis up`` runs this in a background thread of
    low priority while the mission goes on."""
    from matplotlib.lines import Line2D  # noqa: F401
    from matplotlib.patches import Rectangle  # noqa: F401

    fig = _figure((1.0, 1.0), 20)
    ax = fig.add_subplot()
    ax.plot([0.0, 1.0], [0.0, 1.0], "-")
    ax.set_title("warm")
    fig.canvas.draw()


def _figure(figsize: tuple[float, float], dpi: int) -> Any:
    """A matplotlib Figure on its own Agg canvas: no pyplot (no global figure registry, no
    backend selection), so drawing is safe in a thread beside the launcher's shutdown."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _margins(fig: Any, left_in: float, right_in: float, bottom_in: float, top_in: float,
             hspace: float = 0.2) -> None:
    """Fixed margins in inches, sized for the labels and legends these figures draw (what
    ``tight_layout`` chose for them, with room to spare): ``tight_layout`` draws the whole
    figure once more to measure its text, half the cost of drawing it, and eis up's exit
    waits for these files."""
    w_in, h_in = fig.get_size_inches()
    fig.subplots_adjust(left=left_in / w_in, right=1.0 - right_in / w_in,
                        bottom=bottom_in / h_in, top=1.0 - top_in / h_in, hspace=hspace)


def map_rgb(grid: np.ndarray) -> np.ndarray:
    """An (h, w, 3) image of an occupancy grid in ROS map colours."""
    rgb = np.empty(grid.shape + (3,))
    rgb[:] = UNKNOWN_RGB
    rgb[(grid >= 0) & (grid <= FREE_MAX)] = FREE_RGB
    rgb[grid >= OCCUPIED_MIN] = OCCUPIED_RGB
    return rgb


def _draw_map(ax: Any, grid_msg: Any) -> None:
    info = grid_msg.info
    x0, y0, res = info.origin.position.x, info.origin.position.y, info.resolution
    ax.imshow(map_rgb(grid_array(grid_msg)), origin="lower", interpolation="nearest",
              extent=(x0, x0 + info.width * res, y0, y0 + info.height * res))


def _draw_findings(ax: Any, document: dict[str, Any]) -> None:
    """Path, candidates, verified objects and the numbered observations."""
    path = np.asarray(document.get("path_m") or np.zeros((0, 2)), dtype=float).reshape(-1, 2)
    if len(path):
        ax.plot(path[:, 0], path[:, 1], "-", color="red", lw=1.5, label="robot path")
        ax.plot(*path[-1], "o", ms=12, mfc="none", mec="red", mew=2)
    for key, colour in (("candidates", CANDIDATE_COLOUR), ("verified", VERIFIED_COLOUR)):
        for entry in document.get(key, []):
            xy = entry["position_m"][:2]
            ax.plot(*xy, "o", ms=14, mfc="none", mec=colour, mew=2.5)
            ax.annotate(entry.get("class", "?"), xy, color=colour, xytext=(8, 8),
                        textcoords="offset points")
    observations = [s for s in document.get("steps", [])
                    if s.get("action") in OBSERVATIONS and s.get("state") == "done"]
    for i, step in enumerate(observations, start=1):
        if step.get("target_m"):
            ax.annotate(str(i), step["target_m"][:2], color=ORDER_COLOUR, weight="bold",
                        ha="center", va="center", fontsize=11)


def _map_legend(ax: Any) -> None:
    from matplotlib.lines import Line2D

    def square(colour: Any, label: str) -> Any:
        return Line2D([], [], ls="", marker="s", ms=9, mfc=colour, mec="k", label=label)

    def ring(colour: str, label: str) -> Any:
        return Line2D([], [], ls="", marker="o", mfc="none", mec=colour, mew=2, label=label)

    handles = [square(FREE_RGB, "free"), square(OCCUPIED_RGB, "occupied"),
               square(UNKNOWN_RGB, "unknown"), Line2D([], [], color="red", label="robot path"),
               ring(CANDIDATE_COLOUR, "candidate"), ring(VERIFIED_COLOUR, "verified"),
               Line2D([], [], ls="", marker="$1$", color=ORDER_COLOUR, label="observation")]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)


def draw_summary(document: dict[str, Any], grid_msg: Any | None, png: Path) -> None:
    """Draw summary.png (see the module docstring)."""
    fig = _figure((7, 5.8), 110)
    ax = fig.subplots()
    if grid_msg is not None:
        _draw_map(ax, grid_msg)
    _draw_findings(ax, document)
    _map_legend(ax)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ax.set_title(f"{document.get('scenario', '')}  loss {document.get('loss', '')}: "
                 f"{len(document.get('verified', []))} verified, "
                 f"{len(document.get('candidates', []))} candidates, "
                 f"{document.get('total_time_s', 0):.0f} s", fontsize=10)
    _margins(fig, left_in=0.6, right_in=1.25, bottom_in=0.55, top_in=0.33)
    fig.savefig(png)


@dataclass(frozen=True)
class MissionFacts:
    """What the timeline needs beyond summary.json: the deadline and the class values."""

    t_limit_s: float | None = None
    k_limit: float = 0.0
    class_values: dict[str, float] = field(default_factory=dict)


def mission_facts(out_dir: Path) -> MissionFacts:
    """t_limit (``--t-limit`` or the mission's), k_limit and class values of the mission
    recorded in ``out_dir/recording.mcap``: the mission file the planner was started with
    (its recorded flags); empty facts if they cannot be read."""
    try:
        from services.bus.mcap_io import read_metadata

        argv = read_metadata(out_dir / "recording.mcap")["eis.services"]["planner"]
        return planner_facts(json.loads(argv) if isinstance(argv, str) else list(argv))
    except Exception:  # no recording, no metadata: draw without
        return MissionFacts()


def planner_facts(argv: list[str]) -> MissionFacts:
    """The :class:`MissionFacts` of a planner started with ``argv`` (``eis service planner``
    flags: its mission file, ``--t-limit``, ``--k-limit``); empty facts if they cannot be
    read (a mission that moved)."""
    try:
        from services.mission.load import mission_from_args
        from services.planner.args import parse_args

        args = parse_args(argv)
        mission = mission_from_args(args)
        values = {name: float(c.value) for name, c in mission.catalog.items()}
        t_limit = mission.planner.t_limit_s if args.t_limit is None else float(args.t_limit)
        k_limit = mission.planner.k_limit if args.k_limit is None else float(args.k_limit)
        return MissionFacts(t_limit, float(k_limit), values)
    except (Exception, SystemExit):  # SystemExit: argparse refusing the flags
        return MissionFacts()


def _number(value: Any) -> float | None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value)
    return float(value) if ok else None


def timed_steps(document: dict[str, Any]) -> list[tuple[float, float, dict[str, Any]]]:
    """(start s, end s, step) of every step with a numeric end time and duration."""
    out = []
    for step in document.get("steps", []):
        if not isinstance(step, dict):
            continue
        end, duration = _number(step.get("t_s")), _number(step.get("duration_s"))
        if end is not None and duration is not None:
            out.append((end - duration, end, step))
    return out


def _group_member_values(document: dict[str, Any]) -> dict[str, float]:
    """Each candidate id's share of its object group's value in the plans (a fallback)."""
    shares: dict[str, float] = {}
    for plan in document.get("plans", []):
        for gid, value in (plan.get("group_values") or {}).items() \
                if isinstance(plan, dict) else ():
            if isinstance(gid, str) and gid.startswith("obj:") and _number(value) is not None:
                members = gid[4:].split("+")
                shares.update({m: float(value) / len(members) for m in members})
    return shares


def value_events(document: dict[str, Any], facts: MissionFacts) -> list[tuple[float, float, str]]:
    """(time s, value, id) of each verified object: the end of the verify step of its group
    that made the attempt which verified it (its last SIFT attempt)."""
    verifies = [(end, step) for _, end, step in timed_steps(document)
                if step.get("action") == "verify" and step.get("state") == "done"]
    fallback = _group_member_values(document)
    events = []
    for entry in document.get("verified", []):
        oid = str(entry.get("id", ""))
        mine = [end for end, step in verifies if oid and oid in str(step.get("group", ""))]
        attempts = len(entry.get("inliers_history") or []) or len(mine)
        if mine:
            at = mine[min(attempts, len(mine)) - 1]
        else:  # verified in an image taken for another group: by the last verify at the latest
            at = verifies[-1][0] if verifies else _number(document.get("total_time_s"))
        value = facts.class_values.get(str(entry.get("class", "")), fallback.get(oid, 0.0))
        events.append((at or 0.0, value, oid))
    return sorted(events)


MAX_PLAN_ROWS = 8  # the timeline shows the first plans, one row each


def _plan_rows(document: dict[str, Any]) -> list[tuple[float, float, str]]:
    """(start s, expected end s, label) of each plan: its cycle and groups in order."""
    rows = []
    for plan in document.get("plans", []):
        if not isinstance(plan, dict):
            continue
        t0, dt = _number(plan.get("elapsed_s")), _number(plan.get("time_s"))
        if t0 is None or dt is None:
            continue
        groups = " > ".join(str(g).split(":")[-1] for g in plan.get("groups") or []) or "home"
        rows.append((t0, t0 + dt, f"#{plan.get('cycle', len(rows) + 1)}: {groups}"))
    return rows[:MAX_PLAN_ROWS]


def _draw_actions(ax: Any, document: dict[str, Any]) -> list[str]:
    """The actions as bars on the top row, labelled with their group; below, each plan
    from when it was made to when it expected the mission to end. Returns the actions."""
    used: list[str] = []
    for start, end, step in timed_steps(document):
        action = str(step.get("action", ""))
        used += [action] if action not in used else []
        failed = step.get("state") not in ("done", None)
        ax.barh(0.0, max(end - start, 0.05), left=start, height=0.6, edgecolor="k", lw=0.5,
                color=ACTION_COLOURS.get(action, "0.8"), hatch="//" if failed else None)
        group = str(step.get("group", ""))
        if action != "move" and group:
            ax.text((start + end) / 2, -0.38, group.split(":")[-1], ha="center", va="bottom",
                    fontsize=7, rotation=20)
    rows = _plan_rows(document)
    for row, (t0, t1, label) in enumerate(rows, start=1):
        ax.plot([t0, t1], [row, row], "-", color="0.45", lw=1.2)
        ax.plot([t0], [row], "|", color="0.2", ms=8)
        ax.plot([t1], [row], "d", color="0.2", ms=6)
        ax.text(t0, row - 0.15, label, fontsize=7, va="bottom", ha="left")
    ax.set_yticks(range(len(rows) + 1), ["actions"] + [f"plan {i}" for i in
                                                      range(1, len(rows) + 1)], fontsize=8)
    ax.set_ylim(len(rows) + 0.7, -0.9)
    return used


def _draw_value(ax: Any, document: dict[str, Any], facts: MissionFacts, end_s: float) -> None:
    """V(t) as a staircase, and U(t) = V(t) - L(t) under the mission's loss."""
    events = value_events(document, facts)
    times = [0.0] + [t for t, _, _ in events] + [end_s]
    values = np.cumsum([0.0] + [v for _, v, _ in events] + [0.0])
    ax.step(times, values, where="post", color="tab:blue", lw=2, label="value accrued V(t)")
    for k, (t, _, oid) in enumerate(events, start=1):
        ax.annotate(oid, (t, values[k]), xytext=(3, 3), textcoords="offset points",
                    fontsize=7, color="tab:blue")
    loss = str(document.get("loss", "none"))
    if facts.t_limit_s is not None and loss in ("soft", "hard"):
        from services.planner.core import make_loss

        grid = np.linspace(0.0, end_s, 400)
        v_grid = values[np.searchsorted(times, grid, side="right") - 1]
        u = v_grid - make_loss(loss, facts.t_limit_s, facts.k_limit).vec(grid)
        u[~np.isfinite(u)] = np.nan
        ax.plot(grid, u, "--", color="tab:purple", lw=1.5, label=f"U(t) = V - L(t), {loss}")
    top = values.max() or 1.0
    ax.set_ylabel("value")
    ax.set_ylim(-0.25 * top if loss in ("soft", "hard") else -0.05 * top, 1.25 * top)
    ax.legend(loc="upper left", fontsize=8)


def draw_timeline(document: dict[str, Any], facts: MissionFacts, png: Path) -> None:
    """Draw timeline.png (see the module docstring)."""
    from matplotlib.patches import Rectangle

    total = _number(document.get("total_time_s")) or 0.0
    ends = [e for _, e, _ in timed_steps(document)] + [e for _, e, _ in _plan_rows(document)]
    end_s = max([total, facts.t_limit_s or 0.0, *ends]) * 1.05 or 1.0
    rows = len(_plan_rows(document))
    fig = _figure((9, 4.6 + 0.3 * rows), 110)
    top, bottom = fig.subplots(2, 1, sharex=True,
                               gridspec_kw={"height_ratios": [0.8 + 0.35 * rows, 2]})
    used = _draw_actions(top, document)
    _draw_value(bottom, document, facts, end_s)
    for ax in (top, bottom):
        if facts.t_limit_s is not None:
            ax.axvline(facts.t_limit_s, color="red", lw=1.5, ls="--")
        ax.axvline(total, color="k", lw=1, ls=":")
        ax.set_xlim(0.0, end_s)
    if facts.t_limit_s is not None:
        unused = " (L1 ignores it)" if document.get("loss") == "none" else ""
        bottom.text(facts.t_limit_s, bottom.get_ylim()[1], f" t_limit {facts.t_limit_s:g} s"
                    f"{unused}", color="red", va="top", fontsize=8)
    bottom.text(total, bottom.get_ylim()[0], " summary", va="bottom", fontsize=8)
    handles = [Rectangle((0, 0), 1, 1, color=ACTION_COLOURS.get(a, "0.8"), label=a)
               for a in used]
    top.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7,
               title="actions", title_fontsize=7)
    bottom.set_xlabel("mission time [s]")
    top.set_title(f"{document.get('scenario', '')}  loss {document.get('loss', '')}: "
                  f"{len(document.get('verified', []))} verified in {total:.0f} s", fontsize=10)
    _margins(fig, left_in=0.9, right_in=1.2, bottom_in=0.6, top_in=0.36, hspace=0.12)
    fig.savefig(png)


def write_summary_files(out_dir: Path, summary_msg: Any, grid_msg: Any | None,
                        facts: MissionFacts | None = None) -> list[Path]:
    """summary.json (with the map entry filled in), map.pgm/.yaml, summary.png and
    timeline.png; ``facts`` for the timeline (default: read from the recording in
    ``out_dir``, :func:`mission_facts`)."""
    document = json.loads(summary_msg.json)
    written: list[Path] = []
    if grid_msg is not None:
        document["map"] = write_map(out_dir, grid_msg)
        written += [out_dir / "map.yaml", out_dir / "map.pgm"]
    path = out_dir / "summary.json"
    path.write_text(json.dumps(document, indent=2) + "\n")
    png, timeline = out_dir / "summary.png", out_dir / "timeline.png"
    draw_summary(document, grid_msg, png)
    draw_timeline(document, facts if facts is not None else mission_facts(out_dir), timeline)
    return [path, png, timeline, *written]
