"""Contract of napari_moire.hough: local lines, normal votes and find_ring_centers."""

import dataclasses

import numpy as np
import pytest
from scipy import ndimage

from napari_moire import RingCenters, find_ring_centers, random_dots, superimpose
from napari_moire._compiled import kernels
from napari_moire.geometry import fixed_point_from_disparity, image_center
from napari_moire.hough import (
    INTERSECT_ITERATIONS,
    PEAK_SIGMA,
    LocalLines,
    _intersect_normals,
    _local_lines,
    _peak_weights,
    _pixel_pair_offsets,
    _tangents,
    _tree_pair_offsets,
    accumulator_peaks,
    detect_and_refine,
    detection_params,
    local_lines,
    normal_votes,
)
from napari_moire.synthetic import random_dot_stereo_pair


@pytest.fixture(scope="module")
def rings_at_40_90():
    dots = random_dots((128, 128), 0.05, seed=1)
    return superimpose(dots, dots, angle=5.0, center=(40.0, 90.0))


def test_result_is_a_frozen_dataclass_with_consistent_fields(rings_at_40_90, unchanged):
    with unchanged(rings_at_40_90):
        rings = find_ring_centers(rings_at_40_90, max_centers=3)
    assert isinstance(rings, RingCenters) and rings.found and rings.reason == ""
    n = len(rings)
    assert rings.centers.shape == (n, 2)
    for name in ("scores", "support", "chance", "rotations"):
        assert getattr(rings, name).shape == (n,)
    assert (rings.scores >= 25).all()
    assert (np.diff(rings.support) <= 0).all() or n == 1  # strongest first
    with pytest.raises(dataclasses.FrozenInstanceError):
        rings.centers = np.zeros((0, 2))


def test_accumulator_placement_maps_cells_to_image_pixels(rings_at_40_90):
    rings = find_ring_centers(rings_at_40_90)
    assert rings.accumulator_scale == 1.0
    peak = np.unravel_index(rings.accumulator.argmax(), rings.accumulator.shape)
    at = np.asarray(rings.accumulator_origin) + np.asarray(peak) * rings.accumulator_scale
    assert np.hypot(*(at - (40.0, 90.0))) <= 10  # within half the 20-px smoothing box
    # The accumulator covers the image plus a margin of half the larger side; the even
    # 20-cell smoothing box of cell 0 spans cells -10..9, centred on cell -0.5.
    assert rings.accumulator.shape == (128 + 2 * 64, 128 + 2 * 64)
    assert rings.accumulator_origin == (-64.5, -64.5)


def test_accumulator_placement_with_coarse_cells():
    dots = random_dots((384, 384), 0.05, seed=2)
    rings = find_ring_centers(superimpose(dots, dots, angle=5.0, center=(140.0, 250.0)))
    assert rings.accumulator_scale > 1  # large images get coarser cells
    peak = np.unravel_index(rings.accumulator.argmax(), rings.accumulator.shape)
    at = np.asarray(rings.accumulator_origin) + np.asarray(peak) * rings.accumulator_scale
    assert np.hypot(*(at - (140.0, 250.0))) <= 10
    assert np.hypot(*(rings.centers[0] - (140.0, 250.0))) < 0.5


def test_without_refinement_the_centres_are_accumulator_peaks(rings_at_40_90):
    rings = find_ring_centers(rings_at_40_90, refine=False)
    cells = (rings.centers - np.asarray(rings.accumulator_origin)) / rings.accumulator_scale
    np.testing.assert_array_equal(cells, np.round(cells))
    idx = tuple(np.round(cells).astype(int).T)
    np.testing.assert_array_equal(rings.scores, rings.accumulator[idx])
    assert np.hypot(*(rings.centers[0] - (40.0, 90.0))) < 8
    assert np.isnan(rings.rotations).all() and (rings.support == 0).all()


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_two_ring_systems_give_two_centres(seed):
    # The paper's Fig. 5: the top half shifted by 3 px, the bottom half not.
    c = image_center((128, 128))
    left, right = random_dot_stereo_pair((128, 128), 3, seed=seed, split_row=64)
    rings = find_ring_centers(superimpose(left, right, 5.0, c), max_centers=2, angle=5.0,
                              threshold=5)
    truths = [fixed_point_from_disparity((0.0, 3.0), 5.0, c), c]
    assert len(rings) == 2
    for truth in truths:
        assert np.hypot(*(rings.centers - truth).T).min() < 2.0


