"""Compiled loops over dots on a pixel lattice or a grid of cells (numba), where numpy
would evaluate every candidate of every dot (the first candidate that holds a partner
ends a dot's search), and the rotation fits and their evidence (two dot images, or
one image's dots among themselves; partners on whole pixels looked up in their image,
the partners' coverage deciding where no search can), whose many small steps cost numpy
more per call than their work; ``hough``'s stages: the dot-pair offsets of each window,
looked up in the dot image, each window's blurred peak (``window_peaks``), the normal
votes, the accumulator's peaks and the crossings of the normals near them; a dot image's
cells; the rival check's vote maxima; and the blob dots' −LoG, maxima and vertices. The
answers are those of the array versions bit for bit: integer work, or float work in
numpy's or scipy.ndimage's order (:func:`_times`), with the k-d tree's answers asked for
where it would decide."""

from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.extending import intrinsic


@intrinsic
def _trailing_zeros(typingctx, x):
    """The index of the lowest set bit of the int64 `x` (not 0)."""
    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], context.get_constant(types.boolean, True))

    return types.int64(types.int64), codegen


@njit(cache=True, nogil=True, inline="always")  # a call would count references to matrix
def _times(x0, x1, matrix, r):
    """Row r of ``[x0, x1] @ matrix.T``, rounded as ``rings._transformed`` does."""
    return x0 * matrix[r, 0] + x1 * matrix[r, 1]


@njit(cache=True, nogil=True)
def first_partners(image, cells, stencils, lengths, groups, sorted_cells, order):
    """For each stencil k and base cell i, the partner in the first cell
    ``cells[i] − stencils[k, s]`` (s in stencil order) of the bool `image` that holds
    one (−1: none), and whether another held cell ties with it (the same group).

    Cells beyond the image hold nothing; `sorted_cells` are the image's held flat
    cells sorted, `order` which partner each holds.
    """
    rows, cols = image.shape
    fields, n = stencils.shape[0], cells.shape[0]
    chosen = np.full((fields, n), -1, dtype=np.int64)
    tied = np.zeros((fields, n), dtype=np.bool_)
    flat_image = image.ravel()
    for k in range(fields):
        length = lengths[k]
        low0, high0 = stencils[k, :length, 0].min(), stencils[k, :length, 0].max()
        low1, high1 = stencils[k, :length, 1].min(), stencils[k, :length, 1].max()
        for i in range(n):
            r0, c0 = cells[i, 0], cells[i, 1]
            inside = r0 - high0 >= 0 and r0 - low0 < rows and c0 - high1 >= 0 and \
                c0 - low1 < cols
            first = -1
            for s in range(length):
                r = r0 - stencils[k, s, 0]
                c = c0 - stencils[k, s, 1]
                if (inside or (0 <= r < rows and 0 <= c < cols)) and flat_image[r * cols + c]:
                    if first < 0:
                        first = s
                        chosen[k, i] = order[np.searchsorted(sorted_cells, r * cols + c)]
                    elif groups[k, s] == groups[k, first]:
                        tied[k, i] = True
                        break
                    else:
                        break
                elif first >= 0 and groups[k, s] != groups[k, first]:
                    break
    return chosen, tied


@njit(cache=True, nogil=True)
def count_paired(image, cells, offsets, stencil):
    """For each offset k, the base cells i with a held cell among
    ``cells[i] − offsets[k] − stencil[s]`` in the bool `image` (none beyond it).

    Where the image is small against the lookups, it is dilated by the stencil first
    (:func:`_count_dilated`): one lookup per base and offset instead of a search."""
    if image.size <= DILATE_BELOW * cells.shape[0] * offsets.shape[0]:
        return _count_dilated(image, cells, offsets, stencil)
    rows, cols = image.shape
    flat_image = image.ravel()
    fields, size = offsets.shape[0], stencil.shape[0]
    shift = np.empty((fields, size, 2), dtype=np.int64)
    for k in range(fields):
        for s in range(size):
            shift[k, s, 0] = offsets[k, 0] + stencil[s, 0]
            shift[k, s, 1] = offsets[k, 1] + stencil[s, 1]
    flat_shift = shift[:, :, 0] * cols + shift[:, :, 1]
    low0, high0 = shift[:, :, 0].min(), shift[:, :, 0].max()
    low1, high1 = shift[:, :, 1].min(), shift[:, :, 1].max()
    counts = np.zeros(fields, dtype=np.int64)
    for i in range(cells.shape[0]):
        r0, c0 = cells[i, 0], cells[i, 1]
        inside = r0 - high0 >= 0 and r0 - low0 < rows and c0 - high1 >= 0 and c0 - low1 < cols
        at = r0 * cols + c0
        for k in range(fields):
            for s in range(size):
                if inside:
                    held = flat_image[at - flat_shift[k, s]]
                else:
                    r, c = r0 - shift[k, s, 0], c0 - shift[k, s, 1]
                    held = 0 <= r < rows and 0 <= c < cols and flat_image[r * cols + c]
                if held:
                    counts[k] += 1
                    break
    return counts


#: Image cells per lookup (base × offset) below which :func:`count_paired` dilates the
#: image: a dilated cell costs a few byte operations per stencil cell, vectorised, a
#: search up to a stencil's length of unpredictable branches.
DILATE_BELOW = 12


@njit(cache=True, nogil=True)
def _count_dilated(image, cells, offsets, stencil):
    """:func:`count_paired` by a lookup in the image dilated by `stencil`:
    ``held[r, c]`` says whether any ``image[r − stencil[s]]`` holds, over the cells
    (r, c) that some stencil cell maps into the image."""
    rows, cols = image.shape
    low0, high0 = stencil[:, 0].min(), stencil[:, 0].max()
    low1, high1 = stencil[:, 1].min(), stencil[:, 1].max()
    held = np.zeros((rows + high0 - low0, cols + high1 - low1), dtype=np.uint8)
    source = image.view(np.uint8)  # bytes: the row loop below vectorises
    for s in range(stencil.shape[0]):
        # image[i, j] is held[r, c] for r = i + stencil[s, 0], c = j + stencil[s, 1]
        shift0, shift1 = stencil[s, 0] - low0, stencil[s, 1] - low1
        for i in range(rows):
            into, row = held[i + shift0, shift1:shift1 + cols], source[i]
            for j in range(cols):
                into[j] |= row[j]
    # Counted without branches (held is 0 or 1): their outcomes are chance, mispredicted.
    height, width = held.shape
    flat_held, fields = held.ravel(), offsets.shape[0]
    flat_offsets = offsets[:, 0] * width + offsets[:, 1]
    lo0, hi0 = offsets[:, 0].min(), offsets[:, 0].max()
    lo1, hi1 = offsets[:, 1].min(), offsets[:, 1].max()
    counts = np.zeros(fields, dtype=np.int64)
    for i in range(cells.shape[0]):
        r0, c0 = cells[i, 0] - low0, cells[i, 1] - low1
        if r0 - hi0 >= 0 and r0 - lo0 < height and c0 - hi1 >= 0 and c0 - lo1 < width:
            at = r0 * width + c0
            for k in range(fields):
                counts[k] += flat_held[at - flat_offsets[k]]
        else:
            for k in range(fields):
                r, c = r0 - offsets[k, 0], c0 - offsets[k, 1]
                if 0 <= r < height and 0 <= c < width:
                    counts[k] += flat_held[r * width + c]
    return counts


@njit(cache=True, nogil=True)
def window_sums(window, origin, predicted, shifts):
    """For each shift k, the sum of `window` at the pixels rint(predicted + shifts[k])
    (``(row, col)`` from `origin`), clipped onto the window's edges."""
    rows, cols = window.shape
    flat_window = window.ravel()
    # The coordinates as two runs and the bounds read once: 40 % faster, the same sums.
    rows_at, cols_at = predicted[:, 0].copy(), predicted[:, 1].copy()
    top0, top1, origin0, origin1 = rows - 1.0, cols - 1.0, origin[0], origin[1]
    sums = np.zeros(shifts.shape[0], dtype=np.int64)
    for k in range(shifts.shape[0]):
        shift0, shift1 = shifts[k, 0], shifts[k, 1]
        total = 0
        for i in range(rows_at.shape[0]):
            r = min(max(np.rint(rows_at[i] + shift0) - origin0, 0.0), top0)
            c = min(max(np.rint(cols_at[i] + shift1) - origin1, 0.0), top1)
            total += flat_window[int(r) * cols + int(c)]
        sums[k] = total
    return sums


@njit(cache=True, nogil=True)
def stencil_cells(d0, d1, tol):
    """The whole-pixel offsets within `tol` of (d0, d1), nearest first (ties in
    row-major order), their distances, and their groups of distances equal to 1e-9;
    empty when an offset lies within 1e-9 of `tol` (the rounding would decide)."""
    lo0, lo1 = np.floor(d0 - tol), np.floor(d1 - tol)
    rows = int(np.ceil(d0 + tol) - lo0) + 1
    cols = int(np.ceil(d1 + tol) - lo1) + 1
    cells = np.empty((rows * cols, 2), dtype=np.int64)
    dist = np.empty(rows * cols)
    n = 0
    for i in range(rows):
        for j in range(cols):
            r, c = int(lo0) + i, int(lo1) + j
            d = np.hypot(r - d0, c - d1)
            if abs(d - tol) < 1e-9:
                return cells[:0], dist[:0], np.zeros(0, dtype=np.int64)
            if d <= tol:
                k = n  # insertion after every nearer or equal one: a stable sort
                while k > 0 and dist[k - 1] > d:
                    dist[k], cells[k] = dist[k - 1], cells[k - 1]
                    k -= 1
                dist[k], cells[k, 0], cells[k, 1] = d, r, c
                n += 1
    group = np.zeros(n, dtype=np.int64)
    for k in range(1, n):
        group[k] = group[k - 1] + (dist[k] - dist[k - 1] >= 1e-9)
    return cells[:n], dist[:n], group


@njit(cache=True, nogil=True, inline="always")
def _cell_bounds(lo0, hi0, lo1, hi1, rows, cols):
    """The cells ``r_lo .. r_hi`` × ``c_lo .. c_hi`` of a `rows` × `cols` grid that the
    window [lo0, hi0] × [lo1, hi1] (in cells) touches; an empty range when it misses
    the grid or a bound is NaN. Clipped in floats first: a far probe's cells may not
    fit an integer."""
    r_lo, r_hi = max(np.floor(lo0), 0.0), min(np.floor(hi0), rows - 1.0)
    c_lo, c_hi = max(np.floor(lo1), 0.0), min(np.floor(hi1), cols - 1.0)
    if not (r_lo <= r_hi and c_lo <= c_hi):
        return 0, -1, 0, -1
    return int(r_lo), int(r_hi), int(c_lo), int(c_hi)


