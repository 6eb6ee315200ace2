"""Fig. 3's step compiled with numba: ``TDLearner.step`` and the trainer's running branch, line
for line, on the learner's own arrays; whole maze trials over the world's tables
(``run_trial``) and single peg steps beside PyBullet (``peg_step``). Tile coding's
``TileSarsa.step`` likewise, at the end (``tile_trial``, ``tile_peg_step``).

Read beside ``core/learner.py``, ``core/tdavq.py`` and ``core/tiles.py``: each block below names
the method it mirrors. The arithmetic is the same IEEE operations in the same order (no
fastmath, so LLVM contracts nothing into an FMA): the quantizer's squared distances are summed
over the dimensions in order, as ``core.quantizer`` sums them (NumPy adding rows in turn). The
random draws are the same draws from the learner's own PCG64 stream (``rng.py``), and arrays
grow by doubling as the reference's do.

State crosses the boundary as arrays: ``iv`` (ints) and ``fv`` (floats) at the indices below,
``ci``/``cf`` the configuration, ``rs`` the random stream. A step needs room for one more
codeword and one more working-set row; ``run_trial`` makes it, ``peg_step`` asks for it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .rng import integers, random, zipf

# iv: integer state
C_T, U_T, TOTAL, TRIAL_STEPS, EZ_U, EZ_UNTIL, TD_UPDATES, APPENDS, M, NW, POS, END = range(12)
# fv: float state (PREV_X, PREV_Y: the peg task's last pose, m)
ACC, ACC_DISC, DISC_POW, ZS, RET, EPS, PREV_X, PREV_Y = range(8)
# ci: integer configuration
(N_ACT, TERMINAL_TD, TD_ACC, BUMP_RULE, HOLD, EZ, TIE_FIRST, CHI_SIGNAL, CHI_SIGNED,
 DELTA_STRICT, NEW_Q_PARENT, EZ_MAX, MAX_STEPS, AVQ) = range(14)  # fmt: skip
# cf: float configuration
GAMMA, GL, ALPHA, CHI, DELTA2, Q_INIT, EZ_MU = range(7)
# tf: the peg task and the learner's state scaling (INV: 5 entries from there)
HALF_STEP2, INSERT, GOAL_R, BUMP_R, STEP_R, LIMIT_X, INV = range(7)
# END values
RUNNING, GOAL, LIMIT = 0, 1, 2
# peg_step's returns below 0
ENDED, REFUSED, NEED_ROOM = -1, -2, -3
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
    """Codebook.dist2 and the rows of Codebook.nearest: the squared distance from codeword i
    to x, summed in order."""
    d2 = 0.0
    for j in range(x.shape[0]):
        d = x[j] - cc[i, j]
        d2 += d * d
    return d2


@njit(cache=True)
def _explore(iv, fv, ci, cf, rs):
    """learner.explore: the ez run's action, a uniform one with probability epsilon, or -1."""
    if ci[EZ] and iv[TOTAL] < iv[EZ_UNTIL]:
        return iv[EZ_U]
    eps = fv[EPS]
    if eps > 0.0 and random(rs) < eps:
        u = integers(rs, ci[N_ACT])
        if ci[EZ]:  # ez_duration
            iv[EZ_U] = u
            iv[EZ_UNTIL] = iv[TOTAL] + min(zipf(rs, cf[EZ_MU]), ci[EZ_MAX])
        return u
    return -1


@njit(cache=True)
def _policy(iv, fv, ci, cf, q, wslot, wq, c, rs):
    """learner.explore, then TDLearner._policy's greedy choice and its tie-break."""
    u = _explore(iv, fv, ci, cf, rs)
    if u >= 0:
        return u
    return _greedy(_qrow(q, wslot, wq, c), ci[TIE_FIRST], rs)


@njit(cache=True)
def _greedy(row, tie_first, rs):
    """The first maximum of row, or (ties, unless tie_first) one of them drawn uniformly."""
    best = _row_max(row)
    n_ties, first = 0, -1
    for j in range(row.shape[0]):
        if row[j] == best:
            if first < 0:
                first = j
            n_ties += 1
    if tie_first or n_ties == 1:
        return first
    k = integers(rs, n_ties)
    for j in range(row.shape[0]):
        if row[j] == best:
            if k == 0:
                return j
            k -= 1
    return first


