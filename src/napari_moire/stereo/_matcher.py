"""The coarse per-pixel matcher: OpenCV StereoSGBM both ways, and the left–right check.

The left view's disparities come from :func:`cv2.StereoSGBM` in the standard
configuration (block 5, P1 = 8·c·25, P2 = 32·c·25 for c channels, uniqueness
10, speckle filter 100 / 2), with OpenCV's own left–right test off: the right
view's map is computed too (the flipped pair) and the check is made here, so
that a pixel that fails it is told apart as *occluded* (the right view sees a
nearer surface there) or *inconsistent* (a mismatch), as in Hirschmüller's
semi-global matching.

References
----------
H. Hirschmüller, "Stereo processing by semiglobal matching and mutual
information", IEEE TPAMI 30(2), 2008.
"""

from __future__ import annotations

import cv2
import numpy as np

from ._threads import run_all

__all__ = ["SGBM_BLOCK", "lr_check", "search_width", "sgbm"]

#: Matching block side of the SGBM cost (px), as in the standard configuration.
SGBM_BLOCK = 5


def search_width(min_disparity: int, max_disparity: int) -> int:
    """SGBM's numDisparities for the range: the range's length rounded up to 16."""
    return int(np.ceil((max_disparity - min_disparity + 1) / 16.0) * 16)


def _matcher(min_disparity: int, max_disparity: int, channels: int):
    block = SGBM_BLOCK
    return cv2.StereoSGBM_create(
        minDisparity=int(min_disparity),
        numDisparities=search_width(min_disparity, max_disparity),
        blockSize=block, P1=8 * channels * block**2, P2=32 * channels * block**2,
        uniquenessRatio=10, speckleWindowSize=100, speckleRange=2, disp12MaxDiff=-1,
        mode=cv2.STEREO_SGBM_MODE_SGBM)


def _view_map(matcher, left: np.ndarray, right: np.ndarray, min_disparity: int,
              ) -> np.ndarray:
    """``matcher.compute(left, right)`` in px (float32, NaN where it has no answer)."""
    fixed = matcher.compute(left, right)
    out = fixed.astype(np.float32)
    out *= np.float32(1 / 16)  # OpenCV's 4 fractional bits; exact (a power of two)
    out[fixed <= (min_disparity - 1) * 16] = np.nan
    return out


def sgbm(left: np.ndarray, right: np.ndarray, min_disparity: int, max_disparity: int,
         threads: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Disparities of the left view and of the right view (float32, NaN where none).

    `left`, `right` are uint8, 2-D or (rows, cols, 3). The right view's map is
    indexed by right-image pixels: ``right_map[r, x_r]`` is the disparity of the
    right pixel x_r, whose left partner is at x_r + d. With ``threads=2`` the two
    views are matched at once, in this thread and one more (OpenCV releases the
    GIL, and StereoSGBM's ``MODE_SGBM`` runs on one core); the maps are the same.
    """
    channels = 1 if left.ndim == 2 else left.shape[2]
    # One matcher per view: a matcher's working buffers are not shared across threads.
    matchers = [_matcher(min_disparity, max_disparity, channels) for _ in range(2)]
    # The right view's map: the mirrored pair, mirrored back (disparities stay positive).
    mirrored = (np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]))
    left_map, right_map = run_all(
        [lambda: _view_map(matchers[0], left, right, min_disparity),
         lambda: _view_map(matchers[1], *mirrored, min_disparity)], threads)
    return left_map, right_map[:, ::-1]


def lr_check(left_map: np.ndarray, right_map: np.ndarray, tolerance: float,
             blind: np.ndarray | None = None):
    """Left–right consistency of a left-view map against the right view's.

    Returns ``(difference, occluded, inconsistent)``: |d_left − d_right| at each
    left pixel's partner (NaN where either is missing), and the pixels that fail
    the check because the right view holds a larger disparity there (a nearer
    surface hides the left pixel: an occlusion) or for any other reason (a
    mismatch, or no right-view answer). `blind` (one bool per column) marks
    right-image columns whose own search leaves the image: a left pixel whose
    partner has no answer there is not checked, rather than failed.
    """
    cols = left_map.shape[1]
    known = np.isfinite(left_map)
    partner = np.rint(np.arange(cols)[None, :] - np.where(known, left_map, 0)).astype(np.intp)
    clipped = np.clip(partner, 0, cols - 1)
    inside = known & (partner == clipped)
    seen = np.take_along_axis(right_map, clipped, axis=1).astype(np.float32, copy=False)
    seen[~inside] = np.nan
    difference = np.abs(left_map - seen)
    fails = known & ~(difference <= tolerance)
    if blind is not None:
        fails &= ~(np.isnan(seen) & inside & blind[clipped])
    occluded = fails & (seen > left_map + tolerance)
    return difference, occluded, fails & ~occluded
