"""numba's disk cache, kept honest across files.

numba keys a cached function on its own source file alone (its modification time and size):
when a function in ``bullet.py`` calls ``kernel.peg_step``, an edit to ``kernel.py`` leaves
``bullet.py``'s cached machine code running the old ``peg_step``. ``drop_stale`` deletes the
index files (``__pycache__/<module>.*.nbi``) of every module older than a file its compiled
functions call into, before the modules are imported; numba then compiles them afresh.
"""

from __future__ import annotations

from pathlib import Path

#: module -> the modules of this folder its compiled functions call into (directly or not)
DEPENDS = {
    "kernel": ("rng",),
    "tile_kernel": ("kernel", "rng"),
    "bullet": ("kernel", "tile_kernel", "rng"),
}


def drop_stale(folder: Path, depends: dict[str, tuple[str, ...]] = DEPENDS) -> list[str]:
    """Delete the cache index of each module in ``depends`` that is older than one of its
    dependencies' sources; the names deleted. Another process deleting the same file first,
    a read-only or missing cache, or a missing source is not an error (nothing is deleted).
    Only the package's own ``__pycache__`` is looked at: a cache under ``NUMBA_CACHE_DIR`` or
    numba's per-user fallback (a read-only install) is left to numba."""
    cache = folder / "__pycache__"
    dropped: list[str] = []
    if not cache.is_dir():
        return dropped
    for mod, deps in depends.items():
        try:
            newest = max((folder / f"{d}.py").stat().st_mtime for d in deps)
            for index in cache.glob(f"{mod}.*.nbi"):
                if index.stat().st_mtime < newest:
                    index.unlink()
                    dropped.append(index.name)
        except OSError:  # gone meanwhile, read-only, a source missing: numba decides alone
            continue
    return dropped
