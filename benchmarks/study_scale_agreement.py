"""Study (issue 9): how far each scale's accepted fit lands from the one-scale answer that
``measure_disparity`` averages it with (``disparity.across_scales``), on the real tiles of
``bench_real_tiles.py`` (seed 0): the quantiles of the distance, and how many fits lie
beyond ``disparity.SCALE_AGREEMENT`` (left out of the average). Prints only.

Run: ``python benchmarks/study_scale_agreement.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from skimage.color import rgb2gray

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_real_tiles as bench  # noqa: E402
import napari_moire as nm  # noqa: E402
from napari_moire import disparity  # noqa: E402
from napari_moire.geometry import disparity_from_fixed_point  # noqa: E402


def distances(seed: int = 0) -> np.ndarray:
    """Distance (px) of every accepted refit from the answer it refines."""
    found, answer = [], {}
    refits, across = disparity._refits, disparity.across_scales

    def recording_refits(scale_points, start, matrix, angle, center):
        fits = refits(scale_points, start, matrix, angle, center)
        for fit in fits:
            if fit is not None:
                vector = disparity_from_fixed_point(fit.center, angle, np.asarray(center, float))
                found.append(float(np.hypot(*(vector - answer["vector"]))))
        return fits

    def recording_across(result, *args, **kwargs):
        answer["vector"] = result.vector
        return across(result, *args, **kwargs)

    disparity._refits, disparity.across_scales = recording_refits, recording_across
    try:
        rng = np.random.default_rng(seed)
        for _name, left_rgb, right_rgb, gt in bench.scenes():
            left, right = rgb2gray(left_rgb), rgb2gray(right_rgb)
            for r, c, _truth, shift in bench.tiles(gt, rng):
                nm.measure_disparity(left[r:r + bench.TILE, c:c + bench.TILE],
                                     right[r:r + bench.TILE, c - shift:c - shift + bench.TILE],
                                     angle=5)
    finally:
        disparity._refits, disparity.across_scales = refits, across
    return np.array(found)


if __name__ == "__main__":
    d = distances()
    print(f"{len(d)} accepted fits; distance quantiles 50/90/99/100 %:",
          np.round(np.quantile(d, [0.5, 0.9, 0.99, 1.0]), 3),
          f"; beyond SCALE_AGREEMENT = {disparity.SCALE_AGREEMENT} px: "
          f"{(d > disparity.SCALE_AGREEMENT).sum()}")
