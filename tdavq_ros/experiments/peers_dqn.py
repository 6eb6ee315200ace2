"""DQN (Stable-Baselines3, the optional ``baselines`` extra) on a task, for the peers comparison."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from tdavq_ros.training import run_config
from tdavq_ros.training.trial_log import TrialResult

DQN_ENVS = 4  # worlds stepped side by side: one batched forward pass for all of them


def run_dqn(
    cfg: run_config.RunConfig, seed: int, n_envs: int = DQN_ENVS
) -> tuple[list[TrialResult], int, float, list[int], float]:
    """DQN (Stable-Baselines3) on the task wrapper, stopped after the trial budget; returns
    (per-trial results, parameters, wall s, learning-step ns samples, median decision ns).

    Exploration follows the tabular learners' schedule in trials (``LearnerConfig.epsilon`` of
    the number of finished trials), not SB3's schedule in steps: the trial count is what the
    comparison holds equal. ``n_envs`` worlds run side by side (SB3's DummyVecEnv) with one
    gradient step per 4 transitions, as SB3's default with one world (``train_freq=4``); the
    learning-step cost is reported per transition. One gradient step costs ~2 ms on this
    machine (torch's per-op overhead on a 64x64 MLP), so DQN is ~0.6 ms per transition.
    """
    import gymnasium as gym
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)
    worlds = [cfg.make_world() for _ in range(n_envs)]
    venv = DummyVecEnv(
        [lambda w=w: gym.wrappers.RecordEpisodeStatistics(TaskEnv(w, cfg)) for w in worlds]
    )
    trials = cfg.trials
    rows: list[tuple[int, float, bool]] = []
    learn_ns: list[int] = []

    class Stop(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.t = time.perf_counter_ns()

        def _on_step(self) -> bool:
            now = time.perf_counter_ns()
            if self.n_calls % 25 == 0:
                learn_ns.append((now - self.t) // n_envs)
            self.t = now
            for info, done in zip(self.locals["infos"], self.locals["dones"]):
                if done and len(rows) < trials:
                    ep = info.get("episode", {})
                    rows.append(
                        (
                            int(ep.get("l", 0)),
                            float(ep.get("r", 0.0)),
                            bool(info.get("success", False)),
                        )
                    )
            return len(rows) < trials

    t0 = time.perf_counter()
    model = DQN(
        "MlpPolicy",
        venv,
        seed=seed,
        learning_rate=1e-3,
        buffer_size=50_000,
        learning_starts=1000,
        batch_size=64,
        gamma=cfg.learner.gamma,
        train_freq=4,  # vector steps: 4 * n_envs transitions ...
        gradient_steps=n_envs,  # ... then n_envs gradient steps: 1 per 4 transitions
        target_update_interval=500,
        policy_kwargs={"net_arch": [64, 64]},
        device="cpu",
        verbose=0,
    )
    model.exploration_schedule = lambda _progress: cfg.learner.epsilon(len(rows))
    # an upper bound (every trial at the step limit, n_envs trials cut short at the end): the
    # callback stops at the trial budget; nothing else reads the step schedule
    model.learn(total_timesteps=(trials + n_envs) * cfg.max_steps, callback=Stop())
    wall = time.perf_counter() - t0
    env = TaskEnv(worlds[0], cfg)
    obs, _ = env.reset()
    clock = time.perf_counter_ns
    ts = []
    for _ in range(500):
        t1 = clock()
        a, _ = model.predict(obs, deterministic=True)
        ts.append(clock() - t1)
        obs, _, term, trunc, _ = env.step(int(a))
        if term or trunc:
            obs, _ = env.reset()
    for w in worlds:
        w.close()
    params = sum(p.numel() for p in model.policy.q_net.parameters())
    res = [TrialResult(i + 1, n, r, ok, params, float("nan")) for i, (n, r, ok) in enumerate(rows)]
    return res, params, wall, learn_ns, float(np.median(ts))


class TaskEnv:
    """A Gymnasium env of world + task: observation = the scaled state vector, reward and
    termination from the task, truncation at the run's max_steps. Built lazily as a subclass
    of gymnasium.Env so that importing this module needs no gymnasium."""

    def __new__(cls, world: Any, cfg: run_config.RunConfig) -> Any:
        import gymnasium as gym
        from gymnasium import spaces

        task = cfg.make_task()
        inv = 1.0 / np.asarray(task.scale, dtype=np.float64)

        class _Env(gym.Env):
            def __init__(self) -> None:
                self.observation_space = spaces.Box(-np.inf, np.inf, (task.dim,), np.float32)
                self.action_space = spaces.Discrete(task.n_actions)
                self.n = 0

            def reset(self, *, seed: int | None = None, options: dict | None = None):
                super().reset(seed=seed)
                obs, _ = world.reset(seed=seed, options=options)
                self.n = 0
                return (task.reset(obs) * inv).astype(np.float32), {}

            def step(self, action: int):
                obs = world.step(int(action))[0]
                x, g, done, _ = task.step(obs)
                self.n += 1
                trunc = not done and self.n >= cfg.max_steps
                return (x * inv).astype(np.float32), g, done, trunc, {"success": done}

        return _Env()
