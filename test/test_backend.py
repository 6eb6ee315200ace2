"""Where runs execute: the local pool and a real local Ray (2 CPUs, no dashboard, loopback only)
give the same summaries; failures are reported and the rest go on; resume; outputs stay put."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # before ray is imported: it reads it then
from tdavq_ros.experiments.backend import Run, execute, ray_init
from tdavq_ros.experiments.sweep import run_sweep

ray = pytest.importorskip(
    "ray", reason="the cluster extra is not installed: pip install .[cluster]"
)
BIN = Path(sys.executable).parent
TIMING = {"wall_s", "resumed"}


@pytest.fixture(scope="module")
def local_ray():
    started = ray_init(2)
    # this test module is not importable on Ray's workers: send its functions by value
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    if started:
        ray.shutdown()


def square(x: int) -> dict:
    if x == 3:
        raise RuntimeError("planted failure on the worker")
    return {"x": x, "y": x * x}


def descendants(pid: int) -> set[int]:
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    out, todo = set(), [pid]
    while todo:
        for c in kids.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return out


def test_local_ray_listens_on_loopback_only(local_ray):
    pids = descendants(os.getpid())
    ss = subprocess.run(["ss", "-Hltnp"], capture_output=True, text=True, check=True).stdout
    mine = [ln for ln in ss.splitlines() if any(f"pid={p}," in ln for p in pids)]
    assert mine, "no listening socket of a Ray process found: is ss seeing them?"
    for line in mine:
        local = line.split()[3]
        assert local.startswith(("127.0.0.1:", "[::1]:", "[::ffff:127.0.0.1]:")), line


def worker_nice() -> int:
    return os.nice(0)


def test_a_local_rays_workers_run_at_the_callers_priority(local_ray):
    """Not Ray's default nice 15, under which a busy machine starves them (the local pool's
    workers run at the caller's priority)."""
    assert ray.get(ray.remote(worker_nice).remote()) == os.nice(0)


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_failing_run_is_reported_and_the_others_go_on(local_ray, backend):
    done = execute([Run(f"x={x}", square, (x,)) for x in range(5)], backend, 2, progress=False)
    ok = sorted(r["y"] for r in done if "error" not in r)
    bad = [r for r in done if "error" in r]
    assert ok == [0, 1, 4, 16]
    assert len(bad) == 1 and bad[0]["run"] == "x=3" and "planted failure" in bad[0]["error"]


def test_sweep_gives_the_same_summaries_on_both_backends_and_resumes(local_ray, tmp_path):
    axes = {"rho": [0.01, 0.5], "bump_rule": ["redraw", "self_td"]}
    got = {}
    for backend in ("local", "ray"):
        out = tmp_path / backend
        run_sweep("open_maze", axes, 1, out, trials=25, jobs=2, backend=backend)
        import json

        rows = json.loads((out / "sweep.json").read_text())
        assert len(rows) == 4 and not [r for r in rows if "error" in r]
        got[backend] = sorted(
            ({k: v for k, v in r.items() if k not in TIMING} for r in rows),
            key=lambda r: (r["label"], r["seed"]),
        )
        assert (out / "SWEEP.md").read_text().count("| rho=") == 4
        assert (out / "sweep.png").stat().st_size > 1000
    assert got["local"] == got["ray"]
    run_sweep("open_maze", axes, 1, tmp_path / "ray", trials=25, backend="ray", resume=True)
    import json

    again = json.loads((tmp_path / "ray" / "sweep.json").read_text())
    assert all(r.get("resumed") for r in again)


def test_bad_sweep_settings_are_named():
    from tdavq_ros.experiments.sweep import parse_sets

    with pytest.raises(ValueError, match="rhoo"):
        parse_sets(["rhoo=1"])
    with pytest.raises(ValueError, match=r"bump_rule.*bounce"):
        parse_sets(["bump_rule=bounce"])
    with pytest.raises(ValueError, match="not a number"):
        parse_sets(["rho=fast"])
    assert parse_sets(["rho=0.1,0.2", "merge_every=100"]) == {
        "rho": [0.1, 0.2],
        "merge_every": [100],
    }


