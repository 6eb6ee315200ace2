"""Nearest-neighbour (Voronoi) codebook and the uniform grid, both over *scaled* state vectors.

A state x in its own units (metres, newtons, ...) is divided by the per-dimension ``scale`` once
at the boundary; everything here works on the scaled vector, so one Euclidean metric serves mixed
units. Ties in the nearest-neighbour rule (Eq. 6) go to the lowest index.
"""

from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np

#: neighbours kept per codeword, nearest first, for the search's second shortcut
NEIGHBOURS = 32
#: squared-distance work (candidates x dimensions) up to which that shortcut checks the
#: candidates in plain Python rather than searching all m codewords with NumPy
SHORTCUT_WORK = 24
#: relative margin on the shortcut's radius: computed squared distances are within
#: (dim + 2) * 2^-53 of the exact ones (each operation is rounded once, the terms are >= 0)
RADIUS_MARGIN = 1e-9


class Codebook:
    """A growable set of codewords with an exact nearest-neighbour query.

    ``nearest(xs, hint)`` first tries the hint h (usually the current cell): if xs lies strictly
    within half the distance from h's codeword to its own nearest neighbour, no other
    codeword can be nearer (triangle inequality), so the O(m) search is skipped. Failing that,
    a codeword j at least as near to xs as h is within twice |xs - h| of h (|h - j| <= |h - xs|
    + |xs - j| <= 2 |xs - h|): with each codeword's ``NEIGHBOURS`` nearest kept sorted
    (``_sync_neighbours``), the candidates are those within that radius (plus ``RADIUS_MARGIN``,
    far more than rounding can move a distance), checked one by one when they are few; the
    O(m) search runs only when they are many or the list ends inside the radius. The answer
    is the same as brute force in every case, ties to the lowest index included; only the
    cost changes (at 500 codewords in 2-D the learner's step took half the time).

    The search compares exact squared distances, summed over the dimensions in order: a
    contiguous copy of the codewords by dimension (one row each) is made at every change, and
    NumPy adds the rows of the squared differences one after another. It once used
    ``||c||^2 - 2 c.x``, one BLAS product: BLAS sums in an order of its own, which differs
    between CPUs, and the identity rounds differently from the distance itself, so of two
    nearly equidistant codewords it could pick the farther. Exact sums in a fixed order are the
    rule of Eq. 6 as written, the same on every machine, and what the compiled kernel computes
    (``tdavq_ros.fast``).
    """

    def __init__(self, dim: int, capacity: int = 64) -> None:
        self.dim = int(dim)
        cap = max(capacity, 1)
        self._c = np.zeros((cap, self.dim))
        self._x = np.zeros((self.dim, 1))  # scratch: the query as a column
        self._half2 = np.full(cap, np.inf)  # (nn distance / 2)^2 per codeword
        self._tmp = np.zeros(cap)  # scratch: the distances
        self._rows: list[list[float]] = []  # the codewords as Python lists, for dist2
        self._half2l: list[float] = []  # _half2 as Python floats
        self.m = 0
        self._clear_neighbours()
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
        if 0 <= hint < m:
            d2h = self.dist2(hint, xs)
            if d2h < self._half2l[hint]:
                return hint
            j = self._near_hint(xs, hint, d2h)
            if j >= 0:
                return j
        if m <= 1:
            return m - 1
        return int(self._dist2_all(xs).argmin())

    def _near_hint(self, xs: np.ndarray | list[float], h: int, d2h: float) -> int:
        """The nearest codeword found among the neighbours of h within twice |xs - h| (the
        class's second shortcut), or -1 when that cannot settle it cheaply."""
        if self._nb_m != self.m:
            self._sync_neighbours()
        r2 = 4.0 * d2h * (1.0 + RADIUS_MARGIN)
        if not r2 > 1e-250:  # near underflow (or NaN): rounding is no longer relative
            return -1
        nd = self._nb_d2[h]
        k = bisect_right(nd, r2)
        if k * self.dim > SHORTCUT_WORK or (k == len(nd) and k < self.m - 1):
            return -1
        best, bi = d2h, h
        for j in self._nb_ix[h][:k]:
            d2 = self.dist2(j, xs)
            if d2 < best or (d2 == best and j < bi):
                best, bi = d2, j
        return bi

    def dist2(self, i: int, xs: np.ndarray | list[float]) -> float:
        """Squared distance from codeword i to xs, in plain Python (cheaper at these sizes)."""
        d2 = 0.0
        for a, b in zip(xs, self._rows[i]):
            d2 += (a - b) * (a - b)
        return d2

    def _dist2_all(self, xs: np.ndarray | list[float]) -> np.ndarray:
        """Squared distances from xs to the m codewords, each summed over the dimensions in
        order: ``t = (c_0 - x_0)^2 + (c_1 - x_1)^2``, then ``t += (c_k - x_k)^2`` for k = 2,
        3, ..., one row of the m codewords' squared differences at a time (the order of plain
        Python's ``sum``); scratch, valid until the next call. On contiguous copies made at
        each change (``_refresh_views``): NumPy's reduce of a strided (dim, m) view, used
        before, took 1.5-2x as long, and its reduce of a contiguous one is not always
        sequential (3 of 170 shapes up to 17 dimensions differed from Python's sum)."""
        cols, d, rows, t = self._views
        x = self._x
        x[:, 0] = xs
        np.subtract(cols, x, out=d)
        np.multiply(d, d, out=d)
        if len(rows) == 1:
            t[:] = rows[0]
            return t
        add = np.add
        add(rows[0], rows[1], out=t)
        for r in rows[2:]:
            add(t, r, out=t)
        return t

    # -- changes -------------------------------------------------------------------------------
    def append(self, xs: np.ndarray | list[float]) -> int:
        """Append a codeword; returns its index."""
        xs = np.asarray(xs, dtype=float)
        m = self.m
        if m == self._c.shape[0]:
            self._grow()
        if m:
            d2 = self._dist2_all(xs) / 4.0
            np.minimum(self._half2[:m], d2, out=self._half2[:m])
            self._half2[m] = d2.min()
        else:
            self._half2[m] = np.inf
        self._c[m] = xs
        self.m = m + 1
        self._refresh_views()
        self._rows.append(self._c[m].tolist())
        self._half2l = self._half2[: self.m].tolist()
        return m

    def replace_all(self, codewords: np.ndarray) -> None:
        """Replace the whole codebook (after a merge) and rebuild the caches."""
        cw = np.asarray(codewords, dtype=float).reshape(-1, self.dim)
        self.m = len(cw)
        self._allocate(max(self._c.shape[0], self.m))
        self._c[: self.m] = cw
        if self.m > 1:
            d2 = pairwise_dist2(cw)
            np.fill_diagonal(d2, np.inf)
            self._half2[: self.m] = d2.min(axis=1) / 4.0
        self._rows = cw.tolist()
        self._half2l = self._half2[: self.m].tolist()
        self._clear_neighbours()
        self._refresh_views()

    def set_storage(self, c: np.ndarray, half2: np.ndarray) -> None:
        """Take ``c`` (rows: the codewords, then spare capacity) and ``half2`` as the storage,
        the first m rows unchanged (the fast path grows them in its kernel)."""
        self._allocate(c.shape[0])
        self._c, self._half2 = c, half2
        self._refresh_views()

    def _clear_neighbours(self) -> None:
        self._nb_d2: list[list[float]] = []  # per codeword: squared distances, ascending
        self._nb_ix: list[list[int]] = []  # ... and the neighbours they are to
        self._nb_last: list[float] = []  # the farthest kept, inf while fewer than NEIGHBOURS
        self._nb_m = 0  # the codewords the lists cover (the fast path grows m in its kernel)

    def _sync_neighbours(self) -> None:
        """Bring the neighbour lists up to the m codewords, one new codeword at a time."""
        if self._nb_m > self.m:
            self._clear_neighbours()
        c, nb_d2, nb_ix, last = self._c, self._nb_d2, self._nb_ix, self._nb_last
        for n in range(self._nb_m, self.m):
            diff = c[:n] - c[n]
            d2 = np.einsum("ij,ij->i", diff, diff)
            order = np.argsort(d2, kind="stable")[:NEIGHBOURS]
            nb_d2.append(d2[order].tolist())
            nb_ix.append(order.tolist())
            last.append(nb_d2[n][-1] if len(order) == NEIGHBOURS else math.inf)
            if n:
                for i in np.flatnonzero(d2 < np.array(last[:n])).tolist():
                    nd, ni, v = nb_d2[i], nb_ix[i], float(d2[i])
                    pos = bisect_right(nd, v)
                    nd.insert(pos, v)
                    ni.insert(pos, n)
                    if len(nd) > NEIGHBOURS:
                        nd.pop()
                        ni.pop()
                    if len(nd) == NEIGHBOURS:
                        last[i] = nd[-1]
        self._nb_m = self.m

    def _allocate(self, cap: int) -> None:
        self._c = np.zeros((cap, self.dim))
        self._half2 = np.full(cap, np.inf)
        self._tmp = np.zeros(cap)

    def _refresh_views(self) -> None:
        """What a search reads, made once per change (a slice costs ~0.2 us): the first m
        codewords by dimension as one contiguous (dim, m) array, a contiguous scratch of that
        shape and its rows, and the distances' scratch."""
        m = self.m
        cols = np.ascontiguousarray(self._c[:m].T)
        d = np.empty_like(cols)
        self._views = (cols, d, tuple(d), self._tmp[:m])

    def _grow(self) -> None:
        c, half2, m = self._c, self._half2, self.m
        self._allocate(2 * c.shape[0])
        self._c[:m], self._half2[:m] = c[:m], half2[:m]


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
