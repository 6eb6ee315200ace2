"""TD-AVQ and the grid on the compiled kernel (``kernel.py``): the learner's state moved into
the kernel's arrays before a trial's steps and back after them, whole maze trials over the
world's tables (``FastMaze``) and peg steps beside PyBullet (``FastPeg``). ``path`` in
``__init__`` decides when they run."""

from __future__ import annotations

from typing import Any

import numpy as np

import tdavq_ros.fast.bullet as _b
import tdavq_ros.fast.kernel as _k
import tdavq_ros.fast.rng as rng
from tdavq_ros.core.tdavq import TDAVQ

from .tables import MazeTables, TooLarge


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
                cb._rows.extend(cc[cb.m : m].tolist())
                cb.m = m
                cb._half2l = chalf2[:m].tolist()
                cb._refresh_views()
        return self._hand_back(iv, rs)

    def _hand_back(self, iv: np.ndarray, rs: np.ndarray) -> str:
        """What every learner's ``_store`` ends with: the random stream back in the learner,
        the steps counted, and the trial's end ("goal", "limit" or "" while it runs)."""
        k = _k
        rng.unpack(rs, self.agent.rng)
        self.steps += int(iv[k.TRIAL_STEPS])
        end = {k.GOAL: "goal", k.LIMIT: "limit"}.get(int(iv[k.END]), "")
        if end == "goal":
            self.agent.in_trial = False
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


class _OnPeg:
    """A peg trial stepped beside PyBullet: its end handed to the task and the trainer."""

    def _end_peg(self, trainer: Any, end: str, o: tuple, ret: float, refused: bool,
                 check: Any) -> None:  # fmt: skip
        """The task's last observation ``o``, the return so far, then the trainer's end of the
        trial, or (``refused``) the learner's own error for ``o``, raised by ``check``."""
        trainer.task.reset({"pose": np.array(o[:2]), "wrench": np.array(o[2:])})
        trainer.ret = ret
        if refused:
            check(np.array(o))  # raises the reference's error, naming the value
            raise AssertionError(f"the kernel refused a state the learner takes: {o}")
        trainer.finish_trial(end, ret)


class FastPeg(_Kernel, _OnPeg):
    """Runs peg trials one compiled step at a time beside the world's PyBullet step
    (``world.fast_step``: the physics of ``world.step``, the observation as five floats)."""

    def __init__(self, world: Any, task: Any, agent: Any, max_steps: int) -> None:
        super().__init__(agent, max_steps)
        self.world = world
        self.tf = np.array([*task.peg_rule(), agent._limit, *agent._inv_list])
        self.xb = np.zeros(agent.config.dim)
        self.route = _b.Route.of(world)  # or why not: then pybullet's Python calls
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
        peg_step, world_step, route = k.peg_step, self.world.fast_step, self.route
        c_api = not isinstance(route, str)  # else the world's step through pybullet's Python
        if c_api:
            route.begin()
        u = int(iv[k.U_T])
        while True:
            grown = (q, visits, wslot, wrows, wq, wz, cc, chalf2, rs)
            if c_api:
                u = _b.peg_trial(*route.args, u, *args, *grown)
            else:
                while u >= 0:
                    o = world_step(u)
                    u = peg_step(*o, *args, *grown)
            if u != k.NEED_ROOM:
                break
            q, visits, wslot, wrows, wq, wz, cc, chalf2 = k.grow(
                iv, self.ci, self.cf, q, visits, wslot, wrows, wq, wz, cc, chalf2
            )
            u = int(iv[k.U_T])
        if c_api:
            o = route.end(u)
        end = self._store(iv, fv, (q, visits, wslot, wrows, wq, wz, cc, chalf2), rs)
        self._end_peg(trainer, end, o, float(fv[k.RET]), u == k.REFUSED, self.agent._scaled)
        return True
