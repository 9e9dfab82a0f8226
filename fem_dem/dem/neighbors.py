"""Neighbour search: linked cells with a skin (O(N)), and the O(N^2) reference.

``build_pairs`` returns the candidate pairs ``(i, j)``, ``i < j``, whose surfaces
are closer than ``skin``, sorted by the key ``i * N + j`` (so that contact history
can be carried from one list to the next by ``transfer_history``). The list stays
valid while no particle has moved more than ``skin / 2`` since it was built.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["brute_force_pairs", "build_pairs", "max_displacement", "transfer_history"]


@numba.njit(cache=True, inline="always", error_model="numpy")
def _close(x, r, i, j, skin):
    """Whether the surfaces of particles i and j are closer than ``skin``."""
    d2 = 0.0
    for d in range(3):
        t = x[j, d] - x[i, d]
        d2 += t * t
    cut = r[i] + r[j] + skin
    return d2 < cut * cut


@numba.njit(cache=True, error_model="numpy")
def _cell_size(x, r, skin, dim):
    n = x.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = x[0, d]
        hi[d] = x[0, d]
    for i in range(n):
        for d in range(3):
            lo[d] = min(lo[d], x[i, d])
            hi[d] = max(hi[d], x[i, d])
    cs = 2.0 * r.max() + skin
    nc = np.ones(3, dtype=np.int64)
    for _ in range(64):  # coarsen for sparse clouds: at most ~2 cells per particle
        total = 1
        for d in range(dim):
            nc[d] = int((hi[d] - lo[d]) / cs) + 1
            total *= nc[d]
        if total <= 2 * n + 8:
            break
        cs *= 1.25
    return lo, cs, nc


@numba.njit(cache=True, error_model="numpy")
def _scan(x, r, skin, dim, cell, nc, start, order, counts, pi, pj, pos, fill):
    """Visit the neighbour cells of every particle; count (fill=False) or store pairs."""
    n = x.shape[0]
    nz = 1 if dim == 3 else 0
    for i in range(n):
        c = cell[i]
        cx = c % nc[0]
        cy = (c // nc[0]) % nc[1]
        cz = c // (nc[0] * nc[1])
        for dz in range(-nz, nz + 1):
            z = cz + dz
            if z < 0 or z >= nc[2]:
                continue
            for dy in range(-1, 2):
                y = cy + dy
                if y < 0 or y >= nc[1]:
                    continue
                for dx in range(-1, 2):
                    xx = cx + dx
                    if xx < 0 or xx >= nc[0]:
                        continue
                    c2 = (z * nc[1] + y) * nc[0] + xx
                    for s in range(start[c2], start[c2 + 1]):
                        j = order[s]
                        if j > i and _close(x, r, i, j, skin):
                            if fill:
                                pi[pos[i]] = i
                                pj[pos[i]] = j
                                pos[i] += 1
                            else:
                                counts[i] += 1


@numba.njit(cache=True, error_model="numpy")
def build_pairs(x, r, skin, dim):
    """Candidate pairs by linked cells.

    Args:
        x: positions (N, 3); r: radii (N,); skin: distance margin (m); dim: 2 or 3.

    Returns:
        (pi, pj, keys): int32 arrays of the pairs and their int64 keys ``i*N + j``,
        sorted by key.
    """
    n = x.shape[0]
    if n == 0:
        return np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0, np.int64)
    lo, cs, nc = _cell_size(x, r, skin, dim)
    ncell = nc[0] * nc[1] * nc[2]
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = 0
        for d in range(2, -1, -1):
            k = int((x[i, d] - lo[d]) / cs) if d < dim else 0
            k = min(max(k, 0), nc[d] - 1)
            c = c * nc[d] + k
        cell[i] = c
    start = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1

    counts = np.zeros(n, dtype=np.int64)
    dummy = np.zeros(0, dtype=np.int32)
    _scan(x, r, skin, dim, cell, nc, start, order, counts, dummy, dummy, counts, False)
    offs = np.zeros(n + 1, dtype=np.int64)
    for i in range(n):
        offs[i + 1] = offs[i] + counts[i]
    pi = np.empty(offs[n], dtype=np.int32)
    pj = np.empty(offs[n], dtype=np.int32)
    pos = offs[:-1].copy()
    _scan(x, r, skin, dim, cell, nc, start, order, counts, pi, pj, pos, True)
    keys = pi.astype(np.int64) * n + pj.astype(np.int64)
    srt = np.argsort(keys, kind="mergesort")
    return pi[srt], pj[srt], keys[srt]


@numba.njit(cache=True, error_model="numpy")
def brute_force_pairs(x, r, skin):
    """O(N^2) reference of ``build_pairs`` (same output)."""
    n = x.shape[0]
    out_i, out_j = [], []
    for i in range(n):
        for j in range(i + 1, n):
            if _close(x, r, i, j, skin):
                out_i.append(i)
                out_j.append(j)
    pi = np.array(out_i, dtype=np.int32) if out_i else np.zeros(0, np.int32)
    pj = np.array(out_j, dtype=np.int32) if out_j else np.zeros(0, np.int32)
    return pi, pj, pi.astype(np.int64) * n + pj.astype(np.int64)


@numba.njit(cache=True, error_model="numpy")
def transfer_history(old_keys, old_hist, new_keys):
    """Carry per-pair history rows (shape (P_old, k)) to a new sorted key list."""
    k = old_hist.shape[1]
    new_hist = np.zeros((new_keys.shape[0], k))
    if old_keys.shape[0] == 0:
        return new_hist
    idx = np.searchsorted(old_keys, new_keys)
    for p in range(new_keys.shape[0]):
        q = idx[p]
        if q < old_keys.shape[0] and old_keys[q] == new_keys[p]:
            for c in range(k):
                new_hist[p, c] = old_hist[q, c]
    return new_hist


@numba.njit(cache=True, error_model="numpy")
def max_displacement(x, x_ref):
    m = 0.0
    for i in range(x.shape[0]):
        d2 = 0.0
        for d in range(3):
            t = x[i, d] - x_ref[i, d]
            d2 += t * t
        m = max(m, d2)
    return np.sqrt(m)
