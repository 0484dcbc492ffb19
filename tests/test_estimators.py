"""The ladder of centre estimators: what each computes, and how accurate each is.

Tolerances come from docs/reproduction.md (benchmarks/reproduce_paper.py, sections
"Table 1" and "Sub-pixel shifts"), with a margin for the few trials run here.
"""

import numpy as np
import pytest
from skimage.transform import hough_line

import napari_moire as nm
from napari_moire.geometry import fixed_point_from_disparity, image_center
from napari_moire.hough import (
    LocalLines,
    dominant_lines,
    normal_votes,
    subpixel_peak,
    window_hough_lines,
)
from napari_moire.synthetic import random_dot_stereo_pair

SHAPE = (128, 128)
#: Non-integer shifts in 0.25-px steps: a rounded answer errs by 0.25 or 0.5 px on each.
SHIFTS = (0.25, 1.5, 2.75, 3.25, 4.5)


def real_valued_pair(d, seed, density=0.05):
    """Continuous random dot positions (not the project's generator), rounded to pixels
    in the left image, and again after a shift of d in the right one."""
    rng = np.random.default_rng(seed)
    pad = 6
    n = int(density * SHAPE[0] * (SHAPE[1] + 2 * pad))
    rows = rng.uniform(-0.5, SHAPE[0] - 0.5, n)
    cols = rng.uniform(-0.5 - pad, SHAPE[1] - 0.5 + pad, n)

    def render(c):
        r, c = np.rint(rows).astype(int), np.rint(c).astype(int)
        inside = (r >= 0) & (r < SHAPE[0]) & (c >= 0) & (c < SHAPE[1])
        image = np.zeros(SHAPE, dtype=bool)
        image[r[inside], c[inside]] = True
        return image

    return render(cols), render(cols - d)


def disparity_errors(estimator, seeds=(0, 1)):
    errors = []
    for d in SHIFTS:
        for seed in seeds:
            result = nm.measure_disparity(*real_valued_pair(d, seed), estimator=estimator)
            assert result.found and result.estimator == estimator
            errors.append(result.disparity - d)
    return np.array(errors)


def test_a_rounded_disparity_fails_the_tolerances():
    rounded = np.abs(np.round(SHIFTS) - np.asarray(SHIFTS))
    assert rounded.mean() > 0.15 and rounded.max() > 0.3


def test_pairs_estimator_is_sub_pixel():
    # Benchmark: mean 0.02 px, max 0.05 px over 0.25-px steps.
    errors = np.abs(disparity_errors("pairs"))
    assert errors.mean() < 0.05 and errors.max() < 0.1


def test_moire_estimator_is_sub_pixel():
    # Benchmark: mean 0.09 px, max about 0.2 px (the self-pairing's 1-px tolerance
    # truncates the residuals, which pulls a fractional shift towards whole pixels).
    errors = np.abs(disparity_errors("moire"))
    assert errors.mean() < 0.15 and errors.max() < 0.3