def test_experiment_writes_only_under_its_out(tmp_path):
    out = tmp_path / "a" / "b"
    r = subprocess.run(
        [str(BIN / "tdavq"), "experiment", "fig6", "--quick", "--seeds", "1", "--out", str(out),
         "--jobs", "2"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (out / "REPORT.md").exists() and not (tmp_path / "a" / "REPORT.md").exists()
    text = (out / "REPORT.md").read_text()
    assert "](fig7_cells.png)" in text  # links relative to the report, into the same folder


@pytest.mark.parametrize("backend, sig", [("local", "SIGINT"), ("local", "SIGTERM"),
                                          ("ray", "SIGINT")])  # fmt: skip
def test_ctrl_c_cancels_the_rest_and_resume_finishes_the_sweep(tmp_path, backend, sig):
    """SIGINT to `tdavq sweep` mid-way: it stops (exit 130) leaving the finished runs on disk;
    `--resume` then reads those back and runs only the others. On Ray (a local Ray started by
    the command) the in-flight tasks are cancelled, so nothing more is written."""
    import json
    import signal
    import time

    out = tmp_path / "sw"
    cmd = [str(BIN / "tdavq"), "sweep", "open_maze", "--set", "rho=0.01,0.05,0.1,0.2",
           "--seeds", "2", "--trials", "400", "--jobs", "2", "--out", str(out),
           "--backend", backend]  # fmt: skip
    # a Ctrl-C reaches a command whose SIGINT has its default action; under a launcher that
    # ignores it (a background job of a non-interactive shell, nohup'd CI) the child would
    # inherit the ignore and the signal would never arrive, so the test sets the default
    p = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    end = time.monotonic() + 120
    while time.monotonic() < end and not list(out.glob("*/seed*/summary.json")):
        time.sleep(0.05)
    p.send_signal(getattr(signal, sig))  # SIGTERM (kill, a scheduler) stops it as Ctrl-C does
    assert p.wait(60) == 130
    assert "interrupted" in p.stderr.read()
    finished = {f.parent for f in out.glob("*/seed*/summary.json")}
    time.sleep(3.0)  # nothing goes on after the command has stopped
    assert {f.parent for f in out.glob("*/seed*/summary.json")} == finished
    assert 1 <= len(finished) < 8 and not (out / "SWEEP.md").exists()
    if (backend, sig) != ("local", "SIGINT"):
        return  # resuming is the same code on both backends (test above): once is enough
    r = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rows = json.loads((out / "sweep.json").read_text())
    assert len(rows) == 8 and not [x for x in rows if "error" in x]
    assert sum(bool(x.get("resumed")) for x in rows) == len(finished)


def test_the_ablation_gives_the_same_runs_on_both_backends(local_ray, tmp_path):
    """`tdavq experiment ablation --backend ray`: the same per-run summaries and learning
    curves as the local pool (costs and wall times aside), both tasks' own rows."""
    import json

    import numpy as np

    from tdavq_ros.experiments.peers import run_peers

    costs = TIMING | {"learn_us", "decide_us"}
    learners = ["TD-AVQ no persistence", "tiles 5x ez mu=2", "tiles 2x ez mu=2"]
    got = {}
    for backend in ("local", "ray"):
        out = tmp_path / backend
        run_peers(1, out, tasks=["critical_maze", "peg"], jobs=2, quick=True,
                  learners=learners, backend=backend, lineup="ablation")  # fmt: skip
        rows = json.loads((out / "peers.json").read_text())
        got[backend] = sorted(
            ({k: v for k, v in r.items() if k not in costs} for r in rows),
            key=lambda r: (r["task"], r["peer"]),
        )
    assert [(r["task"], r["peer"]) for r in got["local"]] == [
        ("critical_maze", "TD-AVQ no persistence"),
        ("critical_maze", "tiles 5x ez mu=2"),
        ("peg", "TD-AVQ no persistence"),
        ("peg", "tiles 2x ez mu=2"),
    ]
    assert got["local"] == got["ray"]
    for f in (tmp_path / "local").glob("*/*/seed0/success.npy"):
        ray_f = tmp_path / "ray" / f.relative_to(tmp_path / "local")
        assert np.array_equal(np.load(f), np.load(ray_f)), f
