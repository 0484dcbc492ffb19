"""Sub-pixel refinement of a coarse per-pixel disparity map: Moiré, or Lucas–Kanade.

Both start from the same step: the right image is *pre-warped* by the coarse
map, ``R'(x) = R(x − d₀(x))``, so that ``R'(x) = L(x + r(x))`` with the residual
r = d − d₀ small (SGBM's answer is within a pixel where it is right). Then:

- **Moiré** (:func:`moire_residual`): in overlapping `window` × `window`
  windows (stride window / 2) both images become dots (local maxima of the
  negative Laplacian of Gaussian on a grid twice as fine,
  :func:`~napari_moire.stereo.stereo_dots`' ``"blobs"``), the pre-warped
  window's dots are rotated by `angle` about the window centre, and the ring
  centre q* of the superimposed pair is fitted from the window centre (where
  r = 0 puts it) by :func:`~napari_moire.rings.fit_ring_center`; the residual
  is δ = (I − A⁻¹)(q* − c) (METHOD.md §3; Hadi 2002, eq. 5), kept when the
  rings stand out from chance. Each pixel gets the tent-weighted mean of the
  kept windows around it.
- **Lucas–Kanade** (:func:`lk_residual`): the Gauss–Newton step of the
  Gaussian-weighted sum of squared differences of the high-passed images,
  Σ g·(R' − L) / Σ g², iterated, per pixel.

References
----------
S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications", KOMMIT 2002.
B. D. Lucas and T. Kanade, "An iterative image registration technique with an
application to stereo vision", IJCAI 1981.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from ..geometry import disparity_from_fixed_point, rotation_matrix
from ..rings import fit_ring_center, known_apart
from ._tiles import MIN_DOTS, _local_maxima, _strongest

__all__ = ["LK_ITERATIONS", "LK_SIGMA", "MAX_STEP", "lk_residual", "moire_residual",
           "moire_windows", "prewarp"]

#: Largest sub-pixel step (px) a refinement may take; a larger one means the coarse
#: match is doubtful, and the pixel is rejected.
MAX_STEP = 1.0
#: Gaussian window (sigma, px) of the Lucas–Kanade sums, and of its high-pass filter.
LK_SIGMA = 4.0
#: Gauss–Newton iterations of the Lucas–Kanade step.
LK_ITERATIONS = 3
#: Fine grid of the Moiré dots (times the pixel grid) and their Laplacian-of-Gaussian scale.
_UPSAMPLE = 2
_DOT_SIGMA = 1.0


def prewarp(right: np.ndarray, coarse: np.ndarray) -> np.ndarray:
    """The right image sampled at x − d₀(x) (cubic; d₀ = 0 where the map is NaN)."""
    rows, cols = np.mgrid[: right.shape[0], : right.shape[1]].astype(np.float32)
    shift = np.nan_to_num(coarse).astype(np.float32)
    return cv2.remap(right.astype(np.float32), cols - shift, rows, cv2.INTER_CUBIC,
                     borderMode=cv2.BORDER_REPLICATE)


def _highpass(image: np.ndarray) -> np.ndarray:
    return image - cv2.GaussianBlur(image, (0, 0), LK_SIGMA)


def lk_residual(left: np.ndarray, right: np.ndarray, coarse: np.ndarray) -> np.ndarray:
    """Residual r (px) of each pixel of `coarse` by Lucas–Kanade (NaN where coarse is).

    `left`, `right` are float gray images; the images are high-passed (sigma
    ``LK_SIGMA``) so that a brightness difference between the views does not
    bias the step, and each step is clipped to ±0.5 px.
    """
    known = np.isfinite(coarse)
    weight = known.astype(np.float32)
    high_left = _highpass(left.astype(np.float32))
    high_right = _highpass(right.astype(np.float32))
    slope = cv2.Sobel(high_right, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    rows, cols = np.mgrid[: left.shape[0], : left.shape[1]].astype(np.float32)
    estimate = np.nan_to_num(coarse).astype(np.float32)
    for _ in range(LK_ITERATIONS):
        x = cols - estimate
        warped = cv2.remap(high_right, x, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        g = cv2.remap(slope, x, rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        numerator = cv2.GaussianBlur(g * (warped - high_left) * weight, (0, 0), LK_SIGMA)
        denominator = cv2.GaussianBlur(g * g * weight, (0, 0), LK_SIGMA)
        estimate = estimate + np.clip(numerator / np.maximum(denominator, 1e-12), -0.5, 0.5)
    return np.where(known, estimate - np.nan_to_num(coarse), np.nan).astype(np.float32)


def moire_windows(start: int, stop: int, length: int, window: int) -> np.ndarray:
    """Starts of the Moiré windows along an axis whose centres bracket ``start .. stop``.

    Windows sit on a global grid (starts at multiples of window / 2 that fit in
    `length`), so a block of the image and the whole image use the same ones.
    """
    stride = window // 2
    starts = np.arange(0, max(length - window, 0) + 1, stride)
    centres = starts + (window - 1) / 2.0
    return starts[(centres >= start - stride) & (centres <= stop - 1 + stride)]


def _fine(image: np.ndarray) -> np.ndarray:
    """The image on a grid `_UPSAMPLE` times finer: fine pixel i covers (i − ½)/2 (cubic)."""
    return cv2.resize(image.astype(np.float32), None, fx=_UPSAMPLE, fy=_UPSAMPLE,
                      interpolation=cv2.INTER_CUBIC).astype(np.float64)


def _blob_response(fine: np.ndarray):
    """(response, candidates, sub-pixel offsets (2, rows, cols)) of a fine gray image.

    The offsets place each local maximum by a parabola through the response along
    each axis, so that dots are not rounded to the fine grid.
    """
    response = -ndimage.gaussian_laplace(fine, _DOT_SIGMA * _UPSAMPLE, mode="nearest")
    padded = np.pad(response, 1, mode="edge")
    offsets = np.zeros((2,) + response.shape)
    for axis, (before, after) in enumerate(((padded[:-2, 1:-1], padded[2:, 1:-1]),
                                            (padded[1:-1, :-2], padded[1:-1, 2:]))):
        curvature = before - 2 * response + after
        with np.errstate(invalid="ignore", divide="ignore"):
            offset = np.where(curvature < 0, 0.5 * (before - after) / curvature, 0.0)
        offsets[axis] = np.clip(offset, -0.5, 0.5)
    return response, _local_maxima(response), offsets


def _positions(dots: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    rows, cols = np.nonzero(dots)
    return np.column_stack([rows + offsets[0][rows, cols], cols + offsets[1][rows, cols]])


def _window_residual(left, right, r0, c0, window, count, angle):
    """Residual (row, col) of one window from its rings, or None when they are not real."""
    f = _UPSAMPLE
    box = (slice(r0 * f, (r0 + window) * f), slice(c0 * f, (c0 + window) * f))
    left_dots = _strongest(left[0][box], left[1][box], count)
    right_dots = _strongest(right[0][box], right[1][box], count)
    if min(int(left_dots.sum()), int(right_dots.sum())) < MIN_DOTS:
        return None
    center = np.full(2, (window * f - 1) / 2.0)
    bases = _positions(left_dots, left[2][(slice(None), *box)])
    partners = ((_positions(right_dots, right[2][(slice(None), *box)]) - center)
                @ rotation_matrix(angle).T + center)
    fit = fit_ring_center(known_apart(bases, partners), center, angle)
    if fit.evidence.reason():  # the shared acceptance rule: are these rings real?
        return None
    vector = disparity_from_fixed_point(fit.center, angle, center) / f
    return vector if float(np.hypot(*vector)) <= MAX_STEP else None


def moire_residual(left, right, coarse, origin, box, shape, window, angle, density):
    """Residual r (px) of each pixel of `box` by Moiré windows (a generator).

    `left`, `right` are float gray blocks whose ``[0, 0]`` is global pixel
    `origin`, of an image of `shape`; `coarse` is the block's coarse map and
    `box` (row0, col0, row1, col1) the part of the block to refine, in block
    coordinates. Yields once per row of windows; returns ``(residual, refined)``
    for `box`: the residual (0 where no window around a pixel had real rings,
    NaN where `coarse` is NaN) and where a window did.
    """
    r0, c0, r1, c1 = box
    rows = moire_windows(r0 + origin[0], r1 + origin[0], shape[0], window) - origin[0]
    cols = moire_windows(c0 + origin[1], c1 + origin[1], shape[1], window) - origin[1]
    warped = prewarp(right, coarse)
    dots = [_blob_response(_fine(image)) for image in (left, warped)]
    count = max(1, round(density * window * window))  # dots per window, as stereo_dots
    grid = np.full((len(rows), len(cols)), np.nan)
    for i, wr in enumerate(rows):
        for j, wc in enumerate(cols):
            known = np.isfinite(coarse[wr : wr + window, wc : wc + window]).mean()
            if known < 0.5:
                continue
            vector = _window_residual(dots[0], dots[1], wr, wc, window, count, angle)
            if vector is not None:
                grid[i, j] = vector[1]
        yield
    return _spread(grid, rows, cols, box, window, coarse)


def _spread(grid, rows, cols, box, window, coarse):
    """Per-pixel residuals of `box`: tent-weighted mean of the kept windows around each."""
    r0, c0, r1, c1 = box
    stride = window // 2
    kept = np.isfinite(grid)
    u = (np.arange(r0, r1) - rows[0] - (window - 1) / 2.0) / stride if len(rows) else None
    v = (np.arange(c0, c1) - cols[0] - (window - 1) / 2.0) / stride if len(cols) else None
    if u is None or v is None or not kept.any():
        residual = np.zeros((r1 - r0, c1 - c0))
        refined = np.zeros((r1 - r0, c1 - c0), dtype=bool)
    else:
        uu, vv = np.meshgrid(np.clip(u, 0, len(rows) - 1), np.clip(v, 0, len(cols) - 1),
                             indexing="ij")
        total = ndimage.map_coordinates(np.where(kept, grid, 0.0), [uu, vv], order=1)
        weight = ndimage.map_coordinates(kept.astype(np.float64), [uu, vv], order=1)
        refined = weight > 1e-9
        residual = np.where(refined, total / np.where(refined, weight, 1.0), 0.0)
    known = np.isfinite(coarse[r0:r1, c0:c1])
    return np.where(known, residual, np.nan).astype(np.float32), refined & known