def test_unrelated_images_give_no_centre_and_a_reason():
    # Seeds in a small ratio share dots (Park–Miller is linear in the seed): not 1, 2.
    a, b = random_dots((128, 128), seed=11), random_dots((128, 128), seed=12345)
    moire = superimpose(a, b, angle=5.0)
    rings = find_ring_centers(moire)  # "moire": the dots refuse every candidate
    assert not rings.found and len(rings) == 0
    assert rings.centers.shape == (0, 2) and rings.scores.shape == (0,)
    assert "not significantly more than" in rings.reason and "by chance" in rings.reason
    strict = find_ring_centers(moire, threshold=25)  # the paper's: no candidate at all
    assert not strict.found and "below the threshold of 25" in strict.reason
    assert strict.accumulator.max() < 25


@pytest.mark.parametrize("image", [np.zeros((64, 64), bool),
                                   np.pad(np.ones((1, 1), bool), 30)])
def test_images_without_dot_pairs_give_no_centre(image):
    rings = find_ring_centers(image)
    assert not rings.found and "no local lines" in rings.reason
    assert len(rings.lines) == 0 and not rings.accumulator.any()


def test_0_1_numbers_are_dots_like_bools(rings_at_40_90):
    as_bool = find_ring_centers(rings_at_40_90)
    for kind in (np.uint8, np.float32):
        other = find_ring_centers(rings_at_40_90.astype(kind))
        np.testing.assert_array_equal(other.centers, as_bool.centers)


def test_stack_gives_one_result_per_slice(rings_at_40_90):
    other = superimpose(*(random_dots((128, 128), seed=4),) * 2, angle=5.0, center=(70.0, 60.0))
    stack = np.stack([rings_at_40_90, other])
    results = find_ring_centers(stack)
    assert isinstance(results, tuple) and len(results) == 2
    np.testing.assert_array_equal(results[0].centers, find_ring_centers(rings_at_40_90).centers)
    np.testing.assert_array_equal(results[1].centers, find_ring_centers(other).centers)


def test_local_lines_are_tangent_to_the_rings(rings_at_40_90):
    points = np.argwhere(rings_at_40_90).astype(float)
    lines = local_lines(points, rings_at_40_90.shape)
    assert len(lines) > 20
    assert lines.positions.shape == lines.displacements.shape == lines.directions.shape
    np.testing.assert_allclose(np.linalg.norm(lines.directions, axis=1), 1.0)
    radial = lines.positions - (40.0, 90.0)
    radius = np.linalg.norm(radial, axis=1)
    cosine = np.abs(np.sum(radial * lines.directions, axis=1)) / radius
    near = (radius > 15) & (radius < 100)
    # Most lines are tangent (perpendicular to the radius, within the 5° bins and noise),
    # and their length is the rotation's displacement θ·r.
    assert np.median(cosine[near]) < np.sin(np.deg2rad(10))
    length = np.linalg.norm(lines.displacements, axis=1)
    assert np.median(length[near] / (np.deg2rad(5.0) * radius[near])) == pytest.approx(1, abs=0.1)


def test_local_lines_of_too_few_points_is_empty():
    assert len(local_lines(np.zeros((0, 2)), (32, 32))) == 0
    assert len(local_lines(np.array([[5.0, 5.0]]), (32, 32))) == 0


def test_local_lines_need_a_positive_min_count():
    # A window without pairs has no offset: no min_count may keep it (a line with a
    # NaN displacement); a fraction of a pair asks for one.
    points = np.array([[2.0, 2.0], [2.0, 5.0], [40.0, 40.0]])
    for bad in (0, -1, 0.0):
        with pytest.raises(ValueError, match="min_count"):
            local_lines(points, (64, 64), min_count=bad)
    with pytest.raises(TypeError, match="min_count"):
        local_lines(points, (64, 64), min_count="2")
    one = local_lines(points, (64, 64), min_count=1)
    assert len(one) == 1 and np.all(np.isfinite(one.displacements))
    np.testing.assert_array_equal(local_lines(points, (64, 64), min_count=0.5).displacements,
                                  one.displacements)


