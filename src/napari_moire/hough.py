"""Stage 3a: find the centres of circular Moiré rings with a two-stage Hough transform.

The paper's algorithm (``estimator="paper"``), in reading order:

1. **Line Hough per window** (:func:`window_hough_lines`, the transform, then
   :func:`dominant_lines`, its peaks). The dots of each `window` × `window`
   window vote in a standard (ρ, θ) line Hough transform at `angle_step`
   degrees; the strongest line is the window's local line, tangent to the rings.
2. **Normal voting** (:func:`normal_votes`, the transform). Each local line
   votes along its normal into an accumulator, smoothed with a `smoothing` ×
   `smoothing` box and scaled so that a value counts lines: the normals of
   concentric rings all cross at their centre.
3. **Peaks** (:func:`accumulator_peaks`, its peaks): of at least `threshold`
   lines; the centre is the peak cell, or (``"subpixel-peak"``) the centroid
   around it (:func:`subpixel_peak`).

The improvement (``estimator="moire"``, the default) changes the local stage
and adds a fit:

1. **Dot-pair offsets per window** (:func:`local_lines`). Every pair of dots at
   most `max_displacement` apart is binned by its window and its offset; the
   strongest offset is the window's dipole, whose direction and length (θ·r)
   both carry the ring geometry. This is *not* the paper's local stage.
2. Normal voting and peaks as above.
3. **Refinement** (stage 3b, :mod:`napari_moire.rings`). The supporting normals
   are intersected by robust least squares, then the centre is fitted to the
   dots themselves: a rotation about q* moves a dot at p by M(p − q*) with
   M = A − I, so every dot whose predicted partner p + M(p − q*) is present
   (within 1–1.5 px) is a vote, and q* (and M, when the rotation is unknown)
   follow from a linear least-squares fit over those pairs
   (:func:`~napari_moire.rings.fit_rotation_field`), iterated from near the peak
   outwards until the inliers no longer change. This pair-level fit is what
   makes the centre sub-pixel; :class:`~napari_moire.rings.RingEvidence` decides
   whether the rings are real.

:func:`find_ring_centers` runs the whole of it; each step is public on its own.

References
----------
.. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
   KOMMIT 2002, §3.2.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from ._compiled import kernels
from ._validate import (
    MAX_WORK_CELLS,
    as_dot_image,
    check_angle,
    check_bin_size,
    check_flag,
    check_int,
    check_positive,
    check_sparse,
    check_work_size,
    slice_by_slice,
)
from .geometry import disparity_from_fixed_point, rotation_matrix
from .rings import (
    FIT_BASES,
    TOLERANCE_BETWEEN,
    DotPairing,
    RingEvidence,
    every_nth,
    fit_rotation_field,
    has_partner,
    quick_fits,
)
from .superimpose import Moire, dot_cells

__all__ = [
    "RingCenters",
    "LocalLines",
    "WindowHough",
    "find_ring_centers",
    "window_hough_lines",
    "dominant_lines",
    "local_lines",
    "normal_votes",
    "accumulator_peaks",
    "subpixel_peak",
    "default_threshold",
    "ESTIMATORS",
    "THRESHOLDS",
]

# --- constants ------------------------------------------------------------------------------

#: The ladder of centre estimators, from the paper's to the most informed
#: (see :func:`find_ring_centers` Notes).
ESTIMATORS = ("paper", "subpixel-peak", "moire", "pairs")
#: The estimators that read the centre off the line-Hough accumulator.
PEAK_ESTIMATORS = ("paper", "subpixel-peak")
#: The estimators that see only the superimposed image (all but ``"pairs"``).
IMAGE_ESTIMATORS = ("paper", "subpixel-peak", "moire")
#: The default Hough threshold (lines crossing at a centre) of each image estimator,
#: for :func:`find_ring_centers` and :func:`~napari_moire.measure_disparity` alike:
#: the paper's 25 where the peak is the decision; 5 for ``"moire"``, where it only
#: gates candidates that the dots then confirm (25 misses centres near the border).
THRESHOLDS = {"paper": 25.0, "subpixel-peak": 25.0, "moire": 5.0}

#: Gaussian blur (px) of each window's offset histogram before its peak is taken:
#: true pairs spread over neighbouring offsets (rounding, the field's variation).
PEAK_SIGMA = 0.7

#: Dots used (a regular subsample) to screen accumulator peaks.
SCREEN_BASES = 3000

#: Start points (px from the peak, along the normals' common direction) of the quick
#: fits for a later ring system, tried for the `SEARCHED_PEAKS` strongest peaks when
#: the rotation is known. Its normals come from a region off to one side of its
#: centre, nearly parallel, so their crossing is poorly placed along them: 23 px off
#: for a 5-px top shift in the paper's Fig. 5 set-up. A fit converges from about ten
#: pixels away at 5°, hence the 8-px steps.
ALONG_NORMALS = np.arange(-40.0, 41.0, 8.0)
SEARCHED_PEAKS = 3


# --- results --------------------------------------------------------------------------------


@dataclass(frozen=True)
class LocalLines:
    """Dominant local lines, one per window that has one (stage 1).

    Attributes
    ----------
    positions : ndarray (K, 2)
        ``(row, col)`` of each line: the centre of its window.
    displacements : ndarray (K, 2)
        Sub-pixel mean dot-pair offset ``(row, col)`` along the line (its sign is
        arbitrary: a superimposed image does not say which dot came first).
    directions : ndarray (K, 2)
        Unit tangent ``(row, col)``, quantised to the line-Hough resolution.
    counts : ndarray (K,)
        Dot pairs that support the line.
    """

    positions: np.ndarray
    displacements: np.ndarray
    directions: np.ndarray
    counts: np.ndarray

    def __len__(self) -> int:
        return len(self.counts)


def _empty_lines() -> LocalLines:
    z = np.zeros((0, 2))
    return LocalLines(z, z.copy(), z.copy(), np.zeros(0, dtype=np.int64))


@dataclass(frozen=True)
class WindowHough:
    """Straight-line Hough accumulators, one per window (the paper's local stage).

    Attributes
    ----------
    accumulators : ndarray (windows, distances, angles) of int
        Votes of each window's dots; ``accumulators[k, i, j]`` counts the dots of
        window k on the line ``x cos(angles[j]) + y sin(angles[j]) = distances[i]``
        (x = col, y = row, relative to the window's top-left pixel).
    angles : ndarray of float
        Line-normal angles, radians, in ``[-pi/2, pi/2)``, as :func:`skimage.transform.hough_line`.
    distances : ndarray of float
        Signed distances ρ, px (1-px bins, ``-offset .. offset`` with
        ``offset = ceil(window * sqrt(2))``, as :func:`skimage.transform.hough_line`
        for a `window` × `window` image).
    window : int
        Window side, px.
    grid : (rows, cols)
        Windows per column and per row of the image; window k has its top-left
        pixel at ``(k // cols, k % cols) * window``.
    """

    accumulators: np.ndarray
    angles: np.ndarray
    distances: np.ndarray
    window: int
    grid: tuple


def _item(values, k: int) -> float:
    """``values[k]`` as a float, NaN when the array is shorter (not computed)."""
    return float(values[k]) if k < len(values) else float("nan")


@dataclass(frozen=True)
class RingCenters:
    """Ring centres found by :func:`find_ring_centers`, strongest first.

    Attributes
    ----------
    centers : ndarray (N, 2)
        Sub-pixel ``(row, col)`` of each centre, in pixels of the input image
        (may lie outside it). Empty (0, 2) when no rings were found.
    scores : ndarray (N,)
        Local lines whose normals cross at each centre (the smoothed accumulator
        at the peak); the paper declares rings at >= 25.
    accumulator : ndarray
        The smoothed normal-vote accumulator, in lines; it covers the image and
        a margin m around it, with cells of ``accumulator_scale`` pixels.
    accumulator_origin : tuple of float
        ``(row, col)`` image position of the centre of cell ``[0, 0]``;
        cell ``[i, j]`` is at ``origin + (i, j) * accumulator_scale``. Use them as
        the ``translate`` and ``scale`` of a napari image layer to overlay it.
    accumulator_scale : float
        Cell side in image pixels (1 for images up to 256 px).
    support : ndarray (N,)
        Dots whose rotated partner was found for each refined centre (0 when the
        centre was not refined). With ``refine=True`` the centres are ordered by it.
    chance : ndarray (N,)
        How many partners are found by chance: the mean count when the fitted
        rotation field is moved a few pixels aside (same dots, same local density).
    rotations : ndarray (N,)
        Magnitude of the rotation (degrees) fitted for each centre, or the given
        `angle`; NaN when not refined.
    lines : LocalLines
        The local lines of stage 1.
    reason : str
        Why nothing was found, when `centers` is empty; else ``""``.
    significance : ndarray (N,)
        ``(support − chance) / spread`` in standard deviations of the chance count;
        a refined centre is reported only when it passes the acceptance rule of
        :class:`~napari_moire.rings.RingEvidence` (NaN-free; 0 when not refined).
    confidence : ndarray (N,)
        Fraction of the dots not paired by chance that each centre's rotation
        explains (:attr:`~napari_moire.rings.RingEvidence.confidence`).
    estimator : str
        The centre estimator that ran (see :func:`find_ring_centers`).
    angle : float or None
        The rotation that made the image, when the search was given a
        :class:`~napari_moire.superimpose.Moire` without a shift; else None.
    rotation_center : ndarray (2,) or None
        Its rotation centre ``(row, col)``, likewise.
    """

    centers: np.ndarray
    scores: np.ndarray
    accumulator: np.ndarray
    accumulator_origin: tuple
    accumulator_scale: float
    support: np.ndarray
    chance: np.ndarray
    rotations: np.ndarray
    lines: LocalLines = field(repr=False)
    reason: str = ""
    significance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    confidence: np.ndarray = field(default_factory=lambda: np.zeros(0))
    estimator: str = "moire"
    angle: float | None = None
    rotation_center: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.centers)

    @property
    def found(self) -> bool:
        """True when at least one ring centre was found."""
        return len(self.centers) > 0

    def to_records(self, angle=None, rotation_center=None) -> list[dict]:
        """Table rows, one per centre, strongest first (none when nothing was found).

        The one serializer of a detection, shared by the CLI (JSON), the widgets'
        tables and their CSV export. Keys: ``rank``, ``center_row``, ``center_col``,
        with `angle` and `rotation_center` (the superimposition that made the image,
        unshifted; default the recorded ones) the ``disparity`` and ``vertical``
        disparity (px) each centre implies, then ``score`` (lines), ``support``,
        ``chance`` (dot pairs), ``significance``, ``confidence``, ``rotation``
        (degrees) and ``estimator``.
        """
        angle = self.angle if angle is None else angle
        rotation_center = self.rotation_center if rotation_center is None else rotation_center
        rows = []
        for k, q in enumerate(np.asarray(self.centers, dtype=np.float64).reshape(-1, 2)):
            row = {"rank": k + 1, "center_row": float(q[0]), "center_col": float(q[1])}
            if angle is not None and rotation_center is not None:
                vector = disparity_from_fixed_point(q, angle, rotation_center)
                row.update(disparity=float(vector[1]), vertical=float(vector[0]))
            row.update({
                "score": float(self.scores[k]), "support": int(self.support[k]),
                "chance": float(self.chance[k]),
                "significance": _item(self.significance, k),
                "confidence": _item(self.confidence, k),
                "rotation": float(self.rotations[k]), "estimator": self.estimator,
            })
            rows.append(row)
        return rows


# --- stage 1, the paper's: a line Hough transform per window, and its strongest lines --------


def window_hough_lines(points, shape, window: int = 16, angle_step: float = 5.0) -> WindowHough:
    """The standard line Hough transform of the dots of every `window` × `window` window.

    Each dot at window-relative ``(y, x)`` votes once per angle θ, for the line of
    normal angle θ at distance ``ρ = round(x cos θ + y sin θ)``; this is
    :func:`skimage.transform.hough_line` of each window's dot image, computed for
    all windows at once.

    Parameters
    ----------
    points : ndarray (N, 2)
        ``(row, col)`` of the dots (rounded to pixels).
    shape : (rows, cols)
        Image shape, which sets the window grid (edge windows may be partial).
    window : int, optional
        Window side, px (paper: 16).
    angle_step : float, optional
        Angular resolution, degrees (paper: 5).

    Returns
    -------
    WindowHough

    Notes
    -----
    A circular Moiré (Glass) pattern is locally a field of dot pairs (dipoles)
    parallel to the ring tangent. Projected along that direction the two dots of
    a pair fall into the same ρ bin, so the tangent direction is where the
    window's Hough accumulator tends to peak (paper §3.2).

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.2.
    .. [2] P. V. C. Hough, "Method and means for recognizing complex patterns",
       U.S. Patent 3,069,654, 1962.

    Examples
    --------
    >>> hough = window_hough_lines(np.array([[0, 0], [0, 5], [0, 9]]), (16, 16))
    >>> hough.accumulators.shape, int(hough.accumulators.max())  # three dots on row 0
    ((1, 47, 36), 3)
    """
    g = np.rint(np.asarray(points, dtype=np.float64)).astype(np.int64).reshape(-1, 2)
    grid = (-(-int(shape[0]) // window), -(-int(shape[1]) // window))
    angles = np.deg2rad(np.arange(-90.0, 90.0, angle_step))
    offset = int(np.ceil(window * np.sqrt(2.0)))
    distances = np.arange(-offset, offset + 1, dtype=np.float64)
    n_rho, n_theta = len(distances), len(angles)
    window_of = (g[:, 0] // window) * grid[1] + g[:, 1] // window
    y, x = g[:, 0] % window, g[:, 1] % window
    rho = x[:, None] * np.cos(angles) + y[:, None] * np.sin(angles)
    rho = (np.sign(rho) * np.floor(np.abs(rho) + 0.5)).astype(np.int64)  # C round(), as skimage
    cell = (window_of[:, None] * n_rho + rho + offset) * n_theta + np.arange(n_theta)
    acc = np.bincount(cell.ravel(), minlength=grid[0] * grid[1] * n_rho * n_theta)
    return WindowHough(acc.reshape(-1, n_rho, n_theta), angles, distances, window, grid)


def dominant_lines(hough: WindowHough, shape, min_count: int = 2) -> LocalLines:
    """The strongest line of each window's Hough accumulator (the paper's local line).

    Parameters
    ----------
    hough : WindowHough
        From :func:`window_hough_lines`.
    shape : (rows, cols)
        Image shape (for the centres of partial edge windows).
    min_count : int, optional
        Dots a line needs to count (2: any two dots make a line).

    Returns
    -------
    LocalLines
        One line per window that has one, at the window's centre: the normal
        of the line through the window centre is the normal of the line itself
        (they are parallel and meet on the line), so that is where it votes.
        ``displacements`` are NaN (a line has no dot-pair offset); ``counts``
        are the dots on the line.

    Notes
    -----
    The strongest line is the first maximum of the accumulator in
    :func:`skimage.transform.hough_line`'s ``(distance, angle)`` order, i.e.
    ``np.unravel_index(np.argmax(h), h.shape)``: ties (frequent, since a
    window of 16 × 16 px at 5 % density holds two dozen dots) go to the smaller
    distance, then the smaller angle. The paper does not say how it breaks
    them.

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.2.

    Examples
    --------
    >>> hough = window_hough_lines(np.array([[0, 0], [0, 5], [0, 9]]), (16, 16))
    >>> lines = dominant_lines(hough, (16, 16))  # the three dots on row 0: along the row
    >>> lines.positions, np.abs(lines.directions).round(6), lines.counts
    (array([[7.5, 7.5]]), array([[0., 1.]]), array([3]))
    """
    n_win = hough.accumulators.shape[0]
    flat = hough.accumulators.reshape(n_win, -1)
    best = flat.argmax(axis=1)
    counts = flat[np.arange(n_win), best]
    keep = np.flatnonzero(counts >= min_count)
    theta = hough.angles[best[keep] % len(hough.angles)]
    top = np.stack([keep // hough.grid[1], keep % hough.grid[1]], axis=1) * hough.window
    bottom = np.minimum(top + hough.window, np.asarray(shape[:2]))
    # The line x cos θ + y sin θ = ρ runs along (row, col) = (cos θ, −sin θ).
    directions = np.stack([np.cos(theta), -np.sin(theta)], axis=1)
    return LocalLines((top + bottom - 1) / 2.0, np.full_like(directions, np.nan), directions,
                      counts[keep].astype(np.int64))


# --- stage 1, the improvement: the strongest dot-pair offset per window ----------------------


def local_lines(
    points: np.ndarray,
    shape,
    window: int = 16,
    angle_step: float = 5.0,
    max_displacement: int = 12,
    min_displacement: float = 2.0,
    min_count: int = 2,
    tree: cKDTree | None = None,
    explained=(),
) -> LocalLines:
    """The dominant dot-pair offset of each window (the ``"moire"`` local stage).

    Not the paper's line Hough (that is :func:`window_hough_lines`): the
    strongest offset between two dots of a window gives the local dipole, its
    direction tangent to the rings and its length θ·r.

    Parameters
    ----------
    points : ndarray (N, 2)
        ``(row, col)`` of the dots.
    shape : (rows, cols)
        Image shape, which sets the window grid.
    window : int
        Window side in pixels.
    angle_step : float
        Angular resolution of the line directions, degrees.
    max_displacement, min_displacement : float
        Dot pairs farther apart than `max_displacement` are not lines; offsets
        shorter than `min_displacement` cannot give a direction and are ignored.
    min_count : int
        Dot pairs within one pixel (3x3 cells) of a window's strongest offset
        needed for a line (> 0: a window without pairs has no line).
    tree : scipy.spatial.cKDTree, optional
        A tree of `points`, if the caller has one.
    explained : sequence of (center, matrix), optional
        Ring systems found already: dot pairs that one of them explains (offset
        within 1.5 px of M(p − q*) for either dot as p) are left out.

    Returns
    -------
    LocalLines
        One line per window whose strongest offset has `min_count` pairs, at the
        window's centre, with the sub-pixel offset (the centroid of the counts
        around the peak) as its displacement.

    Notes
    -----
    Within a window of a Glass pattern the dipoles all have nearly the same
    offset, M(p − q*), while chance pairs spread over all offsets up to
    `max_displacement`: the offset histogram (blurred by :data:`PEAK_SIGMA`)
    peaks at the dipole. Pairs have no first dot, so o and −o count alike.

    References
    ----------
    .. [1] L. Glass, "Moiré effect from random dots", Nature 223, 578–580 (1969).
    .. [2] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.2 (the local stage this one replaces).

    Examples
    --------
    >>> dots = np.array([[2.0, 2.0], [2.0, 5.0], [13.0, 10.0], [13.0, 13.0]])
    >>> lines = local_lines(dots, (16, 16))  # two dipoles of offset (0, 3) in one window
    >>> lines.positions, np.abs(lines.displacements)
    (array([[7.5, 7.5]]), array([[0., 3.]]))
    """
    min_count = check_positive(min_count, "min_count")
    return _local_lines(points, shape, None, window, angle_step, max_displacement,
                        min_displacement, min_count, tree, explained)


def _local_lines(points, shape, image, window, angle_step, max_displacement,
                 min_displacement=2.0, min_count=2, tree=None, explained=()) -> LocalLines:
    """:func:`local_lines`, the pairs looked up in `image` if given: the bool dot image of
    `shape` whose ``np.argwhere`` `points` are, unchecked (private: an image that is not
    the points' would give wrong lines, or read beyond it)."""
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 2:
        return _empty_lines()
    d = int(np.ceil(max_displacement))
    side = 2 * d + 1
    n_wr = -(-int(shape[0]) // window)
    n_wc = -(-int(shape[1]) // window)
    n_win = n_wr * n_wc
    raw = None if explained else _pixel_pair_offsets(points, shape, window, n_wc, n_win,
                                                     float(max_displacement), d, image)
    if raw is None:
        raw = _tree_pair_offsets(points, shape, window, n_wc, n_win, max_displacement, d,
                                 tree, explained)
    rr, cc = np.mgrid[-d : d + 1, -d : d + 1]
    length = np.hypot(rr, cc)
    # One compiled pass per window: o and -o alike, the blur, the peak, its 3x3 counts.
    peak_r, peak_c, totals = kernels(__package__).window_peaks(
        raw.reshape(n_win, side, side), _peak_weights(),
        (length < min_displacement) | (length > max_displacement))
    counts = totals[:, 0]
    keep = counts >= min_count
    if not keep.any():
        return _empty_lines()
    totals, counts = totals[keep], counts[keep]
    displacements = np.stack([peak_r[keep] - d + totals[:, 1] / counts,
                              peak_c[keep] - d + totals[:, 2] / counts], axis=1)
    index = np.flatnonzero(keep)
    top = np.stack([index // n_wc, index % n_wc], axis=1) * window
    bottom = np.minimum(top + window, np.asarray(shape[:2]))
    positions = (top + bottom - 1) / 2.0
    step = np.deg2rad(angle_step)
    theta = np.round(np.arctan2(displacements[:, 0], displacements[:, 1]) / step) * step
    directions = np.stack([np.sin(theta), np.cos(theta)], axis=1)
    return LocalLines(positions, displacements, directions, np.rint(counts / 2).astype(np.int64))


def _peak_weights() -> np.ndarray:
    """The kernel of ``ndimage.gaussian_filter(sigma=PEAK_SIGMA, truncate=2.0)`` (3 taps:
    its radius is ``int(2 PEAK_SIGMA + 0.5)``), computed as scipy computes it."""
    x = np.arange(-1, 2)
    phi = np.exp(-0.5 / (PEAK_SIGMA * PEAK_SIGMA) * x**2)
    return phi / phi.sum()


def _pixel_pair_offsets(points, shape, window, n_wc, n_win, max_displacement, d, image=None):
    """The pair-offset histogram of :func:`local_lines` (flat counts per window, each
    pair at its first dot's window) by lookups in the dots' image (`image`, or made
    from the points), for distinct dots on whole pixels of `shape` in row-major order
    (``np.argwhere`` of a dot image); None for other dots (the k-d tree's pairs then)."""
    if image is None:
        cells = points.astype(np.int64)
        flat = cells[:, 0] * int(shape[1]) + cells[:, 1]
        if np.any(points != cells) or cells.min() < 0 \
                or np.any(cells >= np.asarray(shape[:2])) or np.any(np.diff(flat) <= 0):
            return None
        image = np.zeros(tuple(int(n) for n in shape[:2]), dtype=np.uint8)
        image.ravel()[flat] = 1
    else:
        cells, image = points, np.ascontiguousarray(image, dtype=bool).view(np.uint8)
    # The pairs query_pairs returns: after the first dot in row-major order, and at a
    # squared distance (exact, whole pixels) within max_displacement².
    rr, cc = np.mgrid[0 : d + 1, -d : d + 1]
    rr, cc = rr.ravel(), cc.ravel()
    after = ((rr > 0) | (cc > 0)) & (rr * rr + cc * cc <= max_displacement**2)
    offsets = np.stack([rr[after], cc[after]], axis=1)
    return kernels(__package__).window_offsets(image, cells, window, n_wc, n_win, offsets, d)


def _tree_pair_offsets(points, shape, window, n_wc, n_win, max_displacement, d, tree,
                       explained):
    """The histogram of :func:`_pixel_pair_offsets` from the k-d tree's pairs, less the
    pairs an `explained` field accounts for."""
    tree = cKDTree(points) if tree is None else tree
    pairs = tree.query_pairs(float(max_displacement), output_type="ndarray")
    for center, matrix in explained:
        a, b = points[pairs[:, 0]], points[pairs[:, 1]]
        forward = np.hypot(*(b - a - (a - center) @ matrix.T).T)
        backward = np.hypot(*(a - b - (b - center) @ matrix.T).T)
        pairs = pairs[np.minimum(forward, backward) > TOLERANCE_BETWEEN]
    side = 2 * d + 1
    if len(pairs) == 0:
        return np.zeros(n_win * side * side, dtype=np.int64)
    # Linear pixel index in a grid wide enough that offsets decode unambiguously;
    # int32 arithmetic where it fits (it halves the memory traffic of ~10^6 pairs).
    stride = int(shape[1]) + side
    itype = np.int32 if (int(shape[0]) + side) * stride < 2**31 else np.int64
    grid = np.rint(points).astype(itype)
    linear = grid[:, 0] * itype(stride) + grid[:, 1]
    first = np.ascontiguousarray(pairs[:, 0])
    diff = linear[pairs[:, 1]] - linear[first]
    off_r = (diff + itype(d)) // itype(stride)
    cell = off_r * itype(side) + (diff - off_r * itype(stride)) + itype(d * (side + 1))
    window_of = (grid[:, 0] // window).astype(np.int64) * n_wc + grid[:, 1] // window
    return np.bincount(window_of[first] * (side * side) + cell, minlength=n_win * side * side)


# --- stage 2: normal votes, and the accumulator's peaks --------------------------------------


def normal_votes(
    lines: LocalLines,
    shape,
    margin: int,
    smoothing: int = 20,
    bin_size: int = 1,
    batch: int = 256,
) -> np.ndarray:
    """Stage 2: each local line votes along its normal; the smoothed accumulator.

    The accumulator covers image rows ``-margin .. rows + margin - 1`` (and
    likewise columns) with cells of `bin_size` × `bin_size` pixels. Each line
    adds 1 to every cell its normal crosses; the sum over a box of `smoothing`
    pixels divided by its side in cells then counts the lines passing near a cell.

    Parameters
    ----------
    lines : LocalLines
        From :func:`dominant_lines` or :func:`local_lines`.
    shape : (rows, cols)
        Image shape.
    margin : int
        How far the accumulator reaches beyond each image edge, px (0: the paper's
        image-sized accumulator).
    smoothing : int, optional
        Side of the smoothing box, px (paper: 20).
    bin_size : int, optional
        Cell side, px.
    batch : int, optional
        Lines drawn alike: each with as many samples either side as the steepest
        normal of its batch needs to cross the accumulator.

    Returns
    -------
    ndarray of float64
        Shape ``ceil((rows + 2 margin) / bin_size)`` × ``ceil((cols + 2 margin) / bin_size)``;
        cell ``[i, j]`` holds the pixels ``(i, j) * bin_size − margin`` onwards.

    Notes
    -----
    The tangents of concentric circles are all perpendicular to the radius, so
    their normals cross at the common centre: the accumulator's peak (paper
    §3.2). Each normal is sampled once per row (or column) it crosses, so a line
    adds 1 to a cell whatever its direction.

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.2.

    Examples
    --------
    >>> lines = LocalLines(positions=np.array([[10.0, 30.0], [30.0, 10.0]]),
    ...                    displacements=np.full((2, 2), np.nan),
    ...                    directions=np.array([[1.0, 0.0], [0.0, 1.0]]),
    ...                    counts=np.array([2, 2]))
    >>> acc = normal_votes(lines, (40, 40), margin=0, smoothing=1)
    >>> np.argwhere(acc == acc.max()), float(acc.max())  # the normals cross at (10, 10)
    (array([[10, 10]]), 2.0)
    """
    h = -(-(int(shape[0]) + 2 * margin) // bin_size)
    w = -(-(int(shape[1]) + 2 * margin) // bin_size)
    acc = np.zeros(h * w, dtype=np.float64)
    if len(lines):
        normals = np.stack([-lines.directions[:, 1], lines.directions[:, 0]], axis=1)
        half = float(np.hypot(h, w))
        # In cell units; pixel p falls in cell floor((p + margin) / bin_size).
        acc = kernels(__package__).normal_samples(
            (lines.positions + margin + 0.5) / bin_size, normals, h, w, half, batch)
    acc = acc.reshape(h, w)
    box = max(1, int(round(smoothing / bin_size)))
    if box > 1:
        # uniform_filter(acc, box, mode="constant") * box, in half scipy's time
        acc = kernels(__package__).box_means(acc, box, float(box))
    return acc


def accumulator_peaks(accumulator: np.ndarray, threshold: float, min_distance: int,
                      num_peaks: int) -> np.ndarray:
    """Cells ``(i, j)`` of the accumulator's peaks of at least `threshold` lines,
    strongest first (the paper: the maximum, "at least twenty five" lines).

    Parameters
    ----------
    accumulator : ndarray, 2-D
        From :func:`normal_votes`.
    threshold : float
        Least value of a peak, lines.
    min_distance : int
        Least separation of two peaks, cells.
    num_peaks : int
        Most peaks returned.

    Returns
    -------
    ndarray (K, 2) of int
        Empty (0, 2) when no cell exceeds `threshold`.

    Notes
    -----
    :func:`skimage.feature.peak_local_max` with ``threshold_abs=threshold``:
    a peak must exceed the threshold, and peaks closer than `min_distance` are
    merged into the stronger one. A compiled loop gives its answer (the maximum
    filter, the candidates in a stable order of strength, the greedy spacing)
    without its k-d tree of every candidate.

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.2.

    Examples
    --------
    >>> acc = np.zeros((20, 20)); acc[5, 6] = 30.0; acc[15, 12] = 26.0; acc[2, 2] = 10.0
    >>> accumulator_peaks(acc, threshold=25.0, min_distance=3, num_peaks=5)
    array([[ 5,  6],
           [15, 12]])
    """
    min_distance = check_int(min_distance, "min_distance", minimum=0)
    num_peaks = check_int(num_peaks, "num_peaks", minimum=0)
    accumulator = np.asarray(accumulator, dtype=np.float64)
    if accumulator.ndim != 2 or accumulator.size == 0:
        raise ValueError(f"accumulator must be a non-empty 2-D array, got shape "
                         f"{accumulator.shape}")
    top = accumulator.max()
    if np.isnan(top) or top == np.inf:  # a NaN anywhere makes the maximum NaN
        raise ValueError("accumulator must be finite: replace its NaN or infinite cells "
                         "(normal_votes gives finite counts)")
    floor = max(float(threshold), 1e-9)
    if top < floor:
        return np.zeros((0, 2), dtype=np.int64)
    return kernels(__package__).accumulator_peaks(
        np.ascontiguousarray(accumulator), floor, max(1, min_distance), num_peaks)


def subpixel_peak(accumulator: np.ndarray, cell, radius: float) -> np.ndarray:
    """Centre of mass of the accumulator's upper half around a peak cell, in cells.

    Parameters
    ----------
    accumulator : ndarray, 2-D
    cell : (i, j)
        An integer peak, e.g. from :func:`accumulator_peaks`.
    radius : float
        Cells within this distance of `cell` take part: the side of the smoothing
        box, which the top half of a crossing's response spans.

    Returns
    -------
    ndarray (2,) of float

    Notes
    -----
    With v the peak value, the estimate is Σ w·x / Σ w over the cells x within
    `radius`, with w = max(a(x) − v/2, 0). The box-smoothed accumulator is flat-topped
    (every cell whose box holds the crossing gets the same count), so its integer
    maximum can sit anywhere on the plateau; its upper half is symmetric about the
    crossing point when the crossing lines are, and the centroid is not tied to
    the grid. For 24 exact lines through a random point it errs by 0.01 px on
    average (0.5 px with a radius of half the box, which cuts the response
    off-centre).

    Examples
    --------
    >>> acc = np.zeros((9, 9)); acc[3:6, 4:7] = 1.0  # a flat top centred on (4, 5)
    >>> subpixel_peak(acc, (3, 4), radius=3.0)  # from a corner of the plateau
    array([4., 5.])
    """
    i, j = (int(v) for v in cell)
    r = int(np.ceil(radius))
    i0, j0 = max(0, i - r), max(0, j - r)
    block = accumulator[i0 : i + r + 1, j0 : j + r + 1]
    ii, jj = np.mgrid[i0 : i0 + block.shape[0], j0 : j0 + block.shape[1]]
    w = np.clip(block - accumulator[i, j] / 2.0, 0.0, None)
    w[np.hypot(ii - i, jj - j) > radius] = 0.0
    return np.array([(w * ii).sum(), (w * jj).sum()]) / w.sum()


# --- parameters -----------------------------------------------------------------------------


def check_estimator(estimator, allowed=ESTIMATORS) -> str:
    """`estimator` if it is one of `allowed`, else a ValueError that lists them.

    Examples
    --------
    >>> check_estimator("paper")
    'paper'
    >>> check_estimator("pairs", IMAGE_ESTIMATORS)
    Traceback (most recent call last):
    ...
    ValueError: estimator must be one of 'paper', 'subpixel-peak', 'moire', got 'pairs'
    """
    if not isinstance(estimator, str) or estimator not in allowed:
        raise ValueError(f"estimator must be one of {', '.join(map(repr, allowed))}, "
                         f"got {estimator!r}")
    return estimator


def default_threshold(estimator: str) -> float:
    """The default Hough threshold of `estimator` (:data:`THRESHOLDS`).

    Examples
    --------
    >>> default_threshold("paper"), default_threshold("moire")
    (25.0, 5.0)
    """
    return THRESHOLDS[check_estimator(estimator, IMAGE_ESTIMATORS)]


@dataclass(frozen=True)
class DetectionParams:
    """Validated parameters of :func:`find_ring_centers`, defaults resolved."""

    max_centers: int
    window: int
    angle_step: float
    smoothing: int
    threshold: float
    max_displacement: float
    margin: int
    bin_size: int
    angle: float | None
    refine: bool
    estimator: str = "moire"


def _check_params(window, angle_step, smoothing, threshold, max_centers, shape):
    window = check_int(window, "window", minimum=4)
    if window > min(shape):
        raise ValueError(
            f"window ({window} px) is larger than the image ({shape[0]}x{shape[1]}); "
            "use a smaller window or a larger image"
        )
    angle_step = check_positive(angle_step, "angle_step")
    if angle_step > 45:
        raise ValueError(f"angle_step must be at most 45 degrees, got {angle_step}")
    smoothing = check_int(smoothing, "smoothing", minimum=1)
    threshold = check_positive(threshold, "threshold", allow_zero=True)
    max_centers = check_int(max_centers, "max_centers", minimum=1)
    return window, angle_step, smoothing, threshold, max_centers


def detection_params(shape, max_centers=1, window=16, angle_step=5.0, smoothing=20,
                     threshold=25.0, max_displacement=None, margin=None, bin_size=None,
                     angle=None, refine=True, estimator="moire") -> DetectionParams:
    """Check the parameters of :func:`find_ring_centers` for an image of `shape`.

    Parameters
    ----------
    shape : (rows, cols)
        The image shape (it sets the defaults and bounds the work).
    max_centers, window, angle_step, smoothing, threshold, max_displacement, margin, \
bin_size, angle, refine, estimator
        As for :func:`find_ring_centers` (None for its defaults); `threshold` is
        required here.

    Returns
    -------
    DetectionParams
        The checked parameters with every default resolved for `shape`.

    Examples
    --------
    >>> p = detection_params((128, 128))
    >>> p.max_displacement, p.margin, p.bin_size
    (12.0, 64, 1)
    """
    estimator = check_estimator(estimator, IMAGE_ESTIMATORS)
    window, angle_step, smoothing, threshold, max_centers = _check_params(
        window, angle_step, smoothing, threshold, max_centers, shape
    )
    if max_displacement is None:
        max_displacement = (0.75 if max(shape) <= 256 else 0.5) * window
    max_displacement = check_positive(max_displacement, "max_displacement")
    if max_displacement < 3:
        raise ValueError(f"max_displacement must be at least 3 px, got {max_displacement}")
    side = 2 * int(np.ceil(min(max_displacement, 2.0**62))) + 1
    largest = int(np.sqrt(MAX_WORK_CELLS / side**2))  # windows a side of a square image
    check_work_size([-(-shape[0] // window) * -(-shape[1] // window), side, side],
                    f"the dot-pair offset histogram (max_displacement {max_displacement:g} px)",
                    f"crop or downscale the image (to at most about {window * largest} x "
                    f"{window * largest} px), or use a smaller max_displacement")
    if margin is None:
        margin = 0 if estimator in PEAK_ESTIMATORS else max(shape) // 2
    margin = check_int(margin, "margin", minimum=0)
    if bin_size is None:
        bin_size = max(1, min(-(-max(shape) // 128), 2 * smoothing))
    bin_size = check_bin_size(bin_size, smoothing)
    check_work_size([-(-(n + 2 * margin) // bin_size) for n in shape[:2]],
                    f"the accumulator (margin {margin} px, bin_size {bin_size})",
                    "use a smaller margin or a larger bin_size")
    if smoothing > max(shape[:2]) + 2 * margin:
        raise ValueError(
            f"smoothing ({smoothing} px) is larger than the accumulator "
            f"({max(shape[:2]) + 2 * margin} px); use a smaller smoothing (the paper uses 20)"
        )
    if angle is not None:
        angle = check_angle(angle)
    return DetectionParams(max_centers, window, angle_step, smoothing, threshold,
                           max_displacement, margin, bin_size, angle,
                           check_flag(refine, "refine"), estimator)


# --- the detection: votes, candidates, ring systems -----------------------------------------


def _box(params: DetectionParams) -> int:
    """Side of the accumulator's smoothing box, cells."""
    return max(1, int(round(params.smoothing / params.bin_size)))


def _origin(params: DetectionParams) -> np.ndarray:
    """Image (row, col) of the centre of accumulator cell [0, 0].

    A smoothed cell holds the box that ends half a box past it: an even box is
    centred half a cell before the cell.
    """
    half = 0.5 * params.bin_size if _box(params) % 2 == 0 else 0.0
    return np.full(2, -float(params.margin) + (params.bin_size - 1) / 2.0 - half)


@dataclass(frozen=True)
class _Votes:
    lines: LocalLines
    accumulator: np.ndarray
    peaks: np.ndarray  # (K, 2) image (row, col) of accumulator peaks, strongest first
    scores: np.ndarray


def _vote(points, tree, shape, params: DetectionParams, n_peaks: int, explained=(),
          image=None) -> _Votes:
    """Stages 1 and 2: local lines, normal votes, and the accumulator's peaks (`image`:
    the dot image of the points, as :func:`_local_lines` takes it)."""
    p = params
    lines = _local_lines(points, shape, image, p.window, p.angle_step, p.max_displacement,
                         tree=tree, explained=explained)
    acc = normal_votes(lines, shape, p.margin, p.smoothing, p.bin_size)
    peaks = accumulator_peaks(acc, p.threshold, _box(p) // 2, n_peaks)
    return _Votes(lines, acc, peaks * float(p.bin_size) + _origin(p), acc[tuple(peaks.T)])


def _below_threshold(accumulator: np.ndarray, threshold: float) -> str:
    """Why no centre was found when no accumulator peak reaches `threshold`."""
    return (f"no ring centre: the strongest accumulator peak has {accumulator.max():.1f} "
            f"lines, below the threshold of {threshold:g}")


def _tangents(lines: LocalLines) -> np.ndarray:
    """The unit tangents of the lines (their displacements normalised)."""
    return lines.displacements / np.linalg.norm(lines.displacements, axis=1, keepdims=True)


#: Iterations of the robust intersection of the normals near a peak.
INTERSECT_ITERATIONS = 5


def _intersect_normals(lines: LocalLines, starts: np.ndarray, radius: float, tangents):
    """For each of `starts`, the robust least-squares point nearest to the normals
    passing within `radius` of it (Tukey weights of their distances, re-weighted
    :data:`INTERSECT_ITERATIONS` times; `tangents`: :func:`_tangents` of the lines), and
    the mask of those lines, one row per start (the compiled ``intersect_normals``)."""
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    if not len(lines):
        return starts.copy(), np.zeros((len(starts), 0), dtype=bool)
    return kernels(__package__).intersect_normals(
        np.ascontiguousarray(lines.positions, dtype=np.float64),
        np.ascontiguousarray(tangents, dtype=np.float64), starts, float(radius),
        INTERSECT_ITERATIONS)


def _along_normals(lines: LocalLines, near: np.ndarray) -> np.ndarray:
    """Unit direction shared by the normals of the `near` lines (sign-free principal axis)."""
    t = lines.directions[near]
    normals = np.stack([-t[:, 1], t[:, 0]], axis=1)
    return np.linalg.eigh(normals.T @ normals)[1][:, -1]


def _start_rotations(lines: LocalLines, q0: np.ndarray, near: np.ndarray, angle):
    """Start matrices M0 = A − I of the quick fits from `q0`, and whether M is fitted.

    The known rotation, else both senses of the rotation θ that the dipoles of the
    `near` lines imply: a dipole of length ℓ at distance r from the centre has
    ℓ = 2 r sin(θ/2). None when those lines cannot say (too few, or none far enough
    from `q0` for the ratio to mean anything).
    """
    if angle is not None:
        return [rotation_matrix(angle) - np.eye(2)], False
    if near.sum() < 2:
        return [], True
    lever = np.linalg.norm(lines.positions[near] - q0, axis=1)
    length = np.linalg.norm(lines.displacements[near], axis=1)
    far = lever > 2.0 * length.min()
    if not far.any():
        far = lever > 0
    if not far.any():
        return [], True
    ratio = np.median(length[far] / lever[far])
    theta = 2.0 * np.arcsin(np.clip(ratio / 2.0, 0.0, 1.0))
    return [rotation_matrix(np.rad2deg(sense * theta)) - np.eye(2) for sense in (1.0, -1.0)], True


def _screen(screen: DotPairing, votes: _Votes, params: DetectionParams, search: bool = False):
    """Quick fits from every peak on the `screen` pairing (a few thousand of the dots as
    bases); the best supported.

    With `search`, the strongest peaks also start fits along their normals
    (`ALONG_NORMALS`).
    Returns ``(index of the peak, fit or None)``.
    """
    p = params
    crossings, nears = _intersect_normals(votes.lines, votes.peaks, p.smoothing / 2.0,
                                          _tangents(votes.lines))
    plans, starts, matrices = [], [], []  # (peak, the point its fit must stay near)
    for k, (peak, q0, near) in enumerate(zip(votes.peaks, crossings, nears, strict=True)):
        if np.hypot(*(q0 - peak)) > p.smoothing:
            q0 = peak
        tried = [(q0, peak)]  # (start, anchor)
        if search and p.angle is not None and k < SEARCHED_PEAKS and near.sum() >= 2:
            axis = _along_normals(votes.lines, near)
            tried += [(peak + t * axis,) * 2 for t in ALONG_NORMALS]
        for start, anchor in tried:
            plans.append((k, anchor))
            starts.append(start)
            matrices.append(_start_rotations(votes.lines, start, near, p.angle)[0])
    # The quick fits of every start in one pass: each is the one it would be alone.
    fits = quick_fits(screen, starts, matrices, p.angle is None, p.max_displacement)
    chosen = [None] * len(votes.peaks)
    for (k, anchor), f in zip(plans, fits, strict=True):
        if (f is not None and np.hypot(*(f.center - anchor)) <= 2 * p.smoothing
                and (chosen[k] is None or f.inliers > chosen[k].inliers)):
            chosen[k] = f
    best = None
    for k, fit in enumerate(chosen):
        key = (0 if fit is None else fit.inliers, votes.scores[k])
        if best is None or key > best[0]:
            best = (key, k, fit)
    return best[1:]


@dataclass(frozen=True)
class _System:
    """One ring system found: its centre, accumulator score, evidence and rotation (deg)."""

    center: np.ndarray
    score: float
    evidence: RingEvidence
    rotation: float


def _ring_centers(votes: _Votes, params: DetectionParams, systems, reason: str = ""):
    """The :class:`RingCenters` of `systems`, with the accumulator and lines of `votes`."""
    def column(values, dtype=np.float64):
        return np.array(list(values), dtype=dtype)

    evidence = [s.evidence for s in systems]
    return RingCenters(
        centers=column(s.center for s in systems).reshape(-1, 2),
        scores=column(s.score for s in systems),
        accumulator=votes.accumulator, accumulator_origin=tuple(_origin(params)),
        accumulator_scale=float(params.bin_size),
        support=column((e.support for e in evidence), np.int64),
        chance=column(e.chance for e in evidence),
        rotations=column(s.rotation for s in systems),
        lines=votes.lines, reason=reason,
        significance=column(e.significance for e in evidence),
        confidence=column(e.confidence for e in evidence),
        estimator=params.estimator)


def _rotation_of(matrix: np.ndarray) -> float:
    """The magnitude (degrees) of the rotation A of a fitted M = A − I."""
    return float(abs(np.rad2deg(np.arctan2(matrix[1, 0], 1.0 + matrix[0, 0]))))


def _ring_systems(points, tree, image, first: _Votes, params: DetectionParams):
    """The ring systems of the dots, one at a time, and why the search stopped.

    The best-supported peak is refined on the dots; it must pass the one acceptance
    rule (:meth:`~napari_moire.rings.RingEvidence.reason`) on the dots that the
    earlier systems leave unpaired. Then the dot pairs it explains are left out
    and the others vote again for the next system; the first one that fails (or
    falls on an earlier one) ends the search. `points` are ``np.argwhere(image)``.
    """
    p = params
    shape = image.shape
    systems, fields = [], []
    votes = first
    unexplained = np.ones(len(points), dtype=bool)
    reason = ""
    for k in range(p.max_centers):
        if k > 0:
            votes = _vote(points, tree, shape, p, 8, explained=fields)
            if len(votes.peaks) == 0:
                break
        bases = np.flatnonzero(unexplained)
        screen = DotPairing.within(points, tree, bases[every_nth(len(bases), SCREEN_BASES)],
                                   image=image)
        index, quick = _screen(screen, votes, p, search=k > 0)
        if quick is None:
            reason = ("no ring centre: no accumulator peak has dots paired by a rotation about "
                      "it (the crossing lines are chance alignments)")
            break
        pairing = DotPairing.within(points, tree, bases[every_nth(len(bases), FIT_BASES)],
                                    like=screen)
        fit = fit_rotation_field(pairing, quick.center, quick.matrix, p.angle is None,
                                 p.max_displacement)
        if fit.inliers == 0:  # the full fit lost its pairs: judge the quick fit's field
            fit = fit_rotation_field(pairing, quick.center, quick.matrix, False, np.inf, 0)
        reason = fit.evidence.reason()
        if reason:
            break
        if k > 0 and min(np.hypot(*(fit.center - s.center)) for s in systems) < p.smoothing / 2:
            break
        systems.append(_System(fit.center, votes.scores[index], fit.evidence,
                               _rotation_of(fit.matrix)))
        fields.append((fit.center, fit.matrix))
        if k + 1 < p.max_centers:
            tree = cKDTree(points) if tree is None else tree
            unexplained &= ~has_partner(points, tree, fit)
    return systems, reason


def peak_centers(image: np.ndarray, params: DetectionParams) -> RingCenters:
    """The ``"paper"`` and ``"subpixel-peak"`` estimators on a checked dot image.

    The paper's steps in order: line Hough per window, the dominant lines,
    normal votes, the accumulator's peaks (and, for ``"subpixel-peak"``, their
    centroids).

    Parameters
    ----------
    image : ndarray of bool, 2-D
        A superimposed dot image, checked (:func:`~napari_moire._validate.as_dot_image`).
    params : DetectionParams
        From :func:`detection_params`, with a peak estimator.

    Returns
    -------
    RingCenters
        The peaks (no support, chance or rotation: nothing is fitted).

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.2.
    """
    p = params
    hough = window_hough_lines(np.argwhere(image), image.shape, p.window, p.angle_step)
    lines = dominant_lines(hough, image.shape)
    acc = normal_votes(lines, image.shape, p.margin, p.smoothing, p.bin_size)
    cells = accumulator_peaks(acc, p.threshold, _box(p) // 2, p.max_centers)
    scores = acc[tuple(cells.T)]
    if p.estimator == "subpixel-peak":
        cells = np.array([subpixel_peak(acc, cell, float(_box(p))) for cell in cells])
    centers = np.asarray(cells, dtype=np.float64).reshape(-1, 2) * p.bin_size + _origin(p)
    systems = [_System(q, s, RingEvidence.none(), np.nan)
               for q, s in zip(centers, scores, strict=True)]
    reason = "" if len(centers) else _below_threshold(acc, p.threshold)
    return _ring_centers(_Votes(lines, acc, centers, scores), p, systems, reason)


def detect_and_refine(image: np.ndarray, params: DetectionParams) -> RingCenters:
    """:func:`find_ring_centers` on a checked dot image.

    Without refinement, the accumulator's peaks are the centres. With it, ring
    systems are taken one at a time: the best-supported peak is refined on the
    dots, then the dot pairs it explains are left out and the others vote again
    for the next system. Each refined system must pass the one acceptance rule
    (:meth:`~napari_moire.rings.RingEvidence.reason`) on the dots the earlier
    ones leave unpaired; the first one that fails ends the search.

    Parameters
    ----------
    image : ndarray of bool, 2-D
        A superimposed dot image, checked (:func:`~napari_moire._validate.as_dot_image`).
    params : DetectionParams
        From :func:`detection_params`.

    Returns
    -------
    RingCenters

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.2.
    """
    p = params
    if p.estimator in PEAK_ESTIMATORS:
        return peak_centers(image, p)
    points = dot_cells(image).astype(np.float64)
    tree = None  # built when a search needs it (ties, and the systems after the first)
    first = _vote(points, tree, image.shape, p,
                  max(8, 3 * p.max_centers) if p.refine else p.max_centers, image=image)
    if len(first.peaks) == 0:
        reason = (_below_threshold(first.accumulator, p.threshold) if len(first.lines)
                  else "no ring centre: no local lines (too few dots, or no dot pairs)")
        return _ring_centers(first, p, [], reason)
    if not p.refine:
        return _ring_centers(first, p, [_System(q, s, RingEvidence.none(), np.nan)
                                        for q, s in zip(first.peaks, first.scores, strict=True)])
    systems, reason = _ring_systems(points, tree, image, first, p)
    return _ring_centers(first, p, systems, "" if systems else reason)


# --- the whole of it ------------------------------------------------------------------------


@slice_by_slice("moire", combine="tuple")
def find_ring_centers(
    moire,
    max_centers: int = 1,
    *,
    window: int = 16,
    angle_step: float = 5.0,
    smoothing: int = 20,
    threshold: float | None = None,
    max_displacement: float | None = None,
    margin: int | None = None,
    bin_size: int | None = None,
    angle: float | None = None,
    refine: bool = True,
    estimator: str = "moire",
) -> RingCenters:
    """Find the centres of circular Moiré rings in a superimposed dot image.

    A two-stage Hough transform (a local line in each window, votes along the
    normals, a smoothed accumulator, its peaks), then, by default, a pair-level
    least-squares refinement of each centre (see the module docstring and
    `estimator`).

    Parameters
    ----------
    moire : Moire, or array_like of bool (or 0/1), 2-D
        A superimposed dot image, e.g. from :func:`superimpose`; dots must cover at
        most half of it. A :class:`~napari_moire.superimpose.Moire` also gives the
        rotation (`angle`, unless it is passed) and, when unshifted, the rotation
        centre, so that :meth:`RingCenters.to_records` gives the disparity each
        centre implies. A stack ``(slices, rows, cols)`` is searched slice by
        slice, and a tuple of results, one per slice, is returned.
    max_centers : int, optional
        Most ring systems to report (several regions give several peaks).
    window : int, optional
        Side of the local line-Hough windows, px (paper: 16).
    angle_step : float, optional
        Line-Hough angular resolution, degrees (paper: 5).
    smoothing : int, optional
        Side of the box that smooths the accumulator, px (paper: 20).
    threshold : float, optional
        Least number of crossing lines for a centre; default the estimator's
        (:data:`THRESHOLDS`: the paper's 25 for ``"paper"`` and
        ``"subpixel-peak"``, where the peak is the decision; 5 for ``"moire"``,
        where it only gates candidates that the dots then confirm).
    max_displacement : float, optional
        Longest dot pair that counts as a local line, px. Rings are seen where
        the rotation moves dots by less than this, within max_displacement /
        (2 sin(θ/2)) of the centre. Default 3/4 of `window` up to 256-px images;
        half of it above, where that disk holds plenty of windows and the pair
        search (which grows with its square) dominates the run time.
    margin : int, optional
        How far the accumulator extends beyond each image edge, px; default half
        the larger image side, 0 (the paper's image-sized accumulator) for the
        ``"paper"`` and ``"subpixel-peak"`` estimators.
    bin_size : int, optional
        Accumulator cell side, px; default 1 (the paper's resolution) up to
        128-px images, then coarser so the accumulator stays about 256 cells
        wide. It only places the candidates; the refinement does not depend on it.
    angle : float, optional
        The rotation (degrees, counter-clockwise positive) that made the Moiré
        image, when known: the refinement then fits only the centre, which is
        more accurate. Default: that of a `moire` given as a ``Moire``, else
        fitted from the dots.
    refine : bool, optional
        For ``estimator="moire"``: fit each centre on the dots (default);
        ``False`` returns the peaks of its (dot-pair offset) accumulator.
    estimator : {"moire", "paper", "subpixel-peak"}, optional
        How the centre is estimated (``result.estimator`` says which ran):

        ``"paper"``
            The paper's algorithm: in each window, the strongest line of a
            standard (ρ, θ) Hough transform of its dots (:func:`window_hough_lines`,
            :func:`dominant_lines`); its normal votes into an image-sized
            accumulator smoothed with a `smoothing` box (:func:`normal_votes`);
            the centres are the accumulator's peaks of at least `threshold`
            lines, at the centre of the peak cell's box (integer cells).
        ``"subpixel-peak"``
            The same accumulator; each peak refined to the centre of mass of
            the accumulator's upper half around it (:func:`subpixel_peak`).
        ``"moire"``
            The improvement built for the Moiré image alone: each window's
            local line is the strongest dot-pair offset (:func:`local_lines`),
            and the centre q* (with the rotation M when `angle` is unknown) is
            then fitted so that dots p have a partner at p + M(p − q*), the
            dots of the one superimposed image pairing among themselves.

        The fit with known dot origins (``"pairs"``) needs the two dot images
        apart: :func:`measure_disparity` has it.

    Returns
    -------
    RingCenters
        ``.centers`` (row, col), ``.scores``, ``.accumulator`` with its
        ``.accumulator_origin`` and ``.accumulator_scale``, strongest first;
        empty with a ``.reason`` when no peak reaches `threshold`.

    Notes
    -----
    What each estimator computes, and when to use it:

    - ``"paper"``: argmax of A(q) = Σ_k [dist(q, n_k) ≤ s/2] (box-smoothed count
      of local-line normals n_k), quantised to the accumulator grid; it
      reproduces the method of [1]_ and nothing more. Its local lines are
      unreliable: a 16-px window holds about two dozen dots, and chance
      alignments of three or four of them often outvote the ring tangent (see
      docs/reproduction.md for the measured rates).
    - ``"subpixel-peak"``: the same A(q), its centroid near the peak instead of
      the argmax. Removes the grid quantisation, not the errors of the lines.
    - ``"moire"``: q* minimising the squared residuals of the dot pairs that
      the field p ↦ p + M(p − q*) explains, from the best accumulator peak.
      Right for a Moiré image on its own, e.g. a napari layer that holds only
      the superposition.
    - ``"pairs"`` (measure_disparity only): every left–right dot pair votes for
      the fixed point it implies, then the same fit with each left dot paired
      only with a rotated right dot: with M known, the mean of p − M⁻¹ o over
      the pairs (offset o), the most accurate rung.

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.2.
    .. [2] J. Illingworth and J. Kittler, "The Adaptive Hough Transform",
       IEEE Trans. PAMI 9(5), 1987.

    Examples
    --------
    >>> from napari_moire import random_dots, superimpose
    >>> dots = random_dots((128, 128), seed=1)
    >>> moire = superimpose(dots, dots, angle=3.0, center=(50.0, 70.0))
    >>> result = find_ring_centers(moire)
    >>> np.round(result.centers)  # whole dots at 3°: within about a pixel
    array([[50., 70.]])
    """
    if estimator == "pairs":
        raise ValueError(
            "estimator 'pairs' needs to know which dot came from which image, which a "
            "Moiré image does not say: use measure_disparity(left, right, estimator='pairs'), "
            "or 'moire' here"
        )
    made = moire if isinstance(moire, Moire) else None
    image = as_dot_image(moire.image if made else moire, "moire")
    check_sparse(image, "moire")
    if made is not None and angle is None:
        angle = made.angle
    if threshold is None:
        threshold = default_threshold(estimator)
    params = detection_params(image.shape, max_centers, window, angle_step, smoothing, threshold,
                              max_displacement, margin, bin_size, angle, refine, estimator)
    rings = detect_and_refine(image, params)
    if made is not None and not np.any(made.shift):
        rings = replace(rings, angle=made.angle, rotation_center=made.center.copy())
    return rings