def test_window_hough_is_skimage_hough_line_of_each_window():
    image = np.random.default_rng(3).random((40, 56)) < 0.1  # partial edge windows too
    hough = window_hough_lines(np.argwhere(image), image.shape)
    lines = dominant_lines(hough, image.shape)
    assert hough.grid == (3, 4) and len(lines) == 12
    for k in range(12):
        r0, c0 = (k // 4) * 16, (k % 4) * 16
        window = np.zeros((16, 16), dtype=bool)
        part = image[r0 : r0 + 16, c0 : c0 + 16]
        window[: part.shape[0], : part.shape[1]] = part
        h, angles, distances = hough_line(window, theta=hough.angles)
        np.testing.assert_array_equal(hough.accumulators[k], h)
        np.testing.assert_allclose(hough.distances, distances)
        i, j = np.unravel_index(np.argmax(h), h.shape)
        assert lines.counts[k] == h[i, j]
        # The line x cos θ + y sin θ = ρ runs along (row, col) = (cos θ, −sin θ).
        np.testing.assert_allclose(lines.directions[k], [np.cos(angles[j]), -np.sin(angles[j])])


def test_dominant_line_of_collinear_dots_is_that_line():
    dots = np.array([[2, 1], [5, 4], [8, 7], [11, 10], [3, 12]])  # four on a 45° diagonal
    lines = dominant_lines(window_hough_lines(dots, (16, 16)), (16, 16))
    assert lines.counts[0] == 4
    np.testing.assert_allclose(np.abs(lines.directions[0]), [np.sqrt(0.5)] * 2, atol=1e-12)


def lines_through(point, n=36):
    theta = np.linspace(0, np.pi, n, endpoint=False) + 0.05
    radius = 30.0 + 10.0 * np.arange(n) % 40
    positions = np.asarray(point) + radius[:, None] * np.stack([np.cos(theta), np.sin(theta)], 1)
    # Tangent lines: their normals point at `point`.
    directions = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    return LocalLines(positions, np.full_like(positions, np.nan), directions,
                      np.ones(n, dtype=np.int64))


@pytest.mark.parametrize("point", [(60.25, 70.75), (50.5, 80.0), (64.8, 61.3)])
def test_subpixel_peak_finds_a_crossing_between_cells(point):
    acc = normal_votes(lines_through(point), SHAPE, margin=0)
    cell = np.unravel_index(acc.argmax(), acc.shape)
    # Cell (i, j) of the 20-box-smoothed accumulator is centred at (i, j) − 0.5.
    estimate = subpixel_peak(acc, cell, 20.0) - 0.5
    assert np.hypot(*(estimate - point)) < 0.1
    assert acc[cell] == pytest.approx(36, abs=0.5)


def test_paper_centres_lie_on_the_grid_and_subpixel_ones_need_not():
    left, right = random_dot_stereo_pair(SHAPE, 3, seed=4)
    moire = nm.superimpose(left, right, 5.0)
    paper = nm.find_ring_centers(moire, estimator="paper", threshold=0.0)
    sub = nm.find_ring_centers(moire, estimator="subpixel-peak", threshold=0.0)
    assert paper.estimator == "paper" and sub.estimator == "subpixel-peak"
    cells = paper.centers - np.asarray(paper.accumulator_origin)
    np.testing.assert_array_equal(cells, np.round(cells))
    np.testing.assert_array_equal(paper.accumulator, sub.accumulator)
    assert np.hypot(*(sub.centers[0] - paper.centers[0])) < 10  # within the smoothing box
    assert paper.accumulator.shape == SHAPE  # the paper's image-sized accumulator


def paper_centre_errors(seeds=range(1, 5)):
    c = image_center(SHAPE)
    errors = []
    for d in range(1, 6):
        truth = fixed_point_from_disparity((0.0, d), 5.0, c)
        for seed in seeds:
            left, right = random_dot_stereo_pair(SHAPE, d, seed=seed)
            r = nm.measure_disparity(left, right, estimator="paper", threshold=0.0)
            errors.append(np.abs(r.center - truth))
    return np.array(errors)  # (trials, (row, col))


def test_paper_estimator_finds_the_rings_to_a_few_pixels():
    # Benchmark: median centre error y 3.3 px (the faithful line Hough); a broken
    # local stage (lines pointing at random) gives tens of pixels.
    errors = paper_centre_errors()
    assert np.median(errors[:, 0]) < 6 and np.median(errors[:, 1]) < 6


@pytest.mark.xfail(strict=True, reason="the faithful reading does not reach the paper's "
                   "Table 1 (0.27 / 0.85 px): see docs/reproduction.md, 'Why the faithful "
                   "paper rung does not reach the paper's numbers'")
def test_paper_estimator_reaches_the_papers_table1():
    errors = paper_centre_errors()
    assert errors[:, 1].mean() <= 0.27 and errors[:, 0].mean() <= 0.85


def test_results_say_which_estimator_ran_and_bad_names_are_refused():
    left, right = random_dot_stereo_pair((64, 64), 2, seed=1)
    assert nm.measure_disparity(left, right).estimator == "pairs"
    assert nm.find_ring_centers(nm.superimpose(left, right, 5.0), threshold=5).estimator == "moire"
    with pytest.raises(ValueError, match="estimator must be one of"):
        nm.measure_disparity(left, right, estimator="best")
    with pytest.raises(ValueError, match="measure_disparity"):
        nm.find_ring_centers(nm.superimpose(left, right, 5.0), estimator="pairs")
    with pytest.raises(ValueError, match="guess works with estimator='pairs' only"):
        nm.measure_disparity(left, right, estimator="moire", guess=(0.0, 2.0))


def test_paper_estimator_declares_rings_at_25_lines():
    left, right = random_dot_stereo_pair(SHAPE, 3, seed=2)
    strict = nm.measure_disparity(left, right, estimator="paper")
    loose = nm.measure_disparity(left, right, estimator="paper", threshold=0.0)
    assert loose.found and np.isfinite(loose.disparity)
    assert strict.found == (loose.score >= 25)
    if not strict.found:
        assert "below the threshold of 25" in strict.reason
