"""Fig. 3's second box: merge nearest-neighbour codewords whose Q profiles differ by at most rho."""

from __future__ import annotations

import numpy as np

from .config import LearnerConfig
from .quantizer import pairwise_dist2


def merge_candidates(cw: np.ndarray, q: np.ndarray, config: LearnerConfig) -> list[tuple[int, int]]:
    """Pairs (i, j), i ascending, where c_j is c_i's unique nearest neighbour (Fig. 3:
    ||c_i - c_j|| < ||c_i - c_h|| for all h != i, j) and the Q profiles differ by <= rho."""
    m = len(cw)
    if m < 2:
        return []
    d2 = pairwise_dist2(cw)
    np.fill_diagonal(d2, np.inf)
    nn = d2.argmin(axis=1)
    nearest = d2[np.arange(m), nn]
    if m > 2:
        d2[np.arange(m), nn] = np.inf
        unique = nearest < d2.min(axis=1)
    else:
        unique = np.ones(m, dtype=bool)
    diff = ((q - q[nn]) ** 2).sum(axis=1)
    if config.merge_metric == "mean":
        diff = diff / q.shape[1]
    ok = unique & (diff <= config.rho)
    if config.merge_pair == "mutual":  # c_i is c_j's unique nearest neighbour too
        ok &= (nn[nn] == np.arange(m)) & unique[nn]
    return [(int(i), int(nn[i])) for i in np.flatnonzero(ok)]


def merge_pass(cw, q, z, visits, config: LearnerConfig, once: bool):
    """Merge the qualifying pairs of one snapshot (once=True: every one whose codewords are
    both still unmerged) or only the first pair (once=False, for the sequential order)."""
    pairs = merge_candidates(cw, q, config)
    if not pairs:
        return cw, q, z, visits
    used = np.zeros(len(cw), dtype=bool)
    new_c, new_q, new_z, new_v = [], [], [], []
    for i, j in pairs:
        if used[i] or used[j]:
            continue
        used[i] = used[j] = True
        new_c.append((cw[i] + cw[j]) / 2.0)
        new_q.append((q[i] + q[j]) / 2.0)
        new_z.append((z[i] + z[j]) / 2.0)
        new_v.append(visits[i] + visits[j])
        if not once:
            break
    keep = ~used
    return (
        np.vstack([cw[keep], np.array(new_c)]),
        np.vstack([q[keep], np.array(new_q)]),
        np.vstack([z[keep], np.array(new_z)]),
        np.concatenate([visits[keep], np.array(new_v, dtype=np.int64)]),
    )