@njit(cache=True)
def _nearest(x, hint, m, cc, chalf2):
    """Codebook.nearest: the hint test, then the first argmin of the squared distances."""
    if 0 <= hint < m and _dist2(x, cc, hint) < chalf2[hint]:
        return hint
    if m <= 1:
        return m - 1
    best, arg = np.inf, 0
    for i in range(m):
        t = _dist2(x, cc, i)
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
def _try_append(iv, fv, ci, cf, x, q, visits, wslot, wq, cc, chalf2):
    """TDAVQ._try_append, then _append and Codebook.append; the new index, or -1 (the grid
    never appends). The arrays have room for the new row."""
    if not ci[AVQ]:
        return -1
    c_t, u_t = iv[C_T], iv[U_T]
    if ci[CHI_SIGNAL] == CHI_ACC:
        acc = fv[ACC]
    elif ci[CHI_SIGNAL] == CHI_DISC:
        acc = fv[ACC_DISC]
    else:  # td_error
        row = _qrow(q, wslot, wq, c_t)
        acc = fv[ACC] + cf[GAMMA] * _row_max(row) - row[u_t]
    if not (acc > cf[CHI] if ci[CHI_SIGNED] else abs(acc) > cf[CHI]):
        return -1
    d2 = _dist2(x, cc, c_t)
    if not (d2 > cf[DELTA2] if ci[DELTA_STRICT] else d2 >= cf[DELTA2]):
        return -1
    m = iv[M]
    for j in range(x.shape[0]):
        cc[m, j] = x[j]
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
    return m


@njit(cache=True)
def _td(iv, fv, ci, cf, tau, c, u, q, wslot, wrows, wq, wz):
    """TDLearner._td (and _enter): zeta(c,u) += 1; Q += alpha*tau*zeta; zeta *= gamma*lambda.
    The working set has room for one more row."""
    s = wslot[c]
    if s < 0:
        s = iv[NW]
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


@njit(cache=True)
def full(iv, ci, q, wq, cc):
    """A step could not add a codeword or a working-set row without growing an array."""
    return (ci[AVQ] != 0 and (iv[M] == q.shape[0] or iv[M] == cc.shape[0])) or (
        iv[NW] == wq.shape[0]
    )


@njit(cache=True)
def grow(iv, ci, cf, q, visits, wslot, wrows, wq, wz, cc, chalf2):
    """Make room for a step: each full array doubled (TDLearner._resize, Codebook._grow,
    TDLearner._enter), the rest as they are. Returns all eight."""
    if ci[AVQ] and iv[M] == q.shape[0]:
        q = _doubled(q, cf[Q_INIT])
        visits = _doubled(visits, 0)
        wslot = _doubled(wslot, -1)
    if ci[AVQ] and iv[M] == cc.shape[0]:
        cc = _doubled(cc, 0.0)
        chalf2 = _doubled(chalf2, np.inf)
    if iv[NW] == wq.shape[0]:
        wq = _doubled(wq, 0.0)
        wz = _doubled(wz, 0.0)
        wrows = _doubled(wrows, -1)
    return q, visits, wslot, wrows, wq, wz, cc, chalf2


@njit(cache=True)
def _step(iv, fv, ci, cf, x, g, terminal, bumped, cell, q, visits, wslot, wrows, wq, wz, cc,
          chalf2, rs):  # fmt: skip
    """TDLearner.step on the scaled state x (the grid's ``cell`` of it, or -1 for TD-AVQ),
    then the trainer's sum of the return and its end test: iv[END] is GOAL, LIMIT or RUNNING."""
    gamma = cf[GAMMA]
    c_t, u_t = iv[C_T], iv[U_T]
    iv[TOTAL] += 1
    iv[TRIAL_STEPS] += 1
    c_next = _nearest(x, c_t, iv[M], cc, chalf2) if ci[AVQ] else cell
    fv[RET] += g  # Trainer.observe adds g after the step; a sum of its own
    if terminal and ci[TERMINAL_TD]:
        _accumulate(fv, g, gamma)
        if c_next == c_t:
            _try_append(iv, fv, ci, cf, x, q, visits, wslot, wq, cc, chalf2)
        r = fv[ACC] if ci[TD_ACC] else g
        tau = r - _qv(q, wslot, wq, c_t, u_t)
        _td(iv, fv, ci, cf, tau, c_t, u_t, q, wslot, wrows, wq, wz)
        _reset_acc(fv)
        iv[END] = GOAL
        return
    if c_next == c_t:
        _accumulate(fv, g, gamma)
        new = _try_append(iv, fv, ci, cf, x, q, visits, wslot, wq, cc, chalf2)
        if new >= 0:
            u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_t, rs)
            _reset_acc(fv)
            c_next = new
        elif bumped and ci[BUMP_RULE] == BUMP_REDRAW:
            u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_t, rs)
        elif bumped and ci[BUMP_RULE] == BUMP_SELF_TD:
            u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_t, rs)
            r = fv[ACC] if ci[TD_ACC] else g
            tau = r + gamma * _qv(q, wslot, wq, c_t, u_next) - _qv(q, wslot, wq, c_t, u_t)
            _td(iv, fv, ci, cf, tau, c_t, u_t, q, wslot, wrows, wq, wz)
            _reset_acc(fv)
        elif ci[HOLD]:
            u_next = u_t
        else:  # persistence "none"
            u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_t, rs)
    else:
        u_next = _policy(iv, fv, ci, cf, q, wslot, wq, c_next, rs)
        r = fv[ACC] + g if ci[TD_ACC] else g
        tau = r + gamma * _qv(q, wslot, wq, c_next, u_next) - _qv(q, wslot, wq, c_t, u_t)
        _td(iv, fv, ci, cf, tau, c_t, u_t, q, wslot, wrows, wq, wz)
        _reset_acc(fv)
    if c_next != c_t:
        visits[c_next] += 1
    iv[C_T] = c_next
    iv[U_T] = u_next
    if terminal:
        iv[END] = GOAL
    elif iv[TRIAL_STEPS] >= ci[MAX_STEPS]:
        iv[END] = LIMIT
    else:
        iv[END] = RUNNING


