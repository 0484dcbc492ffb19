"""The tile map: one disparity per tile (or label region), a coarse search, then Moiré.

``disparity_map(method="tiles")`` and :func:`tile_map`. One global ring centre
(:func:`~napari_moire.measure_disparity`) reaches only a few pixels of
disparity, and a real pair has tens of pixels that vary across the image.
:func:`tile_map` therefore measures each tile (or label region) of the left
image in two steps:

1. **Coarse search.** The integer shift D in ``min_disparity .. max_disparity``
   whose right-image window best matches the tile, by normalised correlation of
   the two images' corner maps (Harris corner candidates blurred by 1 px, so
   that near misses count), refined to a sub-pixel guess by a parabola through
   the peak. Tilted surfaces (a floor, a road) change the disparity from row to
   row, so the search also tries windows sheared by a few disparity gradients
   (``max_slant``). A peak at the end of the searched range is not trusted.
2. **Moiré step.** The tile and the right window at D (sheared by the chosen
   gradient) become dots on a grid `upsample` times finer than the pixels; the
   right dots are rotated by `angle` about the tile centre, and the ring centre
   q* is fitted directly from where the coarse guess puts it
   (:func:`~napari_moire.rings.fit_ring_center`, pairing left dots with rotated
   right dots only). The residual disparity vector is δ = (I − A⁻¹)(q* − c)
   (docs/method.md §4) and d = D + δ_col. When the best-correlating window is
   sheared, the unsheared one is measured too, and the stronger rings win.

A tile is valid only when its rings are real by the shared acceptance rule
(:meth:`~napari_moire.rings.RingEvidence.reason`), also pair
``support > chance + k·sqrt(chance)`` dots, k = `min_confidence`, and |δ|
stays within `max_residual`. Otherwise the tile is marked invalid, not
guessed. The rings of each half of the tile, fitted on their own, give the
tile's disparity gradient (``tile_gradient``), which tells slanted tiles from
fronto-parallel ones.

Dots for real images (``dots="blobs"``, the default) are the local maxima of the
negative Laplacian of Gaussian (scale `sigma`): the paper's high-pass filter on
the smoothed image, with one dot per bright blob instead of a run of dots along
every edge, strongest first up to `density`. ``dots="corners"`` takes Harris
corner maxima; ``dots="highpass"`` the paper's 3×3 Laplacian, whose dots line up
along edges where partners are ambiguous.

Every step is local (filters, per-tile selection), so a tile's result depends
only on the pixels near it. That is what lets the map run chunk by chunk on a
:class:`dask.array.Array` (each chunk with an overlap that covers the search
range), lazily, in parallel or on a ``dask.distributed`` cluster, and give the
same numbers as the in-memory run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import ndimage

from .._validate import (
    as_gray_image,
    check_angle,
    check_blob_scale,
    check_fraction,
    check_int,
    check_positive,
    check_progress,
    check_same_shape,
    check_tile,
    check_unmasked,
    check_upsample,
    image_extent,
)
from ..dots import enhance
from ..geometry import disparity_from_fixed_point, fixed_point_from_disparity
from ..rings import fit_ring_center, known_apart
from ..superimpose import rotate_dots

__all__ = ["DOT_METHODS", "MIN_TILE", "SLANTED", "TILE_STATUS", "TileMap", "stereo_dots",
           "tile_map"]

#: Why a tile has no disparity, by ``tile_status`` code (0 = valid).
TILE_STATUS = (
    "valid",
    "no room for the search: the right-image window leaves the image",
    "the best match is at the end of the search range: widen min/max_disparity",
    "too few dots in the tile (textureless, or too small)",
    "no rings: the Moiré pattern is too weak (confidence below min_confidence)",
    "rings too far from the coarse shift: the residual exceeds max_residual",
)
_VALID, _NO_ROOM, _AT_LIMIT, _FEW_DOTS, _WEAK, _FAR = range(len(TILE_STATUS))

#: Ways to turn a gray tile into dots (see :func:`stereo_dots`).
DOT_METHODS = ("blobs", "corners", "highpass")
#: Least number of dots per tile for the Moiré step.
MIN_DOTS = 12
#: Smallest tile side (px): a tile must hold MIN_DOTS dots at the default density 2.5 %
#: (a 16 px tile holds about 6-11, so it could never be valid).
MIN_TILE = 24
#: Blur (px) of the corner maps correlated in the coarse search.
COARSE_SIGMA = 1.0
#: Change of disparity (px) from a tile's centre to its edge above which it is slanted.
SLANTED = 0.5
#: Interpolation margin (px) read around a resampled window (cubic spline support).
_SPLINE_MARGIN = 3
#: Fields of the per-tile record, in order (one float per tile each).
_FIELDS = ("disparity", "vertical", "coarse", "correlation", "confidence", "n_dots",
           "gradient_row", "gradient_col", "status")


@dataclass(frozen=True)
class TileMap:
    """A disparity map: one disparity per tile (or label region) of the left image.

    The per-pixel arrays are NumPy arrays for in-memory inputs and lazy
    :class:`dask.array.Array` for dask inputs (call :meth:`compute`).

    Attributes
    ----------
    disparity : ndarray (rows, cols) of float64
        d = x_left − x_right in pixels of each pixel's tile; NaN where invalid.
    valid : ndarray (rows, cols) of bool
        Where `disparity` is defined.
    tile_centers : ndarray (N, 2)
        ``(row, col)`` centre of each tile (or region centroid), row-major.
    tile_disparity : ndarray (N,)
        Disparity of each tile, px; NaN where invalid.
    tile_vertical : ndarray (N,)
        Row component of the disparity vector (vertical disparity, px; 0 for a
        perfectly rectified pair); NaN where invalid.
    tile_gradient : ndarray (N, 2)
        How the disparity changes across the tile, ``(per row, per col)`` in px
        per px: the difference between the rings of its two halves (top and
        bottom, left and right) over their distance; NaN where unknown. A tile
        whose disparity varies by more than a pixel across it
        (``abs(tile_gradient) * tile / 2 > SLANTED``, 0.5 px) is slanted; its
        disparity is then carried to the tile centre along the gradient.
    tile_coarse : ndarray (N,)
        The integer shift of the coarse search; NaN where the search failed.
    tile_correlation : ndarray (N,)
        Normalised correlation of the corner maps at the coarse shift, in [-1, 1].
    tile_confidence : ndarray (N,)
        Moiré confidence: dots paired by the ring system above chance, in
        standard deviations of the chance count, (support − chance) / √chance.
    tile_dots : ndarray (N,)
        Dots in the tile's sparser dot image (left or right window).
    tile_valid : ndarray (N,) of bool
    tile_status : ndarray (N,) of int
        Index into :data:`TILE_STATUS` (0 = valid); see :attr:`tile_reasons`.
    tile_bounds : ndarray (N, 4) of int
        ``(row0, col0, row1, col1)`` of each tile (bounding box for regions).
    grid_shape : tuple of int or None
        ``(tile rows, tile cols)`` of the tile grid; None for label regions.
    labels : ndarray (N,) of int or None
        The label value of each region; None for tiles.
    tile, angle, min_disparity, max_disparity : parameters of the run.
    """

    disparity: np.ndarray
    valid: np.ndarray
    tile_centers: np.ndarray
    tile_disparity: np.ndarray
    tile_vertical: np.ndarray
    tile_gradient: np.ndarray
    tile_coarse: np.ndarray
    tile_correlation: np.ndarray
    tile_confidence: np.ndarray
    tile_dots: np.ndarray
    tile_valid: np.ndarray
    tile_status: np.ndarray
    tile_bounds: np.ndarray
    grid_shape: tuple | None
    labels: np.ndarray | None
    tile: int
    angle: float
    min_disparity: int
    max_disparity: int
    _lazy: bool = field(default=False, repr=False)

    @property
    def lazy(self) -> bool:
        """True while the arrays are dask arrays not yet computed."""
        return self._lazy

    @property
    def tile_reasons(self) -> list[str]:
        """Why each tile is invalid (``"valid"`` for valid tiles)."""
        return [TILE_STATUS[int(s)] for s in np.asarray(self.tile_status)]

    def compute(self, **compute_kwargs) -> TileMap:
        """Compute a lazy map (one ``dask.compute`` for all fields); eager maps return self.

        `compute_kwargs` go to :func:`dask.compute` (e.g. ``scheduler="threads"``);
        with a ``dask.distributed.Client`` active, the cluster computes it.
        """
        if not self._lazy:
            return self
        import dask

        names = ("disparity", "valid", "tile_disparity", "tile_vertical", "tile_gradient",
                 "tile_coarse", "tile_correlation", "tile_confidence", "tile_dots",
                 "tile_valid", "tile_status")
        values = dask.compute(*(getattr(self, n) for n in names), **compute_kwargs)
        return replace(self, **dict(zip(names, values, strict=True)), _lazy=False)


def _harris(gray: np.ndarray, sigma: float) -> np.ndarray:
    from skimage.feature import corner_harris

    return corner_harris(gray, method="k", k=0.05, sigma=sigma)


def _local_maxima(response: np.ndarray) -> np.ndarray:
    """Pixels that are the maximum of their 3×3 neighbourhood, with a positive response."""
    return (response == ndimage.maximum_filter(response, size=3, mode="nearest")) & (response > 0)


def _dot_candidates(gray: np.ndarray, dots: str, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """(response, candidate mask): dots are chosen among candidates, strongest first."""
    if dots == "blobs":
        response = -ndimage.gaussian_laplace(gray, sigma, mode="nearest")
        return response, _local_maxima(response)
    if dots == "corners":
        response = _harris(gray, sigma)
        return response, _local_maxima(response)
    response = -ndimage.laplace(gray, mode="reflect")
    return response, np.ones(gray.shape, dtype=bool)


def _strongest(response: np.ndarray, candidates: np.ndarray, count: int) -> np.ndarray:
    """The `count` candidates of highest response (ties broken by position)."""
    flat = np.flatnonzero(candidates)
    if flat.size > count:
        order = np.lexsort((flat, -response.ravel()[flat]))
        flat = flat[order[:count]]
    out = np.zeros(response.size, dtype=bool)
    out[flat] = True
    return out.reshape(response.shape)


def _fine_grid(start: float, length: int, factor: int) -> np.ndarray:
    """Pixel centres of `length` pixels from `start`, each split into `factor` finer ones."""
    return start + (np.arange(length * factor) - (factor - 1) / 2.0) / factor


def _resample(image: np.ndarray, rows: np.ndarray, cols: np.ndarray, order: int) -> np.ndarray:
    """`image` at the (real-valued) coordinates, interpolated from a local cut only.

    Only the bounding box of the coordinates plus a spline margin is read (and
    prefiltered), so the result does not depend on pixels far away: a dask chunk
    with enough overlap gives the same values as the whole image.
    """
    m = _SPLINE_MARGIN
    r0 = max(0, int(np.floor(rows.min())) - m)
    r1 = min(image.shape[0], int(np.ceil(rows.max())) + m + 1)
    c0 = max(0, int(np.floor(cols.min())) - m)
    c1 = min(image.shape[1], int(np.ceil(cols.max())) + m + 1)
    return ndimage.map_coordinates(image[r0:r1, c0:c1], [rows - r0, cols - c0], order=order,
                                   mode="nearest")


def _window_dots(gray, r0, c0, mask, shift, slant, p: _Params) -> np.ndarray:
    """Dots of the window of `mask`'s shape at (r0, c0), on a grid `p.upsample` finer.

    The window is sampled at column ``col − shift − slant·(row − centre row)``
    (the right image at a coarse shift and disparity gradient; 0, 0 for the left
    tile), with its own filter margin, and the strongest `density` candidates
    under `mask` become dots.
    """
    h, w = mask.shape
    f, pad = p.upsample, p.dot_pad
    rows = _fine_grid(r0 - pad, h + 2 * pad, f)
    cols = _fine_grid(c0 - pad, w + 2 * pad, f)
    if f == 1 and slant == 0:  # whole pixels: a plain cut, edges repeated like the filters
        window = gray[np.clip(rows.astype(np.int64), 0, gray.shape[0] - 1)[:, None],
                      np.clip((cols - shift).astype(np.int64), 0, gray.shape[1] - 1)[None, :]]
    else:
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        window = _resample(gray, rr, cc - shift - slant * (rr - (r0 + (h - 1) / 2.0)), order=3)
    response, candidates = _dot_candidates(window, p.dots, p.sigma * f)
    inner = (slice(pad * f, (pad + h) * f), slice(pad * f, (pad + w) * f))
    fine_mask = np.repeat(np.repeat(mask, f, axis=0), f, axis=1)
    count = max(1, round(p.density * int(mask.sum())))
    return _strongest(response[inner], candidates[inner] & fine_mask, count)


def stereo_dots(image, density: float = 0.025, dots: str = "blobs", *, sigma: float = 1.0,
                average: int = 0, upsample: int = 1) -> np.ndarray:
    """Convert a gray image to dots the way :func:`tile_map` does for one tile.

    Parameters
    ----------
    image : array_like, 2-D (or RGB/RGBA)
    density : float, optional
        Most dots, as a fraction of the (input) pixels.
    dots : {"blobs", "corners", "highpass"}, optional
        ``"blobs"``: local maxima (3×3) of the negative Laplacian of Gaussian at
        scale `sigma` (bright blobs), strongest first. ``"corners"``: local maxima
        of the Harris corner response at scale `sigma`. Both give fewer than
        `density` where the image has little structure. ``"highpass"``: the
        paper's 3×3 Laplacian, strongest first, as :func:`~napari_moire.to_dots`.
    sigma : float, optional
        Scale of the blob or corner response, px.
    average : int, optional
        Side of a mean filter applied first (see :func:`~napari_moire.enhance`).
    upsample : int, optional
        Make the dots on a grid this many times finer than the pixels (cubic
        interpolation of the gray image): dot positions get that much finer, which
        is what makes the Moiré step of :func:`tile_map` precise.

    Returns
    -------
    ndarray of bool
        The gray shape of `image`, times `upsample` along each axis.

    Examples
    --------
    >>> from skimage.data import camera
    >>> dots = stereo_dots(camera()[:128, :128], density=0.05)
    >>> dots.shape, bool(0 < dots.mean() <= 0.05)
    ((128, 128), True)
    >>> stereo_dots(camera()[:64, :64], upsample=2).shape
    (128, 128)
    """
    density = check_fraction(density, "density")
    dots = _check_dots(dots)
    upsample = check_upsample(upsample)
    gray = enhance(image, average=average)
    sigma = check_blob_scale(sigma, "sigma", min(gray.shape), "the image's shorter side")
    if upsample > 1:
        rr, cc = np.meshgrid(_fine_grid(0, gray.shape[0], upsample),
                             _fine_grid(0, gray.shape[1], upsample), indexing="ij")
        gray = ndimage.map_coordinates(gray, [rr, cc], order=3, mode="nearest")
    response, candidates = _dot_candidates(gray, dots, sigma * upsample)
    return _strongest(response, candidates, max(1, round(density * gray.size / upsample**2)))


def _check_dots(dots) -> str:
    if dots not in DOT_METHODS:
        raise ValueError(f"dots must be one of {', '.join(map(repr, DOT_METHODS))}, got {dots!r}")
    return dots


@dataclass(frozen=True)
class _Params:
    tile: int
    min_disparity: int
    max_disparity: int
    angle: float
    dots: str
    density: float
    sigma: float
    average: int
    min_confidence: float
    max_residual: float
    upsample: int
    slants: tuple

    @property
    def dot_pad(self) -> int:
        """Pixels around a dot window that its filter reads (Gaussian truncated at 4σ)."""
        return math.ceil(4 * self.sigma) + 2

    @property
    def shear(self) -> int:
        """Most columns a sheared window moves at its top or bottom row."""
        return math.ceil(max(abs(s) for s in self.slants) * (self.tile / 2 + self.dot_pad))

    @property
    def margin(self) -> int:
        """Pixels around a region that its filters and windows read (average, corners,
        blur, sheared dot windows)."""
        coarse = math.ceil(4 * self.sigma) + 2 + math.ceil(4 * COARSE_SIGMA) + 2
        dots = self.dot_pad + self.shear + _SPLINE_MARGIN + 1
        return self.average + max(coarse, dots)


def _slants(max_slant: float, tile: int) -> tuple:
    """Disparity gradients (px per row) the coarse search tries: steps of 4 / tile, so the
    nearest one leaves at most half a step, 1 px of disparity, at the tile's top or bottom."""
    step = 4.0 / tile
    n = int(round(max_slant / step))
    return tuple(float(k * step) for k in range(-n, n + 1))


