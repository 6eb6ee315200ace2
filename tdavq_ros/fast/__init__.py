"""The compiled headless fast path: maze trials and peg steps in numba, the same numbers.

``path(world, task, agent, max_steps)`` returns a ``FastMaze`` or a ``FastPeg`` (tile coding:
a ``TileMaze`` or a ``TilePeg``) when a run can take the fast path, or the reason it cannot (a
string). It can when numba is installed (the ``[fast]`` extra), the environment does not say
``TDAVQ_FAST=0``, the learner is exactly a ``TDAVQ``, a ``GridLearner`` or a ``TileSarsa``
(at most 128 tilings, two actions or more) whose ``step`` nobody wrapped on the instance and
which draws from PCG64 (``default_rng``), and the world is one
the kernel can drive: a deterministic maze (``move`` and ``pose_of``: ``sim_bridge.maze``) or
the peg (``fast_step``: ``sim_bridge.peg``). Anything else runs on the reference path, which
is always there.

A trial on the fast path: the world's ``reset`` (its random start, as ever) and the trainer's
``start_trial`` run in Python; then

- maze: every step until the trial ends runs in one call, ``kernel.run_trial`` (tile coding:
  ``kernel.tile_trial``), over tables of the world and the task (``tables.py``);
- peg: every step until the trial ends runs in one call too, ``bullet.peg_trial``
  (``bullet.tile_peg_trial``): the world's step through PyBullet's C API (``bullet.push``:
  ``PegInHoleWorld.push`` and ``_read`` line for line, the same C calls pybullet's Python
  functions make), then ``kernel.peg_step`` (``tile_kernel.tile_peg_step``), which does the
  task's and the learner's work. Where that route cannot be vouched for (``bullet.Route.of``
  says why, e.g. ``TDAVQ_BULLET_CAPI=0``), each step is the world's ``fast_step`` through
  pybullet's Python calls and one call of ``peg_step``;

on the learner's own arrays, drawing from the learner's own random stream (``rng.py``); then
the trainer ends the trial in Python (merge, log, save). The result is the reference path's,
bit for bit: every action, reward, codeword, Q value and tile weight (``test/test_fast.py``
compares whole runs of every experiment of the reproduction and of every tile-coding peer,
and ``bench/fast_equivalence.py`` full ones).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from tdavq_ros.core.grid import GridLearner
from tdavq_ros.core.tdavq import TDAVQ
from tdavq_ros.core.tiles import TileSarsa

from .cache import drop_stale

drop_stale(Path(__file__).parent)  # before numba loads anything from its cache

try:  # the [fast] extra
    from . import kernel as _k
    from . import rng  # noqa: F401 (the kernel's PCG64, for tests and tools)
    from .td_runs import FastMaze, FastPeg, _Kernel
    from .tile_runs import TileMaze, TilePeg
except ImportError as e:  # pragma: no cover - depends on the environment
    _k = None
    _MISSING = f"numba is not installed ({e}): pip install 'tdavq_ros[fast]'"
else:
    _MISSING = ""


def available() -> bool:
    """True when the compiled kernel can be imported (numba installed)."""
    return _k is not None


def describe() -> str:
    """One line: the compiler the fast path runs on, or why it cannot run."""
    if _k is None:
        return _MISSING
    import numba

    return f"numba {numba.__version__}" + ("" if wanted() else " (off: TDAVQ_FAST=0)")


def wanted() -> bool:
    """False when the environment turns the fast path off (``TDAVQ_FAST=0``)."""
    return os.environ.get("TDAVQ_FAST", "1").strip().lower() not in ("0", "false", "no", "off")


#: At most this many tilings: NumPy sums more terms by halves, which the kernel does not.
MAX_TILINGS = 128


def path(world: Any, task: Any, agent: Any, max_steps: int) -> _Kernel | str:
    """A fast path for this run (``FastMaze``, ``FastPeg``, ``TileMaze`` or ``TilePeg``), or
    why there is none. ``task``: a task object of the run's parameters that the fast path may
    step (not the trainer's own)."""
    if _k is None:
        return _MISSING
    if not wanted():
        return "TDAVQ_FAST=0"
    tiles = type(agent) is TileSarsa
    if type(agent) not in (TDAVQ, GridLearner) and not tiles:
        return f"no kernel for the learner {type(agent).__name__}"
    if tiles and agent.coder.n_tilings > MAX_TILINGS:
        return f"more than {MAX_TILINGS} tilings ({agent.coder.n_tilings})"
    if tiles and agent.config.n_actions < 2:
        return "tile coding with one action (NumPy sums its single column differently)"
    if "step" in vars(agent):  # someone wraps the step (peers time it): it must be called
        return "the learner's step is wrapped on the instance"
    if type(agent.rng.bit_generator) is not np.random.PCG64:
        return f"the kernel steps PCG64, not {type(agent.rng.bit_generator).__name__}"
    kind = getattr(task.params, "kind", None)
    if kind == "maze":
        if not (hasattr(world, "move") and hasattr(world, "pose_of")):
            return f"the world ({type(world).__name__}) is not a tabular maze"
        cls = TileMaze if tiles else FastMaze
        return _stepped_alike(world, "move") or cls(world, task, agent, max_steps)
    if kind == "peg":
        if not hasattr(world, "fast_step"):
            return f"the world ({type(world).__name__}) has no fast_step for the peg"
        cls = TilePeg if tiles else FastPeg
        return _stepped_alike(world, "fast_step") or cls(world, task, agent, max_steps)
    return f"no kernel for the task {kind!r}"


def _stepped_alike(world: Any, hook: str) -> str:
    """Why the world's fast hook may not move as its ``step`` does ("" when it does): the two
    come from different classes (a subclass that changed ``step`` alone would be bypassed),
    or one of them is replaced on the instance."""
    if "step" in vars(world) or hook in vars(world):
        return f"the world's step or {hook} is replaced on the instance"
    owner = {n: next(c for c in type(world).__mro__ if n in vars(c)) for n in ("step", hook)}
    if owner["step"] is not owner[hook]:
        return (
            f"{owner['step'].__name__} overrides step but {hook} is "
            f"{owner[hook].__name__}'s: the kernel would bypass the new step"
        )
    return ""


#: The learner's counters a run leaves behind (``run_state``).
COUNTERS = ("trial", "total_steps", "td_updates", "appends", "merges", "n_cells", "epsilon")


def run_state(agent: Any, world: Any) -> dict[str, Any]:
    """Everything a run leaves in the learner and in the world's random stream: what two runs
    on the two paths must agree on (``test/test_fast.py``, ``bench/fast_equivalence.py``)."""
    if type(agent) is TileSarsa:
        return {
            "w": agent.w.copy(),
            "eligibility": agent.eligibility,
            "touched": agent._touched.copy(),
            "traced": np.sort(agent._act),  # the features with traces (kept in any order)
            "zs": agent._zs,
            "features": agent._f.copy(),
            "rng": agent.rng.bit_generator.state,
            "world_rng": world.np_random.bit_generator.state,
            **{k: getattr(agent, k) for k in ("trial", "total_steps", "n_cells", "epsilon")},
            **{k: getattr(agent, k) for k in ("u_t", "ez_u", "ez_until", "in_trial")},
        }
    s = {
        "q": agent.q.copy(),
        "codewords": agent.codewords.copy(),
        "visits": agent.visits,
        "eligibility": agent.eligibility,
        "rng": agent.rng.bit_generator.state,
        "world_rng": world.np_random.bit_generator.state,
    }
    s.update((k, getattr(agent, k)) for k in COUNTERS)
    return s
