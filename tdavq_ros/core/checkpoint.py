"""Save and load a whole learner as ``.npz`` (no pickle), written atomically.

Layout (format 1): ``format_version`` (int), ``kind`` ("tdavq" | "grid"), ``config`` (JSON of
LearnerConfig), ``state`` (JSON: counters, the open trial's c_t/u_t/acc_reward, the RNG state,
the grid's box for a grid learner), ``codewords`` (scaled units, tdavq only), ``q``, ``zeta``,
``visits``, and optionally ``extra`` (JSON the caller keeps beside the learner). Writing goes to
a temporary file in the same folder, is fsynced, then renamed over the target, so a crash leaves
either the old file or the new one, never half of one.
"""

from __future__ import annotations

import functools
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .config import LearnerConfig
from .grid import GridLearner
from .learner import TDLearner
from .tdavq import TDAVQ

FORMAT_VERSION = 1
_COUNTERS = ("trial", "total_steps", "trial_steps", "td_updates", "appends", "merges")
_OPEN = ("c_t", "u_t", "acc_reward", "in_trial", "epsilon")
# open-trial state added later: read with these defaults from older checkpoints
_OPEN_LATER = {"acc_discounted": 0.0, "disc_pow": 1.0, "ez_u": -1, "ez_until": 0}


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded; the message names the file and the problem."""


def snapshot(learner: TDLearner, extra: dict[str, Any] | None = None) -> dict[str, np.ndarray]:
    """The arrays a checkpoint holds, copied now (cheap: the learner may go on at once, and
    ``write`` can run in another thread). ``extra`` is JSON the caller keeps beside the learner
    (a trainer's run state: the world's RNG, the trial log's length, ...)."""
    state: dict[str, Any] = {k: getattr(learner, k) for k in (*_COUNTERS, *_OPEN, *_OPEN_LATER)}
    state["rng"] = learner.rng.bit_generator.state
    arrays: dict[str, np.ndarray] = {
        "format_version": np.array(FORMAT_VERSION),
        "kind": np.array(learner.kind),
        "config": np.array(_config_json(learner.config)),
        "q": learner.q.copy(),
        "zeta": learner.eligibility,
        "visits": learner.visits,
    }
    if isinstance(learner, TDAVQ):
        arrays["codewords"] = learner.codebook.codewords.copy()
    elif isinstance(learner, GridLearner):
        state["grid"] = [v.tolist() for v in learner.grid_spec]
    arrays["state"] = np.array(json.dumps(state, default=_json_default))
    if extra is not None:
        arrays["extra"] = np.array(json.dumps(extra, default=_json_default))
    return arrays


@functools.lru_cache(maxsize=8)
def _config_json(config: LearnerConfig) -> str:
    """A configuration as JSON, once per configuration (frozen, so equal ones write the same
    text): ``to_dict`` copies every field and took two thirds of a snapshot."""
    return json.dumps(config.to_dict())


def write(arrays: dict[str, np.ndarray], path: str | os.PathLike[str]) -> Path:
    """Write a snapshot atomically: a temporary file in the same folder, fsynced, renamed over
    the target. Any failure (disk full, unwritable folder) removes the temporary file and
    raises OSError; the previous checkpoint at ``path`` is never touched."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def save(
    learner: TDLearner, path: str | os.PathLike[str], extra: dict[str, Any] | None = None
) -> Path:
    """Write the learner to ``path`` (``.npz`` appended if missing); returns the final path."""
    return write(snapshot(learner, extra), path)


def read_extra(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``extra`` JSON saved beside the learner ({} when there is none)."""
    try:
        with np.load(Path(path), allow_pickle=False) as z:
            return json.loads(str(z["extra"])) if "extra" in z.files else {}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
        raise CheckpointError(f"checkpoint {path}: not a readable .npz file: {e}") from None


def load(path: str | os.PathLike[str], expect: LearnerConfig | None = None) -> TDLearner:
    """Read a checkpoint; with ``expect`` the state dimension and action count must match."""
    path = Path(path)

    def fail(problem: str) -> CheckpointError:
        return CheckpointError(f"checkpoint {path}: {problem}")

    if not path.is_file():
        raise fail("no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as e:
        raise fail(f"not a readable .npz file (truncated or corrupt?): {e}") from None
    for key in ("format_version", "kind", "config", "state", "q", "zeta", "visits"):
        if key not in data:
            raise fail(f"missing entry {key!r} (not a tdavq checkpoint?)")
    version = int(data["format_version"])
    if version != FORMAT_VERSION:
        raise fail(f"format version {version}, this build reads version {FORMAT_VERSION}")
    try:
        config = LearnerConfig.from_dict(json.loads(str(data["config"])))
        state = json.loads(str(data["state"]))
    except (ValueError, TypeError) as e:
        raise fail(f"bad configuration: {e}") from None
    if expect is not None:
        for name in ("dim", "n_actions"):
            if getattr(expect, name) != getattr(config, name):
                raise fail(
                    f"{name} is {getattr(config, name)} but {getattr(expect, name)} is expected"
                )
    kind = str(data["kind"])
    q, zeta, visits = data["q"], data["zeta"], data["visits"]
    try:
        if kind == "tdavq":
            learner: TDLearner = TDAVQ(config)
            cw = data.get("codewords")
            if cw is None or cw.ndim != 2 or cw.shape[1] != config.dim:
                raise fail(f"codewords must have shape (m, {config.dim})")
            if len(cw) != len(q):
                raise fail(f"{len(cw)} codewords but {len(q)} rows of q")
            learner._load_cells(cw, q)
        elif kind == "grid":
            low, high, cell = state["grid"]
            learner = GridLearner(config, low, high, cell)
        else:
            raise fail(f"unknown learner kind {kind!r}")
    except (KeyError, ValueError) as e:
        if isinstance(e, CheckpointError):
            raise
        raise fail(f"inconsistent contents: {e}") from None
    m = learner.n_cells
    shape = (m, config.n_actions)
    if q.shape != shape or zeta.shape != shape or visits.shape != (m,):
        raise fail(f"q/zeta/visits shapes {q.shape}/{zeta.shape}/{visits.shape}, expected {shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(zeta))):
        raise fail("q or zeta holds NaN or inf")
    learner._visits[:m] = visits
    learner._set_tables(q, zeta)
    try:
        for k in _COUNTERS:
            setattr(learner, k, int(state[k]))
        learner.c_t, learner.u_t = int(state["c_t"]), int(state["u_t"])
        learner.acc_reward = float(state["acc_reward"])
        learner.in_trial = bool(state["in_trial"])
        learner.epsilon = float(state["epsilon"])
        for k, default in _OPEN_LATER.items():
            setattr(learner, k, type(default)(state.get(k, default)))
        learner.rng.bit_generator.state = state["rng"]
    except (KeyError, TypeError, ValueError) as e:
        raise fail(f"bad state entry: {e}") from None
    if not -1 <= learner.c_t < max(m, 1) or not -1 <= learner.u_t < config.n_actions:
        raise fail(f"open-trial cell {learner.c_t} / action {learner.u_t} out of range")
    return learner


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"cannot store {type(o).__name__} in a checkpoint")