def _prepare(gray: np.ndarray, p: _Params):
    """The (averaged) gray image, for the dots, and its blurred corner map, for the search."""
    if p.average > 1:
        gray = ndimage.uniform_filter(gray, size=p.average, mode="reflect")
    corners = _local_maxima(_harris(gray, p.sigma))
    return gray, ndimage.gaussian_filter(corners.astype(np.float64), COARSE_SIGMA)


def _zncc(template: np.ndarray, mask: np.ndarray, strip: np.ndarray, width: int) -> np.ndarray:
    """Normalised correlation of `template` (under `mask`) with every window of `strip`.

    Window k is ``strip[:, k:k + width]``; returns one value per window.
    """
    m = mask.astype(np.float64)
    n = m.sum()
    a = (template - (template * m).sum() / n) * m
    windows = sliding_window_view(strip, width, axis=1)  # (rows, k, width)
    cov = np.einsum("ij,ikj->k", a, windows)
    s1 = np.einsum("ij,ikj->k", m, windows)
    s2 = np.einsum("ij,ikj->k", m, windows * windows)
    var_b = np.maximum(s2 - s1 * s1 / n, 0.0)
    var_a = float((a * a).sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        z = cov / np.sqrt(var_a * var_b)
    return np.where(var_b > 1e-12 * max(var_a, 1e-300), np.nan_to_num(z, nan=-1.0), -1.0)


def _coarse_candidates(l_coarse, r_coarse, r0, r1, c0, c1, mask, d_lo, d_hi, p: _Params):
    """Coarse matches of a tile, one per slant: ``(correlation, slant, shift, fraction)``.

    For each slant s the right corner map is sheared (row r moved by
    s·(r − centre row)) and correlated with the tile at every shift; a peak
    inside the range is refined by a parabola. Returns the candidates whose peak
    is inside the range, and the status when none is.
    """
    w = c1 - c0
    template = l_coarse[r0:r1, c0:c1]
    centre_row = r0 + (r1 - r0 - 1) / 2.0
    found, status = [], _AT_LIMIT
    for slant in p.slants:
        if slant == 0:
            strip = r_coarse[r0:r1, c0 - d_hi : c0 - d_lo + w]
        else:
            rr, cc = np.mgrid[r0:r1, c0 - d_hi : c0 - d_lo + w].astype(np.float64)
            strip = _resample(r_coarse, rr, cc - slant * (rr - centre_row), order=1)
        scores = _zncc(template, mask, strip, w)[::-1]  # D = d_lo .. d_hi
        best = int(np.argmax(scores))
        if 0 < best < len(scores) - 1:
            below, peak, above = scores[best - 1 : best + 2]
            curvature = below - 2 * peak + above
            fraction = 0.5 * (below - above) / curvature if curvature < 0 else 0.0
            found.append((float(peak), slant, d_lo + best, float(np.clip(fraction, -0.5, 0.5))))
        elif slant == 0:
            # The plain window's best match at the end of the range: the tile's disparity
            # may lie beyond it, and a sheared window's interior peak would be a guess.
            shift = d_lo + best
            return [], _AT_LIMIT if shift in (p.min_disparity, p.max_disparity) else _NO_ROOM
    return found, status


def _rings(left_dots, right_dots, fraction, p: _Params):
    """Fit the ring centre of a tile pair from the coarse guess.

    Returns ``(residual vector (row, col), confidence, gradient (row, col), offset)``
    in image pixels, the vector None when the fit fails. The vector is the mean over
    the dot pairs, so it holds where the left dots are on average: `offset`, their
    centroid's offset from the tile centre.
    """
    f = p.upsample
    h, w = left_dots.shape
    center = np.array([(h - 1) / 2.0, (w - 1) / 2.0])
    bases = np.argwhere(left_dots).astype(np.float64)
    partners = np.argwhere(rotate_dots(right_dots, p.angle, center))
    start = fixed_point_from_disparity((0.0, fraction * f), p.angle, center)
    fit = fit_ring_center(known_apart(bases, partners), start, p.angle)
    q, support, chance = fit.center, fit.evidence.support, fit.evidence.chance
    if fit.inliers == 0:
        return None, 0.0, np.full(2, np.nan), np.zeros(2)
    # The shared acceptance rule (rings.RingEvidence.reason) decides first.
    confidence = (support - chance) / math.sqrt(max(chance, 1.0)) if not (
        fit.evidence.reason()) else 0.0
    vector = disparity_from_fixed_point(q, p.angle, center) / f
    offset = (bases.mean(axis=0) - center) / f
    return vector, confidence, _half_gradient(bases, partners, q, center, p), offset


def _half_gradient(bases, partners, q, center, p: _Params) -> np.ndarray:
    """Disparity gradient (per row, per col) from the rings of each half of the tile.

    The left dots of the top and bottom halves (then the left and right ones) are
    fitted on their own from the tile's centre q; the difference of the halves'
    disparities over the distance between their dots is the gradient. A half has
    half the tile's variation of disparity, so its fit, which assumes one
    disparity, is far less truncated by the pairing tolerance than a fit of the
    pairs of the whole tile would be. NaN where a half has no rings.
    """
    gradient = np.full(2, np.nan)
    for axis in (0, 1):
        disparity, position = [], []
        for half in (bases[:, axis] < center[axis], bases[:, axis] >= center[axis]):
            if half.sum() < MIN_DOTS // 2:
                break
            fit = fit_ring_center(known_apart(bases[half], partners), q, p.angle)
            if fit.inliers == 0:
                break
            disparity.append(disparity_from_fixed_point(fit.center, p.angle, center)[1])
            position.append(bases[half, axis].mean())
        else:
            gradient[axis] = (disparity[1] - disparity[0]) / (position[1] - position[0])
    return gradient


def _measure_region(left, right, box, mask, col_offset, width_total, p: _Params) -> np.ndarray:
    """One region's record (see ``_FIELDS``), from prepared left/right blocks.

    `box` is (row0, col0, row1, col1) in block coordinates, `col_offset` the global
    column of block column 0, `width_total` the image width.
    """
    (l_gray, l_coarse), (r_gray, r_coarse) = left, right
    r0, c0, r1, c1 = box
    w = c1 - c0
    record = np.full(len(_FIELDS), np.nan)
    record[_FIELDS.index("n_dots")] = 0
    g0 = c0 + col_offset
    d_lo = max(p.min_disparity, g0 + w - width_total)
    d_hi = min(p.max_disparity, g0)
    if d_hi - d_lo < 2:
        record[-1] = _NO_ROOM
        return record
    found, status = _coarse_candidates(l_coarse, r_coarse, r0, r1, c0, c1, mask, d_lo, d_hi, p)
    if not found:
        record[-1] = status
        return record
    # The best-correlating window, and the unsheared one if that is another candidate.
    tries = sorted({max(found), *(c for c in found if c[1] == 0)}, reverse=True)
    record[2], record[3] = tries[0][2], tries[0][0]
    left_dots = _window_dots(l_gray, r0, c0, mask, 0.0, 0.0, p)
    best = None
    n_dots = 0
    for correlation, slant, shift, fraction in tries:
        right_dots = _window_dots(r_gray, r0, c0, mask, float(shift), slant, p)
        count = min(int(left_dots.sum()), int(right_dots.sum()))
        n_dots = max(n_dots, count)
        if count < MIN_DOTS:
            continue
        vector, confidence, gradient, offset = _rings(left_dots, right_dots, fraction, p)
        if best is None or (vector is not None, confidence) > (best[0] is not None, best[1]):
            best = (vector, confidence, gradient, offset, slant, shift, correlation)
    record[5] = n_dots
    if best is None:
        record[-1] = _FEW_DOTS
        return record
    vector, confidence, gradient, offset, slant, shift, correlation = best
    record[2], record[3], record[4] = shift, correlation, confidence
    if vector is None or confidence < p.min_confidence:
        record[-1] = _WEAK
        return record
    if float(np.hypot(*vector)) > p.max_residual:
        record[-1] = _FAR
        return record
    # Along an axis where the tile is slanted (the disparity changes by more than
    # SLANTED px from its centre to its edge), carry the dots' mean disparity to the
    # tile centre; below that the correction would be smaller than its own noise.
    slanted = np.isfinite(gradient) & (np.abs(gradient) * mask.shape / 2.0 > SLANTED)
    centring = -float(np.sum(np.where(slanted, gradient * offset, 0.0)))
    disparity = shift + vector[1] + centring
    # An answer within a pixel of either end of the range may be a truncated peak.
    if not p.min_disparity + 1 <= disparity <= p.max_disparity - 1:
        record[-1] = _AT_LIMIT
        return record
    record[0] = disparity
    record[1] = vector[0]
    record[6] = slant + gradient[0]
    record[7] = gradient[1]
    record[-1] = _VALID
    return record


def _spans(length: int, tile: int) -> np.ndarray:
    """(start, stop) of each tile along an axis; the last tile may be shorter."""
    starts = np.arange(0, length, tile)
    return np.stack([starts, np.minimum(starts + tile, length)], axis=1)


def _ext_span(start: int, stop: int, before: int, after: int, length: int) -> tuple[int, int]:
    return max(0, start - before), min(length, stop + after)


def _measure_block(left, right, row_spans, col_spans, origin, width_total, p: _Params,
                   progress=None, done: int = 0, total: int = 0) -> np.ndarray:
    """Records (tile rows, tile cols, fields) of the tiles given by global spans.

    `left`, `right` are gray blocks whose ``[0, 0]`` is global pixel `origin`.
    """
    left = _prepare(as_gray_image(left, "left"), p)
    right = _prepare(as_gray_image(right, "right"), p)
    out = np.empty((len(row_spans), len(col_spans), len(_FIELDS)))
    for i, (r0, r1) in enumerate(row_spans):
        for j, (c0, c1) in enumerate(col_spans):
            box = (r0 - origin[0], c0 - origin[1], r1 - origin[0], c1 - origin[1])
            mask = np.ones((r1 - r0, c1 - c0), dtype=bool)
            out[i, j] = _measure_region(left, right, box, mask, origin[1], width_total, p)
            done += 1
            if progress is not None:
                progress(done, total)
    return out


def _expand(values: np.ndarray, row_spans, col_spans) -> np.ndarray:
    """Paint per-tile `values` (tile rows, tile cols) over the tiles' pixels."""
    rows = np.repeat(np.arange(len(row_spans)), np.diff(row_spans, axis=1)[:, 0])
    cols = np.repeat(np.arange(len(col_spans)), np.diff(col_spans, axis=1)[:, 0])
    return values[rows[:, None], cols[None, :]]


def _expand_block(values, tile, block_info=None):
    shape = block_info[None]["chunk-shape"]
    return np.repeat(np.repeat(values, tile, axis=0), tile, axis=1)[: shape[0], : shape[1]]


def _is_dask(array) -> bool:
    try:
        import dask.array as da
    except ImportError:  # dask is a dependency, but the core must not need it to import
        return False
    return isinstance(array, da.Array)


def _lazy_gray(array, name: str):
    """A 2-D float64 dask array from a 2-D or RGB(A) dask array (values checked per chunk)."""
    if array.dtype == object or not (np.issubdtype(array.dtype, np.number)
                                     or array.dtype == bool):
        raise TypeError(f"{name} must hold real numbers, got dtype {array.dtype}")
    if np.issubdtype(array.dtype, np.complexfloating):
        raise TypeError(f"{name} is complex ({array.dtype}); pass its magnitude or real part")
    if array.ndim == 3 and array.shape[-1] in (3, 4):
        weights = np.array([0.2125, 0.7154, 0.0721])
        array = (array[..., :3].astype(np.float64) * weights).sum(axis=-1)
    if array.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D image (or RGB/RGBA with 3/4 channels last), "
            f"got shape {array.shape}; pass one pair of a stack at a time"
        )
    if min(array.shape) == 0:
        raise ValueError(f"{name} is empty (shape {array.shape}); pass a non-empty image")
    return array.astype(np.float64)


