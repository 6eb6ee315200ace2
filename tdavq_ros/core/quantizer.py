"""Nearest-neighbour (Voronoi) codebook and the uniform grid, both over *scaled* state vectors.

A state x in its own units (metres, newtons, ...) is divided by the per-dimension ``scale`` once
at the boundary; everything here works on the scaled vector, so one Euclidean metric serves mixed
units. Ties in the nearest-neighbour rule (Eq. 6) go to the lowest index.
"""

from __future__ import annotations

import math

import numpy as np


class Codebook:
    """A growable set of codewords with an exact nearest-neighbour query.

    ``nearest(xs, hint)`` first tries the hint (usually the current cell): if xs lies strictly
    within half the distance from the hint's codeword to its own nearest neighbour, no other
    codeword can be nearer (triangle inequality), so the O(m) search is skipped. The answer is
    the same as brute force in every case; only the cost changes.

    The search compares exact squared distances, each summed over the dimensions in order
    (NumPy's sum is sequential below 8 terms). It once used ``||c||^2 - 2 c.x``, one BLAS
    product: BLAS sums in an order of its own, which differs between CPUs, and the identity
    rounds differently from the distance itself, so two states nearly equidistant from two
    codewords could go to the farther one. Exact sums in a fixed order are the rule of Eq. 6 as
    written and are what the compiled kernel computes (``tdavq_ros.fast``).
    """

    def __init__(self, dim: int, capacity: int = 64) -> None:
        self.dim = int(dim)
        self._c = np.zeros((max(capacity, 1), self.dim))
        self._d = np.zeros((max(capacity, 1), self.dim))  # scratch: differences, squared
        self._half2 = np.full(max(capacity, 1), np.inf)  # (nn distance / 2)^2 per codeword
        self._tmp = np.zeros(max(capacity, 1))
        self._rows: list[list[float]] = []  # the codewords as Python lists, for dist2
        self._half2l: list[float] = []  # _half2 as Python floats
        self.m = 0
        self._refresh_views()

    # -- queries -------------------------------------------------------------------------------
    @property
    def codewords(self) -> np.ndarray:
        """The codewords (scaled units), a read-only view of shape (m, dim)."""
        v = self._c[: self.m]
        v.flags.writeable = False
        return v

    def nearest(self, xs: np.ndarray | list[float], hint: int = -1) -> int:
        """Index of the codeword nearest to xs (scaled); -1 for an empty codebook."""
        m = self.m
        if 0 <= hint < m and self.dist2(hint, xs) < self._half2l[hint]:
            return hint
        if m <= 1:
            return m - 1
        c, d, t = self._views
        np.subtract(c, xs, out=d)
        np.multiply(d, d, out=d)
        np.add.reduce(d, axis=1, out=t)
        return int(t.argmin())

    def dist2(self, i: int, xs: np.ndarray | list[float]) -> float:
        """Squared distance from codeword i to xs, in plain Python (cheaper at these sizes)."""
        d2 = 0.0
        for a, b in zip(xs, self._rows[i]):
            d2 += (a - b) * (a - b)
        return d2

    # -- changes -------------------------------------------------------------------------------
    def append(self, xs: np.ndarray | list[float]) -> int:
        """Append a codeword; returns its index."""
        xs = np.asarray(xs, dtype=float)
        m = self.m
        if m == self._c.shape[0]:
            self._grow()
        self._c[m] = xs
        if m:
            d2 = ((self._c[:m] - xs) ** 2).sum(axis=1) / 4.0
            np.minimum(self._half2[:m], d2, out=self._half2[:m])
            self._half2[m] = d2.min()
        else:
            self._half2[m] = np.inf
        self.m = m + 1
        self._refresh_views()
        self._rows.append(self._c[m].tolist())
        self._half2l = self._half2[: self.m].tolist()
        return m

    def replace_all(self, codewords: np.ndarray) -> None:
        """Replace the whole codebook (after a merge) and rebuild the caches."""
        cw = np.asarray(codewords, dtype=float).reshape(-1, self.dim)
        cap = max(self._c.shape[0], len(cw))
        self._c = np.zeros((cap, self.dim))
        self._d = np.zeros((cap, self.dim))
        self._half2 = np.full(cap, np.inf)
        self._tmp = np.zeros(cap)
        self.m = len(cw)
        self._c[: self.m] = cw
        if self.m > 1:
            d2 = pairwise_dist2(cw)
            np.fill_diagonal(d2, np.inf)
            self._half2[: self.m] = d2.min(axis=1) / 4.0
        self._rows = cw.tolist()
        self._half2l = self._half2[: self.m].tolist()
        self._refresh_views()

    def _refresh_views(self) -> None:
        """Slices of the first m rows, made once per change (a slice costs ~0.2 us a step)."""
        m = self.m
        self._views = (self._c[:m], self._d[:m], self._tmp[:m])

    def _grow(self) -> None:
        cap = 2 * self._c.shape[0]
        for name, fill in (
            ("_c", 0.0),
            ("_d", 0.0),
            ("_half2", np.inf),
            ("_tmp", 0.0),
        ):
            old = getattr(self, name)
            new = np.full((cap, *old.shape[1:]), fill)
            new[: old.shape[0]] = old
            setattr(self, name, new)


class UniformGrid:
    """A fixed grid over a box: cell = ravelled floor((x - low) / cell size), clipped to the box."""

    def __init__(self, low: np.ndarray, high: np.ndarray, cell: np.ndarray) -> None:
        self.low = np.asarray(low, dtype=float)
        self.high = np.asarray(high, dtype=float)
        self.cell = np.asarray(cell, dtype=float)
        if not (self.low.shape == self.high.shape == self.cell.shape and self.low.ndim == 1):
            raise ValueError("grid low, high and cell must be 1-D and of equal length")
        if np.any(self.high <= self.low):
            raise ValueError(f"grid high {self.high.tolist()} must exceed low {self.low.tolist()}")
        if np.any(self.cell <= 0) or not np.all(np.isfinite(self.cell)):
            raise ValueError(f"grid cell sizes must be finite and > 0, got {self.cell.tolist()}")
        self.dim = len(self.low)
        self.shape = tuple(int(v) for v in np.ceil((self.high - self.low) / self.cell - 1e-9))
        self.m = int(np.prod(self.shape))
        self._strides = np.array(
            [int(np.prod(self.shape[i + 1 :])) for i in range(self.dim)], dtype=np.int64
        )
        self._axes = list(
            zip(
                self.low.tolist(),
                self.cell.tolist(),
                [n - 1 for n in self.shape],
                self._strides.tolist(),
            )
        )

    def nearest(self, xs: np.ndarray | list[float], hint: int = -1) -> int:
        k = 0
        for x, (lo, cell, hi, stride) in zip(xs, self._axes):
            i = math.floor((x - lo) / cell)
            k += (0 if i < 0 else hi if i > hi else i) * stride
        return k

    def centres(self) -> np.ndarray:
        """Cell centres (scaled units), shape (m, dim), in index order."""
        axes = [self.low[i] + (np.arange(n) + 0.5) * self.cell[i] for i, n in enumerate(self.shape)]
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([g.ravel() for g in mesh], axis=1)


def pairwise_dist2(a: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances between all rows of a, exact (no norm trick)."""
    diff = a[:, None, :] - a[None, :, :]
    return np.einsum("ijk,ijk->ij", diff, diff)
