"""What the peers comparison costs: µs per transition of each learner on each task, and the
projected wall time of ``tdavq experiment peers`` against the issue's 60-minute target.

    python bench/bench_peers.py [--trials 10] [--seeds 10] [--jobs 2] [--budgets task=N,...]

Each learner runs a few early trials (exploration near 1, so every trial runs to the step
limit: the cost of a learner that has not solved the task, which is what dominates the
comparison) through the same code path as the experiment (``peers.run_peer``), and the figure
is the marginal wall time per transition (runs of n and 2n trials, after a one-trial warm-up
that loads the compiled kernel), world and task included, on the path the experiment takes
(the compiled one where it can). The costs timed after each run (``learning_cost``, the
decision rollouts) are outside the runs' wall times and so outside the projection.
The projection multiplies it by every trial of the budget at the step limit, so it is an
upper bound for learners that solve the task (their trials get shorter), and divides by the
number of parallel jobs. DQN's early trials are cheaper than its late ones (random actions
need no forward pass, and no gradient step is taken before 1000 transitions), so its figure
is a lower bound.
"""

from __future__ import annotations

import argparse
import tempfile

import numpy as np

from tdavq_ros.experiments import peers


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10, help="trials measured per learner")
    ap.add_argument("--seeds", type=int, default=10, help="seeds of the projected run")
    ap.add_argument("--jobs", type=int, default=2, help="parallel jobs of the projected run")
    ap.add_argument("--budgets", default=None, help="trial budgets, e.g. critical_maze=3000")
    ap.add_argument("--dqn-share", type=float, default=peers.DQN_SHARE)
    args = ap.parse_args()
    budgets = peers.parse_trials(args.budgets)
    total = 0.0
    print(f"{'task':14s} {'learner':18s} {'us/transition':>14s} {'budget':>7s} {'s/seed max':>11s}")
    with tempfile.TemporaryDirectory() as out:
        for task in peers.TASKS:
            cap = peers.task_config(task).max_steps
            for pi, p in enumerate(peers.peers_for(task, args.dqn_share)):
                if p.kind == "dqn" and peers.dqn_available():
                    print(f"{task:14s} {p.name:18s} skipped: {peers.dqn_available()}")
                    continue
                # marginal cost: runs of n and 2n trials, so set-up and the decision-cost
                # measurement at the end cancel out
                n = max(args.trials, int(np.ceil(args.trials / p.trial_share)))
                peers.run_peer(task, pi, 2, out, 1, args.dqn_share)  # warm-up
                r1 = peers.run_peer(task, pi, 0, out, n, args.dqn_share)
                r2 = peers.run_peer(task, pi, 1, out, 2 * n, args.dqn_share)
                steps = r2["total_steps"] - r1["total_steps"]
                us = (r2["wall_s"] - r1["wall_s"]) / max(steps, 1) * 1e6
                full = p.trials(peers.budget(task, trials=budgets))
                s = full * cap * us / 1e6
                total += s
                print(f"{task:14s} {p.name:18s} {us:14.1f} {full:7d} {s:11.0f}", flush=True)
    proj = total * args.seeds / args.jobs / 60
    print(
        f"projected: {args.seeds} seeds on {args.jobs} jobs <= {proj:.0f} min "
        f"(target 60 min: {'met' if proj <= 60 else 'not met'} by this upper bound)"
    )


if __name__ == "__main__":
    main()
