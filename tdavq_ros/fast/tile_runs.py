"""Tile coding on the compiled kernel (``tile_kernel.py``): ``TileSarsa``'s state moved into the
kernel's arrays and back, whole maze trials over the world's tables (``TileMaze``) and peg
steps beside PyBullet (``TilePeg``). ``path`` in ``__init__`` decides when they run."""

from __future__ import annotations

from typing import Any

import numpy as np

import tdavq_ros.fast.bullet as _b
import tdavq_ros.fast.kernel as _k
import tdavq_ros.fast.rng as rng
import tdavq_ros.fast.tile_kernel as _tk

from .td_runs import _Kernel, _OnPeg, _OnTables, _tables_for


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
        iv[_tk.NACT] = n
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
        n = int(iv[_tk.NACT])
        a._act = self.act[:n].copy()
        a._act_set = set(a._act.tolist())
        self.inact[a._act] = 0
        a._zs = float(fv[k.ZS])
        a._f = f
        return self._hand_back(iv, rs)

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
        _tk.tile_trial(iv, fv, self.ci, self.cf, nxt, rew, term, self._feat, w, z, touched, act,
                      inact, f, self.qbuf, rs)  # fmt: skip
        end = self._store(iv, fv, f, rs)
        self._end(trainer, end, int(iv[_k.POS]), float(fv[_k.RET]))
        return True


class TilePeg(_TileKernel, _OnPeg):
    """Peg trials of tile coding, one compiled step at a time beside the world's PyBullet step."""

    def __init__(self, world: Any, task: Any, agent: Any, max_steps: int) -> None:
        super().__init__(agent, max_steps)
        self.world = world
        self.tf = np.array([*task.peg_rule(), 0.0])
        c = agent.coder
        self.coder = (agent._inv, c.low, c.tile, c._offsets, c._hi, c._strides, c._base)
        self.xb = np.zeros(agent.config.dim)
        self.f2 = np.zeros(c.n_tilings, dtype=np.int64)
        self.route = _b.Route.of(world)  # or why not: then pybullet's Python calls

    def run_trial(self, trainer: Any, info: dict[str, Any], obs: Any) -> bool:
        """As ``FastPeg.run_trial``: raises the learner's ValueError for a refused state."""
        k = _k
        iv, fv, f, rs = self._load(trainer)
        fv[k.PREV_X], fv[k.PREV_Y] = float(obs["pose"][0]), float(obs["pose"][1])
        args = (iv, fv, self.ci, self.cf, self.tf, self.xb, *self.coder, *self._arrays(), f,
                self.f2, self.qbuf, rs)  # fmt: skip
        peg_step, world_step, route = _tk.tile_peg_step, self.world.fast_step, self.route
        u = int(iv[k.U_T])
        if isinstance(route, str):  # the world's step through pybullet's Python calls
            while u >= 0:
                o = world_step(u)
                u = peg_step(*o, *args)
        else:
            route.begin()
            u = _b.tile_peg_trial(*route.args, u, *args)
            o = route.end(u)
        end = self._store(iv, fv, f.copy(), rs)
        self._end_peg(trainer, end, o, float(fv[k.RET]), u == k.REFUSED, self.agent._features)
        return True
