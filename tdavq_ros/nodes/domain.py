"""A free ``ROS_DOMAIN_ID`` for a throw-away ROS graph (tests, benchmarks).

Claimed machine-wide with a lock file (``flock`` on ``/tmp/tdavq-ros-domains/<id>.lock``, a
fixed path whatever ``TMPDIR`` says, the folder writable by every user), so two test suites,
or a suite and a benchmark, on one machine never share a domain. The lock dies with the process
that holds it (also on SIGKILL): nothing to clean up. (Processes it started may outlive it on
that domain; tests and benchmarks stop theirs.)
"""

from __future__ import annotations

import fcntl
import os
import random
from pathlib import Path

#: Fast DDS accepts domain ids 0-232; the low ones are left to people.
LOW, HIGH = 20, 220
#: ``TDAVQ_DOMAINS=LOW-HIGH`` narrows the ids claimed (a CI runner's share of a shared host)
RANGE_VAR = "TDAVQ_DOMAINS"
FOLDER = Path("/tmp/tdavq-ros-domains")

_held: dict[int, int] = {}  # domain -> the open lock file's descriptor


def domain_range(env: dict[str, str] | None = None) -> tuple[int, int]:
    """(low, high) from ``TDAVQ_DOMAINS`` (``"100-140"``), else (LOW, HIGH)."""
    text = (os.environ if env is None else env).get(RANGE_VAR, "").strip()
    if not text:
        return LOW, HIGH
    lo, sep, hi = text.partition("-")
    try:
        low, high = int(lo), int(hi)
    except ValueError:
        low, high = -1, -1
    if not sep or not 0 <= low <= high <= 232:
        raise ValueError(
            f"{RANGE_VAR}={text!r}: expected LOW-HIGH, two domain ids with 0 <= LOW <= HIGH <= 232"
        )
    return low, high


def claim_domain(
    rng: random.Random | None = None,
    low: int | None = None,
    high: int | None = None,
    exclude: frozenset[int] | set[int] = frozenset(),
    folder: Path = FOLDER,
) -> int:
    """A domain id in ``low..high`` (default: :func:`domain_range`), not in ``exclude``, that
    no other process on this machine holds; held until :func:`release_domain` or this
    process's end."""
    if low is None or high is None:
        dlow, dhigh = domain_range()
        low, high = dlow if low is None else low, dhigh if high is None else high
    ids = [i for i in range(low, high + 1) if i not in _held and i not in exclude]
    (rng or random.Random()).shuffle(ids)
    try:
        folder.mkdir(exist_ok=True)
        folder.chmod(0o1777)  # every user's suite claims here (sticky, as /tmp)
    except PermissionError:
        pass  # another user's folder: it was made 1777 by its owner
    for i in ids:
        try:  # read-only is enough for flock, and works on another user's lock file
            fd = os.open(folder / f"{i}.lock", os.O_CREAT | os.O_RDONLY | os.O_NOFOLLOW, 0o444)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[i] = fd
        return i
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {low}-{high}: other processes hold them all")


def release_domain(domain: int | None = None) -> None:
    """Give back one claimed domain (or, with None, every one this process holds)."""
    for i in [domain] if domain is not None else list(_held):
        fd = _held.pop(i, None)
        if fd is not None:
            os.close(fd)  # closing the descriptor releases the flock
