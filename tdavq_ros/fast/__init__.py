"""The compiled headless fast path: whole maze trials in one numba call, the same numbers.

``maze_path(world, task, agent, max_steps)`` returns a ``FastMaze`` when a run can take it, or
the reason it cannot (a string). It can when numba is installed (the ``[fast]`` extra), the
environment does not say ``TDAVQ_FAST=0``, the world is a deterministic maze (it has ``move``
and ``pose_of``: ``sim_bridge.maze``), the task is a maze and the learner is exactly a
``TDAVQ`` or a ``GridLearner`` whose ``step`` nobody wrapped (the peers comparison times it).
Anything else runs on the reference path, which is always there.

A trial on the fast path: the world's ``reset`` (its random start, as ever) and the trainer's
``start_trial`` run in Python; every step until the trial ends runs in ``kernel.run_trial`` over
tables of the world and the task (``tables.py``), on the learner's own arrays, drawing from the
learner's own random generator; then the trainer ends the trial in Python (merge, log, save).
The result is the reference path's, bit for bit: every action, reward, codeword and Q value
(``test/test_fast.py`` compares whole runs of every maze experiment).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from tdavq_ros.core.grid import GridLearner
from tdavq_ros.core.tdavq import TDAVQ

from .tables import MazeTables, TooLarge

try:  # the [fast] extra
    from . import kernel as _k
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


def maze_path(world: Any, task: Any, agent: Any, max_steps: int) -> FastMaze | str:
    """A fast path for this run, or why there is none. ``task``: a task object of the run's
    parameters that the tables may step (not the trainer's own)."""
    if _k is None:
        return _MISSING
    if not wanted():
        return "TDAVQ_FAST=0"
    if not (hasattr(world, "move") and hasattr(world, "pose_of")):
        return f"the world ({type(world).__name__}) is not a tabular maze"
    if getattr(task.params, "kind", None) != "maze":
        return "the task is not a maze"
    if type(agent) not in (TDAVQ, GridLearner):
        return f"no kernel for the learner {type(agent).__name__}"
    if "step" in vars(agent):  # someone wraps the step (peers time it): it must be called
        return "the learner's step is wrapped on the instance"
    return FastMaze(world, task, agent, max_steps)


#: The learner's counters a run leaves behind (``run_state``).
COUNTERS = ("trial", "total_steps", "td_updates", "appends", "merges", "n_cells", "epsilon")


def run_state(agent: Any, world: Any) -> dict[str, Any]:
    """Everything a run leaves in the learner and in the world's random stream: what two runs
    on the two paths must agree on (``test/test_fast.py``, ``bench/fast_equivalence.py``)."""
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
    key = (task.params, tuple(cfg.scale), cfg.state_limit, cfg.dim)
    if key not in cache:
        cache[key] = MazeTables(world, task, agent)
    return cache[key]


class FastMaze:
    """Runs the steps of maze trials in the compiled kernel (module notes)."""

    def __init__(self, world: Any, task: Any, agent: Any, max_steps: int) -> None:
        self.agent = agent
        self.tables = _tables_for(world, task, agent)
        self.max_steps = int(max_steps)
        cfg = agent.config
        self.avq = type(agent) is TDAVQ
        self._cellof = np.zeros(1, dtype=np.int64)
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
            ],
            dtype=np.int64,
        )
        self.cf = np.array(
            [cfg.gamma, agent._gl, cfg.alpha, cfg.chi, cfg.delta**2, cfg.q_init, cfg.ez_mu]
        )
        self.steps = 0  # steps run in the kernel
        self.off = ""  # set when a table turned out unusable: the reference path runs

    def run_trial(self, trainer: Any, info: dict[str, Any]) -> bool:
        """Run the trial the trainer has just started (from ``info["position"]``) to its end,
        and end it in the trainer. False (nothing changed) when the fast path cannot take it:
        the caller steps it on the reference path."""
        if self.off:
            return False
        try:
            p = self.tables.ensure(info["position"])
        except TooLarge as e:
            self.off = str(e)
            return False
        t = self.tables
        if not t.valid:
            self.off = "a reachable state or reward would be refused"
            return False
        if self.avq and not t.dyadic():
            self.off = "states are not dyadic (the quantizer's sums might round)"
            return False
        if not self.avq and len(self._cellof) != len(t):
            quant = self.agent._quantize
            self._cellof = np.array([quant(x, -1) for x in t.arrays[4].tolist()], dtype=np.int64)
        a = self.agent
        k = _k
        iv = np.zeros(12, dtype=np.int64)
        iv[k.C_T], iv[k.U_T], iv[k.TOTAL], iv[k.TRIAL_STEPS] = (
            a.c_t, a.u_t, a.total_steps, a.trial_steps,
        )  # fmt: skip
        iv[k.EZ_U], iv[k.EZ_UNTIL], iv[k.TD_UPDATES], iv[k.APPENDS] = (
            a.ez_u, a.ez_until, a.td_updates, a.appends,
        )  # fmt: skip
        iv[k.NW], iv[k.POS] = len(a._wrows), p
        fv = np.array([a.acc_reward, a.acc_discounted, a.disc_pow, a._zs, trainer.ret, a.epsilon])
        wslot = np.full(a._q.shape[0], -1, dtype=np.int64)
        wrows = np.full(a._wq.shape[0], -1, dtype=np.int64)
        for c, s in a._wslot.items():
            wslot[c] = s
            wrows[s] = c
        if self.avq:
            cb = a.codebook
            iv[k.M] = m0 = cb.m
            arrays = (cb._c, cb._m2c, cb._n2, cb._half2)
        else:
            m0 = 0
            arrays = (np.zeros((1, a.config.dim)), np.zeros((1, a.config.dim)), np.zeros(1),
                      np.zeros(1))  # fmt: skip
        nxt, rew, term, bmp, xs = t.arrays
        out = k.run_trial(
            iv, fv, self.ci, self.cf, nxt, rew, term, bmp, xs, self._cellof,
            a._q, a._visits, wslot, wrows, a._wq, a._wz, *arrays, a.rng,
        )  # fmt: skip
        q, visits, wslot, wrows, wq, wz, cc, cm2c, cn2, chalf2 = out
        # -- the learner's Python state, as the reference steps would have left it -----------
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
                cb._c, cb._m2c, cb._n2, cb._half2 = cc, cm2c, cn2, chalf2
                cb._tmp = np.zeros(cc.shape[0])
            if m != m0:
                cb._rows.extend(cc[m0:m].tolist())
                cb.m = m
                cb._half2l = chalf2[:m].tolist()
                cb._refresh_views()
        end = "goal" if iv[k.END] == k.GOAL else "limit"
        if end == "goal":
            a.in_trial = False
        self.steps += int(iv[k.TRIAL_STEPS])
        p_end = t._pos[int(iv[k.POS])]
        trainer.task.reset({"pose": t.world.pose_of(*p_end)})  # the task's last pose
        trainer.finish_trial(end, float(fv[k.RET]))
        return True
