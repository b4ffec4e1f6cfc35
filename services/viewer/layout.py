"""The committed Foxglove layout of the live view, made with foxglove-sdk's layout types.

``services/viewer/foxglove_layout.json`` is what :func:`layout` makes (``python -m
services.viewer.layout`` rewrites it, ``--check`` says whether it is current;
``tests/launch/test_view.py`` checks it is). Panels:

- 3D, top-down on the ``map`` frame: ``/map`` in ROS map colours, ``/scan``,
  ``/perception/markers`` (candidates and verified objects), ``/viewer/plan_markers`` and
  ``/planner/markers`` (the plan), ``/viewer/robot_path`` (the walked path), the transforms;
- the head camera ``/camera/image_raw`` with ``/camera/camera_info``;
- a gauge of ``/viewer/deadline.fraction``: elapsed mission time / t_limit (1 = the deadline);
- the newest ``/planner/plan`` (groups, V, t, L, U) and ``/perception/candidates``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import foxglove.layouts as fl

from services.bus import schema
from services.viewer.node import DEADLINE_TOPIC, PATH_TOPIC, PLAN_TOPIC

LAYOUT_FILE = Path(__file__).with_name("foxglove_layout.json")


def _three_dee() -> fl.ThreeDeePanel:
    topics: dict[str, fl.BaseRendererBaseSettings] = {
        schema.MAP.name: fl.BaseRendererRosOccupancyGridTopicSettings(
            visible=True, color_mode="map", frame_locked=False),
        schema.SCAN.name: fl.BaseRendererLaserScanTopicSettings(
            visible=True, point_size=4, color_mode="flat", flat_color="#ff3b30"),
        schema.PERCEPTION_MARKERS.name: fl.BaseRendererRosMarkerTopicSettings(visible=True),
        PLAN_TOPIC: fl.BaseRendererRosMarkerTopicSettings(visible=True),
        schema.PLANNER_MARKERS.name: fl.BaseRendererRosMarkerTopicSettings(visible=True),
        PATH_TOPIC: fl.BaseRendererPosesTopicSettings(
            visible=True, type="line", line_width=0.04, gradient=("#d00000", "#ff6060")),
    }
    config = fl.ThreeDeeConfig(
        fixed_frame=schema.FRAME_MAP, follow_tf=schema.FRAME_MAP, follow_mode="follow-none",
        topics=topics,
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=14.0, phi=0.0,
                                            target=(3.0, 3.0, 0.0)),
    )
    return fl.ThreeDeePanel(config=config, title="map, scan, candidates, plan, robot path")


def _camera() -> fl.ImagePanel:
    mode = fl.ImageModeConfig(image_topic=schema.IMAGE.name,
                              calibration_topic=schema.CAMERA_INFO.name)
    return fl.ImagePanel(config=fl.ImageConfig(image_mode=mode), title="head camera")


def _gauge() -> fl.GaugePanel:
    config = fl.GaugeConfig(path=f"{DEADLINE_TOPIC}.fraction", min_value=0.0, max_value=1.2,
                            tick_interval=0.1, show_ticks=True, color_mode="colormap",
                            color_map="red-yellow-green", reverse=True)
    return fl.GaugePanel(config=config, title="mission time / t_limit (1 = deadline)")


def _raw(topic: str, title: str) -> fl.RawMessagesPanel:
    return fl.RawMessagesPanel(config=fl.RawMessagesConfig(topic_path=topic), title=title)


def layout() -> fl.Layout:
    """The live view's layout (see the module docstring)."""
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=2, content=_camera()),
        fl.SplitItem(proportion=1, content=_gauge()),
        fl.SplitItem(proportion=2, content=fl.TabContainer(tabs=[
            fl.TabItem(title="plan", content=_raw(schema.PLAN.name, "plan")),
            fl.TabItem(title="candidates",
                       content=_raw(schema.CANDIDATES.name, "candidates")),
            fl.TabItem(title="deadline", content=_raw(DEADLINE_TOPIC, "deadline")),
        ])),
    ])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=_three_dee()),
        fl.SplitItem(proportion=2, content=right),
    ]))


def layout_text() -> str:
    """The layout as the committed file holds it (indented JSON)."""
    return json.dumps(json.loads(layout().to_json()), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Write the layout file, or with ``--check`` exit 1 if it is stale."""
    p = argparse.ArgumentParser(prog="python -m services.viewer.layout",
                                description=__doc__.split("\n")[0])
    p.add_argument("-o", "--output", type=Path, default=LAYOUT_FILE)
    p.add_argument("--check", action="store_true", help="exit 1 if the file is not current")
    args = p.parse_args(argv)
    text = layout_text()
    if args.check:
        current = args.output.exists() and args.output.read_text() == text
        print(f"{args.output}: {'current' if current else 'stale: rerun without --check'}")
        return 0 if current else 1
    args.output.write_text(text)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
