"""The tree is a correct ament_python package: colcon builds it, ros2 run would find it."""

import ast
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def test_package_xml_format3_ament_python_with_exec_depends():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3" and root.findtext("name") == "tdavq_ros"
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    for needed in (
        "rclpy",
        "geometry_msgs",
        "sensor_msgs",
        "std_srvs",
        "visualization_msgs",
        "diagnostic_msgs",
        "python3-numpy",
        "python3-pybullet-pip",
    ):
        assert needed in deps, needed


@pytest.mark.skipif(shutil.which("colcon", path=str(BIN)) is None, reason="colcon not installed")
def test_colcon_build_installs_executables_index_and_share(tmp_path):
    src = tmp_path / "ws" / "src" / "tdavq_ros"
    ignore = shutil.ignore_patterns(
        ".venv",
        ".git",
        "build",
        "install",
        "log",
        "runs",
        "out",
        "__pycache__",
        "*.egg-info",
        ".pytest_cache",
        ".hypothesis",
        "mutants",
    )
    shutil.copytree(ROOT, src, ignore=ignore)
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ['PATH']}")
    r = subprocess.run(
        [str(BIN / "colcon"), "build", "--base-paths", "src"],
        cwd=tmp_path / "ws",
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    inst = tmp_path / "ws" / "install" / "tdavq_ros"
    for exe in ("planner", "sim", "recorder", "tdavq"):
        p = inst / "lib" / "tdavq_ros" / exe
        assert p.is_file() and os.access(p, os.X_OK), exe
    assert (inst / "share/ament_index/resource_index/packages/tdavq_ros").is_file()
    share = inst / "share" / "tdavq_ros"
    assert (share / "package.xml").is_file()
    assert sorted(p.name for p in (share / "launch").iterdir()) == sorted(
        p.name for p in (ROOT / "launch").glob("*.launch.py")
    )
    assert sorted(p.name for p in (share / "config").iterdir()) == sorted(
        [p.name for p in (ROOT / "config").glob("*.yaml")] + ["maps"]
    )
    # the maps a task file names, installed beside it (a map's image beside its yaml)
    assert sorted(p.name for p in (share / "config" / "maps").iterdir()) == sorted(
        p.name for p in (ROOT / "config" / "maps").iterdir()
    )


def test_console_scripts_on_path_and_tdavq_subcommands_have_help():
    for exe in ("planner", "sim", "recorder", "tdavq"):
        assert (BIN / exe).is_file(), exe
    for sub in ("train", "experiment", "reproduce", "analyze", "demo"):
        r = subprocess.run([str(BIN / "tdavq"), sub, "--help"], capture_output=True, text=True)
        assert r.returncode == 0 and "usage: tdavq " + sub in r.stdout, sub


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_core_is_plain_numpy_and_nothing_in_tdavq_ros_imports_sim_bridge():
    ros = {
        "rclpy",
        "geometry_msgs",
        "sensor_msgs",
        "std_msgs",
        "std_srvs",
        "rosbags",
        "visualization_msgs",
        "diagnostic_msgs",
        "pybullet",
        "sim_bridge",
    }
    for f in (ROOT / "tdavq_ros" / "core").glob("*.py"):
        assert not (_imports(f) & ros), f
    # worlds reach the runner through a configured entry point ("module:Class"), never an import
    for f in (ROOT / "tdavq_ros").rglob("*.py"):
        assert not (_imports(f) & {"sim_bridge", "pybullet"}), f
