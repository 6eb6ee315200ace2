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
- peg: each step is the world's PyBullet step (``fast_step``, five floats back) and one call
  of ``kernel.peg_step`` (``kernel.tile_peg_step``), which does the task's and the learner's
  work;

on the learner's own arrays, drawing from the learner's own random stream (``rng.py``); then
the trainer ends the trial in Python (merge, log, save). The result is the reference path's,
bit for bit: every action, reward, codeword, Q value and tile weight (``test/test_fast.py``
compares whole runs of every experiment of the reproduction and of every tile-coding peer,
and ``bench/fast_equivalence.py`` full ones).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from tdavq_ros.core.grid import GridLearner
from tdavq_ros.core.tdavq import TDAVQ
from tdavq_ros.core.tiles import TileSarsa

from .tables import MazeTables, TooLarge

try:  # the [fast] extra
    from . import kernel as _k
    from . import rng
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


def _tables_for(world: Any, task: Any, agent: Any) -> MazeTables:
    """The world's tables for this task and state scaling, kept on the world: runs that share
    a world (seeds of one experiment, a benchmark's repeats) explore it once."""
    cache = world.__dict__.setdefault("_tdavq_fast_tables", {})
    cfg = agent.config
    key = (type(agent).kind, task.params, tuple(cfg.scale), cfg.state_limit, cfg.dim)
    if key not in cache:
        cache[key] = MazeTables(world, task, agent)
    return cache[key]


class _Kernel:
    """What both paths share: the configuration as the kernel's arrays, and the learner's
    state moved into the kernel's arrays before a trial's steps and back after them."""

    def __init__(self, agent: Any, max_steps: int) -> None:
        self.agent = agent
        self.max_steps = int(max_steps)
        cfg = agent.config
        self.avq = type(agent) is TDAVQ
        self.ci = np.array(
            [
                cfg.n_actions,
                cfg.terminal_rule == "td",
                cfg.td_reward == "accumulated",
                ("hold", "redraw", "self_td").index(cfg.bump_rule),
                cfg.persistence == "cell",
                cfg.exploration == "ez",
                cfg.tie_break == "first",
                ("accumulated", "discounted", "td_error").index(cfg.chi_signal),
                cfg.chi_test == "signed",
                cfg.delta_test == "strict",
                cfg.new_q == "parent",
                cfg.ez_max,
                self.max_steps,
                self.avq,
                getattr(agent, "traces", "") == "replacing",  # tile coding's traces
            ],
            dtype=np.int64,
        )
        self.cf = np.array(  # gamma * lambda: TDLearner._gl's product (tile coding's too)
            [cfg.gamma, cfg.gamma * cfg.lam, cfg.alpha, cfg.chi, cfg.delta**2, cfg.q_init,
             cfg.ez_mu]
        )  # fmt: skip
        self.steps = 0  # steps run in the kernel

    def _load(self, trainer: Any) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], np.ndarray]:
        """(iv, fv, the eight arrays, the random stream) of the trial the trainer started."""
        a = self.agent
        k = _k
        iv = np.zeros(12, dtype=np.int64)
        iv[k.C_T], iv[k.U_T], iv[k.TOTAL], iv[k.TRIAL_STEPS] = (
            a.c_t, a.u_t, a.total_steps, a.trial_steps,
        )  # fmt: skip
        iv[k.EZ_U], iv[k.EZ_UNTIL], iv[k.TD_UPDATES], iv[k.APPENDS] = (
            a.ez_u, a.ez_until, a.td_updates, a.appends,
        )  # fmt: skip
        iv[k.NW] = len(a._wrows)
        fv = np.array(
            [a.acc_reward, a.acc_discounted, a.disc_pow, a._zs, trainer.ret, a.epsilon, 0.0, 0.0]
        )
        wslot = np.full(a._q.shape[0], -1, dtype=np.int64)
        wrows = np.full(a._wq.shape[0], -1, dtype=np.int64)
        for c, s in a._wslot.items():
            wslot[c] = s
            wrows[s] = c
        if self.avq:
            iv[k.M] = a.codebook.m
            cc, chalf2 = a.codebook._c, a.codebook._half2
        else:
            cc, chalf2 = np.zeros((1, a.config.dim)), np.zeros(1)
        arrays = [a._q, a._visits, wslot, wrows, a._wq, a._wz, cc, chalf2]
        if k.full(iv, self.ci, a._q, a._wq, cc):
            arrays = list(k.grow(iv, self.ci, self.cf, *arrays))
        return iv, fv, arrays, rng.pack(a.rng)

    def _store(self, iv: np.ndarray, fv: np.ndarray, arrays: Any, rs: np.ndarray) -> str:
        """The learner's Python state as the reference steps would have left it; the trial's
        end ("goal", "limit" or "" while it runs)."""
        a = self.agent
        k = _k
        q, visits, wslot, wrows, wq, wz, cc, chalf2 = arrays
        a._q, a._visits = q, visits
        if wq is not a._wq:
            a._wq, a._wz = wq, wz
            a._wt = np.zeros_like(wq)
        n = int(iv[k.NW])
        a._wrows = wrows[:n].tolist()
        a._wslot = {c: s for s, c in enumerate(a._wrows)}
        a._widx = None
        a.c_t, a.u_t = int(iv[k.C_T]), int(iv[k.U_T])
        a.total_steps, a.trial_steps = int(iv[k.TOTAL]), int(iv[k.TRIAL_STEPS])
        a.ez_u, a.ez_until = int(iv[k.EZ_U]), int(iv[k.EZ_UNTIL])
        a.td_updates, a.appends = int(iv[k.TD_UPDATES]), int(iv[k.APPENDS])
        a.acc_reward, a.acc_discounted, a.disc_pow, a._zs = (float(v) for v in fv[:4])
        if self.avq:
            cb = a.codebook
            m = int(iv[k.M])
            if cc is not cb._c:
                cb.set_storage(cc, chalf2)
            if m != cb.m:
                cb._cols[:, cb.m : m] = cc[cb.m : m].T
                cb._rows.extend(cc[cb.m : m].tolist())
                cb.m = m
                cb._half2l = chalf2[:m].tolist()
                cb._refresh_views()
        rng.unpack(rs, a.rng)
        self.steps += int(iv[k.TRIAL_STEPS])
        end = {k.GOAL: "goal", k.LIMIT: "limit"}.get(int(iv[k.END]), "")
        if end == "goal":
            a.in_trial = False
        return end