@njit(cache=True, nogil=True)
def nearest_in_grid(points, starts, order, low, shape, size, probes, tol):
    """For each probe, the index of the nearest of `points` at a distance below `tol`
    (−1: none) by the squared distances a k-d tree compares, and whether another
    point lies at exactly that distance (the tree's order would decide).

    `points` are binned in square cells of `size` px from `low`: ``order[starts[k]:
    starts[k + 1]]`` are the points of flat cell k of a `shape` grid.
    """
    rows, cols = shape[0], shape[1]
    bound = tol**2
    nearest = np.full(probes.shape[0], -1, dtype=np.int64)
    even = np.zeros(probes.shape[0], dtype=np.bool_)
    for i in range(probes.shape[0]):
        p0, p1 = probes[i, 0], probes[i, 1]
        if not (np.isfinite(p0) and np.isfinite(p1)):
            continue
        r_lo, r_hi, c_lo, c_hi = _cell_bounds(
            (p0 - tol - low[0]) / size, (p0 + tol - low[0]) / size,
            (p1 - tol - low[1]) / size, (p1 + tol - low[1]) / size, rows, cols)
        best = np.inf
        for r in range(r_lo, r_hi + 1):
            for c in range(c_lo, c_hi + 1):
                cell = r * cols + c
                for j in range(starts[cell], starts[cell + 1]):
                    k = order[j]
                    d0 = p0 - points[k, 0]
                    d1 = p1 - points[k, 1]
                    squared = d0 * d0 + d1 * d1
                    if squared < bound:
                        if squared < best:
                            best, nearest[i], even[i] = squared, k, False
                        elif squared == best:
                            even[i] = True
    return nearest, even


@njit(cache=True, nogil=True)
def _in_grid_order(points, order):
    """`points` copied in the order of a grid's ``order``: the cells of one grid row are
    then one run of them."""
    out = np.empty((order.shape[0], 2))
    for j in range(order.shape[0]):
        out[j, 0], out[j, 1] = points[order[j], 0], points[order[j], 1]
    return out


@njit(cache=True, nogil=True)
def _nearest_one(sorted_points, starts, order, low, shape, size, p0, p1, tol):
    """:func:`nearest_in_grid` of the one probe (p0, p1) (the same search, in the same
    order), with the points given in grid order (:func:`_in_grid_order`)."""
    rows, cols = shape[0], shape[1]
    bound = tol**2
    nearest, even = -1, False
    if not (np.isfinite(p0) and np.isfinite(p1)):
        return nearest, even
    r_lo, r_hi, c_lo, c_hi = _cell_bounds(
        (p0 - tol - low[0]) / size, (p0 + tol - low[0]) / size,
        (p1 - tol - low[1]) / size, (p1 + tol - low[1]) / size, rows, cols)
    if c_lo > c_hi:
        return nearest, even
    best = np.inf
    for r in range(r_lo, r_hi + 1):
        for j in range(starts[r * cols + c_lo], starts[r * cols + c_hi + 1]):
            d0 = p0 - sorted_points[j, 0]
            d1 = p1 - sorted_points[j, 1]
            squared = d0 * d0 + d1 * d1
            if squared < bound:
                if squared < best:
                    best, nearest, even = squared, order[j], False
                elif squared == best:
                    even = True
    return nearest, even


@njit(cache=True, nogil=True)
def _stencil_bits(stencil, group, cols):
    """The stencil's flat offsets on rows of `cols` cells, its bounds, and for each of
    its first 63 cells the bits of the cells of its group (for :func:`rotation_fits`)."""
    length = stencil.shape[0]
    flat = stencil[:, 0] * cols + stencil[:, 1]
    bounds = np.array([stencil[:, 0].min(), stencil[:, 0].max(), stencil[:, 1].min(),
                       stencil[:, 1].max()])
    same = np.zeros(length, dtype=np.int64)
    for s in range(min(length, 63)):
        for t in range(min(length, 63)):
            if group[t] == group[s]:
                same[s] |= np.int64(1) << t
    return flat, bounds, same


@njit(cache=True, nogil=True)
def _first_held(flat_image, rows, cols, r0, c0, stencil, group):
    """The flat cell of :func:`first_partners`' choice for the base cell (r0, c0) and one
    `stencil` (−1: none), and whether another held cell ties with it."""
    first, cell = -1, -1
    for s in range(stencil.shape[0]):
        r = r0 - stencil[s, 0]
        c = c0 - stencil[s, 1]
        if 0 <= r < rows and 0 <= c < cols and flat_image[r * cols + c]:
            if first < 0:
                first, cell = s, r * cols + c
            elif group[s] == group[first]:
                return cell, True
            else:
                break
        elif first >= 0 and group[s] != group[first]:
            break
    return cell, False


#: Margin (px) by which :func:`coverage` keeps a cell's distances from the tolerance
#: before it decides the cell, and by which :func:`_nearest_on_pixels` keeps a kept
#: partner's reach clear of a change of answer: far above the rounding of the distances.
COVERAGE_MARGIN = 1e-6


@njit(cache=True, nogil=True)
def coverage(points, tol, size):
    """Square cells of `size` px over `points` and `tol` around them, each marked 2 when
    every position in it has one of the points closer than `tol`, 0 when none has one
    within `tol`, 1 otherwise (both decided :data:`COVERAGE_MARGIN` clear of `tol`),
    and the ``(row, col)`` of cell ``[0, 0]``'s corner. Beyond the cells: 0."""
    pad = tol + 2.0 * size
    low0, low1 = points[:, 0].min() - pad, points[:, 1].min() - pad
    rows = int((points[:, 0].max() + pad - low0) / size) + 1
    cols = int((points[:, 1].max() + pad - low1) / size) + 1
    cells = np.zeros((rows, cols), dtype=np.uint8)
    inner, outer = (tol - COVERAGE_MARGIN) ** 2, (tol + COVERAGE_MARGIN) ** 2
    for k in range(points.shape[0]):
        p0, p1 = points[k, 0], points[k, 1]
        i_lo, i_hi = int((p0 - pad - low0) / size), int((p0 + pad - low0) / size)
        j_lo, j_hi = int((p1 - pad - low1) / size), int((p1 + pad - low1) / size)
        for i in range(max(i_lo, 0), min(i_hi, rows - 1) + 1):
            top, bottom = low0 + i * size - p0, low0 + (i + 1) * size - p0
            near0 = max(top, 0.0, -bottom)
            far0 = max(abs(top), abs(bottom))
            for j in range(max(j_lo, 0), min(j_hi, cols - 1) + 1):
                left, right = low1 + j * size - p1, low1 + (j + 1) * size - p1
                near1 = max(left, 0.0, -right)
                far1 = max(abs(left), abs(right))
                if far0 * far0 + far1 * far1 < inner:
                    cells[i, j] = 2
                elif near0 * near0 + near1 * near1 <= outer and cells[i, j] == 0:
                    cells[i, j] = 1
    return cells, np.array([low0, low1])


@njit(cache=True, nogil=True)
def _count_on_grid(points, grid, predicted, shifts, tol, cover, cover_low, cover_size):
    """For each shift k, the predictions that, moved by ``shifts[k]``, have one of
    `points` at a squared distance below ``tol**2``, searched as by
    :func:`nearest_in_grid` on its `grid` (``(low, shape, starts, order, size)``),
    where the points' :func:`coverage` for `tol` (`cover` from `cover_low`, cells of
    `cover_size`; none for size 0) does not decide it.

    The points are read in grid order (:func:`_in_grid_order`)."""
    low, shape, starts, order, size = grid
    rows, cols = shape[0], shape[1]
    bound = tol**2
    sorted_points = _in_grid_order(points, order)
    counts = np.zeros(shifts.shape[0], dtype=np.int64)
    # The coverage mark of a probe's cell (0 beyond the cells) looked up inline with its
    # bounds read once, and the counts summed in a local: 4-5x faster than a call.
    flat_cover = cover.ravel()
    cover_rows, cover_cols, stride = float(cover.shape[0]), float(cover.shape[1]), cover.shape[1]
    cover0, cover1, low0, low1 = cover_low[0], cover_low[1], low[0], low[1]
    for k in range(shifts.shape[0]):
        s0, s1 = shifts[k, 0], shifts[k, 1]
        total = 0
        for i in range(predicted.shape[0]):
            p0, p1 = predicted[i, 0] + s0, predicted[i, 1] + s1
            if not (np.isfinite(p0) and np.isfinite(p1)):
                continue
            if cover_size > 0.0:
                a0, a1 = (p0 - cover0) / cover_size, (p1 - cover1) / cover_size
                if not (0.0 <= a0 < cover_rows and 0.0 <= a1 < cover_cols):
                    continue
                decided = flat_cover[int(a0) * stride + int(a1)]
                if decided != 1:
                    total += decided == 2
                    continue
            r_lo, r_hi, c_lo, c_hi = _cell_bounds(
                (p0 - tol - low0) / size, (p0 + tol - low0) / size,
                (p1 - tol - low1) / size, (p1 + tol - low1) / size, rows, cols)
            if c_lo > c_hi:
                continue
            found = False
            for r in range(r_lo, r_hi + 1):
                for j in range(starts[r * cols + c_lo], starts[r * cols + c_hi + 1]):
                    d0 = p0 - sorted_points[j, 0]
                    d1 = p1 - sorted_points[j, 1]
                    if d0 * d0 + d1 * d1 < bound:
                        found = True
                        break
                if found:
                    break
            total += found
        counts[k] = total
    return counts


@njit(cache=True, nogil=True)
def _disparity_stencil(q0, q1, center, inverse, tol):
    """:func:`stencil_cells` about the disparity δ = (I − A⁻¹)(q − c) of the fixed
    point (q0, q1), A⁻¹ = `inverse` (the sums of ``rings._lattice_stencil``)."""
    c0, c1 = q0 - center[0], q1 - center[1]
    d0 = c0 - (inverse[0, 0] * c0 + inverse[0, 1] * c1)
    d1 = c1 - (inverse[1, 0] * c0 + inverse[1, 1] * c1)
    return stencil_cells(d0, d1, tol)