def _chunk_spans(length: int, tile: int, tiles_per_chunk: int) -> list[tuple[int, int]]:
    step = tile * tiles_per_chunk
    return [(s, min(s + step, length)) for s in range(0, length, step)]


def _tiles_per_chunk(chunks, tile: int) -> tuple[int, int]:
    if isinstance(chunks, (int, np.integer)):
        chunks = (chunks, chunks)
    try:
        rows, cols = (int(c) for c in chunks)
    except (TypeError, ValueError):
        raise TypeError(f"chunks must be an int or a (rows, cols) pair, got {chunks!r}") from None
    if rows < 1 or cols < 1:
        raise ValueError(f"chunks must be positive, got {chunks!r}")
    return max(1, round(rows / tile)), max(1, round(cols / tile))


def _lazy_records(left, right, p: _Params, chunks):
    """Per-tile records as a dask array (tile rows, tile cols, fields), one task per chunk."""
    import dask
    import dask.array as da

    height, width = left.shape
    if chunks is None:
        chunks = tuple(int(c[0]) for c in left.chunks)
    per_row, per_col = _tiles_per_chunk(chunks, p.tile)
    before = max(p.max_disparity, 0) + p.margin
    after = max(-p.min_disparity, 0) + p.margin
    measure = dask.delayed(_measure_block, pure=True)
    grid = []
    for r0, r1 in _chunk_spans(height, p.tile, per_row):
        row = []
        rows = _spans(r1 - r0, p.tile) + r0
        er0, er1 = _ext_span(r0, r1, p.margin, p.margin, height)
        for c0, c1 in _chunk_spans(width, p.tile, per_col):
            cols = _spans(c1 - c0, p.tile) + c0
            ec0, ec1 = _ext_span(c0, c1, before, after, width)
            record = measure(left[er0:er1, ec0:ec1], right[er0:er1, ec0:ec1], rows, cols,
                             (er0, ec0), width, p)
            row.append(da.from_delayed(record, shape=(len(rows), len(cols), len(_FIELDS)),
                                       dtype=np.float64))
        grid.append(da.concatenate(row, axis=1))
    return da.concatenate(grid, axis=0), (per_row, per_col)


