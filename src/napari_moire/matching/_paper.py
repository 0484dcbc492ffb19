"""The paper's matching rule: local lines crossing at the centre of the superimposed image."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validate import MAX_DOT_FRACTION
from ..hough import find_ring_centers
from ._settings import Settings

#: The paper's detection threshold, lines, for the windows of its 128×128 random-dot
#: images, all of which hold dots: 25 of 64 windows (39 %).
PAPER_THRESHOLD = 25.0
PAPER_WINDOWS = 64

#: A window holds dots when it holds this many of the superimposed image's: the two
#: dot pairs a local line needs.
WINDOW_MIN_DOTS = 4


@dataclass(frozen=True)
class PaperCount:
    """What the paper's rule counted.

    ``lines``: the smoothed accumulator's maximum within smoothing/2 of the centre;
    ``at_centre``: whether that is the accumulator's strongest peak; ``windows``:
    windows that hold dots (at least WINDOW_MIN_DOTS); ``needed``: the lines a match
    needs, 25 per 64 such windows (or the user's threshold).
    """

    lines: float
    at_centre: bool
    windows: int
    needed: float


def windows_with_dots(moire: np.ndarray, window: int) -> int:
    """Windows of the superimposed image that hold at least WINDOW_MIN_DOTS dots."""
    rows, cols = (-(-n // window) * window for n in moire.shape)
    padded = np.zeros((rows, cols), dtype=np.int64)
    padded[: moire.shape[0], : moire.shape[1]] = moire
    counts = padded.reshape(rows // window, window, cols // window, window).sum(axis=(1, 3))
    return int(np.count_nonzero(counts >= WINDOW_MIN_DOTS))


def paper_count(moire: np.ndarray, s: Settings, required: bool) -> PaperCount:
    """Count the paper's way; NaN lines where the Hough stage does not apply.

    The stage does not apply when the image is smaller than a window or its dots
    are too dense; with `required` (``method="paper"``) find_ring_centers then says why.
    """
    windows = windows_with_dots(moire, s.window)
    needed = s.threshold if s.threshold is not None else (
        PAPER_THRESHOLD * windows / PAPER_WINDOWS)
    if not required and (min(moire.shape) < s.window or moire.mean() > MAX_DOT_FRACTION):
        return PaperCount(float("nan"), False, windows, needed)
    rings = find_ring_centers(moire, max_centers=1, window=s.window, angle_step=s.angle_step,
                              smoothing=s.smoothing, threshold=0.0, refine=False)
    acc = rings.accumulator
    grid = [np.asarray(rings.accumulator_origin)[k] + rings.accumulator_scale * np.arange(n)
            for k, n in enumerate(acc.shape)]
    near = np.hypot(grid[0][:, None] - s.center[0],
                    grid[1][None, :] - s.center[1]) <= max(s.smoothing / 2.0,
                                                           rings.accumulator_scale)
    lines = float(acc[near].max())
    return PaperCount(lines, bool(lines >= acc.max()), windows, float(needed))


def decide_paper(count: PaperCount, s: Settings) -> tuple[bool, str]:
    """The paper's decision: the centre holds the accumulator's peak, of enough lines."""
    if count.windows == 0:
        return False, (f"no match: no {s.window}x{s.window} window holds {WINDOW_MIN_DOTS} "
                       "dots, so no local line can be found")
    if not count.lines >= count.needed:
        return False, (
            f"no match: {count.lines:.1f} local lines cross at the centre, {count.needed:.1f} "
            f"are needed ({PAPER_THRESHOLD:g} per {PAPER_WINDOWS} of the {count.windows} "
            "windows that hold dots)"
        )
    if not count.at_centre:
        return False, (
            "no match: the accumulator's strongest peak is not at the centre "
            f"(within {s.smoothing / 2:g} px of row {s.center[0]:.1f}, col {s.center[1]:.1f})"
        )
    return True, ""