@njit(cache=True)
def run_trial(
    iv, fv, ci, cf, nxt, rew, term, bmp, xs, cellof,
    q, visits, wslot, wrows, wq, wz, cc, chalf2, rs,
):  # fmt: skip
    """Maze steps over the tables from position iv[POS] with action iv[U_T] until the task's
    terminal rule or MAX_STEPS; iv[END] says which. Returns the arrays that may have been
    replaced by larger ones: (q, visits, wslot, wrows, wq, wz, cc, chalf2)."""
    iv[END] = RUNNING
    while iv[END] == RUNNING:
        if full(iv, ci, q, wq, cc):
            q, visits, wslot, wrows, wq, wz, cc, chalf2 = grow(
                iv, ci, cf, q, visits, wslot, wrows, wq, wz, cc, chalf2
            )
        p, u_t = iv[POS], iv[U_T]
        # Trainer.observe, running: the task's verdict on the move (tabled)
        pn = nxt[p, u_t]
        iv[POS] = pn
        _step(iv, fv, ci, cf, xs[pn], rew[p, u_t], term[p, u_t] != 0, bmp[p, u_t] != 0,
              cellof[pn], q, visits, wslot, wrows, wq, wz, cc, chalf2, rs)  # fmt: skip
    return q, visits, wslot, wrows, wq, wz, cc, chalf2


@njit(cache=True)
def _grid_cell(x, axes):
    """UniformGrid.nearest: rows of axes are (low, cell, last index, stride) per dimension."""
    k = 0
    for j in range(x.shape[0]):
        i = np.floor((x[j] - axes[j, 0]) / axes[j, 1])
        hi = axes[j, 2]
        k += int(0.0 if i < 0.0 else hi if i > hi else i) * int(axes[j, 3])
    return k


@njit(cache=True)
def _peg_rule(px, py, fv, tf):
    """Task.step on a peg pose (blocked=None: the pose moved less than half a step):
    (reward, terminal, bumped)."""
    dx, dy = px - fv[PREV_X], py - fv[PREV_Y]
    fv[PREV_X], fv[PREV_Y] = px, py
    bumped = dx * dx + dy * dy < tf[HALF_STEP2]
    terminal = -py >= tf[INSERT]
    g = tf[GOAL_R] if terminal else (tf[BUMP_R] if bumped else tf[STEP_R])
    return g, terminal, bumped


@njit(cache=True)
def peg_step(
    px, py, fx, fy, mz, iv, fv, ci, cf, tf, xb, axes,
    q, visits, wslot, wrows, wq, wz, cc, chalf2, rs,
):  # fmt: skip
    """Trainer.observe, running, on one peg observation (SI: tip x, y; Fx, Fy, Mz): Task.step
    judged from the pose, TDLearner._scaled into xb, then _step. Returns the next action, or
    ENDED (iv[END] says how), REFUSED (the state is out of range or not finite: the task has
    moved on, the learner has not, as when the reference raises) or NEED_ROOM (``grow``
    before the next step; the action is iv[U_T])."""
    g, terminal, bumped = _peg_rule(px, py, fv, tf)
    # -- TDLearner._scaled ---------------------------------------------------------------------
    xb[0], xb[1], xb[2], xb[3], xb[4] = px, py, fx, fy, mz
    for j in range(5):
        if not np.isfinite(xb[j]):
            return REFUSED
    lim = tf[LIMIT_X]
    for j in range(5):
        xb[j] = xb[j] * tf[INV + j]
        if xb[j] > lim or xb[j] < -lim:
            return REFUSED
    cell = -1 if ci[AVQ] else _grid_cell(xb, axes)
    _step(iv, fv, ci, cf, xb, g, terminal, bumped, cell, q, visits, wslot, wrows, wq, wz, cc,
          chalf2, rs)  # fmt: skip
    if iv[END] != RUNNING:
        return ENDED
    if full(iv, ci, q, wq, cc):
        return NEED_ROOM
    return iv[U_T]
