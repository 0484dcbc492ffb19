"""Compiled loops of the Moiré window fit (numba): the iterated nearest-partner means and
the ring counts of every window, one pass over each window's candidate pairs instead of
arrays over all of them. The sums run in the order of the array version (by base, then
partner), so the answers are bit-identical to it."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def fit_entries(entry_window, entry_dot, pair_start, vector, offsets, eligible, tol, reach,
                iterations, least):
    """The fit of :func:`~napari_moire.stereo._refine.fit_windows` from its entries.

    Entry e is base ``entry_dot[e]`` of window ``entry_window[e]`` (entries grouped by
    dot); the candidate pairs of base b are ``vector[pair_start[b]:pair_start[b + 1]]``
    (base − partner, dot units, in partner order). A pair takes part at offset k when
    it lies within `reach` of it. Returns ``(residual (windows, 2), counts (windows,
    offsets), fitted)``: the residual iterated (at least `least` of `iterations` times)
    to the mean of each base's nearest pairs within `tol` (all of those equally near),
    and per window and offset the bases with a pair within `tol` of residual + offset.
    """
    n_windows = eligible.shape[0]
    n_entries = entry_window.shape[0]
    n_pairs = vector.shape[0]
    n_offsets = offsets.shape[0]
    tol2 = tol * tol
    reach2 = reach * reach
    field = np.empty(n_pairs, dtype=np.bool_)
    any_field = False
    for q in range(n_pairs):
        field[q] = vector[q, 0] ** 2 + vector[q, 1] ** 2 <= reach2
        any_field = any_field or field[q]
    # A field pair's base must have an entry: only those enter the arrays' iteration.
    has_field = False
    for e in range(n_entries):
        b = entry_dot[e]
        for q in range(pair_start[b], pair_start[b + 1]):
            if field[q]:
                has_field = True
                break
        if has_field:
            break
    residual = np.zeros((n_windows, 2))
    fitted = eligible.copy()
    active = eligible.copy()
    n = np.zeros(n_windows, dtype=np.int64)
    sums = np.zeros((n_windows, 2))
    for iteration in range(iterations if has_field else 0):
        n[:] = 0
        sums[:] = 0.0
        for e in range(n_entries):
            w = entry_window[e]
            if not active[w]:
                continue
            b = entry_dot[e]
            nearest = np.inf
            for q in range(pair_start[b], pair_start[b + 1]):
                if field[q]:
                    dr = vector[q, 0] - residual[w, 0]
                    dc = vector[q, 1] - residual[w, 1]
                    d2 = dr * dr + dc * dc
                    if d2 <= tol2 and d2 < nearest:
                        nearest = d2
            if nearest == np.inf:
                continue
            for q in range(pair_start[b], pair_start[b + 1]):
                if field[q]:
                    dr = vector[q, 0] - residual[w, 0]
                    dc = vector[q, 1] - residual[w, 1]
                    if dr * dr + dc * dc == nearest:
                        n[w] += 1
                        sums[w, 0] += vector[q, 0]
                        sums[w, 1] += vector[q, 1]
        any_active = False
        for w in range(n_windows):
            if not active[w]:
                continue
            if n[w] < 6:
                fitted[w] = False
                active[w] = False
                continue
            new0 = sums[w, 0] / n[w]
            new1 = sums[w, 1] / n[w]
            moved = np.hypot(new0 - residual[w, 0], new1 - residual[w, 1])
            residual[w, 0] = new0
            residual[w, 1] = new1
            if iteration + 1 >= least and not moved >= 1e-4:
                active[w] = False
            any_active = any_active or active[w]
        if not any_active:
            break
    counts = np.zeros((n_windows, n_offsets), dtype=np.int64)
    for e in range(n_entries):
        w = entry_window[e]
        b = entry_dot[e]
        for k in range(n_offsets):
            for q in range(pair_start[b], pair_start[b + 1]):
                ar = vector[q, 0] - offsets[k, 0]
                ac = vector[q, 1] - offsets[k, 1]
                if ar ** 2 + ac ** 2 > reach2:
                    continue
                dr = vector[q, 0] - residual[w, 0] - offsets[k, 0]
                dc = vector[q, 1] - residual[w, 1] - offsets[k, 1]
                if dr * dr + dc * dc <= tol2:
                    counts[w, k] += 1
                    break
    return residual, counts, fitted
