"""A deterministic maze as tables: every reachable position, and per (position, action) where the
move ends and what the task makes of it. Plain numpy, no numba.

Every entry is computed by the reference objects themselves: the world's ``move`` (its own ray
casts), its ``pose_of``, the task's ``step`` (reward, terminal, bump) and the learner's
``_scaled`` (the state it learns from; tile coding, which scales and codes a state itself:
the state, checked by its ``_features``). A run over the tables therefore sees exactly what a run
through ``world.step`` and ``task.step`` sees, bit for bit, as long as the world is the pure
function of (position, action) that its ``move`` promises.

Positions are keyed by their exact floats (units), so a step size whose sums round differently
along different paths only makes more entries, never a wrong one.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

#: More reachable positions than this: the tables are not built (the reference path runs).
MAX_POSITIONS = 500_000


def _checked(agent: Any) -> Any:
    """The state as it is, once the learner's ``_features`` has accepted it (or raised)."""

    def state(x: np.ndarray) -> list[float]:
        agent._features(x)
        return np.asarray(x, dtype=float).tolist()

    return state


class TooLarge(Exception):
    """The reachable set outgrew ``MAX_POSITIONS``."""


class MazeTables:
    """The reachable part of a deterministic maze, grown on demand from new start positions.

    Arrays (P positions, A actions): ``nxt[p, a]`` the position index a move ends at,
    ``reward``, ``terminal`` and ``bumped`` as the task reports them for that move, ``xs[p]``
    the learner's scaled state at p (tile coding: the state) and ``pose[p]`` the pose (m).
    ``valid`` is False when some entry would make the reference path raise (a refused state or
    a non-finite reward): then only the reference path may run, and it raises where it always
    did.
    """

    def __init__(self, world: Any, task: Any, agent: Any) -> None:
        self.world, self.task, self.agent = world, task, agent
        self._scaled = getattr(agent, "_scaled", None) or _checked(agent)
        self.n_actions = int(task.n_actions)
        self.index: dict[tuple[float, float], int] = {}
        self._pos: list[tuple[float, float]] = []
        self._nxt: list[list[int]] = []
        self._rew: list[list[float]] = []
        self._term: list[list[bool]] = []
        self._bump: list[list[bool]] = []
        self._xs: list[list[float]] = []
        self.valid = True
        self.arrays: tuple[np.ndarray, ...] = ()

    def __len__(self) -> int:
        return len(self._pos)

    def ensure(self, pos: tuple[float, float]) -> int:
        """The index of a start position, exploring what is reachable from it if it is new."""
        key = (float(pos[0]), float(pos[1]))
        k = self.index.get(key)
        if k is None:
            self._explore(key)
            self._pack()
            k = self.index[key]
        return k

    def _add(self, pos: tuple[float, float], queue: deque) -> int:
        k = self.index.get(pos)
        if k is None:
            if len(self._pos) >= MAX_POSITIONS:
                raise TooLarge(f"more than {MAX_POSITIONS} reachable positions")
            k = self.index[pos] = len(self._pos)
            self._pos.append(pos)
            for rows in (self._nxt, self._rew, self._term, self._bump):
                rows.append([])
            try:
                xs = self._scaled(self.task.state({"pose": self.world.pose_of(*pos)}))
            except ValueError:
                self.valid = False
                xs = [0.0] * int(self.agent.config.dim)
            self._xs.append(xs)
            queue.append(pos)
        return k

    def _explore(self, start: tuple[float, float]) -> None:
        world, task = self.world, self.task
        queue: deque = deque()
        self._add(start, queue)
        while queue:
            pos = queue.popleft()
            k = self.index[pos]
            here = {"pose": world.pose_of(*pos)}
            for a in range(self.n_actions):
                x, y, _ = world.move(pos[0], pos[1], a)
                j = self._add((float(x), float(y)), queue)
                task.reset(here)
                _, g, terminal, bumped = task.step({"pose": world.pose_of(x, y)})
                if not math.isfinite(g):
                    self.valid = False
                self._nxt[k].append(j)
                self._rew[k].append(float(g))
                self._term[k].append(bool(terminal))
                self._bump[k].append(bool(bumped))

    def _pack(self) -> None:
        self.arrays = (
            np.array(self._nxt, dtype=np.int64),
            np.array(self._rew, dtype=np.float64),
            np.array(self._term, dtype=np.uint8),
            np.array(self._bump, dtype=np.uint8),
            np.array(self._xs, dtype=np.float64),
        )