def _params(tile, min_disparity, max_disparity, angle, dots, density, sigma, average,
            min_confidence, max_residual, upsample, max_slant) -> _Params:
    tile = check_tile(tile)
    if tile < MIN_TILE:
        raise ValueError(
            f"tile must be at least {MIN_TILE} px, got {tile}: a smaller tile holds fewer than "
            f"{MIN_DOTS} dots and can never be valid; for finer detail use the per-pixel map "
            "(disparity_map with method='sgbm')")
    min_disparity = check_int(min_disparity, "min_disparity", minimum=-(2**31))
    max_disparity = check_int(max_disparity, "max_disparity", minimum=-(2**31))
    if max_disparity - min_disparity < 2:
        raise ValueError(
            f"max_disparity ({max_disparity}) must exceed min_disparity ({min_disparity}) "
            "by at least 2 px: the search range must contain the disparities with a margin"
        )
    angle = check_angle(angle)
    upsample = check_upsample(upsample)
    max_slant = check_positive(max_slant, "max_slant", allow_zero=True)
    if max_slant > 1:
        raise ValueError(
            f"max_slant is a disparity gradient in px per row, at most 1, got {max_slant}")
    density = check_fraction(density, "density")
    if density > 0.25:
        raise ValueError(f"density must be at most 0.25, got {density}: two superimposed dot "
                         "images must stay sparse for their rings to show (the default is 0.025)")
    return _Params(tile, min_disparity, max_disparity, angle, _check_dots(dots),
                   density, check_blob_scale(sigma, "sigma", tile, "the tile"),
                   check_int(average, "average", minimum=0),
                   check_positive(min_confidence, "min_confidence", allow_zero=True),
                   check_positive(max_residual, "max_residual"), upsample,
                   _slants(max_slant, tile))