def test_the_detection_finds_the_rings_in_a_dot_image_of_any_dtype(rings_at_40_90):
    # Its pairs are looked up in the image it is given: as dots, whatever their dtype.
    params = detection_params(rings_at_40_90.shape, max_centers=1, angle=5.0)
    want = detect_and_refine(rings_at_40_90, params)
    assert want.found
    for dtype in (np.uint8, np.int64, np.float32, np.float64):
        got = detect_and_refine(rings_at_40_90.astype(dtype), params)
        np.testing.assert_array_equal(got.centers, want.centers)


def test_local_lines_take_no_unchecked_dot_image(rings_at_40_90):
    # The lookup in a caller's dot image trusts it to be the points' (the detection's
    # own): the public function has no way in for an image that is not, and the
    # private one gives the public one's lines for the points' image.
    points = np.argwhere(rings_at_40_90).astype(np.float64)
    other = np.roll(rings_at_40_90, 3, axis=1)
    with pytest.raises(TypeError):
        local_lines(points, rings_at_40_90.shape, image=other)
    lines = local_lines(points, rings_at_40_90.shape)
    given = _local_lines(points, rings_at_40_90.shape, rings_at_40_90, 16, 5.0, 12)
    for name in ("positions", "displacements", "directions", "counts"):
        np.testing.assert_array_equal(getattr(given, name), getattr(lines, name))


def test_normal_votes_follow_the_normal_of_a_line():
    from napari_moire.hough import LocalLines

    # One line at (10, 20) tangent to the columns: its normal is the column through it.
    line = LocalLines(np.array([[10.0, 20.0]]), np.array([[0.0, 3.0]]),
                      np.array([[0.0, 1.0]]), np.array([5]))
    acc = normal_votes(line, (32, 40), margin=4, smoothing=1)
    assert acc.shape == (32 + 8, 40 + 8)
    voted = np.argwhere(acc > 0)
    assert set(voted[:, 1]) == {20 + 4}  # one column, shifted by the margin
    assert len(voted) == acc.shape[0]  # every row of the accumulator crossed once


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(window=3), ValueError, "window must be >= 4"),
        (dict(window=200), ValueError, "larger than the image"),
        (dict(window=8.5), TypeError, "window must be an integer"),
        (dict(angle_step=0), ValueError, "angle_step"),
        (dict(angle_step=50), ValueError, "at most 45"),
        (dict(smoothing=0), ValueError, "smoothing"),
        (dict(threshold=-1), ValueError, "threshold"),
        (dict(threshold=np.nan), ValueError, "finite"),
        (dict(max_centers=0), ValueError, "max_centers"),
        (dict(max_displacement=2), ValueError, "at least 3 px"),
        (dict(margin=-1), ValueError, "margin"),
        (dict(margin=10**5), ValueError, "accumulator .* cells"),
        (dict(bin_size=0), ValueError, "bin_size"),
        (dict(angle=0.0), ValueError, "non-zero rotation"),
        (dict(refine="no"), TypeError, "refine must be True or False"),
    ],
)
def test_find_ring_centers_refuses_bad_parameters(rings_at_40_90, kwargs, error, match):
    with pytest.raises(error, match=match):
        find_ring_centers(rings_at_40_90, **kwargs)


@pytest.mark.parametrize(
    "image, error, match",
    [
        (np.ones((64, 64), bool), ValueError, "100% dots"),
        (~random_dots((64, 64), 0.05, seed=1), ValueError, r"invert"),
        (np.full((64, 64), 255, np.uint8), ValueError, "not a dot image"),
        (np.zeros((64,), bool), ValueError, "2-D"),
        (np.zeros((0, 64), bool), ValueError, "empty"),
        (np.full((64, 64), np.nan), ValueError, "NaN"),
        ("moire.png", TypeError, "image array"),
    ],
)
def test_find_ring_centers_refuses_bad_images(image, error, match):
    with pytest.raises(error, match=match):
        find_ring_centers(image)