class _OnTables:
    """A maze on the world's tables: the trial's start as a table position."""

    tables: MazeTables
    off: str  # set when a table turned out unusable: the reference path runs

    def _start(self, info: dict[str, Any]) -> int:
        """The table index of the trial's start, or -1 when the tables cannot take it."""
        if self.off:
            return -1
        try:
            p = self.tables.ensure(info["position"])
        except TooLarge as e:
            self.off = str(e)
            return -1
        if not self.tables.valid:
            self.off = "a reachable state or reward would be refused"
            return -1
        return p

    def _end(self, trainer: Any, end: str, p_end: int, ret: float) -> None:
        """The task's last pose, then the trainer's end of the trial."""
        t = self.tables
        trainer.task.reset({"pose": t.world.pose_of(*t._pos[p_end])})
        trainer.finish_trial(end, ret)


class FastMaze(_Kernel, _OnTables):
    """Runs whole maze trials in the compiled kernel, over the world's tables (module notes)."""

    def __init__(self, world: Any, task: Any, agent: Any, max_steps: int) -> None:
        super().__init__(agent, max_steps)
        self.tables = _tables_for(world, task, agent)
        self._cellof = np.zeros(1, dtype=np.int64)
        self.off = ""

    def run_trial(self, trainer: Any, info: dict[str, Any], obs: Any = None) -> bool:
        """Run the trial the trainer has just started (from ``info["position"]``) to its end,
        and end it in the trainer. False (nothing changed) when the fast path cannot take it:
        the caller steps it on the reference path."""
        p = self._start(info)
        if p < 0:
            return False
        t = self.tables
        if not self.avq and len(self._cellof) != len(t):
            quant = self.agent._quantize
            self._cellof = np.array([quant(x, -1) for x in t.arrays[4].tolist()], dtype=np.int64)
        iv, fv, arrays, rs = self._load(trainer)
        iv[_k.POS] = p
        nxt, rew, term, bmp, xs = t.arrays
        out = _k.run_trial(iv, fv, self.ci, self.cf, nxt, rew, term, bmp, xs, self._cellof,
                           *arrays, rs)  # fmt: skip
        end = self._store(iv, fv, out, rs)
        self._end(trainer, end, int(iv[_k.POS]), float(fv[_k.RET]))
        return True