def _grid_geometry(shape, tile):
    row_spans, col_spans = _spans(shape[0], tile), _spans(shape[1], tile)
    r = np.repeat(row_spans, len(col_spans), axis=0)
    c = np.tile(col_spans, (len(row_spans), 1))
    bounds = np.stack([r[:, 0], c[:, 0], r[:, 1], c[:, 1]], axis=1)
    centers = np.stack([(r[:, 0] + r[:, 1] - 1) / 2.0, (c[:, 0] + c[:, 1] - 1) / 2.0], axis=1)
    return row_spans, col_spans, bounds, centers


def _from_records(records, disparity, bounds, centers, grid_shape, labels, p, lazy):
    flat = records.reshape(-1, len(_FIELDS))
    status = flat[:, -1].astype(np.int64)
    valid = status == _VALID
    column = {name: flat[:, k] for k, name in enumerate(_FIELDS)}
    return TileMap(
        disparity=disparity, valid=~np.isnan(disparity),
        tile_centers=centers, tile_disparity=column["disparity"],
        tile_vertical=column["vertical"], tile_gradient=flat[:, 6:8],
        tile_coarse=column["coarse"], tile_correlation=column["correlation"],
        tile_confidence=column["confidence"], tile_dots=column["n_dots"],
        tile_valid=valid, tile_status=status, tile_bounds=bounds, grid_shape=grid_shape,
        labels=labels, tile=p.tile, angle=p.angle, min_disparity=p.min_disparity,
        max_disparity=p.max_disparity, _lazy=lazy,
    )


