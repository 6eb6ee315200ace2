"""Where runs execute: a local process pool (default) or Ray, for every multi-run command.

A *run* is one picklable call ``fn(*args)`` that does its own work (training, writing its
``summary.json``) and returns a small summary dict. The backend only decides where it runs and
collects the summaries as they finish, so results, progress and ``--resume`` are the same for
both. A run that raises is reported with its error (a summary ``{"error": ..., "run": key}``)
and the others go on; Ctrl-C cancels what is left (finished runs are on disk for ``--resume``).

Ray: ``address`` (or ``RAY_ADDRESS``) joins a running cluster; without one a local Ray is
started on this machine with ``workers`` CPUs, no dashboard, and
``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` so that it listens and connects on 127.0.0.1 only (without
it Ray connects to the machine's network address). Every worker needs this package installed
(``pip install .[cluster]``) and the task files it is given.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from tdavq_ros.training.progress import bar as progress_bar
from tdavq_ros.training.progress import note

BACKENDS = ("local", "ray")


@dataclass
class Run:
    key: str  # for progress lines and error reports
    fn: Callable[..., dict[str, Any]]
    args: tuple = ()
    cost: float = 1.0  # a rough relative cost: the longest runs start first


def execute(
    runs: Iterable[Run],
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    label: str = "runs",
    progress: bool = True,
    describe: Callable[[dict[str, Any]], str] | None = None,
) -> list[dict[str, Any]]:
    """Every run's summary, in completion order (errors included as ``{"error", "run"}``)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}; got {backend!r}")
    runs = sorted(runs, key=lambda r: r.cost, reverse=True)
    if not runs:
        return []
    bar = progress_bar(len(runs), label, what="run") if progress else None
    done: list[dict[str, Any]] = []

    def finished(run: Run, result: dict[str, Any]) -> None:
        done.append(result)
        if bar is not None:
            if "error" in result:
                text = f"{run.key}: FAILED: {result['error']}"
            else:
                text = f"{run.key}" + (f": {describe(result)}" if describe else "")
            bar.update(1)
            note(bar, f"[{len(done)}/{len(runs)}] {text}")

    workers = workers or os.cpu_count() or 1
    try:
        if backend == "local":
            _local(runs, workers, finished)
        else:
            _ray(runs, workers, address, finished)
    finally:
        if bar is not None:
            bar.close()
    return done


def _error(run: Run, e: BaseException) -> dict[str, Any]:
    return {"run": run.key, "error": f"{type(e).__name__}: {e}"}


def _local(runs: list[Run], workers: int, finished: Callable) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # forkserver: workers fork from a clean server process, not from this one (which may hold
    # threads: a Ray driver, a writer thread), so nothing half-copied reaches them
    ctx = multiprocessing.get_context("forkserver")
    pool = None
    try:  # an interrupt while the pool starts must stop its workers too
        pool = ProcessPoolExecutor(max_workers=min(workers, len(runs)), mp_context=ctx)
        futs = {pool.submit(r.fn, *r.args): r for r in runs}
        for f in as_completed(futs):
            run = futs[f]
            try:
                finished(run, f.result())
            except Exception as e:  # the run raised on its worker: report it, go on
                finished(run, _error(run, e))
    except KeyboardInterrupt:
        # stop the runs in flight too (their summary.json is written only at their end, so
        # --resume runs them again), then drop the queued ones
        if pool is not None:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                proc.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def ray_init(workers: int, address: str | None = None) -> bool:
    """Connect to ``address`` / ``RAY_ADDRESS``, or start a loopback-only local Ray; True if
    this call started it (then the caller shuts it down)."""
    address = address or os.environ.get("RAY_ADDRESS") or None
    if not address:  # read when ray is imported: set it first (measured: a Ray imported without
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # it listened on 192.0.2.2 too)
        # Ray starts its workers at nice 15: on a busy machine they got a few % of a core (an
        # ablation test ran for over 8 min, 36 s when quiet, beside two CPU-bound processes).
        # The local pool's workers run at the caller's priority; so do these, unless set.
        os.environ.setdefault("RAY_worker_niceness", "0")
    try:
        import ray
    except ImportError:
        raise ValueError(
            "the ray backend needs Ray: pip install .[cluster] (or --backend local)"
        ) from None
    if ray.is_initialized():
        return False
    if address:
        ray.init(address=address, log_to_driver=False)
        return True
    ray.init(
        num_cpus=workers,
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
    )
    return True


def _ray(runs: list[Run], workers: int, address: str | None, finished: Callable) -> None:
    import ray

    started = ray_init(workers, address)
    try:
        remote = {}
        pending = {}
        for r in runs:
            fn = remote.setdefault(r.fn, ray.remote(num_cpus=1, max_retries=0)(r.fn))
            pending[fn.remote(*r.args)] = r
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                run = pending.pop(ready[0])
                try:
                    finished(run, ray.get(ready[0]))
                except Exception as e:  # a RayTaskError wraps the run's own exception
                    cause = getattr(e, "cause", None) or e
                    finished(run, _error(run, cause))
        except KeyboardInterrupt:
            # a local Ray we started is stopped whole by ray.shutdown below, workers included;
            # force-cancelling its tasks first raced with tasks just finishing (seen here:
            # Ray 2.61's core worker aborted, "Tried to complete task that was not pending")
            if not (started and not (address or os.environ.get("RAY_ADDRESS"))):
                for ref in pending:
                    ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()