@pytest.mark.parametrize("shape, reach", [((64, 80), 12.0), ((37, 29), 6.5), ((200, 150), 8.0)])
def test_the_pair_offsets_looked_up_in_the_image_are_the_tree_pairs(shape, reach):
    # Every pair within reach of the k-d tree, counted at its first dot's window, also at
    # the image's edges and for windows cut short by them.
    rng = np.random.default_rng(int(reach * 10))
    for density in (0.02, 0.1, 0.4):
        image = rng.random(shape) < density
        points = np.argwhere(image).astype(np.float64)
        window, d = 16, int(np.ceil(reach))
        n_wc = -(-shape[1] // window)
        n_win = -(-shape[0] // window) * n_wc
        looked_up = _pixel_pair_offsets(points, shape, window, n_wc, n_win, reach, d)
        np.testing.assert_array_equal(
            looked_up.ravel(), _tree_pair_offsets(points, shape, window, n_wc, n_win, reach, d,
                                                  None, ()))
        assert looked_up.sum() > 0
        # In the caller's image (in C order or not), as in the image made from the points.
        for given in (image, np.asfortranarray(image)):
            np.testing.assert_array_equal(_pixel_pair_offsets(
                points, shape, window, n_wc, n_win, reach, d, given), looked_up)
    # Not the dots of an image in row-major order (the tree's pairs then).
    assert _pixel_pair_offsets(points[::-1], shape, window, n_wc, n_win, reach, d) is None
    assert _pixel_pair_offsets(points + 0.5, shape, window, n_wc, n_win, reach, d) is None


@pytest.mark.parametrize("d", [1, 6, 9])
def test_the_compiled_window_peaks_are_those_of_scipys_blur_and_numpys_argmax(d):
    # The blurred histogram's first greatest cell and the counts around it, bit for bit
    # as gaussian_filter + argmax give them (ties and empty windows included).
    rng = np.random.default_rng(d)
    side = 2 * d + 1
    raw = rng.poisson(0.4, (300, side, side))
    raw[:20] = 0
    raw[20:40] = rng.integers(0, 2, (20, side, side))  # many ties
    length = np.hypot(*np.mgrid[-d : d + 1, -d : d + 1])
    outside = (length < 2.0) | (length > d - 0.5)
    counts = raw.astype(np.float64)
    counts += counts[:, ::-1, ::-1]
    blurred = ndimage.gaussian_filter(counts, (0, PEAK_SIGMA, PEAK_SIGMA), mode="constant",
                                      truncate=2.0)
    blurred[:, outside] = 0.0
    best = blurred.reshape(len(raw), -1).argmax(axis=1)
    rows, cols, totals = kernels("napari_moire").window_peaks(raw, _peak_weights(), outside)
    np.testing.assert_array_equal(rows * side + cols, best)
    padded = np.pad(counts, ((0, 0), (1, 1), (1, 1)))
    block = np.stack([padded[k, r : r + 3, c : c + 3] for k, (r, c) in
                      enumerate(zip(rows, cols, strict=True))])
    offsets = np.arange(-1, 2)
    np.testing.assert_array_equal(totals, np.stack(
        [block.sum(axis=(1, 2)), (block * offsets[:, None]).sum(axis=(1, 2)),
         (block * offsets).sum(axis=(1, 2))], axis=1))


def array_votes(lines, shape, margin, bin_size, batch):
    """The votes of normal_votes (before the smoothing) drawn with arrays, a batch of
    lines at a time: its former implementation."""
    h = -(-(int(shape[0]) + 2 * margin) // bin_size)
    w = -(-(int(shape[1]) + 2 * margin) // bin_size)
    acc = np.zeros(h * w)
    normals = np.stack([-lines.directions[:, 1], lines.directions[:, 0]], axis=1)
    half = float(np.hypot(h, w))
    for start in range(0, len(lines), batch):
        pos = (lines.positions[start : start + batch] + margin + 0.5) / bin_size
        nrm = normals[start : start + batch]
        major = np.abs(nrm).argmax(axis=1)
        along = np.take_along_axis(nrm, major[:, None], 1)[:, 0]
        u = np.take_along_axis(pos, major[:, None], 1)[:, 0]
        step = 1.0 / np.abs(along)
        t0 = (np.floor(u) + 0.5 - u) / along
        n_samples = int(np.ceil(2 * half / step.min())) + 1
        extent = np.where(major == 0, h, w)
        first = np.where(along > 0, -np.floor(u) - 1, np.floor(u) - extent)
        j = first.astype(np.int64)[:, None] + np.arange(max(h, w) + 2)[None, :]
        t = t0[:, None] + j * step[:, None]
        rows = np.floor(pos[:, :1] + t * nrm[:, :1]).astype(np.int64)
        cols = np.floor(pos[:, 1:] + t * nrm[:, 1:]).astype(np.int64)
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        inside &= (j >= -(n_samples // 2)) & (j < n_samples - n_samples // 2)
        acc += np.bincount((rows * w + cols)[inside], minlength=h * w)
    return acc.reshape(h, w)


def test_the_compiled_normal_votes_equal_the_array_votes():
    # Window centres and anywhere (also far outside), directions on the 5° grid (45°:
    # rows and columns alike) and any; small batches, where the sample count differs.
    rng = np.random.default_rng(12)
    for trial in range(60):
        n = int(rng.integers(1, 700))
        shape = tuple(int(x) for x in rng.integers(20, 300, 2))
        theta = rng.uniform(-np.pi, np.pi, n)
        if trial % 3 == 0:
            theta = np.round(theta / np.deg2rad(5)) * np.deg2rad(5)
        pos = rng.uniform(-3, 4, (n, 2)) * shape
        if trial % 2:
            pos = np.floor(pos / 16) * 16 + 7.5
        lines = LocalLines(pos, np.zeros((n, 2)), np.stack([np.sin(theta), np.cos(theta)], 1),
                           np.ones(n, dtype=np.int64))
        margin, bin_size = int(rng.integers(0, 150)), int(rng.integers(1, 5))
        batch = int(rng.choice([7, 256]))
        votes = normal_votes(lines, shape, margin, 1, bin_size, batch)
        np.testing.assert_array_equal(votes, array_votes(lines, shape, margin, bin_size, batch))


def test_the_smoothed_votes_are_scipys_uniform_filter_bit_for_bit():
    # Whole votes as normal_votes draws them and fractions (the running sums round),
    # boxes wider than the accumulator, one row or column.
    rng = np.random.default_rng(15)
    lines = LocalLines(np.array([[10.0, 30.0], [30.0, 10.0], [5.0, 5.0]]), np.zeros((3, 2)),
                       np.array([[1.0, 0.0], [0.0, 1.0], [0.6, 0.8]]), np.ones(3, np.int64))
    raw = normal_votes(lines, (40, 50), margin=3, smoothing=1)
    for box in (2, 5, 20):
        np.testing.assert_array_equal(
            normal_votes(lines, (40, 50), margin=3, smoothing=box),
            ndimage.uniform_filter(raw, box, mode="constant") * box)
    box_means = kernels("napari_moire").box_means
    for trial in range(300):
        votes = rng.integers(0, 40, tuple(int(x) for x in rng.integers(1, 70, 2))) / 1.0
        if trial % 2:
            votes /= rng.integers(1, 7)
        box = int(rng.integers(2, 30))
        np.testing.assert_array_equal(box_means(votes, box),
                                      ndimage.uniform_filter(votes, box, mode="constant"))
    # Any floats, NaN and infinities (scipy's running sums carry them to the line's
    # end), even boxes (their origin), one row or column.
    for trial in range(300):
        shape = tuple(int(x) for x in rng.integers(1, 30, 2))
        values = rng.normal(size=(1, shape[1]) if trial % 5 == 0 else shape) * 1e3
        odd = rng.random(values.shape) < 0.03
        values[odd] = rng.choice([np.nan, np.inf, -np.inf], int(odd.sum()))
        box = int(rng.integers(2, 40))
        np.testing.assert_array_equal(box_means(values, box),
                                      ndimage.uniform_filter(values, box, mode="constant"))


def test_the_smoothed_votes_of_an_empty_accumulator_are_empty():
    # No cells: nothing written (with bounds checked, a write beyond the arrays raises).
    from numba import njit

    checked = njit(boundscheck=True, cache=False)(kernels("napari_moire").box_means.py_func)
    for shape in ((0, 7), (7, 0), (0, 0)):
        assert checked(np.zeros(shape), 4).shape == shape
        np.testing.assert_array_equal(
            normal_votes(LocalLines(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)),
                                    np.zeros(0, np.int64)), shape, margin=0, smoothing=4),
            np.zeros(shape))


def test_the_accumulator_peaks_are_those_of_skimages_peak_local_max():
    # Plateaus of the box-smoothed votes (ties in strength and in place), flat and
    # single-cell images, floors above and below the values, any spacing and count.
    from skimage.feature import peak_local_max

    rng = np.random.default_rng(14)
    for trial in range(400):
        shape = tuple(int(x) for x in rng.integers(1, 70, 2))
        kind = trial % 4
        if kind == 0:
            acc = rng.integers(0, 6, shape).astype(np.float64)
        elif kind == 1:
            box = int(rng.integers(1, 8))
            acc = ndimage.uniform_filter(rng.integers(0, 3, shape).astype(np.float64), box,
                                         mode="constant") * box
        elif kind == 2:
            acc = np.full(shape, 7.0)
        else:
            acc = rng.random(shape) * 10
        spacing, n = int(rng.integers(1, 12)), int(rng.integers(1, 30))
        threshold = float(rng.choice([0.0, 0.5, 2.0, 5.0]))
        want = peak_local_max(acc, min_distance=spacing, threshold_abs=max(threshold, 1e-9),
                              num_peaks=n, exclude_border=False) \
            if acc.max() >= max(threshold, 1e-9) else np.zeros((0, 2), dtype=np.int64)
        np.testing.assert_array_equal(accumulator_peaks(acc, threshold, spacing, n), want)


def test_accumulator_peaks_refuse_what_has_no_peaks_to_give():
    acc = np.zeros((5, 5))
    acc[2, 2] = 30.0
    for bad in (np.where(acc > 0, np.nan, acc), np.where(acc > 0, np.inf, acc),
                np.zeros((0, 4)), np.zeros(5)):
        with pytest.raises(ValueError, match="accumulator must be"):
            accumulator_peaks(bad, 25.0, 1, 5)
    with pytest.raises(ValueError, match="num_peaks must be >= 0"):
        accumulator_peaks(acc, 25.0, 1, -1)
    with pytest.raises(TypeError, match="min_distance must be an integer"):
        accumulator_peaks(acc, 25.0, 1.5, 5)
    np.testing.assert_array_equal(accumulator_peaks(acc, 25.0, 0, 5), [[2, 2]])


def array_intersection(lines, q, radius, tangents):
    """The robust intersection of the normals near q with arrays: the former
    implementation of hough._intersect_normals (one start)."""
    near = np.zeros(len(lines), dtype=bool)
    for _ in range(INTERSECT_ITERATIONS):
        dist = np.abs(np.sum(tangents * (q - lines.positions), axis=1))
        near = dist <= radius
        if near.sum() < 2:
            break
        wts = (1.0 - np.clip(dist[near] / radius, 0.0, 1.0) ** 2) ** 2
        t = tangents[near]
        normal_matrix = np.einsum("k,ki,kj->ij", wts, t, t)
        rhs = np.einsum("k,ki,kj,kj->i", wts, t, t, lines.positions[near])
        if abs(np.linalg.det(normal_matrix)) < 1e-9 * max(1.0, np.trace(normal_matrix)) ** 2:
            break
        q = np.linalg.solve(normal_matrix, rhs)
    return q, near


def test_the_compiled_intersections_of_the_normals_equal_the_array_ones():
    # Bit for bit: the local lines of real rings from their accumulator peaks and from
    # anywhere, and random lines (few near a start, parallel ones: degenerate sums).
    dots = random_dots((256, 256), 0.05, seed=3)
    lines = local_lines(np.argwhere(superimpose(dots, dots, 4.0, center=(90.0, 160.0))),
                        (256, 256), max_displacement=8)
    rng = np.random.default_rng(15)
    cases = [(lines, np.vstack([[90.0, 160.0], rng.uniform(-50, 300, (40, 2))]))]
    for n in (1, 2, 3, 30, 600):
        theta = rng.uniform(-np.pi, np.pi, n) if n != 3 else np.zeros(n)
        direction = np.stack([np.sin(theta), np.cos(theta)], axis=1)
        cases.append((LocalLines(rng.uniform(0, 100, (n, 2)), 3 * direction, direction,
                                 np.ones(n, dtype=np.int64)), rng.uniform(0, 100, (20, 2))))
    for case, starts in cases:
        tangents = _tangents(case)
        points, near = _intersect_normals(case, starts, 10.0, tangents)
        for k, start in enumerate(starts):
            q, mask = array_intersection(case, start, 10.0, tangents)
            np.testing.assert_array_equal(points[k], q)
            np.testing.assert_array_equal(near[k], mask)