def tile_map(
    left,
    right,
    tile: int = 48,
    max_disparity: int = 64,
    angle: float = 5.0,
    *,
    min_disparity: int = 0,
    labels=None,
    dots: str = "blobs",
    density: float = 0.025,
    sigma: float = 1.0,
    average: int = 0,
    upsample: int = 2,
    max_slant: float = 0.2,
    min_confidence: float = 3.0,
    max_residual: float = 1.5,
    chunks=None,
    progress=None,
) -> TileMap:
    """Disparity map of a rectified stereo pair: coarse search, then Moiré, per tile.

    Each `tile` × `tile` tile of the left image (or each region of `labels`) gets
    one disparity d = x_left − x_right: the integer shift D that best matches it
    in the right image (normalised correlation of corner maps over
    ``min_disparity .. max_disparity``, also with windows sheared for slanted
    surfaces), plus the sub-pixel residual from the ring centre of the tile's dots
    superimposed on the right window's dots at D, rotated by `angle` about the
    tile centre (see the module docstring). Tiles whose rings are too weak, or
    whose best match lies at the end of the range, are invalid (NaN, with the
    reason in ``tile_status``).

    Parameters
    ----------
    left, right : array_like or dask.array.Array, 2-D (or RGB/RGBA), same shape
        A rectified pair (epipolar lines are rows), any real dtype. Dask arrays
        give a lazy result computed chunk by chunk.
    tile : int, optional
        Tile side, px (>= MIN_TILE, 24; the last row/column of tiles may be smaller).
    max_disparity, min_disparity : int, optional
        The search range of d, px. It must contain the scene's disparities with at
        least a pixel to spare: a best match at either end is not trusted.
    angle : float, optional
        Rotation of the Moiré step, degrees, counter-clockwise positive.
    labels : array_like of int, optional
        A label image (0 = background): one disparity per region instead of per
        tile (computed in memory).
    dots : {"blobs", "corners", "highpass"}, optional
        How gray tiles become dots (:func:`stereo_dots`).
    density : float, optional
        Most dots per tile, as a fraction of its pixels.
    sigma : float, optional
        Scale of the blob (or corner) response, px.
    average : int, optional
        Side of a mean filter applied first (noise suppression), px.
    upsample : int, optional
        The dots are made on a grid this many times finer than the pixels (1 to
        4): dot positions, and so the ring centre, get that much finer.
    max_slant : float, optional
        Largest disparity gradient (px of disparity per row, e.g. a floor) for
        which sheared windows are tried; 0 searches unsheared windows only.
    min_confidence : float, optional
        k of the validity test: the rings must pair more than
        chance + k·sqrt(chance) dots. The default 3 keeps false tiles on unrelated
        images below about 1 % (docs/stereo.md).
    max_residual : float, optional
        Largest residual disparity the Moiré step may add to the coarse shift, px.
    chunks : int or (int, int), optional
        Process in chunks of about this many pixels (rounded to whole tiles) with
        dask, lazily; the default for dask inputs is their own chunking.
    progress : callable, optional
        ``progress(done, total)`` after each tile (in-memory runs only).

    Returns
    -------
    TileMap
        ``.disparity`` (the input's shape, NaN where invalid), ``.valid``, and per
        tile ``.tile_centers`` (row, col), ``.tile_disparity``,
        ``.tile_gradient``, ``.tile_confidence``, ``.tile_valid``, ``.tile_status``...

    Examples
    --------
    >>> from napari_moire.stereo import textured_stereo_pair
    >>> left, right = textured_stereo_pair((96, 192), 14.4, seed=7)  # d = 14.4 px
    >>> result = tile_map(left, right, tile=48, max_disparity=30)
    >>> result.disparity.shape, result.grid_shape
    ((96, 192), (2, 4))
    >>> d = result.tile_disparity[result.tile_valid]
    >>> bool(len(d) >= 4 and np.all(np.abs(d - 14.4) < 0.2))
    True
    """
    check_tile(tile, image_extent(left))
    p = _params(tile, min_disparity, max_disparity, angle, dots, density, sigma, average,
                min_confidence, max_residual, upsample, max_slant)
    check_progress(progress)
    lazy = chunks is not None or _is_dask(left) or _is_dask(right)
    if labels is not None:
        return _region_map(left, right, labels, p, progress)
    if lazy:
        return _lazy_map(left, right, p, chunks)
    left = as_gray_image(left, "left")
    right = as_gray_image(right, "right")
    check_same_shape(left, right, ("left", "right"))
    row_spans, col_spans, bounds, centers = _grid_geometry(left.shape, p.tile)
    records = _measure_block(left, right, row_spans, col_spans, (0, 0), left.shape[1], p,
                             progress, 0, len(bounds))
    disparity = _expand(records[..., 0], row_spans, col_spans)
    return _from_records(records, disparity, bounds, centers,
                         (len(row_spans), len(col_spans)), None, p, False)