class FastPeg(_Kernel):
    """Runs peg trials one compiled step at a time beside the world's PyBullet step
    (``world.fast_step``: the physics of ``world.step``, the observation as five floats)."""

    def __init__(self, world: Any, task: Any, agent: Any, max_steps: int) -> None:
        super().__init__(agent, max_steps)
        self.world = world
        self.tf = np.array([*task.peg_rule(), agent._limit, *agent._inv_list])
        self.xb = np.zeros(agent.config.dim)
        if self.avq:
            self.axes = np.zeros((1, 4))
        else:  # UniformGrid._axes: (low, cell, last index, stride) per dimension
            self.axes = np.array(agent.grid._axes, dtype=float)

    def run_trial(self, trainer: Any, info: dict[str, Any], obs: Any) -> bool:
        """Step the trial the trainer has just started (from the observation ``obs``) to its
        end, and end it in the trainer. Raises the learner's ValueError for a refused state,
        where the reference path raises it."""
        k = _k
        iv, fv, arrays, rs = self._load(trainer)
        fv[k.PREV_X], fv[k.PREV_Y] = float(obs["pose"][0]), float(obs["pose"][1])
        q, visits, wslot, wrows, wq, wz, cc, chalf2 = arrays
        args = (iv, fv, self.ci, self.cf, self.tf, self.xb, self.axes)
        peg_step, world_step = k.peg_step, self.world.fast_step
        u = int(iv[k.U_T])
        while True:
            o = world_step(u)
            u = peg_step(*o, *args, q, visits, wslot, wrows, wq, wz, cc, chalf2, rs)
            if u >= 0:
                continue
            if u != k.NEED_ROOM:
                break
            q, visits, wslot, wrows, wq, wz, cc, chalf2 = k.grow(
                iv, self.ci, self.cf, q, visits, wslot, wrows, wq, wz, cc, chalf2
            )
            u = int(iv[k.U_T])
        end = self._store(iv, fv, (q, visits, wslot, wrows, wq, wz, cc, chalf2), rs)
        trainer.task.reset({"pose": np.array(o[:2]), "wrench": np.array(o[2:])})
        trainer.ret = float(fv[k.RET])
        if u == k.REFUSED:
            self.agent._scaled(list(o))  # raises the reference's error, naming the value
            raise AssertionError(f"the kernel refused a state the learner takes: {o}")
        trainer.finish_trial(end, trainer.ret)
        return True


