"""Tile coding's ``TileSarsa.step`` (``core/tiles.py``) compiled with numba, line for line,
as ``kernel.py`` does Fig. 3's: whole maze trials over the world's tables (``tile_trial``,
each position's features from the learner's own coder) and single peg steps beside PyBullet
(``tile_peg_step``, the features coded here: ``tile_features``). The state crosses the
boundary as in ``kernel.py`` (its ``iv``/``fv``/``ci``/``cf`` indices), plus the weights, the
traces, the touched flags and the traced features, all updated in place: a tile step never
grows anything.

numba's on-disk cache keys these functions on this file alone; ``cache.py`` drops their cache
when ``kernel.py`` or ``rng.py`` is newer.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .kernel import (
    ALPHA,
    END,
    ENDED,
    GAMMA,
    GL,
    GOAL,
    LIMIT,
    MAX_STEPS,
    POS,
    REFUSED,
    RENORM,
    RET,
    RUNNING,
    TOTAL,
    TRIAL_STEPS,
    U_T,
    ZS,
    _explore,
    _greedy,
    _peg_rule,
)

# iv[NACT]: how many features have traces (act[:n], in the order they entered; inact flags
# them). ci[REPLACING]: replacing traces (else accumulating). A tile step never grows anything.
NACT = 12
REPLACING = 14
TRACE_CUTOFF = 1e-8  # tiles.TRACE_CUTOFF


@njit(cache=True)
def _pairwise(w, f, u):
    """w[f, u].sum(): NumPy's sum of a 1-D array (0.0 plus its pairwise sum: in order below 8
    terms, eight running sums combined pairwise up to 128). More than 128 terms: not here
    (the fast path refuses such a tiling)."""
    n = f.shape[0]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += w[f[i], u]
        return 0.0 + res
    r = np.empty(8)
    for j in range(8):
        r[j] = w[f[j], u]
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += w[f[i + j], u]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += w[f[i], u]
        i += 1
    return 0.0 + res


@njit(cache=True)
def _tile_policy(iv, fv, ci, cf, w, f, qbuf, rs):
    """TileSarsa._policy: explore, else the greedy action of w[f].sum(axis=0) (NumPy adds the
    rows in turn), ties drawn uniformly."""
    u = _explore(iv, fv, ci, cf, rs)
    if u >= 0:
        return u
    for j in range(qbuf.shape[0]):
        qbuf[j] = 0.0
    for i in range(f.shape[0]):
        for j in range(qbuf.shape[0]):
            qbuf[j] += w[f[i], j]
    return _greedy(qbuf, False, rs)


@njit(cache=True)
def _tile_update(w, z, act, n, k):
    """w[act] += k * z[act]."""
    for i in range(n):
        a = act[i]
        for j in range(w.shape[1]):
            w[a, j] += k * z[a, j]


@njit(cache=True)
def _tile_begin(iv, fv, ci, w, z, f, act, inact):
    """TileSarsa.step up to its terminal test: Q(x, u), the traces of the active features,
    the counters. Returns Q(x, u)."""
    u = iv[U_T]
    q_sa = _pairwise(w, f, u)
    inv = 1.0 / fv[ZS]
    for i in range(f.shape[0]):
        a = f[i]
        if ci[REPLACING]:
            for j in range(z.shape[1]):
                z[a, j] = 0.0
            z[a, u] = inv
        else:
            z[a, u] += inv
    n = iv[NACT]
    for i in range(f.shape[0]):
        a = f[i]
        if not inact[a]:
            inact[a] = 1
            act[n] = a
            n += 1
    iv[NACT] = n
    iv[TOTAL] += 1
    iv[TRIAL_STEPS] += 1
    return q_sa


@njit(cache=True)
def _tile_end(iv, fv, ci, cf, g, q_sa, w, z, act, inact, f, f2, touched, qbuf, rs):
    """The rest of a non-terminal TileSarsa.step on the next state's features f2, then the
    trainer's sum of the return and its step limit."""
    for i in range(f2.shape[0]):
        touched[f2[i]] = True
    u2 = _tile_policy(iv, fv, ci, cf, w, f2, qbuf, rs)
    delta = g + cf[GAMMA] * _pairwise(w, f2, u2) - q_sa
    n = iv[NACT]
    _tile_update(w, z, act, n, cf[ALPHA] * delta * fv[ZS])
    fv[ZS] *= cf[GL]
    if fv[ZS] < RENORM:
        for i in range(n):
            for j in range(z.shape[1]):
                z[act[i], j] *= fv[ZS]
        fv[ZS] = 1.0
    if iv[TOTAL] % 32 == 0:  # drop the features whose traces all fell below the cutoff
        k = 0
        for i in range(n):
            a = act[i]
            top = 0.0
            for j in range(z.shape[1]):
                v = abs(z[a, j])
                if j == 0 or v > top:
                    top = v
            if top * fv[ZS] >= TRACE_CUTOFF:
                act[k] = a
                k += 1
            else:
                for j in range(z.shape[1]):
                    z[a, j] = 0.0
                inact[a] = 0
        iv[NACT] = k
    for i in range(f.shape[0]):
        f[i] = f2[i]
    iv[U_T] = u2
    fv[RET] += g
    iv[END] = LIMIT if iv[TRIAL_STEPS] >= ci[MAX_STEPS] else RUNNING


