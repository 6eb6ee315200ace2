"""Launch files: executed against a recording stand-in of the Jazzy launch API.

The launch packages are not installable here; the stand-in records what each file builds with
the names and keyword arguments of the Jazzy API (launch, launch_ros), so a misspelt class, a
wrong keyword or a missing node shows up here rather than on a robot.
"""

import importlib.util
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BUILT: list[tuple[str, tuple, dict]] = []

# The Jazzy signatures used (keyword names as in launch / launch_ros).
API = {
    "launch": {"LaunchDescription": ("initial_entities",)},
    "launch.actions": {
        "DeclareLaunchArgument": ("name", "default_value", "description", "choices"),
        "IncludeLaunchDescription": ("launch_description_source", "launch_arguments"),
    },
    "launch.substitutions": {
        "LaunchConfiguration": ("variable_name", "default"),
        "PathJoinSubstitution": ("substitutions",),
        "PythonExpression": ("expression",),
    },
    "launch.launch_description_sources": {"PythonLaunchDescriptionSource": ("launch_file_path",)},
    "launch.conditions": {"IfCondition": ("predicate_expression",)},
    "launch_ros.actions": {
        "Node": (
            "package",
            "executable",
            "name",
            "namespace",
            "output",
            "parameters",
            "remappings",
            "arguments",
            "condition",
        )
    },
    "launch_ros.substitutions": {"FindPackageShare": ("package",)},
}


def _stub(cls_name, allowed):
    def init(self, *args, **kwargs):
        bad = set(kwargs) - set(allowed)
        assert not bad, f"{cls_name} has no keyword(s) {bad} in the Jazzy API"
        assert len(args) <= len(allowed), f"{cls_name}: too many positional arguments"
        BUILT.append((cls_name, args, kwargs))

    return type(cls_name, (), {"__init__": init})


@pytest.fixture
def fake_launch(monkeypatch):
    for mod, classes in API.items():
        m = types.ModuleType(mod)
        for name, allowed in classes.items():
            setattr(m, name, _stub(name, allowed))
        monkeypatch.setitem(sys.modules, mod, m)
    BUILT.clear()
    yield BUILT


def _run(path):
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.generate_launch_description()


def test_common_launch_starts_sim_and_planner_with_the_task_file(fake_launch):
    _run(ROOT / "launch" / "tdavq.launch.py")
    nodes = {kw["executable"]: kw for name, _, kw in fake_launch if name == "Node"}
    assert set(nodes) == {"sim", "planner"}
    assert nodes["sim"]["name"] == "tdavq_sim" and nodes["planner"]["name"] == "tdavq_planner"
    for kw in nodes.values():
        assert kw["package"] == "tdavq_ros" and len(kw["parameters"]) == 2
        assert "task_file" in kw["parameters"][1]
    assert "use_sim_time" in nodes["planner"]["parameters"][1]
    args = {
        a[0] if a else kw["name"] for name, a, kw in fake_launch if name == "DeclareLaunchArgument"
    }
    assert {"task", "params_file", "mode", "rate", "autostart", "sim"} <= args
    assert "autostart" in nodes["planner"]["parameters"][1]
    remapped = {a for a, _ in nodes["planner"]["remappings"]}
    assert remapped == {"pose", "wrench", "cmd_vel", "range", "map_pose"}  # every endpoint
    assert {"pose_topic", "wrench_topic", "cmd_vel_topic", "scan_topic", "map_pose_topic"} <= args
    assert "condition" in nodes["sim"] and "condition" not in nodes["planner"]


@pytest.mark.parametrize("task", ["open_maze", "critical_maze", "peg_in_hole"])
def test_each_task_has_a_launch_file_with_its_config(fake_launch, task):
    _run(ROOT / "launch" / f"{task}.launch.py")
    inc = [kw for name, _, kw in fake_launch if name == "IncludeLaunchDescription"]
    assert inc and dict(inc[0]["launch_arguments"]) == {"task": task}
    assert (ROOT / "config" / f"{task}.yaml").is_file()
