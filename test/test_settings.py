"""Every setting is declared once: the schema, the docs' parameter page, and no second default
anywhere in the source."""

from __future__ import annotations

import ast
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

from sim_bridge.params import SimSettings, WorldParams
from tdavq_ros.core import schema
from tdavq_ros.core.schema import Spec, coerce, setting
from tdavq_ros.nodes.recorder import RecorderSettings
from tdavq_ros.training.run_config import GROUPS
from tdavq_ros.training.settings import PlannerSettings

ROOT = Path(__file__).resolve().parents[1]
CLASSES = [PlannerSettings, SimSettings, WorldParams, RecorderSettings] + [
    c for cs in GROUPS.values() for c in cs
]
#: Same-named parameters that are another concept, not a second declaration of the setting.
OTHER_CONCEPT = {
    "resume": "experiments' --resume keeps finished runs; not the planner's resume",
    "mode": "a map_server file's mode (trinary, scale, raw; maps.py); not the sim's clock mode",
}


def test_the_docs_parameter_page_equals_the_declarations():
    page = runpy.run_path(str(ROOT / "docs" / "parameters.py"))
    assert page["main"](["--check"]) == 0, "docs/parameters.md is stale: python docs/parameters.py"
    text = (ROOT / "docs" / "parameters.md").read_text()
    for cls in CLASSES:  # every parameter has its row
        for name in schema.params(cls):
            assert re.search(rf"\| `([a-z]+\.)?{name}` \|", text), (cls.__name__, name)


def _literal_defaults() -> list[tuple[str, int, str, object]]:
    """(file, line, name, value) of every literal default of a schema setting's name outside
    the declaring classes: function parameters, class fields and ``.get(name, literal)``."""
    names = {n for c in CLASSES for n in schema.specs(c)} - set(OTHER_CONCEPT)
    declaring = {c.__name__ for c in CLASSES}
    hits = []
    for pkg in ("tdavq_ros", "sim_bridge"):
        for f in (ROOT / pkg).rglob("*.py"):
            rel = str(f.relative_to(ROOT))
            for node in ast.walk(ast.parse(f.read_text())):
                pairs: list[tuple[str, ast.AST, int]] = []
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    a = node.args
                    pos = a.posonlyargs + a.args
                    pairs += [
                        (x.arg, d, node.lineno)
                        for x, d in zip(pos[len(pos) - len(a.defaults) :], a.defaults)
                    ]
                    pairs += [
                        (x.arg, d, node.lineno)
                        for x, d in zip(a.kwonlyargs, a.kw_defaults)
                        if d is not None
                    ]
                elif isinstance(node, ast.ClassDef) and node.name not in declaring:
                    pairs += [
                        (st.target.id, st.value, st.lineno)
                        for st in node.body
                        if isinstance(st, ast.AnnAssign)
                        and isinstance(st.target, ast.Name)
                        and st.value is not None
                    ]
                elif (
                    isinstance(node, ast.Call)
                    and isinstance(node.func, ast.Attribute)
                    and node.func.attr == "get"
                    and len(node.args) == 2
                    and isinstance(node.args[0], ast.Constant)
                ):
                    pairs.append((node.args[0].value, node.args[1], node.lineno))  # fmt: skip
                for name, value, line in pairs:
                    if (
                        name in names
                        and isinstance(value, ast.Constant)
                        and value.value is not None
                    ):
                        hits.append((rel, line, name, value.value))
    return hits


def test_no_setting_has_a_second_literal_default_in_the_source():
    assert _literal_defaults() == []


def test_the_duplicate_scan_sees_a_planted_second_default(tmp_path, monkeypatch):
    """The scan is not blind: a function with ``save_every: int = 3`` is flagged."""
    planted = ROOT / "tdavq_ros" / "training" / "_planted_default.py"
    planted.write_text("def f(save_every: int = 3):\n    return save_every\n")
    try:
        assert ("tdavq_ros/training/_planted_default.py", 1, "save_every", 3) in _literal_defaults()
    finally:
        planted.unlink()


