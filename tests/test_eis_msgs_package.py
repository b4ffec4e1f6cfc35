"""ros/eis_msgs is an ament interface package made from the very .msg files the Python side
uses: the committed package is what `eis msgs` makes of services/bus/msg (a drift fails
here), its message files are byte-for-byte those, its CMakeLists.txt generates every one with
rosidl and declares the packages their fields use (nav_msgs for CandidateArray's coverage
grid), package.xml agrees, and every name passes rosidl's rules."""

from __future__ import annotations

import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from services.bus import ros_package
from services.bus.codec import MSG_DIR

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "ros" / "eis_msgs"
# rosidl_adapter/parser.py: what rosidl_generate_interfaces accepts
MESSAGE_NAME = re.compile(r"^[A-Z][A-Za-z0-9]*$")
FIELD_NAME = re.compile(r"^(?!.*__)(?!.*_$)[a-z][a-z0-9_]*$")
CONSTANT_NAME = re.compile(r"^[A-Z]([A-Z0-9_]?[A-Z0-9]+)*$")


def test_the_committed_package_is_what_the_msg_files_make() -> None:
    assert ros_package.problems(PACKAGE) == [], "run `eis msgs`"
    out = subprocess.run([sys.executable, "-m", "services.cli", "msgs", "--check"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr


def test_the_message_files_are_the_python_sides_own() -> None:
    ours = {p.name: p.read_bytes() for p in MSG_DIR.glob("*.msg")}
    theirs = {p.name: p.read_bytes() for p in (PACKAGE / "msg").glob("*.msg")}
    assert ours == theirs and ours


def test_a_drift_is_found(tmp_path: Path) -> None:
    ros_package.write(tmp_path)
    assert ros_package.problems(tmp_path) == []
    edited = tmp_path / "msg" / "Plan.msg"
    edited.write_text(edited.read_text() + "float64 extra\n")
    (tmp_path / "msg" / "Old.msg").write_text("int32 x\n")
    (tmp_path / "CMakeLists.txt").unlink()
    assert ros_package.problems(tmp_path) == [
        "CMakeLists.txt is missing", "msg/Plan.msg differs from what services/bus/msg makes",
        "msg/Old.msg is not made from services/bus/msg"]


def test_cmake_generates_every_message_with_its_dependencies() -> None:
    cmake = (PACKAGE / "CMakeLists.txt").read_text()
    call = re.search(r"rosidl_generate_interfaces\(\$\{PROJECT_NAME\}(.*?)\)", cmake, re.S)
    assert call is not None
    files = re.findall(r'"(msg/[^"]+\.msg)"', call[1])
    assert files == [f"msg/{p.name}" for p in sorted(MSG_DIR.glob("*.msg"))]
    deps = call[1].split("DEPENDENCIES", 1)[1].split()
    assert deps == ["builtin_interfaces", "geometry_msgs", "nav_msgs", "std_msgs"]
    assert "nav_msgs/OccupancyGrid coverage" in (MSG_DIR / "CandidateArray.msg").read_text()
    for dep in deps:
        assert f"find_package({dep} REQUIRED)" in cmake
    assert "find_package(rosidl_default_generators REQUIRED)" in cmake
    assert "ament_export_dependencies(rosidl_default_runtime)" in cmake


def test_package_xml_is_an_interface_package() -> None:
    root = ET.parse(PACKAGE / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "eis_msgs"
    assert [e.text for e in root.findall("buildtool_depend")] == [
        "ament_cmake", "rosidl_default_generators"]
    assert [e.text for e in root.findall("depend")] == [
        "builtin_interfaces", "geometry_msgs", "nav_msgs", "std_msgs"]
    assert [e.text for e in root.findall("exec_depend")] == ["rosidl_default_runtime"]
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    assert root.find("export/build_type").text == "ament_cmake"
    assert root.find("maintainer").get("email") and root.findtext("license")


def test_every_name_passes_rosidl() -> None:
    for path in (PACKAGE / "msg").glob("*.msg"):
        assert MESSAGE_NAME.match(path.stem), path.name
        for line in path.read_text().splitlines():
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            type_, rest = line.split(None, 1)
            name = rest.split("=", 1)[0].strip()
            pattern = CONSTANT_NAME if "=" in rest else FIELD_NAME
            assert pattern.match(name), f"{path.name}: {name!r}"
            assert "/" not in type_ or type_.count("/") == 1, f"{path.name}: {type_}"