@njit(cache=True, nogil=True, inline="always")
def _hypot_at_most(x, y, bound):
    """``np.hypot(x, y) <= bound`` (finite `bound`), by the squared length wherever that
    is decided far beyond both roundings (hypot's call costs more than the fit's other
    work on a base); by hypot where the squares would be subnormal."""
    squared, limit = x * x + y * y, bound * bound
    if limit < 1e-290:
        return np.hypot(x, y) <= bound
    if squared < limit * (1.0 - 1e-9):
        return True
    if squared > limit * (1.0 + 1e-9):
        return False
    return np.hypot(x, y) <= bound


@njit(cache=True, nogil=True)
def rotation_fits(on_lattice, image, origin, cells, bases, partners, selves, grid, cover,
                  pixels, pixel_at, rotation, center, inverse, starts, inliers, matrix,
                  matrix_inverse, radii, tols, first, answers, given):
    """The fixed points fitted from each of `starts` for the known M = `matrix` (the
    iterations of ``rings._fit_fields``, one per entry of `radii` and `tols`), each
    base's partner the nearest on the partners' `grid` (``(low, shape, starts, order,
    size)``, :func:`nearest_in_grid`) or, `on_lattice`, looked up on the partners'
    lattice (``image`` from `origin`, the bases' `cells` on it, as for
    :func:`first_partners`; the partner at a cell is the unrotated dot there rotated by
    `rotation` about `center`; A⁻¹ = `inverse`), ties broken on the grid (by the tree
    without one: ``starts`` empty). Within one image, ``selves[i]`` is base i's own
    index among the partners: a base whose nearest partner is itself has none
    (``selves`` empty for dots known apart). On the grid, a base whose prediction lies
    where the partners' `cover` (``(cells, low, size, tol)``, :func:`coverage`) has no
    partner within the iteration's tolerance has none, without the search. Partners on
    whole pixels (within one image) are sought in their bool image `pixels` from
    `pixel_at` instead of the grid (:func:`_nearest_on_pixels`; `pixels` empty else),
    a base's answer there kept for the next iteration of its fit with the same
    tolerance while its prediction moves less than the distance that keeps it.

    Fit j starts at iteration ``first[j]`` (with ``inliers[j]`` from before), where the
    partners of its bases with two at exactly one distance are ``answers[given[j, 0]:
    given[j, 1]]`` in the order of the bases (the k-d tree's; none given at later
    iterations). Returns the fitted points, their inliers, each fit's state — 0
    fitted, 1 failed (fewer than 6 pairs), 2 waiting for the tree's answers for the
    bases marked in ``ties[j]``, 3 a stencil point on the tolerance (left to
    Python) — and the iteration of a state 2 or 3, the point and inliers then being
    those from before it.
    """
    low, shape, grid_starts, grid_order, size = grid
    cover_cells, cover_low, cover_size, cover_tol = cover
    flat_cover, cover0, cover1 = cover_cells.ravel(), cover_low[0], cover_low[1]
    cover_rows, cover_cols = float(cover_cells.shape[0]), float(cover_cells.shape[1])
    cover_stride = cover_cells.shape[1]
    rows, cols = image.shape
    flat_image = image.ravel()
    n = bases.shape[0]
    fits = starts.copy()
    inliers = inliers.copy()
    state = np.zeros(starts.shape[0], dtype=np.int64)
    undecided = np.zeros(starts.shape[0], dtype=np.int64)
    ties = np.zeros((starts.shape[0], n), dtype=np.bool_)
    near = np.empty(n, dtype=np.int64)
    predicted = np.empty((n, 2))
    sorted_partners = _in_grid_order(partners, grid_order)
    # Each base's last answer on the pixels, where its probe was and how far (squared)
    # it may move and keep it: the iterations of a fit move the probes by little.
    kept, kept_at = np.empty((n, 2)), np.empty((n, 2))
    kept_tol, kept_reach = np.empty(n), np.empty(n)
    kept_found = np.zeros(n, dtype=np.bool_)
    for j in range(starts.shape[0]):
        q0, q1 = fits[j, 0], fits[j, 1]
        kept_tol[:] = np.nan
        for it in range(first[j], radii.shape[0]):
            radius, tol = radii[it], tols[it]
            m = 0
            for i in range(n):
                x0, x1 = bases[i, 0] - q0, bases[i, 1] - q1
                e0, e1 = _times(x0, x1, matrix, 0), _times(x0, x1, matrix, 1)
                if radius == np.inf or _hypot_at_most(e0, e1, radius):
                    near[m] = i
                    predicted[m, 0], predicted[m, 1] = bases[i, 0] + e0, bases[i, 1] + e1
                    m += 1
            if on_lattice:
                stencil, _, group = _disparity_stencil(q0, q1, center, inverse, tol)
                if stencil.shape[0] == 0:
                    state[j], undecided[j] = 3, it
                    break
            else:
                stencil, group = np.zeros((1, 2), dtype=np.int64), np.zeros(1, dtype=np.int64)
            flat, bounds, same = _stencil_bits(stencil, group, cols)
            lo0, hi0, lo1, hi1 = bounds[0], bounds[1], bounds[2], bounds[3]
            length = stencil.shape[0]
            answered = given[j, 0] if it == first[j] else given[j, 1]
            # the answers on the pixels are kept for the next iteration if it has this tol
            reuse = REUSE_REACH if it + 1 < radii.shape[0] and tols[it + 1] == tol else 0.0
            count, s0, s1 = 0, 0.0, 0.0
            for t in range(m):
                held_row, held_col = 0, 0
                if not on_lattice:  # every base's partner sought on the grid, if any is near
                    held, tied = -1, True
                    if tol == cover_tol and cover_size > 0.0:  # the coverage's mark, 0 beyond it
                        a0 = (predicted[t, 0] - cover0) / cover_size
                        a1 = (predicted[t, 1] - cover1) / cover_size
                        tied = 0.0 <= a0 < cover_rows and 0.0 <= a1 < cover_cols and \
                            flat_cover[int(a0) * cover_stride + int(a1)] != 0
                elif length <= 63 and cells[near[t], 0] - hi0 >= 0 and \
                        cells[near[t], 0] - lo0 < rows and cells[near[t], 1] - hi1 >= 0 and \
                        cells[near[t], 1] - lo1 < cols:
                    r0, c0 = cells[near[t], 0], cells[near[t], 1]
                    # first_partners' choice without a branch on each cell (its outcome is
                    # chance): the held cells as bits, the first the lowest, a tie another
                    # bit of its group. (Inline: a call per base costs more than the work.)
                    at, bits = r0 * cols + c0, np.int64(0)
                    for s in range(length):
                        bits |= np.int64(flat_image[at - flat[s]]) << s
                    held, tied = -1, False
                    if bits:
                        low_bit = _trailing_zeros(bits)
                        held = at - flat[low_bit]
                        # its row and column (within the image, as the bounds above make
                        # sure) without the divisions of its flat index
                        held_row = r0 - stencil[low_bit, 0]
                        held_col = c0 - stencil[low_bit, 1]
                        tied = (bits & same[low_bit]) != (np.int64(1) << low_bit)
                else:
                    held, tied = _first_held(flat_image, rows, cols, cells[near[t], 0],
                                             cells[near[t], 1], stencil, group)
                    held_row, held_col = held // cols, held % cols
                if tied:
                    # without pixels or a grid to search, the tree decides
                    k, even, on_pixel = -1, True, False
                    if pixels.shape[0]:
                        i = near[t]
                        moved0 = predicted[t, 0] - kept_at[i, 0]
                        moved1 = predicted[t, 1] - kept_at[i, 1]
                        if kept_tol[i] == tol and moved0 * moved0 + moved1 * moved1 < kept_reach[i]:
                            on_pixel, even, p0, p1 = kept_found[i], False, kept[i, 0], kept[i, 1]
                        else:
                            on_pixel, even, p0, p1, kept_reach[i] = _nearest_on_pixels(
                                pixels, pixel_at, predicted[t, 0], predicted[t, 1], tol, reuse)
                            kept_tol[i], kept_found[i] = tol, on_pixel
                            kept_at[i, 0], kept_at[i, 1] = predicted[t, 0], predicted[t, 1]
                            kept[i, 0], kept[i, 1] = p0, p1
                        k = 0 if on_pixel else -1
                    elif grid_starts.shape[0]:
                        k, even = _nearest_one(sorted_partners, grid_starts, grid_order, low,
                                               shape, size, predicted[t, 0], predicted[t, 1], tol)
                    if even:
                        on_pixel = False
                        if answered < given[j, 1]:
                            k = answers[answered]
                            answered += 1
                        else:
                            state[j], undecided[j] = 2, it
                            ties[j, near[t]] = True
                    if on_pixel:  # the base's own dot is the one at its pixel
                        if selves.shape[0] and p0 == partners[selves[near[t]], 0] and \
                                p1 == partners[selves[near[t]], 1]:
                            k = -1
                    else:
                        if k >= 0 and selves.shape[0] and k == selves[near[t]]:
                            k = -1
                        if k >= 0:
                            p0, p1 = partners[k, 0], partners[k, 1]
                elif held >= 0:  # the partner's rotated position, as known_apart computes it
                    x0 = held_row + origin[0] - center[0]
                    x1 = held_col + origin[1] - center[1]
                    k = 0
                    p0 = _times(x0, x1, rotation, 0) + center[0]
                    p1 = _times(x0, x1, rotation, 1) + center[1]
                else:
                    k = -1
                if k >= 0:
                    b0, b1 = bases[near[t], 0], bases[near[t], 1]
                    o0, o1 = p0 - b0, p1 - b1
                    s0 += b0 - _times(o0, o1, matrix_inverse, 0)
                    s1 += b1 - _times(o0, o1, matrix_inverse, 1)
                    count += 1
            if state[j] == 2:
                break
            if count < 6:
                state[j] = 1
                break
            s0, s1 = s0 / count, s1 / count
            moved = np.hypot(s0 - q0, s1 - q1)
            q0, q1, inliers[j] = s0, s1, count
            fits[j, 0], fits[j, 1] = q0, q1
            if radius == np.inf and moved < 1e-3:
                break
    return fits, inliers, state, undecided, ties