@pytest.mark.parametrize(
    "spec, kind, value, message",
    [
        (Spec("", lo=0.0, hi=1.0, lo_open=True), "float", 0.0, "x must be in (0.0, 1.0], got 0.0"),
        (Spec("", lo=0.0, hi=1.0, lo_open=True), "float", 1.0, None),  # the closed edge
        (Spec("", lo=0.0, hi=1.0, hi_open=True), "float", 1.0, "x must be in [0.0, 1.0), got 1.0"),
        (Spec("", lo=1.0), "int", 0, "x must be an integer >= 1.0, got 0"),
        (Spec("", lo=1.0), "int", 1, None),
        (Spec("", lo=1.0), "int", True, "x must be an integer >= 1.0, got True"),
        (Spec("", hi=2.0, hi_open=True), "float", 2.0, "x must be < 2.0, got 2.0"),
        (Spec(""), "float", float("nan"), "x must be a finite number, got nan"),
        (Spec("", choices=("a", "b")), "str", "c", "x must be one of a, b; got 'c'"),
        (Spec(""), "bool", 1, "x must be true or false, got 1"),
        (Spec("", lo=0.0, lo_open=True), "floats", [1, 0], "x entries must be > 0.0, got [1, 0]"),
        (Spec(""), "floats", [1.0, "a"], "x must be a list of finite numbers, got [1.0, 'a']"),
        (Spec(""), "strs", ["a", 1], "x must be a list of strings, got ['a', 1]"),
    ],
)  # fmt: skip
def test_values_are_checked_against_their_declaration_at_and_past_each_edge(
    spec, kind, value, message
):
    if message is None:
        coerce("x", kind, spec, value)
    else:
        with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
            coerce("x", kind, spec, value)


def test_a_setting_takes_one_bound_per_side():
    with pytest.raises(ValueError, match="one lower bound"):
        setting(1.0, "x", ge=0.0, gt=0.0)


