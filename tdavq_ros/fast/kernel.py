"""One trial of Fig. 3 over maze tables, compiled with numba: ``TDLearner.step`` and the
trainer's running branch, line for line, on the learner's own arrays.

Read beside ``core/learner.py`` and ``core/tdavq.py``: each block below names the method it
mirrors. The arithmetic is the same IEEE operations in the same order (no fastmath, so LLVM
contracts nothing into an FMA), the random draws are the same calls on the same
``numpy.random.Generator`` (numba draws from its bit generator and ports NumPy's algorithms;
``test_fast`` checks the streams agree), and arrays grow at the same moments to the same sizes.
The one place an order could differ is the quantizer's dot products (BLAS in the reference):
``tables.MazeTables.dyadic`` makes them exact, so the order cannot matter.

State crosses the boundary as arrays: ``iv`` (ints) and ``fv`` (floats) at the indices below,
``ci``/``cf`` the configuration. Arrays that may grow come back in the returned tuple.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# iv: integer state
C_T, U_T, TOTAL, TRIAL_STEPS, EZ_U, EZ_UNTIL, TD_UPDATES, APPENDS, M, NW, POS, END = range(12)
# fv: float state
ACC, ACC_DISC, DISC_POW, ZS, RET, EPS = range(6)
# ci: integer configuration
(N_ACT, TERMINAL_TD, TD_ACC, BUMP_RULE, HOLD, EZ, TIE_FIRST, CHI_SIGNAL, CHI_SIGNED,
 DELTA_STRICT, NEW_Q_PARENT, EZ_MAX, MAX_STEPS, AVQ) = range(14)  # fmt: skip
# cf: float configuration
GAMMA, GL, ALPHA, CHI, DELTA2, Q_INIT, EZ_MU = range(7)
# END values
RUNNING, GOAL, LIMIT = 0, 1, 2
BUMP_HOLD, BUMP_REDRAW, BUMP_SELF_TD = 0, 1, 2
CHI_ACC, CHI_DISC, CHI_TD = 0, 1, 2
RENORM = 1e-100  # learner._RENORM


@njit(cache=True)
def _doubled(a, fill):
    """A copy of a (1-D or 2-D) with twice the rows, the new ones ``fill``."""
    new = np.empty_like(np.concatenate((a, a)))
    new[: a.shape[0]] = a
    new[a.shape[0] :] = fill
    return new


@njit(cache=True)
def _qrow(q, wslot, wq, c):
    """TDLearner._qrow: Q(c, .) as it is now (the working set's copy for its rows)."""
    s = wslot[c]
    return q[c] if s < 0 else wq[s]


@njit(cache=True)
def _qv(q, wslot, wq, c, u):
    """_qrow(c)[u]."""
    return _qrow(q, wslot, wq, c)[u]


@njit(cache=True)
def _row_max(row):
    """max(row), the first maximum (Python's max over the row)."""
    best = row[0]
    for j in range(1, row.shape[0]):
        if row[j] > best:
            best = row[j]
    return best


@njit(cache=True)
def _dist2(x, cc, i):
    """Codebook.dist2: the squared distance from codeword i to x, summed in order."""
    d2 = 0.0
    for j in range(x.shape[0]):
        d = x[j] - cc[i, j]
        d2 += d * d
    return d2


@njit(cache=True)
def _policy(iv, fv, ci, cf, q, wslot, wq, c, rng):
    """learner.explore, then TDLearner._policy's greedy choice and its tie-break."""
    if ci[EZ] and iv[TOTAL] < iv[EZ_UNTIL]:
        return iv[EZ_U]
    eps = fv[EPS]
    if eps > 0.0 and rng.random() < eps:
        u = rng.integers(0, ci[N_ACT])
        if ci[EZ]:  # ez_duration
            iv[EZ_U] = u
            iv[EZ_UNTIL] = iv[TOTAL] + min(rng.zipf(cf[EZ_MU]), ci[EZ_MAX])
        return u
    row = _qrow(q, wslot, wq, c)
    best = _row_max(row)
    n_ties, first = 0, -1
    for j in range(row.shape[0]):
        if row[j] == best:
            if first < 0:
                first = j
            n_ties += 1
    if ci[TIE_FIRST] or n_ties == 1:
        return first
    k = rng.integers(0, n_ties)
    for j in range(row.shape[0]):
        if row[j] == best:
            if k == 0:
                return j
            k -= 1
    return first


@njit(cache=True)
def _nearest(x, hint, m, cc, cm2c, cn2, chalf2):
    """Codebook.nearest: the hint test, then the first argmin of ||c||^2 - 2 c.x."""
    if 0 <= hint < m and _dist2(x, cc, hint) < chalf2[hint]:
        return hint
    if m <= 1:
        return m - 1
    best, arg = np.inf, 0
    for i in range(m):
        t = 0.0
        for j in range(x.shape[0]):
            t += cm2c[i, j] * x[j]
        t += cn2[i]
        if t < best:
            best, arg = t, i
    return arg


@njit(cache=True)
def _accumulate(fv, g, gamma):
    fv[ACC] += g
    fv[ACC_DISC] += fv[DISC_POW] * g
    fv[DISC_POW] *= gamma


@njit(cache=True)
def _reset_acc(fv):
    fv[ACC] = 0.0
    fv[ACC_DISC] = 0.0
    fv[DISC_POW] = 1.0


@njit(cache=True)
def _try_append(iv, fv, ci, cf, x, q, visits, wslot, wq, cc, cm2c, cn2, chalf2):
    """TDAVQ._try_append, then _append and Codebook.append; -1 for the grid (no append).
    Returns (new index or -1, q, visits, wslot, cc, cm2c, cn2, chalf2)."""
    if not ci[AVQ]:
        return -1, q, visits, wslot, cc, cm2c, cn2, chalf2
    c_t, u_t = iv[C_T], iv[U_T]
    if ci[CHI_SIGNAL] == CHI_ACC:
        acc = fv[ACC]
    elif ci[CHI_SIGNAL] == CHI_DISC:
        acc = fv[ACC_DISC]
    else:  # td_error
        row = _qrow(q, wslot, wq, c_t)
        acc = fv[ACC] + cf[GAMMA] * _row_max(row) - row[u_t]
    if not (acc > cf[CHI] if ci[CHI_SIGNED] else abs(acc) > cf[CHI]):
        return -1, q, visits, wslot, cc, cm2c, cn2, chalf2
    d2 = _dist2(x, cc, c_t)
    if not (d2 > cf[DELTA2] if ci[DELTA_STRICT] else d2 >= cf[DELTA2]):
        return -1, q, visits, wslot, cc, cm2c, cn2, chalf2
    m = iv[M]
    if m == q.shape[0]:  # TDLearner._resize(2 * cap)
        q = _doubled(q, cf[Q_INIT])
        visits = _doubled(visits, 0)
        wslot = _doubled(wslot, -1)
    if m == cc.shape[0]:  # Codebook._grow
        cc = _doubled(cc, 0.0)
        cm2c = _doubled(cm2c, 0.0)
        cn2 = _doubled(cn2, 0.0)
        chalf2 = _doubled(chalf2, np.inf)
    n2 = 0.0
    for j in range(x.shape[0]):
        cc[m, j] = x[j]
        cm2c[m, j] = -2.0 * x[j]
        n2 += x[j] * x[j]
    cn2[m] = n2
    if m:
        dmin = np.inf
        for i in range(m):  # ((c - x)^2).sum(): the same squares as (x - c)^2
            d2 = _dist2(x, cc, i) / 4.0
            if d2 < chalf2[i]:
                chalf2[i] = d2
            if d2 < dmin:
                dmin = d2
        chalf2[m] = dmin
    else:
        chalf2[m] = np.inf
    iv[M] = m + 1
    if ci[NEW_Q_PARENT]:
        q[m] = _qrow(q, wslot, wq, c_t)
    else:
        q[m] = cf[Q_INIT]
    visits[m] = 0
    iv[APPENDS] += 1
    return m, q, visits, wslot, cc, cm2c, cn2, chalf2


@njit(cache=True)
def _td(iv, fv, ci, cf, tau, c, u, q, wslot, wrows, wq, wz):
    """TDLearner._td (and _enter): zeta(c,u) += 1; Q += alpha*tau*zeta; zeta *= gamma*lambda.
    Returns (wrows, wq, wz)."""
    s = wslot[c]
    if s < 0:
        s = iv[NW]
        if s == wq.shape[0]:
            wq = _doubled(wq, 0.0)
            wz = _doubled(wz, 0.0)
            wrows = _doubled(wrows, -1)
        wq[s] = q[c]
        wz[s] = 0.0
        wslot[c] = s
        wrows[s] = c
        iv[NW] = s + 1
    wz[s, u] += 1.0 / fv[ZS]
    n = iv[NW]
    k = cf[ALPHA] * tau * fv[ZS]
    if k != 0.0:
        for i in range(n):
            for j in range(wq.shape[1]):
                wq[i, j] += wz[i, j] * k
    fv[ZS] *= cf[GL]
    if fv[ZS] < RENORM:
        for i in range(n):
            for j in range(wz.shape[1]):
                wz[i, j] *= fv[ZS]
        fv[ZS] = 1.0
    iv[TD_UPDATES] += 1
    return wrows, wq, wz


@njit(cache=True)
def run_trial(
    iv, fv, ci, cf, nxt, rew, term, bmp, xs, cellof,
    q, visits, wslot, wrows, wq, wz, cc, cm2c, cn2, chalf2, rng,
):  # fmt: skip
    """Steps from position iv[POS] with action iv[U_T] until the task's terminal rule or
    MAX_STEPS; iv[END] says which. Returns the arrays that may have been replaced by larger
    ones: (q, visits, wslot, wrows, wq, wz, cc, cm2c, cn2, chalf2)."""
    gamma = cf[GAMMA]
    iv[END] = RUNNING
    while iv[END] == RUNNING:
        p, c_t, u_t = iv[POS], iv[C_T], iv[U_T]
        # -- Trainer.observe, running: the task's verdict on the move (tabled) --------------
        pn = nxt[p, u_t]
        g = rew[p, u_t]
        terminal = term[p, u_t] != 0
        bumped = bmp[p, u_t] != 0
        x = xs[pn]
        # -- TDLearner.step ------------------------------------------------------------------
        iv[TOTAL] += 1
        iv[TRIAL_STEPS] += 1
        c_next = _nearest(x, c_t, iv[M], cc, cm2c, cn2, chalf2) if ci[AVQ] else cellof[pn]
        fv[RET] += g  # Trainer.observe adds g after the step; a sum in the same order
        iv[POS] = pn
        if terminal and ci[TERMINAL_TD]:
            _accumulate(fv, g, gamma)
            if c_next == c_t:
                _, q, visits, wslot, cc, cm2c, cn2, chalf2 = _try_append(
                    iv, fv, ci, cf, x, q, visits, wslot, wq, cc, cm2c, cn2, chalf2
                )
            r = fv[ACC] if ci[TD_ACC] else g
            tau = r - _qv(q, wslot, wq, c_t, u_t)
            wrows, wq, wz = _td(iv, fv, ci, cf, tau, c_t, u_t, q, wslot, wrows, wq, wz)
            _reset_acc(fv)
            iv[END] = GOAL
            break
        if c_next == c_t:
            _accumulate(fv, g, gamma)
            new, q, visits, wslot, cc, cm2c, cn2, chalf2 = _try_append(
                iv, fv, ci, cf, x, q, visits, wslot, wq, cc, cm2c, cn2, chalf2
            )
            if new >= 0:
                u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_t, rng)
                _reset_acc(fv)
                c_next = new
            elif bumped and ci[BUMP_RULE] == BUMP_REDRAW:
                u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_t, rng)
            elif bumped and ci[BUMP_RULE] == BUMP_SELF_TD:
                u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_t, rng)
                r = fv[ACC] if ci[TD_ACC] else g
                tau = r + gamma * _qv(q, wslot, wq, c_t, u_next) - _qv(q, wslot, wq, c_t, u_t)
                wrows, wq, wz = _td(iv, fv, ci, cf, tau, c_t, u_t, q, wslot, wrows, wq, wz)
                _reset_acc(fv)
            elif ci[HOLD]:
                u_next = u_t
            else:  # persistence "none"
                u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_t, rng)
        else:
            u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_next, rng)
            r = fv[ACC] + g if ci[TD_ACC] else g
            tau = r + gamma * _qv(q, wslot, wq, c_next, u_next) - _qv(q, wslot, wq, c_t, u_t)
            wrows, wq, wz = _td(iv, fv, ci, cf, tau, c_t, u_t, q, wslot, wrows, wq, wz)
            _reset_acc(fv)
        if c_next != c_t:
            visits[c_next] += 1
        iv[C_T] = c_next
        iv[U_T] = u_next
        if terminal:
            iv[END] = GOAL
        elif iv[TRIAL_STEPS] >= ci[MAX_STEPS]:
            iv[END] = LIMIT
    return q, visits, wslot, wrows, wq, wz, cc, cm2c, cn2, chalf2