@njit(cache=True)
def _tile_terminal(iv, fv, cf, g, q_sa, w, z, act):
    """A terminal TileSarsa.step's update; the trial has reached the goal."""
    _tile_update(w, z, act, iv[NACT], cf[ALPHA] * (g - q_sa) * fv[ZS])
    fv[RET] += g
    iv[END] = GOAL


@njit(cache=True)
def tile_trial(iv, fv, ci, cf, nxt, rew, term, feat, w, z, touched, act, inact, f, qbuf, rs):
    """Maze steps of tile coding over the tables (feat[p]: the features of position p) from
    iv[POS] until the goal or MAX_STEPS; iv[END] says which."""
    iv[END] = RUNNING
    while iv[END] == RUNNING:
        p, u = iv[POS], iv[U_T]
        pn = nxt[p, u]
        iv[POS] = pn
        g = rew[p, u]
        q_sa = _tile_begin(iv, fv, ci, w, z, f, act, inact)
        if term[p, u]:
            _tile_terminal(iv, fv, cf, g, q_sa, w, z, act)
        else:
            _tile_end(iv, fv, ci, cf, g, q_sa, w, z, act, inact, f, feat[pn], touched, qbuf, rs)


@njit(cache=True)
def tile_features(x, inv, low, tile, offsets, hi, strides, base, out):
    """TileSarsa._features (TileCoder.active of x * inv) into out; False if x is not finite."""
    for j in range(x.shape[0]):
        if not np.isfinite(x[j]):
            return False
    for k in range(out.shape[0]):
        idx = base[k]
        for j in range(x.shape[0]):
            i = int(np.floor((x[j] * inv[j] - low[j] + offsets[k, j]) / tile[j]))
            idx += (0 if i < 0 else hi[j] if i > hi[j] else i) * strides[j]
        out[k] = idx
    return True


@njit(cache=True)
def tile_peg_step(px, py, fx, fy, mz, iv, fv, ci, cf, tf, xb, inv, low, tile, offsets, hi,
                  strides, base, w, z, touched, act, inact, f, f2, qbuf, rs):  # fmt: skip
    """peg_step for tile coding: Task.step, then TileSarsa.step, which computes the next
    state's features after its terminal test (a state that is not finite is REFUSED there,
    with the step's first half done, as when the reference raises)."""
    g, terminal, bumped = _peg_rule(px, py, fv, tf)
    q_sa = _tile_begin(iv, fv, ci, w, z, f, act, inact)
    if terminal:
        _tile_terminal(iv, fv, cf, g, q_sa, w, z, act)
        return ENDED
    xb[0], xb[1], xb[2], xb[3], xb[4] = px, py, fx, fy, mz
    if not tile_features(xb, inv, low, tile, offsets, hi, strides, base, f2):
        return REFUSED
    _tile_end(iv, fv, ci, cf, g, q_sa, w, z, act, inact, f, f2, touched, qbuf, rs)
    return ENDED if iv[END] != RUNNING else iv[U_T]