def test_cli_flags_come_from_the_schema():
    """``tdavq train --save-every`` has the schema's default and refuses what it refuses."""
    from tdavq_ros.cli import build_parser

    args = build_parser().parse_args(["train", "open_maze"])
    assert args.save_every == PlannerSettings.save_every and args.seed == PlannerSettings.seed
    r = subprocess.run(
        [str(Path(sys.executable).parent / "tdavq"), "train", "open_maze", "--save-every", "-1"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "--save-every must be an integer in [0, 1000000000]" in r.stderr


# -- the schema's own functions, called directly (mutation testing cannot see the calls made
# -- while the settings classes are defined, at import)
def test_setting_records_exactly_what_it_is_given():
    from dataclasses import MISSING

    f = schema.setting(3, "a doc", gt=0.0, le=9.0, runtime=True, param=False, cli="--x")
    assert f.default == 3 and f.default_factory is MISSING
    assert f.metadata["spec"] == schema.Spec(
        doc="a doc", lo=0.0, hi=9.0, lo_open=True, hi_open=False, choices=(), runtime=True,
        param=False, cli="--x",
    )  # fmt: skip
    g = schema.setting("b", "d", ge=1.0, lt=2.0, choices=["a", "b"])
    assert g.metadata["spec"] == schema.Spec(
        doc="d", lo=1.0, hi=2.0, lo_open=False, hi_open=True, choices=("a", "b")
    )
    assert schema.setting(0, "plain").metadata["spec"] == schema.Spec(doc="plain")
    spec = schema.Spec(doc="plain")
    assert (spec.runtime, spec.param, spec.cli) == (False, True, "")


@pytest.mark.parametrize(
    "bounds, ok",
    [
        ({"ge": 0, "gt": 0}, False),
        ({"le": 1, "lt": 1}, False),
        ({"ge": 0}, True),
        ({"gt": 0}, True),
        ({"le": 1}, True),
        ({"lt": 1}, True),
        ({"ge": 0, "lt": 1}, True),
        ({"gt": 0, "le": 1}, True),
    ],
)
def test_setting_takes_one_bound_per_side(bounds, ok):
    if ok:
        schema.setting(0.5, "d", **bounds)
        return
    with pytest.raises(ValueError) as e:
        schema.setting(0.5, "d", **bounds)
    assert str(e.value) == "give one lower bound (ge or gt) and one upper bound (le or lt)"


def test_a_categorical_option_is_a_setting_with_its_choices():
    from tdavq_ros.core.config import CHOICES, _option

    f = _option("tie_break", "first", "ties", runtime=True)
    assert f.default == "first"
    assert f.metadata["spec"] == schema.Spec(doc="ties", choices=CHOICES["tie_break"], runtime=True)
    assert _option("new_q", "init", "q").metadata["spec"].runtime is False


def test_range_text_and_coerce_messages_for_every_shape_of_range():
    up, up_open = schema.Spec(doc="", hi=5.0), schema.Spec(doc="", hi=5.0, hi_open=True)
    assert (up.range_text(), up_open.range_text()) == ("<= 5.0", "< 5.0")
    free = schema.Spec(doc="")
    with pytest.raises(ValueError) as e:
        schema.coerce("n", "int", free, "x")
    assert str(e.value) == "n must be an integer, got 'x'"
    with pytest.raises(ValueError) as e:
        schema.coerce("n", "int", schema.Spec(doc="", lo=1.0), 0)
    assert str(e.value) == "n must be an integer >= 1.0, got 0"
    with pytest.raises(ValueError) as e:
        schema.coerce("s", "str", free, 3)
    assert str(e.value) == "s must be a string, got 3"
    assert schema.coerce("t", "strs", free, ["a", "b"]) == ("a", "b")
    assert schema.coerce("t", "strs", free, ("c",)) == ("c",)
    with pytest.raises(ValueError, match="t must be a list of strings"):
        schema.coerce("t", "strs", free, ["a", 1])


def test_kind_refuses_an_unsupported_type_naming_the_setting():
    from dataclasses import dataclass, fields

    @dataclass(frozen=True)
    class Odd:
        xs: list = schema.setting(None, "a list")  # noqa: RUF009

    with pytest.raises(TypeError) as e:
        schema.kind(fields(Odd)[0])
    assert str(e.value) == "setting xs: unsupported type 'list'"


def test_runtime_names_the_settings_that_may_change_during_a_run():
    from tdavq_ros.core.config import LearnerConfig

    # read off config.py's declarations (runtime=True): rho and the epsilon schedule
    want = {"rho", "epsilon_start", "epsilon_end", "epsilon_decay_trials", "epsilon_schedule"}
    assert schema.runtime(LearnerConfig) == want


def test_tile_settings_are_checked_with_their_prefix_and_by_the_learner():
    from tdavq_ros.core import LearnerConfig
    from tdavq_ros.core.tiles import TileParams, TileSarsa

    with pytest.raises(ValueError) as e:
        TileParams(n_tilings=0)
    assert str(e.value) == "tiles.n_tilings must be an integer >= 1, got 0"
    cfg = LearnerConfig()
    with pytest.raises(ValueError, match=r"^tiles\.n_tilings must be an integer >= 1, got 0$"):
        TileSarsa(cfg, [0.0, 0.0], [1.0, 1.0], [0.5, 0.5], n_tilings=0)


def test_defaults_are_each_parameters_declared_default():
    from tdavq_ros.core.tiles import TileParams

    assert schema.defaults(TileParams) == {"tile": (), "n_tilings": 8, "traces": "replacing"}


# -- settings whose 0 (or less) would divide by zero, spin a timer or loop forever --------------
#: (class, setting, the first value refused, the least value accepted, what the value does):
#: written from the code that uses each one, not from the schema, so a range that loosens
#: fails here as well as on the docs page
EDGES = [
    (PlannerSettings, "control_rate", 0.0, 0.1, "the control period is 1 / control_rate"),
    (PlannerSettings, "snapshot_every", 0, 1, "trial % snapshot_every"),
    (PlannerSettings, "input_depth", 0, 1, "a subscription's queue"),
    (PlannerSettings, "input_timeout", 0.0, 0.001, "the watchdog's period is input_timeout / 2"),
    (PlannerSettings, "reset_timeout", 0.0, 0.01, "an unanswered reset is retried after it"),
    (PlannerSettings, "rotate_to_heading_angular_vel", 0.0, 1e-9, "a turn's time is pi / it"),
    (PlannerSettings, "reach", 0.0, 1e-9, "a move of 0 steps is reached before it moves"),
    (PlannerSettings, "min_progress", 0.0, 1e-9, "a stall is under min_progress per window"),
    (PlannerSettings, "save_every", -1, 0, "trial % save_every (0: only at the end)"),
    (SimSettings, "rate", 0.0, 0.1, "the world step is 1 / rate"),
    (SimSettings, "rtf", 0.0, 1e-9, "the free-running timer's period is 1 / (rate rtf)"),
    (SimSettings, "substeps", 0, 1, "a period is cut into substeps"),
    (SimSettings, "idle_republish", 0.0, 0.001, "a timer of idle_republish / 2"),
    (SimSettings, "cmd_wait", 0.0, 0.001, "a period passes after cmd_wait without an answer"),
    (SimSettings, "odom_rate", -1.0, 0.0, "odometry every 1 / odom_rate (0: every step)"),
    (WorldParams, "unit", 0.0, 1e-9, "metres per unit divide every pose"),
    (WorldParams, "step", 0.0, 1e-9, "the lattice's spacing"),
    (WorldParams, "dt", 0.0, 1e-9, "the peg's physics steps per period: period / dt"),
    (RecorderSettings, "flush_period", 0.0, 0.01, "the flush timer's period"),
]


@pytest.mark.parametrize("cls, name, bad, good, why", EDGES, ids=[e[1] for e in EDGES])
def test_a_setting_that_would_divide_or_spin_at_zero_is_refused_at_its_edge(cls, name, bad, good,
                                                                             why):  # fmt: skip
    """The first value past the edge is refused with a message naming the setting; the least
    one is taken (the edge itself where it means something, e.g. save_every 0)."""
    with pytest.raises(ValueError, match=name):
        cls(**{name: bad})
    assert getattr(cls(**{name: good}), name) == good


def test_the_task_and_learner_groups_refuse_their_dividing_zeros():
    from tdavq_ros.core.config import LearnerConfig
    from tdavq_ros.training.run_config import RunParams
    from tdavq_ros.training.tasks import TaskParams

    for cls, name, bad, good in [
        (TaskParams, "unit", 0.0, 1e-9),
        (TaskParams, "step", 0.0, 1e-9),
        (TaskParams, "force_scale", 0.0, 1e-9),
        (TaskParams, "torque_scale", 0.0, 1e-9),
        (RunParams, "max_steps", 0, 1),
        (LearnerConfig, "epsilon_decay_trials", 0, 1),
    ]:
        with pytest.raises(ValueError, match=name):
            cls(**{name: bad})
        assert getattr(cls(**{name: good}), name) == good


def test_the_planners_log_names_the_file_whose_settings_apply_or_says_parameters_did(tmp_path):
    """``--params-file config/peg_in_hole.yaml`` alone (no task_file: the defaults are
    open_maze.yaml's) runs the peg, and the log says its settings came from parameters over
    open_maze.yaml, not "task peg (open_maze.yaml)"; with task_file naming the same file, the
    file is named alone. (The planner in this process, its parameters as rclpy hands a
    --params-file to a node: overrides.)"""
    import rclpy
    import yaml
    from rclpy.context import Context
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    from tdavq_ros.nodes.planner import Planner
    from tdavq_ros.nodes.planner_params import overridden
    from tdavq_ros.training.run_config import config_dir

    peg = config_dir() / "peg_in_hole.yaml"
    section = yaml.safe_load(peg.read_text())["tdavq_planner"]["ros__parameters"]

    def flat(d, prefix=""):
        for k, v in d.items():
            yield from flat(v, f"{prefix}{k}.") if isinstance(v, dict) else [(prefix + k, v)]

    said: list[str] = []

    class Logged(Planner):
        def get_logger(self):  # the configure line, as the node logs it
            log = super().get_logger()
            return type("L", (), {"info": said.append, "warn": log.warn, "error": log.error})()

    for task_file, want in (("", "parameters over"), (str(peg), None)):
        ctx = Context()
        rclpy.init(context=ctx, domain_id=0)
        over = [Parameter(k, value=v) for k, v in flat(section)]
        over += [Parameter("task_file", value=task_file), Parameter("autostart", value=False),
                 Parameter("save_path", value=str(tmp_path / "peg.npz"))]  # fmt: skip
        node = Logged(context=ctx, parameter_overrides=over)
        try:
            keys = overridden(node, node.file_keys, node.file_values)
            assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS, (
                node.configure_error
            )
            line = next(m for m in said if m.startswith("task peg"))
            if want:
                assert "task.kind" in keys and want in line and "open_maze.yaml" in line, line
            else:
                assert keys == [] and f"task peg ({peg})" in line, line
        finally:
            node.finish()
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
        said.clear()