@njit(cache=True, nogil=True)
def field_evidence(on_lattice, image, cells, bases, partners, grid, cover, center, inverse, q,
                   matrix, tol, offsets, shifts, window, origin, low, high):
    """The partner counts of ``rings._count_partners`` for the field about `q` and its
    nulls moved by each of `shifts` (the whole-pixel `offsets`), and the density sums
    of ``rings._partner_density`` (the field's partners at the predictions and those
    moved by each of `shifts`; all zero when the predictions are too far flung to
    grid). The counts by the nearest search on the partners' `grid`
    (:func:`nearest_in_grid`: a partner below `tol`) or, `on_lattice`, by lookups in
    the lattice as for :func:`count_paired` (A⁻¹ = `inverse` about `center`); no counts
    (empty) when a stencil point lies on the tolerance."""
    n = bases.shape[0]
    predicted = np.empty((n, 2))
    for i in range(n):
        x0, x1 = bases[i, 0] - q[0], bases[i, 1] - q[1]
        predicted[i, 0] = bases[i, 0] + _times(x0, x1, matrix, 0)
        predicted[i, 1] = bases[i, 1] + _times(x0, x1, matrix, 1)
    all_shifts = np.zeros((shifts.shape[0] + 1, 2))
    all_shifts[1:] = shifts
    if on_lattice:
        stencil, _, _ = _disparity_stencil(q[0], q[1], center, inverse, tol)
        if stencil.shape[0] == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(all_shifts.shape[0], dtype=np.int64)
        counts = count_paired(image, cells, offsets, stencil)
    else:
        counts = _count_on_grid(partners, grid, predicted, all_shifts, tol, *cover)
    span = 1.0
    for r in range(2):
        least, most = predicted[:, r].min(), predicted[:, r].max()
        lo = int(np.floor(min(min(low[r], least), least + shifts[:, r].min()))) - 1
        hi = int(np.ceil(max(max(high[r], most), most + shifts[:, r].max()))) + 2
        span *= float(hi - lo)
    if span > 2.0**26:
        return counts, np.zeros(all_shifts.shape[0], dtype=np.int64)
    return counts, window_sums(window, origin, predicted, all_shifts)


