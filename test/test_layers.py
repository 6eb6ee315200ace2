"""The tree shows the architecture: layers as folders, dependencies one way, no cycles.

Read from the source with ``ast`` (every import, also those inside functions), so a lazy import
cannot hide a cycle or a dependency that points the wrong way.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tdavq_ros", "sim_bridge")
#: layer -> the layers its modules may import (besides their own)
ALLOWED = {
    "core": set(),
    "plots": set(),
    "fast": {"core"},
    "training": {"core", "fast"},
    "bags": {"core", "training", "plots"},
    "experiments": {"core", "training", "plots"},
    "nodes": {"core", "training", "bags", "plots"},
    "cli": {"core", "training", "bags", "experiments", "nodes", "plots"},
    "package": set(),
}
ROS = ("rclpy", "rcl_interfaces", "builtin_interfaces", "launch", "launch_ros", "ament_index")
MAX_LINES = 420  # "no module over about 400 lines"


def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def imports(name: str, path: Path) -> set[str]:
    """Every module name imported by a module (relative imports resolved)."""
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                head = base[: len(base) - node.level + 1]
                mod = ".".join(head + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)  # "from pkg import module"
    return found


def own_graph(mods: dict[str, Path] | None = None) -> dict[str, set[str]]:
    mods = mods or modules()
    return {m: {i for i in imports(m, p) if i in mods and i != m} for m, p in mods.items()}


def layer(mod: str) -> str:
    parts = mod.split(".")
    if parts[0] == "sim_bridge":
        return "sim_bridge"
    if len(parts) == 1:
        return "package"
    return parts[1]


def cycles_in(graph: dict[str, set[str]]) -> list[list[str]]:
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return cycles


def wrong_way(graph: dict[str, set[str]]) -> list[str]:
    bad = []
    for mod, deps in graph.items():
        lay = layer(mod)
        if lay == "sim_bridge":
            continue
        for d in deps:
            if d.split(".")[0] == "sim_bridge":
                bad.append(f"{mod} imports the simulator package ({d})")
                continue
            target = layer(d)
            if target not in (lay, "package") and target not in ALLOWED[lay]:
                bad.append(f"{mod} ({lay}) imports {d} ({target})")
    return bad


def test_no_import_cycles():
    assert not cycles_in(own_graph())


def test_dependencies_point_one_way():
    bad = wrong_way(own_graph())
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("lay", ["core", "fast", "training", "experiments", "bags", "plots"])
def test_layers_below_the_nodes_import_no_ros_and_no_simulator(lay):
    for mod, path in modules().items():
        if mod.startswith("tdavq_ros") and layer(mod) == lay:
            heads = {i.split(".")[0] for i in imports(mod, path)}
            assert not {h for h in heads if h in ROS or h.endswith("_msgs")}, mod
            assert not heads & {"pybullet", "sim_bridge"}, mod
    if lay == "core":  # numpy and the standard library only
        for mod, path in modules().items():
            if layer(mod) == "core":
                heads = {i.split(".")[0] for i in imports(mod, path)} - {"tdavq_ros"}
                assert heads <= {
                    "numpy",
                    "__future__",
                    "math",
                    "bisect",
                    "json",
                    "functools",
                    "os",
                    "tempfile",
                    "zipfile",
                    "pathlib",
                    "typing",
                    "dataclasses",
                }, (mod, heads)


def test_only_the_fast_layer_imports_numba_and_it_runs_without_it():
    """numba is an optional extra: one layer names it, and the package (the planner node's
    modules, the headless runner) imports and trains with numba made unimportable."""
    users = {m for m, p in modules().items() if "numba" in {i.split(".")[0] for i in imports(m, p)}}
    assert users and all(layer(m) == "fast" for m in users), users
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import tdavq_ros.nodes.planner, tdavq_ros.training.runner as r\n"
        "from tdavq_ros import fast\n"
        "from tdavq_ros.training import run_config\n"
        "assert not fast.available() and 'numba' in fast._MISSING\n"
        "cfg = run_config.load('open_maze').replace(max_steps=50)\n"
        "agent, res = r.train(cfg, seed=0, trials=2)\n"
        "assert len(res) == 2 and all(x.steps > 0 for x in res)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_modules_stay_readable_in_size():
    big = {m: n for m, p in modules().items() if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not big, big


def test_the_checks_see_a_planted_wrong_way_import_and_cycle(tmp_path):
    """A core module importing the planner (which imports the core) is flagged twice."""
    mods = modules()
    fake = tmp_path / "learner.py"
    fake.write_text(mods["tdavq_ros.core.learner"].read_text() + "\nfrom ..nodes import planner\n")
    mods["tdavq_ros.core.learner"] = fake
    graph = own_graph(mods)
    assert any(
        "tdavq_ros.core.learner (core) imports tdavq_ros.nodes" in b for b in wrong_way(graph)
    )
    assert any("tdavq_ros.core.learner" in c for c in cycles_in(graph))