def _lazy_map(left, right, p: _Params, chunks) -> TileMap:
    import dask.array as da

    left = _lazy_gray(da.asarray(left), "left")
    right = _lazy_gray(da.asarray(right), "right")
    check_same_shape(left, right, ("left", "right"))
    records, (per_row, per_col) = _lazy_records(left, right, p, chunks)
    row_spans, col_spans, bounds, centers = _grid_geometry(left.shape, p.tile)
    pixel_chunks = tuple(
        tuple(b - a for a, b in _chunk_spans(n, p.tile, k))
        for n, k in zip(left.shape, (per_row, per_col), strict=True)
    )
    disparity = da.map_blocks(_expand_block, records[..., 0], p.tile, chunks=pixel_chunks,
                              dtype=np.float64)
    return _from_records(records, disparity, bounds, centers,
                         (len(row_spans), len(col_spans)), None, p, True)


def _region_map(left, right, labels, p: _Params, progress) -> TileMap:
    left = as_gray_image(np.asarray(check_unmasked(left, "left")), "left")
    right = as_gray_image(np.asarray(check_unmasked(right, "right")), "right")
    check_same_shape(left, right, ("left", "right"))
    labels = np.asarray(labels)
    if labels.shape != left.shape:
        raise ValueError(f"labels {labels.shape} must have the shape of the images {left.shape}")
    if not (np.issubdtype(labels.dtype, np.integer) or labels.dtype == bool):
        raise TypeError(f"labels must be an integer label image, got dtype {labels.dtype}")
    labels = labels.astype(np.int64)
    values = np.unique(labels[labels > 0])
    prepared = (_prepare(left, p), _prepare(right, p))
    records = np.empty((len(values), len(_FIELDS)))
    bounds = np.zeros((len(values), 4), dtype=np.int64)
    centers = np.zeros((len(values), 2))
    disparity = np.full(left.shape, np.nan)
    for k, value in enumerate(values):
        region = labels == value
        rows, cols = np.nonzero(region)
        r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        bounds[k] = (r0, c0, r1, c1)
        centers[k] = (rows.mean(), cols.mean())
        records[k] = _measure_region(*prepared, (r0, c0, r1, c1), region[r0:r1, c0:c1], 0,
                                     left.shape[1], p)
        disparity[region] = records[k, 0]
        if progress is not None:
            progress(k + 1, len(values))
    return _from_records(records, disparity, bounds, centers, None, values, p, False)