@njit(cache=True, nogil=True)
def offset_counts(bases, partners, reach, upper):
    """The histogram (flat, row-major, ``2 reach + 1`` cells a side) of the rounded
    offsets ``(r, c) = rint(base − partner)`` of all pairs with ``|r|, |c| <= reach``;
    with `upper`, of those with ``r >= 0`` only (the other rows 0).

    The partners are binned by their rounded pixel (a prefix count of the cells), so
    each base visits the cells within ``reach + 1`` of its own: every pair whose
    rounded offset is within `reach` lies there, and the offset itself decides (with
    `upper`, the rows up to one past its own: r >= 0 puts a partner's rounded row there)."""
    side = 2 * reach + 1
    counts = np.zeros(side * side, dtype=np.int64)
    n = partners.shape[0]
    if n == 0 or bases.shape[0] == 0:
        return counts
    cells = np.empty((n, 2), dtype=np.int64)
    for k in range(n):
        cells[k, 0] = int(np.rint(partners[k, 0]))
        cells[k, 1] = int(np.rint(partners[k, 1]))
    lo0, lo1 = cells[:, 0].min(), cells[:, 1].min()
    rows, cols = cells[:, 0].max() - lo0 + 1, cells[:, 1].max() - lo1 + 1
    starts = np.zeros(rows * cols + 1, dtype=np.int32)
    for k in range(n):
        starts[(cells[k, 0] - lo0) * cols + cells[k, 1] - lo1 + 1] += 1
    for j in range(rows * cols):
        starts[j + 1] += starts[j]
    filled = starts[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for k in range(n):
        flat = (cells[k, 0] - lo0) * cols + cells[k, 1] - lo1
        order[filled[flat]] = k
        filled[flat] += 1
    for i in range(bases.shape[0]):
        b0, b1 = bases[i, 0], bases[i, 1]
        r0, c0 = int(np.rint(b0)) - lo0, int(np.rint(b1)) - lo1
        c_lo, c_hi = max(c0 - reach - 1, 0), min(c0 + reach + 1, cols - 1)
        if c_lo > c_hi:
            continue
        r_hi = min(r0 + (1 if upper else reach + 1), rows - 1)
        for r in range(max(r0 - reach - 1, 0), r_hi + 1):
            for j in range(starts[r * cols + c_lo], starts[r * cols + c_hi + 1]):
                k = order[j]
                dr = np.rint(b0 - partners[k, 0])
                dc = np.rint(b1 - partners[k, 1])
                if abs(dr) <= reach and abs(dc) <= reach and (dr >= 0 or not upper):
                    counts[(int(dr) + reach) * side + int(dc) + reach] += 1
    return counts


@njit(cache=True, nogil=True)
def _reflected(i, n):
    """Index `i` of a line of `n` samples extended by reflection (``d c b a | a b c d |
    d c b a``, ndimage's ``"reflect"``), however far beyond its ends."""
    i %= 2 * n
    return 2 * n - 1 - i if i >= n else i


@njit(cache=True, nogil=True)
def _log_row(image, r, smooth, second, lines, out):
    """Row `r` of −``ndimage.gaussian_laplace(image, sigma, mode="reflect")`` bit for bit,
    into `out`, from the 1-D kernels of order 0 (`smooth`) and 2 (`second`) at sigma.

    ndimage sums two separable correlations (`second` down the columns then `smooth`
    along the rows, and `smooth` then `second`); each output of a correlation with
    symmetric weights is the centre tap's product, then the sums of the taps' mirrored
    pairs times their weight added outermost first, as ndimage's loop for symmetric
    filters adds them. Here the same sums of row `r` alone: its two column correlations
    in the middle of ``lines[0]`` and ``lines[1]`` (their ends filled by reflection), its
    two row correlations in `out` and ``lines[2]``, each starting with the centre's
    product and the outermost pair in one pass. Slices, not offset indices, so that the
    compiler vectorises the loops.
    """
    rows, cols = image.shape
    half = smooth.shape[0] // 2
    at = image[r]
    if half == 0:  # sigma below 1/8 px: one tap
        for c in range(cols):
            out[c] = -(at[c] * second[0] * smooth[0] + at[c] * smooth[0] * second[0])
        return
    down_second, down_smooth = lines[0, half:half + cols], lines[1, half:half + cols]
    across = lines[2, :cols]
    for j in range(half, 0, -1):
        above, below = image[_reflected(r - j, rows)], image[_reflected(r + j, rows)]
        w_second, w_smooth = second[half - j], smooth[half - j]
        if j == half:
            centre_second, centre_smooth = second[half], smooth[half]
            for c in range(cols):
                pair = above[c] + below[c]
                down_second[c] = at[c] * centre_second + pair * w_second
                down_smooth[c] = at[c] * centre_smooth + pair * w_smooth
        else:
            for c in range(cols):
                pair = above[c] + below[c]
                down_second[c] += pair * w_second
                down_smooth[c] += pair * w_smooth
    for line in (lines[0], lines[1]):
        for c in range(half):
            line[c] = line[half + _reflected(c - half, cols)]
            line[cols + half + c] = line[half + _reflected(cols + c, cols)]
    for j in range(half, 0, -1):
        w_smooth, w_second = smooth[half - j], second[half - j]
        second_before, second_after = lines[0, half - j:half - j + cols], \
            lines[0, half + j:half + j + cols]
        smooth_before, smooth_after = lines[1, half - j:half - j + cols], \
            lines[1, half + j:half + j + cols]
        if j == half:
            centre_smooth, centre_second = smooth[half], second[half]
            for c in range(cols):
                out[c] = down_second[c] * centre_smooth + \
                    (second_before[c] + second_after[c]) * w_smooth
                across[c] = down_smooth[c] * centre_second + \
                    (smooth_before[c] + smooth_after[c]) * w_second
        else:
            for c in range(cols):
                out[c] += (second_before[c] + second_after[c]) * w_smooth
                across[c] += (smooth_before[c] + smooth_after[c]) * w_second
    for c in range(cols):
        out[c] = -(out[c] + across[c])


@njit(cache=True, nogil=True)
def _log_lines(cols, smooth):
    """The working lines of :func:`_log_row` for rows of `cols` pixels."""
    return np.empty((3, cols + smooth.shape[0] - 1))


@njit(cache=True, nogil=True)
def _largest_magnitude(line, largest):
    """The largest of `largest` and the magnitudes of `line`: four running maxima, so that
    no comparison waits on the one before it (one running maximum would)."""
    m0 = m1 = m2 = m3 = largest
    n = line.shape[0] - line.shape[0] % 4
    for c in range(0, n, 4):
        x0, x1, x2, x3 = abs(line[c]), abs(line[c + 1]), abs(line[c + 2]), abs(line[c + 3])
        m0 = x0 if x0 > m0 else m0
        m1 = x1 if x1 > m1 else m1
        m2 = x2 if x2 > m2 else m2
        m3 = x3 if x3 > m3 else m3
    for c in range(n, line.shape[0]):
        x = abs(line[c])
        m0 = x if x > m0 else m0
    m0 = m0 if m0 > m1 else m1
    m2 = m2 if m2 > m3 else m3
    return m0 if m0 > m2 else m2


@njit(cache=True, nogil=True)
def _spread(line, out):
    """The largest of each interior sample of `line` and its two neighbours, in `out`."""
    for c in range(1, line.shape[0] - 1):
        before, at, after = line[c - 1], line[c], line[c + 1]
        most = before if before > at else at
        out[c] = most if most > after else after


@njit(cache=True, nogil=True)
def _row_maxima(at, spread_above, spread_at, spread_below, flags):
    """`flags` of the interior pixels of the row `at`: positive and at least their eight
    neighbours, whose largest (with their own) is that of the rows' :func:`_spread`.
    No branch per pixel, so that the compiler vectorises it."""
    for c in range(1, at.shape[0] - 1):
        most = spread_above[c] if spread_above[c] > spread_at[c] else spread_at[c]
        most = most if most > spread_below[c] else spread_below[c]
        flags[c] = (at[c] > 0.0) & (at[c] >= most)


@njit(cache=True, nogil=True)
def vote_peaks(counts, background):
    """The cells ``(row, col)`` of `counts`, row-major, above `background` and at least
    their eight neighbours, 0 beyond the edges (the 3 × 3 maxima that a dilation with a
    constant 0 border leaves unchanged)."""
    rows, cols = counts.shape
    out = np.empty((rows * cols, 2), dtype=np.int64)
    n = 0
    for r in range(rows):
        for c in range(cols):
            v = counts[r, c]
            if not v > background:
                continue
            peak = v >= 0.0 or (0 < r < rows - 1 and 0 < c < cols - 1)
            for rr in range(max(r - 1, 0), min(r + 2, rows)):
                if not peak:  # decided: the rest of the window is not read
                    break
                for cc in range(max(c - 1, 0), min(c + 2, cols)):
                    if not counts[rr, cc] <= v:
                        peak = False
                        break
            if peak:
                out[n, 0], out[n, 1] = r, c
                n += 1
    return out[:n]


@njit(cache=True, nogil=True)
def _vertex(before, at, after):
    """The vertex of the parabola through three samples (0 where it opens upwards or is
    flat), within half a sample."""
    curvature = before - 2.0 * at + after
    offset = 0.5 * (before - after) / curvature if curvature < 0 else 0.0
    return min(max(offset, -0.5), 0.5)


@njit(cache=True, nogil=True)
def _strongest(found, n, wanted):
    """How many of the first `n` rows ``(value, …)`` of `found` are the `wanted` of
    highest value, moved to its front in their order: all of them if there are no more,
    and values tied at the threshold all left out unless all of them fit."""
    if wanted >= n:
        return n
    threshold = np.partition(found[:n, 0], n - wanted)[n - wanted]  # a copy
    tied = 0
    for i in range(n):
        tied += found[i, 0] >= threshold
    kept = 0
    for i in range(n):
        if found[i, 0] > threshold or (tied <= wanted and found[i, 0] == threshold):
            found[kept] = found[i]
            kept += 1
    return kept


@njit(cache=True, nogil=True)
def blob_dots(image, smooth, second, wanted, room):
    """The ``"blobs"`` dots of `image`: the 3 × 3 maxima of its −LoG `response`
    (:func:`_log_row`, kernels `smooth` and `second`) in the interior, positive and
    above 1e-9 of its largest magnitude, each moved to the vertices of the parabolas
    through the response about it along its column and its row (:func:`_vertex`), for
    the `wanted` maxima of highest response (:func:`_strongest`), in one pass over the
    rows that keeps three rows of the response, not all of them.

    Returns the maxima ``(value, row, col)`` as the rows of an array, the dots first,
    and how many dots. The array starts with `room` rows and grows while the pass goes
    on (to an eighth more than the maxima so far would fill at their rate, at least a
    quarter more, at most the interior's pixels): every flat area of positive gray
    level is a plateau of tied maxima (ndimage's truncated kernels do not sum to 0, so
    its response is a small positive constant there).
    """
    rows, cols = image.shape
    lines = _log_lines(cols, smooth)
    response, spread = np.empty((3, cols)), np.empty((3, cols))
    flags = np.zeros(cols, dtype=np.bool_)
    found, most = np.empty((max(room, 1), 3)), max(rows - 2, 0) * max(cols - 2, 0)
    largest = 0.0
    n = 0
    for r in range(rows):
        _log_row(image, r, smooth, second, lines, response[r % 3])
        largest = _largest_magnitude(response[r % 3], largest)
        _spread(response[r % 3], spread[r % 3])
        if r < 2:
            continue
        above, at, below = response[(r - 2) % 3], response[(r - 1) % 3], response[r % 3]
        _row_maxima(at, spread[(r - 2) % 3], spread[(r - 1) % 3], spread[r % 3], flags)
        if n + cols > found.shape[0]:
            rate = n * (rows - 2) // (r - 1) + 2 * cols
            grown = np.empty((min(max(found.shape[0] * 5 // 4, rate + rate // 8), most), 3))
            grown[:n] = found[:n]
            found = grown
        for c in range(1, cols - 1):
            if flags[c]:
                found[n, 0] = at[c]
                found[n, 1] = r - 1 + _vertex(above[c], at[c], below[c])
                found[n, 2] = c + _vertex(at[c - 1], at[c], at[c + 1])
                n += 1
    floor = 1e-9 * largest
    above_floor = 0
    for i in range(n):
        if found[i, 0] > floor:
            found[above_floor] = found[i]
            above_floor += 1
    return found, _strongest(found, above_floor, wanted)


@njit(cache=True, nogil=True)
def window_totals(image, at, side, rows):
    """The sum over the cells `at` of the ``side × side`` windows of the count `image`
    whose corner they are: ``[k0, k1]`` counts ``image[at[i, 0] + k0, at[i, 1] + k1]``,
    for the first `rows` rows ``k0`` (the others 0).

    Summed in the image's dtype over 255 windows at a time (bytes, the fastest sum, hold
    255 single partners), then in int64. The rows are summed :func:`window_width`
    cells wide, whole vectors where a row's remainder would be added cell by cell: the
    image holds that many cells right of each corner."""
    width = window_width(side)
    totals = np.zeros((side, side), dtype=np.int64)
    part = np.zeros((side, width), dtype=image.dtype)
    for start in range(0, at.shape[0], 255):
        part[:] = 0
        for i in range(start, min(start + 255, at.shape[0])):
            r0, c0 = at[i, 0], at[i, 1]
            for k0 in range(rows):
                row = image[r0 + k0, c0:c0 + width]
                into = part[k0]
                for k1 in range(width):
                    into[k1] += row[k1]
        totals += part[:, :side]
    return totals


@njit(cache=True, nogil=True)
def window_width(side):
    """`side` rounded up to a multiple of 32 cells (whole vectors of bytes)."""
    return -(-side // 32) * 32


@njit(cache=True, nogil=True)
def _paired_within(points, grid, p0, p1, own, tol):
    """Whether the nearest of `points` below `tol` of (p0, p1), searched as by
    :func:`nearest_in_grid` on its `grid`, is another than ``points[own]``: 1 yes, 0
    no, −1 when ``points[own]`` ties with the nearest other (the k-d tree decides)."""
    low, shape, starts, order, size = grid
    rows, cols = shape[0], shape[1]
    bound = tol**2
    if not (np.isfinite(p0) and np.isfinite(p1)):
        return 0
    r_lo, r_hi, c_lo, c_hi = _cell_bounds(
        (p0 - tol - low[0]) / size, (p0 + tol - low[0]) / size,
        (p1 - tol - low[1]) / size, (p1 + tol - low[1]) / size, rows, cols)
    other = np.inf
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            cell = r * cols + c
            for j in range(starts[cell], starts[cell + 1]):
                k = order[j]
                if k == own:
                    continue
                d0 = p0 - points[k, 0]
                d1 = p1 - points[k, 1]
                squared = d0 * d0 + d1 * d1
                if squared < bound and squared < other:
                    other = squared
    if other == np.inf:
        return 0
    d0 = p0 - points[own, 0]
    d1 = p1 - points[own, 1]
    squared = d0 * d0 + d1 * d1
    if squared < other:
        return 0
    return -1 if squared == other else 1


@njit(cache=True, nogil=True, inline="always")
def _pixel_bounds(pixels, at, p0, p1, tol):
    """The pixels of the bool image `pixels` (its ``[0, 0]`` at ``(row, col)`` `at`) that
    can hold a point within `tol` of (p0, p1): within ``ceil(tol)`` whole pixels of
    ``floor(p)`` (:func:`_cell_bounds` of them)."""
    reach = np.ceil(tol)
    return _cell_bounds(
        np.floor(p0) - reach + 1.0 - at[0], np.floor(p0) + reach - at[0],
        np.floor(p1) - reach + 1.0 - at[1], np.floor(p1) + reach - at[1], pixels.shape[0],
        pixels.shape[1])


@njit(cache=True, nogil=True, inline="always")  # a call would count references to pixels
def _paired_on_pixels(points, pixels, at, p0, p1, own, tol):
    """:func:`_paired_within` for `points` on distinct whole pixels, looked up in the
    bool image `pixels` from ``(row, col)`` `at`: a point within `tol` of p lies
    within ``ceil(tol)`` whole pixels of ``floor(p)``, and a pixel's point is the one
    at its coordinates (the squared distances decide as there)."""
    if not (np.isfinite(p0) and np.isfinite(p1)):
        return 0
    bound = tol**2
    r_lo, r_hi, c_lo, c_hi = _pixel_bounds(pixels, at, p0, p1, tol)
    own0, own1 = points[own, 0], points[own, 1]
    other = np.inf
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            if not pixels[r, c]:
                continue
            x0, x1 = r + at[0], c + at[1]
            if x0 == own0 and x1 == own1:
                continue
            d0 = p0 - x0
            d1 = p1 - x1
            squared = d0 * d0 + d1 * d1
            if squared < bound and squared < other:
                other = squared
    if other == np.inf:
        return 0
    d0 = p0 - own0
    d1 = p1 - own1
    squared = d0 * d0 + d1 * d1
    if squared < other:
        return 0
    return -1 if squared == other else 1


#: Distance (px) beyond the tolerance out to which :func:`_nearest_on_pixels` reads the
#: pixels: a probe that moves less keeps its answer (the fits' next iterations move by
#: hundredths of a pixel), up to it and within :data:`COVERAGE_MARGIN`.
REUSE_REACH = 0.5


@njit(cache=True, nogil=True, inline="always")  # a call would count references to pixels
def _nearest_on_pixels(pixels, at, p0, p1, tol, reach):
    """:func:`_nearest_one` for points on distinct whole pixels, looked up in the bool
    image `pixels` from ``(row, col)`` `at` (as :func:`_paired_on_pixels`): whether
    one lies below `tol`, whether another ties with the nearest, its coordinates, and
    the squared distance (−1: none) that the probe may move and keep this answer, up
    to `reach` (0: none asked for).

    The answer holds while no pixel within ``tol + reach`` crosses `tol` and the
    nearest stays nearer than the next, all :data:`COVERAGE_MARGIN` clear."""
    found, even, x0, x1 = False, False, 0.0, 0.0
    if not (np.isfinite(p0) and np.isfinite(p1)):
        return found, even, x0, x1, -1.0
    bound = tol**2
    r_lo, r_hi, c_lo, c_hi = _pixel_bounds(pixels, at, p0, p1, tol + reach)
    # the nearest and the next (equal: a tie), the farthest within tol, the nearest beyond
    best, after, inner, outer = np.inf, np.inf, -1.0, np.inf
    for r in range(r_lo, r_hi + 1):
        for c in range(c_lo, c_hi + 1):
            if not pixels[r, c]:
                continue
            d0 = p0 - (r + at[0])
            d1 = p1 - (c + at[1])
            squared = d0 * d0 + d1 * d1
            if squared < bound:
                if squared < best:
                    after, best, x0, x1 = best, squared, r + at[0], c + at[1]
                else:
                    after = min(after, squared)
                inner = max(inner, squared)
            else:
                outer = min(outer, squared)
    found = best < np.inf
    even = found and after == best
    if even or reach == 0.0:
        return found, even, x0, x1, -1.0
    if found:
        reach = min(reach, tol - np.sqrt(inner))
        if after < np.inf:
            reach = min(reach, 0.5 * (np.sqrt(after) - np.sqrt(best)))
    if outer < np.inf:
        reach = min(reach, np.sqrt(outer) - tol)
    reach -= COVERAGE_MARGIN
    return found, even, x0, x1, reach * reach if reach > 0.0 else -1.0


@njit(cache=True, nogil=True)
def within_evidence(bases, selves, points, grid, pixels, at, q, matrix, tol, least, shifts,
                    scales, window, origin, low, high):
    """``rings.ring_evidence`` within one image: of the `bases` that the field about `q`
    (M = `matrix`) moves by at least `least`, how many have their nearest dot below
    `tol` of their prediction moved by each of `shifts` (the field's own first, at
    (0, 0)) and of their displacement scaled by each of `scales` another than
    themselves (``points[selves[i]]``), searched on the dots' `grid`
    (:func:`_paired_within`), or looked up in their `pixels` from `at` when they lie on
    whole pixels (:func:`_paired_on_pixels`; `pixels` empty else); the bases so moved;
    and the density sums of :func:`field_evidence` at their predictions. No counts
    (empty) where a base's own dot ties with the nearest other."""
    n = bases.shape[0]
    keep = np.empty(n, dtype=np.int64)
    predicted = np.empty((n, 2))
    moves = np.empty((n, 2))
    m = 0
    for i in range(n):
        x0, x1 = bases[i, 0] - q[0], bases[i, 1] - q[1]
        e0, e1 = _times(x0, x1, matrix, 0), _times(x0, x1, matrix, 1)
        if np.hypot(e0, e1) >= least:
            keep[m] = i
            moves[m, 0], moves[m, 1] = e0, e1
            predicted[m, 0], predicted[m, 1] = bases[i, 0] + e0, bases[i, 1] + e1
            m += 1
    predicted, moves, keep = predicted[:m], moves[:m], keep[:m]
    fields = shifts.shape[0]
    counts = np.zeros(fields + scales.shape[0], dtype=np.int64)
    sums = np.zeros(fields, dtype=np.int64)
    if m == 0:
        return counts, 0, sums
    for k in range(fields + scales.shape[0]):
        for t in range(m):
            if k < fields:
                p0, p1 = predicted[t, 0] + shifts[k, 0], predicted[t, 1] + shifts[k, 1]
            else:
                i, scale = keep[t], scales[k - fields]
                p0, p1 = bases[i, 0] + scale * moves[t, 0], bases[i, 1] + scale * moves[t, 1]
            if pixels.shape[0]:
                paired = _paired_on_pixels(points, pixels, at, p0, p1, selves[keep[t]], tol)
            else:
                paired = _paired_within(points, grid, p0, p1, selves[keep[t]], tol)
            if paired < 0:
                return np.zeros(0, dtype=np.int64), m, sums
            counts[k] += paired
    span = 1.0
    for r in range(2):
        least_r, most_r = predicted[:, r].min(), predicted[:, r].max()
        lo = int(np.floor(min(min(low[r], least_r), least_r + shifts[:, r].min()))) - 1
        hi = int(np.ceil(max(max(high[r], most_r), most_r + shifts[:, r].max()))) + 2
        span *= float(hi - lo)
    if span > 2.0**26:
        return counts, m, sums
    return counts, m, window_sums(window, origin, predicted, shifts)


@njit(cache=True, nogil=True)
def dot_cells(image):
    """``np.argwhere`` of the C-contiguous bool `image` (2-D): every pixel is written
    and the count moves on where it holds a dot (no branch on it: that is chance)."""
    rows, cols = image.shape
    flat = image.ravel()
    n = 0
    for i in range(flat.shape[0]):
        n += flat[i]
    cells = np.empty((n + 1, 2), dtype=np.int64)
    k = 0
    for r in range(rows):
        for c in range(cols):
            cells[k, 0], cells[k, 1] = r, c
            k += flat[r * cols + c]
    return cells[:n]


@njit(cache=True, nogil=True)
def window_offsets(image, cells, window, n_wc, n_win, offsets, d):
    """For each window w of `window` px (``n_wc`` a row, `n_win` in all) and each of the
    `offsets` o (whole pixels, each pair of dots once: o after (0, 0) in row-major order),
    the dots p of the bool `image` in w (`cells`, row-major) with a dot at p + o, in the
    cells ``(o_r + d, o_c + d)`` of a ``2d + 1`` square: the offset histogram of the dot
    pairs of ``hough.local_lines``, each counted at its first dot's window (int32: a
    window's pairs at one offset are at most its pixels)."""
    rows, cols = image.shape
    side = 2 * d + 1
    raw = np.zeros((n_win, side, side), dtype=np.int32)
    flat_raw = raw.ravel()
    flat_image = image.ravel()
    flat_offsets = offsets[:, 0] * cols + offsets[:, 1]
    into = (offsets[:, 0] + d) * side + offsets[:, 1] + d
    # The offsets as runs along a row (consecutive columns): each dot adds one run of
    # its image row to one run of its histogram row, a vector at a time.
    runs = np.zeros(offsets.shape[0] + 1, dtype=np.int64)
    n_runs = 0
    for k in range(1, offsets.shape[0] + 1):
        if k == offsets.shape[0] or offsets[k, 0] != offsets[k - 1, 0] or \
                offsets[k, 1] != offsets[k - 1, 1] + 1:
            n_runs += 1
            runs[n_runs] = k
    for i in range(cells.shape[0]):
        r0, c0 = cells[i, 0], cells[i, 1]
        base = ((r0 // window) * n_wc + c0 // window) * side * side
        at = r0 * cols + c0
        if r0 + d < rows and c0 - d >= 0 and c0 + d < cols:
            for u in range(n_runs):
                first, length = runs[u], runs[u + 1] - runs[u]
                source = flat_image[at + flat_offsets[first]:at + flat_offsets[first] + length]
                into_run = flat_raw[base + into[first]:base + into[first] + length]
                for j in range(length):
                    into_run[j] += source[j]
        else:
            for k in range(offsets.shape[0]):
                r, c = r0 + offsets[k, 0], c0 + offsets[k, 1]
                if r < rows and 0 <= c < cols:
                    flat_raw[base + into[k]] += flat_image[r * cols + c]
    return raw


@njit(cache=True, nogil=True)
def normal_samples(pos, nrm, h, w, half, batch):
    """The votes of ``hough.normal_votes`` before the smoothing: each line (at `pos`, in
    cells, with the unit normal `nrm`) adds 1 to the cell of an ``h × w`` grid that each
    of its samples falls in, one sample per row (or column) its normal crosses, taken
    at that row's centre, as many samples either side as the lines of its `batch`
    need to span ``2 half`` cells (the same floats as the arrays)."""
    acc = np.zeros(h * w + 1)
    n = pos.shape[0]
    width = max(h, w) + 2
    cells = np.empty(width, dtype=np.int64)
    for start in range(0, n, batch):
        stop = min(start + batch, n)
        step_min = np.inf
        for i in range(start, stop):
            major = 1 if abs(nrm[i, 1]) > abs(nrm[i, 0]) else 0
            step_min = min(step_min, 1.0 / abs(nrm[i, major]))
        n_samples = int(np.ceil(2 * half / step_min)) + 1
        j_lo, j_hi = -(n_samples // 2), n_samples - n_samples // 2
        for i in range(start, stop):
            major = 1 if abs(nrm[i, 1]) > abs(nrm[i, 0]) else 0
            along, u = nrm[i, major], pos[i, major]
            step = 1.0 / abs(along)
            t0 = (np.floor(u) + 0.5 - u) / along
            extent = h if major == 0 else w
            first = int(-np.floor(u) - 1 if along > 0 else np.floor(u) - extent)
            # the samples' cells first (a vector loop; beyond the grid: the spare cell
            # h × w), then their votes
            p0, p1, n0, n1 = pos[i, 0], pos[i, 1], nrm[i, 0], nrm[i, 1]
            j_first = max(first, j_lo)
            count = min(first + width, j_hi) - j_first
            for q in range(count):
                t = t0 + (j_first + q) * step
                r = np.floor(p0 + t * n0)
                c = np.floor(p1 + t * n1)
                inside = (r >= 0.0) & (r < h) & (c >= 0.0) & (c < w)
                cells[q] = int(r) * w + int(c) if inside else h * w
            for q in range(count):
                acc[cells[q]] += 1.0
    return acc[:h * w]


@njit(cache=True, nogil=True)
def intersect_normals(positions, tangents, starts, radius, iterations):
    """``hough._intersect_normals`` from each of `starts`: the Tukey-weighted
    least-squares point nearest to the normals of the lines (at `positions`, unit
    `tangents`) that pass within `radius` of the point, `iterations` times; and the
    mask of those lines at the last iteration. The sums in numpy's ``einsum`` order
    (over the lines, each line's terms of a right-hand side first added together),
    the determinant and the solve numpy's (LAPACK's)."""
    n = positions.shape[0]
    points = starts.copy()
    near = np.zeros((starts.shape[0], n), dtype=np.bool_)
    dist = np.empty(n)
    normal_matrix = np.empty((2, 2))
    rhs = np.empty(2)
    for k in range(starts.shape[0]):
        q0, q1 = starts[k, 0], starts[k, 1]
        for _ in range(iterations):
            count = 0
            for i in range(n):
                dist[i] = abs(tangents[i, 0] * (q0 - positions[i, 0])
                              + tangents[i, 1] * (q1 - positions[i, 1]))
                near[k, i] = dist[i] <= radius
                count += near[k, i]
            if count < 2:
                break
            a00, a01, a10, a11, r0, r1 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
            for i in range(n):
                if near[k, i]:
                    u = min(max(dist[i] / radius, 0.0), 1.0)
                    w = (1.0 - u * u) * (1.0 - u * u)
                    t0, t1, p0, p1 = tangents[i, 0], tangents[i, 1], positions[i, 0], \
                        positions[i, 1]
                    a00 += w * t0 * t0
                    a01 += w * t0 * t1
                    a10 += w * t1 * t0
                    a11 += w * t1 * t1
                    r0 += w * t0 * t0 * p0 + w * t0 * t1 * p1
                    r1 += w * t1 * t0 * p0 + w * t1 * t1 * p1
            normal_matrix[0, 0], normal_matrix[0, 1] = a00, a01
            normal_matrix[1, 0], normal_matrix[1, 1] = a10, a11
            if abs(np.linalg.det(normal_matrix)) < 1e-9 * max(1.0, a00 + a11) ** 2:
                break
            rhs[0], rhs[1] = r0, r1
            q0, q1 = np.linalg.solve(normal_matrix, rhs)
        points[k, 0], points[k, 1] = q0, q1
    return points, near


@njit(cache=True, nogil=True)
def _maximum_filter(image, half):
    """``scipy.ndimage.maximum_filter(image, size=2 half + 1, mode="nearest")``: along
    the rows, then along the columns (whole rows at a time), each by the maxima of
    blocks of ``2 half + 1`` samples of the line extended by its end values, running
    forward and backward (van Herk, Gil and Werman): the maximum of the window from
    i is the greater of the backward one at i and the forward one at its last sample."""
    rows, cols = image.shape
    size = 2 * half + 1
    across = np.empty((rows, cols))
    forward, backward = np.empty(cols + 2 * half), np.empty(cols + 2 * half)
    for r in range(rows):
        line = image[r]
        for start in range(0, cols + 2 * half, size):
            stop = min(start + size, cols + 2 * half)
            forward[start] = line[min(max(start - half, 0), cols - 1)]
            for i in range(start + 1, stop):
                forward[i] = max(forward[i - 1], line[min(max(i - half, 0), cols - 1)])
            backward[stop - 1] = line[min(max(stop - 1 - half, 0), cols - 1)]
            for i in range(stop - 2, start - 1, -1):
                backward[i] = max(backward[i + 1], line[min(max(i - half, 0), cols - 1)])
        for i in range(cols):
            across[r, i] = max(backward[i], forward[i + size - 1])
    forward, backward = np.empty((rows + 2 * half, cols)), np.empty((rows + 2 * half, cols))
    for start in range(0, rows + 2 * half, size):
        stop = min(start + size, rows + 2 * half)
        forward[start] = across[min(max(start - half, 0), rows - 1)]
        for i in range(start + 1, stop):
            line = across[min(max(i - half, 0), rows - 1)]
            for c in range(cols):
                forward[i, c] = max(forward[i - 1, c], line[c])
        backward[stop - 1] = across[min(max(stop - 1 - half, 0), rows - 1)]
        for i in range(stop - 2, start - 1, -1):
            line = across[min(max(i - half, 0), rows - 1)]
            for c in range(cols):
                backward[i, c] = max(backward[i + 1, c], line[c])
    out = np.empty((rows, cols))
    for r in range(rows):
        for c in range(cols):
            out[r, c] = max(backward[r, c], forward[r + size - 1, c])
    return out


@njit(cache=True, nogil=True)
def accumulator_peaks(image, floor, min_distance, num_peaks):
    """``skimage.feature.peak_local_max(image, min_distance, threshold_abs=floor,
    num_peaks=num_peaks, exclude_border=False)`` (``hough.accumulator_peaks``): the
    cells equal to the maximum of the ``2 min_distance + 1`` square about them (none
    when every cell of several is) and above `floor`, strongest first (ties in row-major order),
    each one closer than `min_distance` (Chebyshev) to a stronger one left out when
    `min_distance` exceeds 1, at most `num_peaks` of them."""
    rows, cols = image.shape
    top = _maximum_filter(image, min_distance)
    local = np.zeros((rows, cols), dtype=np.bool_)
    trivial = True
    count = 0
    for r in range(rows):
        for c in range(cols):
            if image[r, c] == top[r, c]:
                if image[r, c] > floor:
                    local[r, c] = True
                    count += 1
            else:
                trivial = False
    if trivial and rows * cols > 1:  # a single cell is a peak if above the floor
        return np.zeros((0, 2), dtype=np.int64)
    cells = np.empty((count, 2), dtype=np.int64)
    values = np.empty(count)
    k = 0
    for r in range(rows):
        for c in range(cols):
            if local[r, c]:
                cells[k, 0], cells[k, 1], values[k] = r, c, image[r, c]
                k += 1
    order = np.argsort(-values, kind="mergesort")
    chosen = np.empty((min(count, num_peaks), 2), dtype=np.int64)
    n = 0
    for k in order:
        if n == chosen.shape[0]:
            break
        r, c = cells[k, 0], cells[k, 1]
        spaced = True
        if min_distance > 1:
            for j in range(n):
                if max(abs(r - chosen[j, 0]), abs(c - chosen[j, 1])) < min_distance:
                    spaced = False
                    break
        if spaced:
            chosen[n, 0], chosen[n, 1] = r, c
            n += 1
    return chosen[:n]


@njit(cache=True, nogil=True)
def window_peaks(raw, weights, outside):
    """The peak of each window's offset histogram in ``hough.local_lines``: `raw`
    ``(windows, side, side)`` pair counts, each with its point reflection added (o
    and −o alike), blurred along both offset axes by the 3-tap `weights` as
    ``scipy.ndimage.gaussian_filter(..., mode="constant")`` rounds it (the centre
    tap times the cell, plus the outer tap times the sum of its neighbours), cells
    `outside` the lengths zeroed (point-symmetric); the first greatest cell ``(row,
    col)`` of each window and, of the counts in the 3 × 3 cells around it, their sum
    and their sums weighted by the row and column offset (−1, 0, 1).

    The blurred counts are point-symmetric to the last bit (each sum has the same two
    terms as its mirror's), so the first greatest cell lies in the first half of the
    cells, up to the centre: only those are blurred and searched."""
    n_win, side = raw.shape[0], raw.shape[1]
    half = side // 2
    centre, outer = weights[1], weights[0]
    peak_r = np.zeros(n_win, dtype=np.int64)
    peak_c = np.zeros(n_win, dtype=np.int64)
    totals = np.zeros((n_win, 3))
    counts = np.empty((side, side))
    across = np.empty((side, side))
    for w in range(n_win):
        for i in range(side):
            for j in range(side):
                counts[i, j] = float(raw[w, i, j]) + float(raw[w, side - 1 - i, side - 1 - j])
        for i in range(half + 1):
            for j in range(side):
                before = counts[i - 1, j] if i > 0 else 0.0
                after = counts[i + 1, j] if i + 1 < side else 0.0
                across[i, j] = counts[i, j] * centre + (before + after) * outer
        best, at = -np.inf, 0
        for i in range(half + 1):
            for j in range(side if i < half else half + 1):
                before = across[i, j - 1] if j > 0 else 0.0
                after = across[i, j + 1] if j + 1 < side else 0.0
                value = 0.0 if outside[i, j] else across[i, j] * centre + (before + after) * outer
                if value > best:
                    best, at = value, i * side + j
        r, c = at // side, at % side
        peak_r[w], peak_c[w] = r, c
        for dr in range(-1, 2):
            for dc in range(-1, 2):
                if 0 <= r + dr < side and 0 <= c + dc < side:
                    value = counts[r + dr, c + dc]
                    totals[w, 0] += value
                    totals[w, 1] += value * dr
                    totals[w, 2] += value * dc
    return peak_r, peak_c, totals


@njit(cache=True, nogil=True)
def _box_counts(points, half):
    """``rings._window_counts`` of `points`: their count at each rounded pixel summed over
    the ``2 half + 1`` square around each cell (0 beyond), over their extent with an
    empty border of ``half + 1`` cells, as uint16, and the cell ``(row, col)`` of
    ``[0, 0]``; an empty image where a sum could exceed uint16 (``cv2.boxFilter`` then
    sums in float32)."""
    n = points.shape[0]
    cells = np.empty((n, 2), dtype=np.int64)
    for k in range(n):
        cells[k, 0], cells[k, 1] = int(np.rint(points[k, 0])), int(np.rint(points[k, 1]))
    o0, o1 = cells[:, 0].min() - half - 1, cells[:, 1].min() - half - 1
    rows, cols = cells[:, 0].max() - o0 + half + 2, cells[:, 1].max() - o1 + half + 2
    origin = np.array([o0, o1])
    count = np.zeros((rows, cols), dtype=np.uint16)
    most, side = 0, 2 * half + 1
    for k in range(n):
        r, c = cells[k, 0] - o0, cells[k, 1] - o1
        if count[r, c] < 65535:
            count[r, c] += 1
        most = max(most, int(count[r, c]))
    if most * side * side >= 2**16:
        return np.zeros((0, 0), dtype=np.uint16), origin
    # Running sums along the rows, then down the columns: whole integers, as exact.
    across = np.zeros((rows, cols), dtype=np.uint16)
    for r in range(rows):
        total = 0
        for c in range(min(half, cols)):
            total += count[r, c]
        for c in range(cols):
            if c + half < cols:
                total += count[r, c + half]
            if c - half - 1 >= 0:
                total -= count[r, c - half - 1]
            across[r, c] = total
    window = np.zeros((rows, cols), dtype=np.uint16)
    total_row = np.zeros(cols, dtype=np.int64)
    for r in range(min(half, rows)):
        total_row += across[r]
    for r in range(rows):
        if r + half < rows:
            total_row += across[r + half]
        if r - half - 1 >= 0:
            total_row -= across[r - half - 1]
        window[r] = total_row
    return window, origin


@njit(cache=True, nogil=True)
def known_apart_fit(bases, unrotated, rotation, center, start, matrix, matrix_inverse, radii,
                    tols, grid_cell, grid_most, offsets, shifts, half):
    """``rings.fit_rotation_field`` (M = `matrix` known, from `start`) on the pairing that
    ``rings.known_apart(bases, unrotated, angle, center)`` makes of sub-pixel dots
    (`bases` subsampled already, A = `rotation`), with its evidence, in one call: the
    partners rotated, their grid (cells of `grid_cell`), the fit of
    :func:`rotation_fits` over the iterations of `radii` and `tols` and, for a fitted
    field, :func:`field_evidence` with the partners' window counts (:func:`_box_counts`,
    ``2 half + 1`` cells), all as the pairing computes them, every search made (no
    :func:`coverage`).

    Returns whether it decided, the fitted point, its inliers (0: failed), and the
    field's counts and density sums (empty when failed). It does not decide (False)
    where the pairing would take another way: dots on whole pixels (its lattice), a grid
    of more than `grid_most` cells (the k-d tree), two partners at exactly one distance
    (the tree's order), window sums beyond uint16."""
    none = np.zeros(0, dtype=np.int64)
    n, k = bases.shape[0], unrotated.shape[0]
    if n == 0 or k == 0:
        return False, start.copy(), 0, none, none
    whole = True
    for i in range(k):
        for r in range(2):
            x = unrotated[i, r]
            whole = whole and np.floor(x) == x and not np.isinf(x)
    for i in range(n):
        for r in range(2):
            x = bases[i, r]
            whole = whole and np.floor(x) == x and not np.isinf(x)
    if whole:
        return False, start.copy(), 0, none, none
    partners = np.empty((k, 2))
    for i in range(k):
        x0, x1 = unrotated[i, 0] - center[0], unrotated[i, 1] - center[1]
        partners[i, 0] = _times(x0, x1, rotation, 0) + center[0]
        partners[i, 1] = _times(x0, x1, rotation, 1) + center[1]
    low = np.array([partners[:, 0].min(), partners[:, 1].min()])
    high = np.array([partners[:, 0].max(), partners[:, 1].max()])
    # as DotPairing.on_grid: a NaN extent (a NaN or infinite partner) is not on the grid
    if not (np.floor((high[0] - low[0]) / grid_cell) + 1.0) * \
            (np.floor((high[1] - low[1]) / grid_cell) + 1.0) <= grid_most:
        return False, start.copy(), 0, none, none
    # DotPairing.grid: a stable sort of the partners by flat cell (a counting sort)
    cells = np.empty((k, 2), dtype=np.int64)
    shape = np.zeros(2, dtype=np.int64)
    for i in range(k):
        for r in range(2):
            cells[i, r] = int(np.floor((partners[i, r] - low[r]) / grid_cell))
            shape[r] = max(shape[r], cells[i, r] + 1)
    flat = cells[:, 0] * shape[1] + cells[:, 1]
    starts = np.zeros(shape[0] * shape[1] + 1, dtype=np.int32)
    for i in range(k):
        starts[flat[i] + 1] += 1
    for j in range(shape[0] * shape[1]):
        starts[j + 1] += starts[j]
    filled = starts[:-1].copy()
    order = np.empty(k, dtype=np.int64)
    for i in range(k):
        order[filled[flat[i]]] = i
        filled[flat[i]] += 1
    grid = (low, shape, starts, order, grid_cell)
    # No coverage: made for one fit and one evidence it costs more than the searches it
    # saves (it decides only where a search would find the same).
    tol, cover_cells, cover_low, cover_size = tols[-1], np.zeros((1, 1), dtype=np.uint8), \
        np.zeros(2), 0.0
    q, inliers, state, _, _ = rotation_fits(
        False, np.zeros((1, 1), dtype=np.bool_), np.zeros(2), np.zeros((0, 2), dtype=np.int64),
        bases, partners, np.zeros(0, dtype=np.int64), grid,
        (cover_cells, cover_low, cover_size, tol), np.zeros((0, 0), dtype=np.bool_),
        np.zeros(2), np.eye(2), np.zeros(2), np.eye(2), start.reshape(1, 2).copy(),
        np.zeros(1, dtype=np.int64), matrix, matrix_inverse, radii, tols,
        np.zeros(1, dtype=np.int64), none, np.zeros((1, 2), dtype=np.int64))
    if state[0] >= 2:
        return False, start.copy(), 0, none, none
    if state[0] == 1:
        return True, q[0], 0, none, none
    window, origin = _box_counts(partners, half)
    if window.shape[0] == 0:
        return False, start.copy(), 0, none, none
    counts, sums = field_evidence(
        False, np.zeros((1, 1), dtype=np.bool_), np.zeros((0, 2), dtype=np.int64), bases,
        partners, grid, (cover_cells, cover_low, cover_size), np.zeros(2), np.eye(2), q[0],
        matrix, tol, offsets, shifts, window, origin.astype(np.float64), low, high)
    return True, q[0], inliers[0], counts, sums


# ---------------------------------------------------------------------------------------
# The fixed costs of a small measurement (a 48-px tile): steps that numpy or scipy make
# in several calls whose set-up costs more than their work, made in one.
# ---------------------------------------------------------------------------------------


@njit(cache=True, nogil=True)
def _uniform3(values, out, axis):
    """``scipy.ndimage.uniform_filter1d(values, 3, axis, out, mode="constant")`` of a
    float64 image, in scipy's order of operations (a running sum, each step adding
    the difference of the sample entering and the one leaving, divided by 3 on
    output): the same floats."""
    rows, cols = values.shape
    lines, length = (cols, rows) if axis == 0 else (rows, cols)
    line = np.zeros(length + 2)
    for k in range(lines):
        for ll in range(length):
            line[ll + 1] = values[ll, k] if axis == 0 else values[k, ll]
        tmp = 0.0
        for ll in range(3):
            tmp += line[ll]
        first = tmp / 3
        if axis == 0:
            out[0, k] = first
        else:
            out[k, 0] = first
        for ll in range(1, length):
            tmp += line[ll + 2] - line[ll - 1]
            if axis == 0:
                out[ll, k] = tmp / 3
            else:
                out[k, ll] = tmp / 3


@njit(cache=True, nogil=True)
def vote_box(cells):
    """``scipy.ndimage.uniform_filter(cells.astype(np.float64), 3, mode="constant") *
    9.0`` of an integer offset histogram (``rings.offset_votes``' 3 × 3 sums): the
    same floats, bit for bit, without scipy's per-call set-up."""
    values = cells.astype(np.float64)
    across = np.empty_like(values)
    _uniform3(values, across, 0)
    out = np.empty_like(values)
    _uniform3(across, out, 1)
    return out * 9.0


@njit(cache=True, nogil=True)
def fields_evidence(on_lattice, image, cells, bases, partners, grid, cover, center, inverse, qs,
                    matrix, tol, offsets, shifts, window, origin, low, high):
    """:func:`field_evidence` of the field about each of the fixed points `qs` (one M):
    whether it counted (False where it gives no counts), and its counts and density
    sums as rows (zeros where it did not count)."""
    fields = shifts.shape[0] + 1
    decided = np.zeros(qs.shape[0], dtype=np.bool_)
    counts = np.zeros((qs.shape[0], fields), dtype=np.int64)
    sums = np.zeros((qs.shape[0], fields), dtype=np.int64)
    for j in range(qs.shape[0]):
        count, total = field_evidence(on_lattice, image, cells, bases, partners, grid, cover,
                                      center, inverse, qs[j], matrix, tol, offsets, shifts,
                                      window, origin, low, high)
        if count.shape[0]:
            decided[j] = True
            counts[j], sums[j] = count, total
    return decided, counts, sums


@njit(cache=True, nogil=True)
def known_apart_fits(bases, base_ends, unrotated, unrotated_ends, rotation, center, start,
                     matrix, matrix_inverse, radii, tols, grid_cell, grid_most, offsets, shifts,
                     half):
    """:func:`known_apart_fit` of each of several dot sets (the scales of one view pair,
    from one `start`): set j's bases are ``bases[base_ends[j]:base_ends[j + 1]]``, its
    partners (before the rotation) ``unrotated[unrotated_ends[j]:unrotated_ends[j + 1]]``.
    Returns each one's decision, fitted point, inliers, counts and density sums as rows
    (zeros where it did not decide or failed)."""
    sets, fields = base_ends.shape[0] - 1, shifts.shape[0] + 1
    decided = np.zeros(sets, dtype=np.bool_)
    points = np.zeros((sets, 2))
    inliers = np.zeros(sets, dtype=np.int64)
    counts = np.zeros((sets, fields), dtype=np.int64)
    sums = np.zeros((sets, fields), dtype=np.int64)
    for j in range(sets):
        done, q, count, field_counts, field_sums = known_apart_fit(
            bases[base_ends[j]:base_ends[j + 1]],
            unrotated[unrotated_ends[j]:unrotated_ends[j + 1]], rotation, center, start,
            matrix, matrix_inverse, radii, tols, grid_cell, grid_most, offsets, shifts, half)
        decided[j], points[j], inliers[j] = done, q, count
        if field_counts.shape[0]:
            counts[j], sums[j] = field_counts, field_sums
    return decided, points, inliers, counts, sums


@njit(cache=True, nogil=True)
def partner_grid(partners, size):
    """``rings.DotPairing.grid`` of finite `partners` (at least one) in cells of `size`
    px: their least ``(row, col)``, the grid's shape, the prefix counts of its flat cells
    (int32) and the partners in a stable order by cell (a counting sort: the order of
    numpy's stable argsort)."""
    k = partners.shape[0]
    low = np.array([partners[:, 0].min(), partners[:, 1].min()])
    cells = np.empty((k, 2), dtype=np.int64)
    shape = np.zeros(2, dtype=np.int64)
    for i in range(k):
        for r in range(2):
            cells[i, r] = int(np.floor((partners[i, r] - low[r]) / size))
            shape[r] = max(shape[r], cells[i, r] + 1)
    starts = np.zeros(shape[0] * shape[1] + 1, dtype=np.int32)
    for i in range(k):
        starts[cells[i, 0] * shape[1] + cells[i, 1] + 1] += 1
    for j in range(shape[0] * shape[1]):
        starts[j + 1] += starts[j]
    filled = starts[:-1].copy()
    order = np.empty(k, dtype=np.int64)
    for i in range(k):
        flat = cells[i, 0] * shape[1] + cells[i, 1]
        order[filled[flat]] = i
        filled[flat] += 1
    return low, shape, starts, order


@njit(cache=True, nogil=True)
def rival_offsets(counts, background, reach, best0, best1, apart, most):
    """``rings.rival_peaks``: the offsets (cell − `reach`) of the :func:`vote_peaks` of
    `counts` at least `apart` px from ``(best0, best1)`` (by ``np.hypot``), the `most`
    strongest, strongest first (the first of equal ones first, as a stable sort)."""
    cells = vote_peaks(counts, background)
    far = np.empty(cells.shape[0], dtype=np.int64)
    m = 0
    for i in range(cells.shape[0]):
        if np.hypot(cells[i, 0] - reach - best0, cells[i, 1] - reach - best1) >= apart:
            far[m] = i
            m += 1
    chosen = min(most, m)
    out = np.empty((chosen, 2))
    taken = np.zeros(m, dtype=np.bool_)
    for t in range(chosen):
        pick, strongest = -1, 0.0
        for i in range(m):
            value = counts[cells[far[i], 0], cells[far[i], 1]]
            if not taken[i] and (pick < 0 or value > strongest):
                pick, strongest = i, value
        taken[pick] = True
        out[t, 0] = cells[far[pick], 0] - reach
        out[t, 1] = cells[far[pick], 1] - reach
    return out
