"""The mission's files: summary.json, the free-space map (map_server PGM + YAML), summary.png.

summary.png is drawn like the paper's Fig. 11 right column: black free space, white
obstacles, grey unknown cells (the paper's colours), the robot's path in red, candidates as
green circles, verified objects as blue circles, and the order of the steps numbered.
"""

from __future__ import annotations

import json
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


def draw_summary(document: dict[str, Any], grid_msg: Any | None, png: Path) -> None:
    """Draw summary.png (see the module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5.8), dpi=110)
    if grid_msg is not None:
        grid = grid_array(grid_msg)
        info = grid_msg.info
        rgb = np.full(grid.shape + (3,), 0.55)
        rgb[(grid >= 0) & (grid <= FREE_MAX)] = 0.0
        rgb[grid >= OCCUPIED_MIN] = 1.0
        x0, y0, res = info.origin.position.x, info.origin.position.y, info.resolution
        ax.imshow(
            rgb,
            origin="lower",
            interpolation="nearest",
            extent=(x0, x0 + info.width * res, y0, y0 + info.height * res),
        )
    path = np.asarray(document.get("path_m") or np.zeros((0, 2)), dtype=float).reshape(-1, 2)
    if len(path):
        ax.plot(path[:, 0], path[:, 1], "-", color="red", lw=1.5, label="robot path")
        ax.plot(*path[-1], "o", ms=12, mfc="none", mec="red", mew=2)
    for key, colour in (("candidates", "lime"), ("verified", "deepskyblue")):
        for entry in document.get(key, []):
            xy = entry["position_m"][:2]
            ax.plot(*xy, "o", ms=14, mfc="none", mec=colour, mew=2.5)
            ax.annotate(entry.get("class", "?"), xy, color=colour, xytext=(8, 8),
                        textcoords="offset points")
    observations = [s for s in document.get("steps", [])
                    if s.get("action") in ("look_around", "observe", "verify")
                    and s.get("state") == "done"]
    for i, step in enumerate(observations, start=1):
        if step.get("target_m"):
            ax.annotate(
                str(i),
                step["target_m"][:2],
                color="orange",
                weight="bold",
                ha="center",
                va="center",
                fontsize=11,
            )
    handles = [
        plt.Line2D([], [], ls="", marker="s", mfc="black", mec="k", label="free"),
        plt.Line2D([], [], ls="", marker="s", mfc="white", mec="k", label="obstacle"),
        plt.Line2D([], [], ls="", marker="s", mfc="0.55", mec="k", label="unknown"),
        plt.Line2D([], [], color="red", label="robot path"),
        plt.Line2D([], [], ls="", marker="o", mfc="none", mec="lime", label="candidate"),
        plt.Line2D([], [], ls="", marker="o", mfc="none", mec="deepskyblue", label="verified"),
        plt.Line2D([], [], ls="", marker="$1$", color="orange", label="step order"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    title = (
        f"{document.get('scenario', '')}  loss {document.get('loss', '')}: "
        f"{len(document.get('verified', []))} verified, "
        f"{len(document.get('candidates', []))} candidates, "
        f"{document.get('total_time_s', 0):.0f} s"
    )
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)


def write_summary_files(out_dir: Path, summary_msg: Any, grid_msg: Any | None) -> list[Path]:
    """summary.json (with the map entry filled in), map.pgm/.yaml and summary.png."""
    document = json.loads(summary_msg.json)
    written: list[Path] = []
    if grid_msg is not None:
        document["map"] = write_map(out_dir, grid_msg)
        written += [out_dir / "map.yaml", out_dir / "map.pgm"]
    path = out_dir / "summary.json"
    path.write_text(json.dumps(document, indent=2) + "\n")
    png = out_dir / "summary.png"
    draw_summary(document, grid_msg, png)
    return [path, png, *written]