class _TileKernel(_Kernel):
    """Tile coding's state (``TileSarsa``) moved into the kernel's arrays and back. Its weights,
    traces and touched flags are fixed-size arrays the kernel updates in place."""

    def __init__(self, agent: Any, max_steps: int) -> None:
        super().__init__(agent, max_steps)
        self.cf[_k.ALPHA] = agent.alpha  # alpha / n_tilings
        n = agent.coder.n_features
        self.act = np.zeros(n, dtype=np.int64)
        self.inact = np.zeros(n, dtype=np.uint8)
        self.qbuf = np.zeros(agent.config.n_actions)

    def _load(self, trainer: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(iv, fv, the active features, the random stream) of the trial the trainer started."""
        a, k = self.agent, _k
        iv = np.zeros(13, dtype=np.int64)
        iv[k.U_T], iv[k.TOTAL], iv[k.TRIAL_STEPS] = a.u_t, a.total_steps, a.trial_steps
        iv[k.EZ_U], iv[k.EZ_UNTIL] = a.ez_u, a.ez_until
        n = len(a._act)
        iv[k.NACT] = n
        self.act[:n] = a._act
        self.inact[a._act] = 1
        fv = np.array([0.0, 0.0, 0.0, a._zs, trainer.ret, a.epsilon, 0.0, 0.0])
        return iv, fv, np.array(a._f, dtype=np.int64), rng.pack(a.rng)

    def _store(self, iv: np.ndarray, fv: np.ndarray, f: np.ndarray, rs: np.ndarray) -> str:
        """TileSarsa's Python state as its own steps would have left it; the trial's end."""
        a, k = self.agent, _k
        a.u_t, a.total_steps = int(iv[k.U_T]), int(iv[k.TOTAL])
        a.trial_steps = int(iv[k.TRIAL_STEPS])
        a.ez_u, a.ez_until = int(iv[k.EZ_U]), int(iv[k.EZ_UNTIL])
        n = int(iv[k.NACT])
        a._act = self.act[:n].copy()
        a._act_set = set(a._act.tolist())
        self.inact[a._act] = 0
        a._zs = float(fv[k.ZS])
        a._f = f
        rng.unpack(rs, a.rng)
        self.steps += int(iv[k.TRIAL_STEPS])
        end = {k.GOAL: "goal", k.LIMIT: "limit"}.get(int(iv[k.END]), "")
        if end == "goal":
            a.in_trial = False
        return end

    def _arrays(self) -> tuple[np.ndarray, ...]:
        a = self.agent
        return a.w, a.z, a._touched, self.act, self.inact


class TileMaze(_TileKernel, _OnTables):
    """Whole maze trials of tile coding in the kernel, over the world's tables."""

    def __init__(self, world: Any, task: Any, agent: Any, max_steps: int) -> None:
        super().__init__(agent, max_steps)
        self.tables = _tables_for(world, task, agent)
        self._feat = np.zeros((0, agent.coder.n_tilings), dtype=np.int64)
        self.off = ""

    def run_trial(self, trainer: Any, info: dict[str, Any], obs: Any = None) -> bool:
        """As ``FastMaze.run_trial``."""
        p = self._start(info)
        if p < 0:
            return False
        t = self.tables
        if len(self._feat) != len(t):  # the learner's own features of every position
            self._feat = np.array([self.agent._features(x) for x in t.arrays[4]], dtype=np.int64)
        iv, fv, f, rs = self._load(trainer)
        iv[_k.POS] = p
        nxt, rew, term, _, _ = t.arrays
        w, z, touched, act, inact = self._arrays()
        _k.tile_trial(iv, fv, self.ci, self.cf, nxt, rew, term, self._feat, w, z, touched, act,
                      inact, f, self.qbuf, rs)  # fmt: skip
        end = self._store(iv, fv, f, rs)
        self._end(trainer, end, int(iv[_k.POS]), float(fv[_k.RET]))
        return True


class TilePeg(_TileKernel):
    """Peg trials of tile coding, one compiled step at a time beside the world's PyBullet step."""

    def __init__(self, world: Any, task: Any, agent: Any, max_steps: int) -> None:
        super().__init__(agent, max_steps)
        self.world = world
        self.tf = np.array([*task.peg_rule(), 0.0])
        c = agent.coder
        self.coder = (agent._inv, c.low, c.tile, c._offsets, c._hi, c._strides, c._base)
        self.xb = np.zeros(agent.config.dim)
        self.f2 = np.zeros(c.n_tilings, dtype=np.int64)

    def run_trial(self, trainer: Any, info: dict[str, Any], obs: Any) -> bool:
        """As ``FastPeg.run_trial``: raises the learner's ValueError for a refused state."""
        k = _k
        iv, fv, f, rs = self._load(trainer)
        fv[k.PREV_X], fv[k.PREV_Y] = float(obs["pose"][0]), float(obs["pose"][1])
        args = (iv, fv, self.ci, self.cf, self.tf, self.xb, *self.coder, *self._arrays(), f,
                self.f2, self.qbuf, rs)  # fmt: skip
        peg_step, world_step = k.tile_peg_step, self.world.fast_step
        u = int(iv[k.U_T])
        while u >= 0:
            o = world_step(u)
            u = peg_step(*o, *args)
        end = self._store(iv, fv, f.copy(), rs)
        trainer.task.reset({"pose": np.array(o[:2]), "wrench": np.array(o[2:])})
        trainer.ret = float(fv[k.RET])
        if u == k.REFUSED:
            self.agent._features(np.array(o))  # raises the reference's error, naming the value
            raise AssertionError(f"the kernel refused a state the learner takes: {o}")
        trainer.finish_trial(end, trainer.ret)
        return True
