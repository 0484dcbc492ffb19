"""The fast paths of rings.py give what their plain definitions give."""

import subprocess
import sys

import numpy as np
import pytest
from scipy import ndimage

from napari_moire.geometry import rotation_matrix
from napari_moire.rings import (
    DENSITY_WINDOW,
    NULL_OFFSETS,
    DotPairing,
    _compiled_evidence,
    _compiled_fits,
    _count_partners,
    _evidence_within,
    _filtered_window_counts,
    _partner_density,
    _searched_fits,
    _whole_pixel_offsets,
    _window_counts,
    fit_known_apart,
    fit_rotation_field,
    fit_rotation_fields,
    kinds_apart,
    known_apart,
    offset_votes,
    ring_evidence,
)


def brute_votes(bases, partners, reach):
    """offset_votes by its definition: every pair, rounded offset, 3 × 3 sum."""
    off = np.rint(bases[:, None] - partners[None]).reshape(-1, 2).astype(int)
    off = off[(np.abs(off) <= reach).all(axis=1)] + reach
    counts = np.zeros((2 * reach + 1,) * 2)
    np.add.at(counts, (off[:, 0], off[:, 1]), 1.0)
    return ndimage.uniform_filter(counts, 3, mode="constant") * 9.0


def dots(rng, n, shape=(60, 70), whole=True):
    points = rng.uniform(0, 1, (n, 2)) * np.array(shape)
    return np.floor(points) if whole else points


@pytest.mark.parametrize("whole", [True, False])
@pytest.mark.parametrize("reach", [1, 4, 13])
def test_offset_votes_count_every_pair(whole, reach):
    rng = np.random.default_rng(reach + 10 * whole)
    bases, partners = dots(rng, 150, whole=whole), dots(rng, 200, whole=whole) - 3.0
    np.testing.assert_allclose(offset_votes(bases, partners, reach).counts,
                               brute_votes(bases, partners, reach), atol=1e-9)


@pytest.mark.parametrize("reach", [2, 9])
def test_the_three_ways_of_counting_the_offsets_agree(reach):
    rng = np.random.default_rng(reach)
    bases, partners = dots(rng, 300), dots(rng, 900) + 5.0
    bases[:3] = bases[3]  # a pixel holding several dots counts each
    partners[:2] = partners[2]
    want = brute_votes(bases, partners, reach)
    for way in ("windows", "fft", "pairs"):
        counts = _whole_pixel_offsets(bases, partners, reach, way).reshape(want.shape)
        np.testing.assert_allclose(ndimage.uniform_filter(counts.astype(float), 3,
                                                          mode="constant") * 9.0, want, atol=1e-9)
    assert _whole_pixel_offsets(bases + 0.25, partners, reach) is None


@pytest.mark.parametrize("reach", [0, 1, 4, 13])
def test_a_dot_set_against_itself_counts_half_the_offsets_and_mirrors_them(reach):
    """offset_votes of a set with itself (rows of offsets >= 0 counted, mirrored) is the
    full count, bit for bit, on whole pixels (each way), sub-pixel and half-pixel dots,
    several dots on one pixel, and 0, 1 and 2 dots."""
    from napari_moire._compiled import kernels

    rng = np.random.default_rng(40 + reach)
    side = 2 * reach + 1
    sets = [dots(rng, 120), dots(rng, 120, whole=False), np.round(dots(rng, 80) * 2) / 2,
            np.zeros((0, 2)), np.array([[3.0, 4.0]]), np.array([[3.0, 4.0], [3.5, 5.5]])]
    sets[0][:4] = sets[0][4]
    for points in sets:
        want = offset_votes(points, points.copy(), reach).counts  # not the same object
        np.testing.assert_array_equal(offset_votes(points, points, reach).counts, want)
        np.testing.assert_allclose(want, brute_votes(points, points, reach), atol=1e-9)
        full = kernels("napari_moire").offset_counts(points, points, reach, False)
        upper = kernels("napari_moire").offset_counts(points, points, reach, True)
        np.testing.assert_array_equal(upper.reshape(side, side)[reach:],
                                      full.reshape(side, side)[reach:])
        assert not upper.reshape(side, side)[:reach].any()
        if len(points) and (np.floor(points) == points).all():
            for way in ("windows", "pairs"):
                got = _whole_pixel_offsets(points, points, reach, way, upper=True)
                np.testing.assert_array_equal(got.reshape(side, side)[reach:],
                                              full.reshape(side, side)[reach:])


def test_offset_votes_half_pixel_offsets_round_as_numpy():
    bases = np.array([[10.0, 10.0], [10.5, 12.0], [20.25, 5.75]])
    partners = np.array([[10.0, 15.5], [6.5, 10.0], [20.0, 10.0], [15.75, 1.25]])
    np.testing.assert_allclose(offset_votes(bases, partners, 5).counts,
                               brute_votes(bases, partners, 5), atol=1e-9)


def fields(pairing, center, matrix):
    predicted = pairing.bases + (pairing.bases - center) @ matrix.T
    return predicted[None] + np.vstack([[0.0, 0.0], null_shifts(matrix)])[:, None]


def null_shifts(matrix):
    return -NULL_OFFSETS @ (matrix + np.eye(2)).T


def _compiled_counts(pairing, center, matrix, tol):
    (evidence,) = _compiled_evidence(pairing, np.array([center]), matrix, tol,
                                     null_shifts(matrix))
    return None if evidence is None else evidence[0]


@pytest.mark.parametrize("whole, grid", [(True, True), (False, True), (True, False)])
@pytest.mark.parametrize("angle", [5.0, -30.0, 90.0])
def test_compiled_evidence_equals_the_tree_counts_and_the_density(angle, whole, grid,
                                                                  monkeypatch):
    # Whole pixels under the pairing's rotation: the lattice (with or without the
    # partners' grid); else the grid.
    from napari_moire import rings

    monkeypatch.setattr(rings, "GRID_MOST", rings.GRID_MOST if grid else 10)
    rng = np.random.default_rng(int(angle) + 100)
    left, right = dots(rng, 400, whole=whole), dots(rng, 400, whole=whole)
    center = np.array([31.5, 40.0])
    pairing = known_apart(left, right, angle, center)
    matrices = [rotation_matrix(angle) - np.eye(2)]
    if grid:
        matrices.append(rotation_matrix(angle + 1) - np.eye(2))
    for matrix in matrices:
        centers = rng.uniform(-40, 100, (20, 2))  # counted together, each as on its own
        compiled = _compiled_evidence(pairing, centers, matrix, 1.5, null_shifts(matrix))
        for q, evidence in zip(centers, compiled, strict=True):
            assert evidence is not None
            counts, density = evidence
            np.testing.assert_array_equal(counts, _count_partners(
                pairing, fields(pairing, q, matrix), 1.5))
            assert density == _partner_density(pairing, fields(pairing, q, matrix)[0],
                                               null_shifts(matrix))


def test_compiled_evidence_leaves_a_lattice_point_on_the_tolerance_to_the_tree():
    rng = np.random.default_rng(7)
    center, matrix = np.array([30.0, 30.0]), rotation_matrix(5.0) - np.eye(2)
    whole = known_apart(dots(rng, 200), dots(rng, 200), 5.0, center)
    # A disparity that puts a lattice point exactly at the tolerance: the tree decides.
    c = whole.unrotated[2]
    a = rotation_matrix(5.0)
    edge = c + np.linalg.solve(np.eye(2) - np.linalg.inv(a), np.array([1.5, 0.0]))
    assert _compiled_counts(whole, edge, matrix, 1.5) is None
    # Among other fields, that one alone is left to the tree.
    inside = c + np.linalg.solve(np.eye(2) - np.linalg.inv(a), np.array([0.3, 2.2]))
    together = _compiled_evidence(whole, np.array([inside, edge, inside]), matrix, 1.5,
                                  null_shifts(matrix))
    assert together[1] is None and together[0] is not None
    np.testing.assert_array_equal(together[0][0], _compiled_counts(whole, inside, matrix, 1.5))
    np.testing.assert_array_equal(together[2][0], together[0][0])


@pytest.mark.parametrize("grid", [True, False])
@pytest.mark.parametrize("reach", [np.inf, 12.0])
def test_compiled_fits_equal_the_searched_fits_bit_for_bit(reach, grid, monkeypatch):
    # Whole-pixel starts put partners at exactly one distance (the tree decides), half
    # pixels put stencil points on the tolerance (a Python iteration), others neither;
    # without the partners' grid (too large an extent) the tree breaks every tie.
    from napari_moire import rings

    monkeypatch.setattr(rings, "GRID_MOST", rings.GRID_MOST if grid else 10)
    rng = np.random.default_rng(int(reach) if np.isfinite(reach) else 3)
    from napari_moire.geometry import fixed_point_from_disparity
    from napari_moire.synthetic import random_dot_stereo_pair

    for n, angle in ((64, 5.0), (128, -20.0)):
        left, right = random_dot_stereo_pair((n, n), 2.5, seed=n)
        center = np.array([n / 2 - 0.5, n / 2 - 0.5])
        pairing = known_apart(np.argwhere(left), np.argwhere(right), angle, center)
        assert pairing.on_grid == grid
        matrix = rotation_matrix(angle) - np.eye(2)
        starts = [fixed_point_from_disparity(np.array([r, c]) + extra, angle, center)
                  for r, c in rng.integers(-4, 5, (8, 2))
                  for extra in (0.0, np.array([0.0, 0.5]), rng.random())]
        schedule = [(reach, 1.5), (2 * reach, 1.5), (4 * reach, 1.5)] + [(np.inf, 1.5)] * 8
        compiled = _compiled_fits(pairing, starts, [matrix] * len(starts), schedule)
        searched = _searched_fits(pairing, starts, [matrix] * len(starts), False, schedule)
        assert [f.inliers for f in compiled] == [f.inliers for f in searched]
        assert all(np.array_equal(a.center, b.center) for a, b in zip(compiled, searched,
                                                                      strict=True))


def test_the_tree_answers_of_several_fits_are_each_fit_s_own_query():
    """One query per tolerance for all the fits waiting for the tree gives each fit the
    answers (and their order) of its own query, ties included: whole-pixel dots probed
    on pixel corners (a quarter turn about pixel edges), where partners tie."""
    from scipy.spatial import cKDTree

    from napari_moire.rings import _transformed, _tree_answers

    rng = np.random.default_rng(5)
    points = np.unique(rng.integers(0, 40, (300, 2)), axis=0).astype(np.float64)
    pairing = DotPairing.within(points, cKDTree(points), np.arange(len(points)))
    matrix = rotation_matrix(90.0).round() - np.eye(2)
    waiting = [(points[rng.choice(len(points), rng.integers(0, 40))],
                np.round(rng.uniform(0, 40, 2)) + [0.5, 0.0], np.float64(rng.choice([0.75, 1.6])))
               for _ in range(30)]
    tied = 0
    for (bases, q, tol), got in zip(waiting, _tree_answers(pairing, waiting, matrix),
                                    strict=True):
        probes = bases + _transformed(bases - q, matrix)
        near, nearest = pairing.search_tree.query(probes, distance_upper_bound=tol)
        np.testing.assert_array_equal(got, np.where(np.isfinite(near), nearest, -1))
        two, _ = pairing.search_tree.query(probes.reshape(-1, 2), k=2)
        tied += int(np.count_nonzero((two[:, 0] == two[:, 1]) & (two[:, 0] <= tol)))
    assert tied > 20 and len({tol for _, _, tol in waiting}) == 2


@pytest.mark.parametrize("step", [0.0, 0.25])
def test_coverage_marks_only_cells_whose_every_position_agrees(step):
    """Cells marked 2 have a partner below the tolerance from every position in them,
    cells marked 0 (and beyond the cells) none within it; probed at random positions,
    at the cells' corners and edges (step 0.25) and from the partners at the tolerance."""
    from napari_moire._compiled import kernels

    rng = np.random.default_rng(int(step * 100) + 5)
    for tol in (1.0, 1.5):
        partners = rng.uniform(0, 40, (60, 2))
        cells, low = kernels("napari_moire").coverage(partners, tol, 0.5)
        angles = rng.uniform(0, 2 * np.pi, 4000)
        probes = np.vstack([rng.uniform(-5, 45, (20000, 2)),
                            partners[rng.integers(0, 60, 4000)]
                            + tol * np.c_[np.cos(angles), np.sin(angles)]])
        if step:
            probes = np.round(probes / step) * step
        at = np.floor((probes - low) / 0.5).astype(int)
        inside = ((at >= 0) & (at < cells.shape)).all(axis=1)
        mark = np.zeros(len(probes), dtype=int)
        mark[inside] = cells[at[inside, 0], at[inside, 1]]
        squared = ((probes[:, None] - partners[None]) ** 2).sum(axis=2).min(axis=1)
        assert (squared[mark == 2] < tol**2).all() and (squared[mark == 0] >= tol**2).all()
        assert (mark == 1).mean() < 0.5 and (mark == 2).any() and (mark == 0).any()


@pytest.mark.parametrize("reach", [np.inf, 12.0])
def test_compiled_fits_of_sub_pixel_dots_equal_the_searched_fits_bit_for_bit(reach):
    """On the partners' grid, where the coverage spares the searches of bases without a
    partner near their prediction."""
    rng = np.random.default_rng(21)
    from napari_moire.geometry import fixed_point_from_disparity

    for angle in (5.0, -20.0):
        scene = rng.uniform(0, 90, (300, 2))
        left = scene + rng.normal(0, 0.2, scene.shape)
        right = scene - [0.0, 2.3] + rng.normal(0, 0.2, scene.shape)
        keep = (right >= 0).all(axis=1)
        center = np.array([44.5, 44.5])
        pairing = known_apart(left, right[keep], angle, center)
        assert pairing.on_grid and pairing.lattice is None
        matrix = rotation_matrix(angle) - np.eye(2)
        starts = [fixed_point_from_disparity(np.array([r, c]) + rng.random(2), angle, center)
                  for r, c in rng.integers(-4, 5, (12, 2))]
        schedule = [(reach, 1.5), (2 * reach, 1.5), (4 * reach, 1.5)] + [(np.inf, 1.5)] * 8
        compiled = _compiled_fits(pairing, starts, [matrix] * len(starts), schedule)
        searched = _searched_fits(pairing, starts, [matrix] * len(starts), False, schedule)
        assert [f.inliers for f in compiled] == [f.inliers for f in searched]
        assert any(f.inliers for f in compiled)
        assert all(np.array_equal(a.center, b.center) for a, b in zip(compiled, searched,
                                                                      strict=True))


@pytest.mark.parametrize("whole", [False, True])
def test_fit_known_apart_equals_the_fit_on_the_pairing_bit_for_bit(whole):
    """The one compiled call of the refits across scales: the same centre, inliers and
    evidence as the fit and evidence on ``known_apart``'s pairing, for fits that converge,
    that pair only chance and that fail; dots on whole pixels take the pairing's way."""
    from napari_moire._compiled import kernels
    from napari_moire.geometry import fixed_point_from_disparity
    from napari_moire.rings import _FIELD_AND_NULLS, GRID_CELL, GRID_MOST, _inverse, _null_shifts

    rng = np.random.default_rng(23 + whole)
    decided, accepted, failed = [], [], []
    for angle in (5.0, -20.0):
        scene = rng.uniform(0, 60, (200, 2))
        left = scene + rng.normal(0, 0.2, scene.shape)
        right = scene - [0.4, 2.3] + rng.normal(0, 0.2, scene.shape)
        if whole:
            left, right = np.floor(left), np.floor(right)
        center = np.array([30.0, 29.5])
        matrix = rotation_matrix(angle) - np.eye(2)
        for d in ([0.4, 2.3], [0.0, 2.0], [3.0, -5.0], [40.0, 40.0], [300.0, -300.0]):
            start = fixed_point_from_disparity(np.array(d), angle, center)
            want = fit_rotation_field(known_apart(left, right, angle, center), start, matrix,
                                      False, np.inf)
            got = fit_known_apart(left, right, angle, center, start, matrix)
            assert got.center.tobytes() == want.center.tobytes()
            assert (got.inliers, got.evidence) == (want.inliers, want.evidence)
            accepted.append(want.evidence.accepted)
            failed.append(want.inliers == 0)
            schedule = np.array([(np.inf, 1.5)] * 11).T.copy()
            decided.append(kernels("napari_moire").known_apart_fit(
                left, right, rotation_matrix(angle), center, start, matrix,
                _inverse(matrix.tobytes()), *schedule, GRID_CELL, float(GRID_MOST),
                _FIELD_AND_NULLS, _null_shifts(matrix.tobytes()), DENSITY_WINDOW // 2)[0])
    assert decided == [not whole] * len(decided)
    assert any(accepted) and not all(accepted) and any(failed)


def test_fit_known_apart_each_is_each_fit_on_its_own_pairing():
    """Several dot sets fitted in one call: each the fit on its own pairing, bit for bit,
    sets the compiled loop leaves to the pairing (whole pixels, no dots) among them."""
    from napari_moire.geometry import fixed_point_from_disparity
    from napari_moire.rings import fit_known_apart_each

    rng = np.random.default_rng(41)
    center, angle = np.array([30.0, 29.5]), 5.0
    matrix = rotation_matrix(angle) - np.eye(2)
    sets = []
    for k in range(6):
        scene = rng.uniform(0, 60, (int(rng.integers(50, 250)), 2))
        left = scene + rng.normal(0, 0.2, scene.shape)
        right = scene - [0.4, 2.3] + rng.normal(0, 0.2, scene.shape)
        if k == 2:
            left, right = np.floor(left), np.floor(right)
        if k == 4:
            right = rng.uniform(0, 60, (150, 2))  # unrelated: fails or pairs at chance
        sets.append((left, right))
    sets.append((np.zeros((0, 2)), sets[0][1]))
    start = fixed_point_from_disparity(np.array([0.4, 2.3]), angle, center)
    got = fit_known_apart_each(sets, angle, center, start, matrix)
    for (left, right), fit in zip(sets, got, strict=True):
        want = fit_rotation_field(known_apart(left, right, angle, center), start, matrix,
                                  False, np.inf)
        assert fit.center.tobytes() == want.center.tobytes()
        assert (fit.inliers, fit.evidence) == (want.inliers, want.evidence)
    assert fit_known_apart_each([], angle, center, start, matrix) == []


def test_fit_known_apart_takes_the_pairings_way_for_what_the_pairing_refuses():
    """A NaN or infinite partner dot is refused as by the pairing (not read off a grid it
    cannot be on), and a start given as a column or a strided view is a (row, col) too."""
    from napari_moire.geometry import fixed_point_from_disparity

    rng = np.random.default_rng(5)
    scene = rng.uniform(0, 60, (300, 2))
    left = scene + rng.normal(0, 0.2, scene.shape)
    right = scene - [0.4, 2.3] + rng.normal(0, 0.2, scene.shape)
    center = np.array([30.0, 30.0])
    matrix = rotation_matrix(5.0) - np.eye(2)
    start = fixed_point_from_disparity(np.array([0.4, 2.3]), 5.0, center)
    want = fit_known_apart(left, right, 5.0, center, start, matrix)
    for view in (start.reshape(2, 1), np.stack([start, start], axis=1)[:, 0]):
        got = fit_known_apart(left, right, 5.0, center, view, matrix)
        assert got.center.tobytes() == want.center.tobytes()
    for bad in ([np.nan, 3.0], [np.inf, np.inf]):
        broken = right.copy()
        broken[7] = bad
        with pytest.raises(ValueError):
            fit_known_apart(left, broken, 5.0, center, start, matrix)


def test_box_counts_are_the_window_counts():
    """The compiled window counts of the partners' density: those of cv2.boxFilter, the
    same origin, none where a sum could pass uint16."""
    from napari_moire._compiled import kernels

    rng = np.random.default_rng(29)
    for case in range(40):
        points = rng.uniform(-20, rng.uniform(1, 120), (int(rng.integers(1, 300)), 2))
        if case % 3 == 0:
            points = np.round(points)
        if case % 5 == 0:
            points[:len(points) // 2] = points[0]  # many on one pixel
        window, origin = _filtered_window_counts(points)
        got, at = kernels("napari_moire")._box_counts(points, DENSITY_WINDOW // 2)
        assert np.array_equal(at, origin)
        assert np.array_equal(got.astype(np.int64), window.astype(np.int64))
    got, _ = kernels("napari_moire")._box_counts(np.zeros((810, 2)), DENSITY_WINDOW // 2)
    assert got.size == 0 and _window_counts(np.zeros((810, 2)))[0].dtype == np.float32
    assert _window_counts(points)[0].dtype == np.uint8  # the compiled counts, as bytes


def test_vote_peaks_are_the_cells_a_dilation_leaves_above_the_background():
    """The compiled 3 × 3 maxima (0 beyond the edges) of rival_peaks, as cv2.dilate finds
    them, on plateaus, edges and negative counts too."""
    import cv2

    from napari_moire._compiled import kernels

    rng = np.random.default_rng(17)
    for k in range(500):
        counts = rng.integers(0, 4, rng.integers(1, 12, 2)) - 1.5 * (k % 3 == 0)
        background = float(np.median(counts)) if k % 2 else float(rng.choice([-2.0, 0.0, 0.5]))
        around = cv2.dilate(counts, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT,
                            borderValue=0.0)
        np.testing.assert_array_equal(kernels("napari_moire").vote_peaks(counts, background),
                                      np.argwhere((counts == around) & (counts > background)))


def test_the_partners_grid_is_their_stable_sort_by_cell():
    """The compiled grid of a pairing's partners: numpy's stable argsort of their flat
    cells and its prefix counts, on sub-pixel, whole-pixel and stacked dots."""
    rng = np.random.default_rng(37)
    for case in range(60):
        partners = rng.uniform(-30, rng.uniform(1, 200), (int(rng.integers(1, 400)), 2))
        if case % 3 == 0:
            partners = np.round(partners)
        if case % 4 == 0:
            partners[: len(partners) // 2] = partners[0]  # many in one cell
        low, shape, starts, order = DotPairing.between(partners[:3], partners).grid
        cells = np.floor((partners - partners.min(axis=0)) / 2.0).astype(np.int64)
        flat = cells[:, 0] * shape[1] + cells[:, 1]
        assert np.array_equal(low, partners.min(axis=0))
        assert shape.tolist() == (cells.max(axis=0) + 1).tolist()
        assert np.array_equal(order, np.argsort(flat, kind="stable"))
        assert starts.dtype == np.int32 and np.array_equal(
            starts, np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=starts.size - 1))]))


def test_vote_box_is_scipys_uniform_filter_bit_for_bit():
    """The compiled 3 × 3 sums of offset_votes: scipy's uniform_filter (constant 0
    border) times 9, the same floats (its running sums' rounding), on sparse, dense,
    one-cell-wide and large-count histograms."""
    from napari_moire._compiled import kernels

    rng = np.random.default_rng(31)
    for k in range(2000):
        counts = rng.integers(0, int(rng.choice([2, 5, 30, 10**6])), rng.integers(1, 40, 2))
        if k % 3 == 0:
            counts[rng.random(counts.shape) < 0.7] = 0
        want = ndimage.uniform_filter(counts.astype(np.float64), 3, mode="constant") * 9.0
        got = kernels("napari_moire").vote_box(counts)
        assert np.array_equal(got.view(np.int64), want.view(np.int64)), counts.shape


def test_rival_peaks_are_the_far_vote_peaks_strongest_first():
    """rival_peaks by its definition: the 3 × 3 vote maxima above the background, those
    SECOND_APART from the best, in a stable order of strength (ties: row-major)."""
    from napari_moire._compiled import kernels
    from napari_moire.rings import SECOND_APART, OffsetVotes, rival_peaks

    rng = np.random.default_rng(43)
    for k in range(400):
        reach = int(rng.integers(1, 12))
        votes = OffsetVotes(rng.integers(0, 4, (2 * reach + 1,) * 2).astype(np.float64), reach)
        best = rng.choice([0.0, 1.0, -2.0, 0.37], 2) if k % 2 else np.zeros(2)
        cells = kernels("napari_moire").vote_peaks(votes.counts, votes.background)
        offsets = cells - float(reach)
        far = np.hypot(*(offsets - best).T) >= SECOND_APART
        strength = votes.counts[tuple(cells[far].T)]
        most = int(rng.integers(1, 5))
        want = offsets[far][np.argsort(-strength, kind="stable")[:most]]
        np.testing.assert_array_equal(rival_peaks(votes, best, most), want)


def test_partner_density_is_the_mean_of_the_window_counts():
    rng = np.random.default_rng(3)
    pairing = known_apart(dots(rng, 300, whole=False), dots(rng, 300, whole=False))
    predicted = dots(rng, 100, (80, 90), whole=False) - 10.0
    shifts = -NULL_OFFSETS @ rotation_matrix(5.0).T
    everything = np.vstack([pairing.partners, predicted,
                            (predicted[None] + shifts[:, None]).reshape(-1, 2)])
    lo = np.floor(everything.min(axis=0)).astype(int) - 1
    hi = np.ceil(everything.max(axis=0)).astype(int) + 2
    grid = np.zeros(hi - lo)
    cells = np.rint(pairing.partners).astype(int) - lo
    np.add.at(grid, (cells[:, 0], cells[:, 1]), 1.0)
    density = ndimage.uniform_filter(grid, DENSITY_WINDOW, mode="constant")

    def total(points):
        at = np.rint(points).astype(int) - lo
        return density[at[..., 0], at[..., 1]].sum()

    at_field, at_nulls = _partner_density(pairing, predicted, shifts)
    assert at_field == pytest.approx(total(predicted), rel=1e-9)
    assert at_nulls == pytest.approx(total(predicted[None] + shifts[:, None]) / len(shifts),
                                     rel=1e-9)


@pytest.mark.parametrize("step", [0.0, 0.5])
def test_grid_search_finds_what_the_tree_finds(step):
    """The partners' grid gives the tree's nearest partner below the tolerance, also on
    half pixels, where distances tie and sit on the tolerance (step 0: sub-pixel)."""
    rng = np.random.default_rng(int(step * 10) + 7)
    snap = (lambda x: np.round(x / step) * step) if step else (lambda x: x)
    for _ in range(20):
        left = snap(rng.uniform(0, 60, (rng.integers(5, 300), 2)))
        right = snap(rng.uniform(0, 60, (rng.integers(5, 300), 2)))
        pairing = known_apart(left, right)
        probes = snap(rng.uniform(-5, 65, (400, 2)))
        for tol in (0.5, 1.0, 1.5):
            ok, partner = pairing.find(probes, tol)
            dist, idx = pairing.search_tree.query(probes, distance_upper_bound=tol)
            np.testing.assert_array_equal(ok, np.isfinite(dist))
            np.testing.assert_array_equal(partner[ok], pairing.partners[idx[ok]])


def within(points, every, grid, monkeypatch):
    """The pairing of `points` (one image's dots) among themselves, every `every`-th a
    base: searched on the dots' grid, or by the tree alone (an extent too large)."""
    from scipy.spatial import cKDTree

    from napari_moire import rings

    monkeypatch.setattr(rings, "GRID_MOST", 2**22 if grid else 10)
    pairing = DotPairing.within(points, cKDTree(points), np.arange(0, len(points), every))
    assert pairing.on_grid == grid
    _ = pairing.pixels  # built (and cached) with this GRID_MOST
    return pairing


def moire_dots(n, angle, center, seed):
    from napari_moire import random_dots, superimpose

    dots = random_dots((n, n), 0.08, seed=seed)
    return np.argwhere(superimpose(dots, dots, angle=angle, center=center)).astype(float)


@pytest.mark.parametrize("tol", [float("nan"), float("inf"), -1.0, 0.0])
def test_ring_evidence_refuses_a_tolerance_that_is_not_a_positive_number(tol):
    points = moire_dots(64, 4.0, (32.0, 32.0), 1)
    pairing = DotPairing.within(points, None, np.arange(len(points)))
    with pytest.raises(ValueError, match="tol must be"):
        ring_evidence(pairing, (32.0, 32.0), rotation_matrix(4.0) - np.eye(2), tol=tol)


@pytest.mark.parametrize("grid", [True, False])
def test_probes_far_beyond_the_dots_or_nan_find_no_partner(grid, monkeypatch):
    """The searches clip a probe's cells in floats: one beyond 2⁶³ cells, or NaN, finds
    nothing (and reads nothing outside the grid or the dots' pixels)."""
    points = moire_dots(64, 4.0, (32.0, 32.0), 2)
    pairing = within(points, 1, grid, monkeypatch)
    far = np.array([[1e300, 5.0], [-1e300, 5.0], [5.0, 1e19], [5.0, -1e19], [np.nan, 5.0],
                    [5.0, np.inf]])
    if grid:  # (the tree refuses non-finite probes)
        ok, _ = pairing.find(far, 1.5, subset=slice(0, len(far)))
        assert not ok.any()
    field = rotation_matrix(4.0) - np.eye(2)
    assert ring_evidence(pairing, (1e300, 5.0), field).support == 0
    assert ring_evidence(pairing, (32.0, 32.0), field).support > 0  # near ones are found


def test_a_pairing_like_another_of_the_same_dots_reuses_what_depends_on_them_alone():
    from functools import cached_property

    from napari_moire.rings import _OF_PARTNERS

    points = moire_dots(64, 4.0, (32.0, 32.0), 4)
    first = DotPairing.within(points, None, np.arange(0, len(points), 2))
    built = {name: getattr(first, name) for name in _OF_PARTNERS}
    again = DotPairing.within(points, None, np.arange(1, len(points), 2), like=first)
    assert all(again.__dict__[name] is built[name] for name in _OF_PARTNERS)
    other = DotPairing.within(points.copy(), None, np.arange(len(points)), like=first)
    assert not set(_OF_PARTNERS) & set(other.__dict__)  # other dots: nothing reused
    cached = {n for n, v in vars(DotPairing).items() if isinstance(v, cached_property)}
    assert set(_OF_PARTNERS) <= cached  # names of cached properties (a renamed one fails)


@pytest.mark.parametrize("step", [0.0, 0.5])
def test_within_one_image_the_grid_finds_what_the_tree_finds(step, monkeypatch):
    """Also where the nearest dot is the base itself (none then), and on half pixels,
    where distances tie (step 0: sub-pixel probes)."""
    rng = np.random.default_rng(int(step * 10) + 11)
    points = moire_dots(80, 4.0, (40.0, 35.0), 3)
    fast, tree = (within(points, 2, grid, monkeypatch) for grid in (True, False))
    for tol in (1.0, 1.5):
        near_self = fast.bases + rng.uniform(-1.2, 1.2, fast.bases.shape)
        probes = np.round(near_self / step) * step if step else near_self
        ok, partner = fast.find(probes, tol)
        want_ok, want = tree.find(probes, tol)
        assert 0 < (~ok).sum() < len(ok)
        np.testing.assert_array_equal(ok, want_ok)
        np.testing.assert_array_equal(partner[ok], want[ok])


@pytest.mark.parametrize("offset", [0.0, 0.25])
@pytest.mark.parametrize("reach", [np.inf, 12.0])
def test_within_one_image_the_compiled_fits_equal_the_tree_fits_bit_for_bit(reach, offset,
                                                                            monkeypatch):
    # Whole and half-pixel starts put the predictions of whole-pixel dots at exactly one
    # distance from two dots (the tree decides), others at none. Dots on whole pixels
    # are looked up in their image, others (offset) on the grid of cells.
    rng = np.random.default_rng(5)
    for n, angle in ((64, 5.0), (128, -8.0)):
        center = (n / 2 - 0.5 + offset, n / 2 + 3.0 + offset)
        points = moire_dots(n, angle, center, n) + offset
        fast, tree = (within(points, 1, grid, monkeypatch) for grid in (True, False))
        assert (fast.pixels[0].size > 0) == (offset == 0.0)
        matrix = rotation_matrix(angle) - np.eye(2)
        starts = [np.array(center) + extra for extra in
                  [*rng.integers(-4, 5, (6, 2)), *(rng.integers(-4, 5, (6, 2)) + 0.5),
                   *rng.uniform(-4, 4, (6, 2))]]
        for tol in (1.0, 1.5):
            schedule = [(reach, 1.5), (2 * reach, 1.5), (4 * reach, 1.5)] + [(np.inf, tol)] * 8
            compiled = _compiled_fits(fast, starts, [matrix] * len(starts), schedule)
            searched = _searched_fits(tree, starts, [matrix] * len(starts), False, schedule)
            assert [f.inliers for f in compiled] == [f.inliers for f in searched]
            assert sum(f.inliers > 0 for f in compiled) >= len(starts) // 2
            assert all(np.array_equal(a.center, b.center)
                       for a, b in zip(compiled, searched, strict=True))


@pytest.mark.parametrize("offset", [0.0, 0.25])
@pytest.mark.parametrize("angle", [3.0, -7.0])
def test_within_one_image_the_compiled_evidence_equals_the_tree_evidence(angle, offset,
                                                                         monkeypatch):
    # Dots on whole pixels are looked up in their image, others on the grid of cells.
    rng = np.random.default_rng(int(angle) + 50)
    center = (50.0 + offset, 61.5 + offset)
    points = moire_dots(120, angle, center, 9) + offset
    fast, tree = (within(points, 3, grid, monkeypatch) for grid in (True, False))
    assert (fast.pixels[0].size > 0) == (offset == 0.0)
    for matrix in (rotation_matrix(angle) - np.eye(2), rotation_matrix(angle / 2) - np.eye(2)):
        for q in [np.array(center), *rng.uniform(-20, 140, (15, 2)),
                  *np.round(rng.uniform(0, 120, (5, 2)))]:
            for tol in (1.0, 1.5):
                assert _evidence_within(fast, q, matrix, tol, null_shifts(matrix)) is not None
                assert ring_evidence(fast, q, matrix, tol) == ring_evidence(tree, q, matrix, tol)
    assert ring_evidence(fast, center, rotation_matrix(angle) - np.eye(2)).accepted


def test_within_one_image_a_base_tied_with_its_own_dot_is_left_to_the_tree(monkeypatch):
    # M = rot(90°) − I moves the base (10, 10) by (0, 2) about (9, 11): the null at half
    # that displacement predicts (10, 11), 1 px from the base and from the dot (10, 12).
    points = np.array([[10.0, 10.0], [10.0, 12.0], [30.0, 5.0], [3.0, 25.0]])
    fast, tree = (within(points, 1, grid, monkeypatch) for grid in (True, False))
    matrix = rotation_matrix(90.0) - np.eye(2)
    matrix = np.rint(matrix)  # exactly [[-1, -1], [1, -1]]
    q = np.array([9.0, 11.0])
    assert _evidence_within(fast, q, matrix, 1.5, null_shifts(matrix)) is None
    assert ring_evidence(fast, q, matrix, 1.5) == ring_evidence(tree, q, matrix, 1.5)


def test_importing_the_package_does_not_load_numba():
    # The compiled kernels load on first use: an import (and the CLI's --help) stays fast.
    code = "import sys, napari_moire, napari_moire.cli; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_partners_spread_along_one_line_are_searched_by_the_tree_not_a_huge_grid():
    bases = np.array([[0.0, 0.0], [0.0, 3.0]])
    pairing = known_apart(bases, np.array([[0.0, 0.0], [0.0, 4e9]]))
    assert not pairing.on_grid  # 2e9 cells in one row: no area, but far too many cells
    ok, partner = pairing.find(bases, 1.5)
    np.testing.assert_array_equal(ok, [True, False])
    np.testing.assert_array_equal(partner[0], [0.0, 0.0])


@pytest.mark.parametrize("shape", [(40, 50), (400, 500)])
def test_count_paired_searched_or_dilated_counts_every_base(shape):
    # The small image is dilated by the stencil first, the large one searched per base.
    from napari_moire._compiled import kernels

    compiled = kernels("napari_moire")
    rng = np.random.default_rng(shape[0])
    image = rng.random(shape) < 0.05
    cells = rng.integers(-8, 60, (300, 2))
    offsets = np.vstack([[0, 0], NULL_OFFSETS.astype(np.int64)])
    stencil = compiled.stencil_cells(0.3, -1.2, 1.5)[0]
    want = [sum(any(0 <= r - o0 - s0 < shape[0] and 0 <= c - o1 - s1 < shape[1]
                    and image[r - o0 - s0, c - o1 - s1] for s0, s1 in stencil)
                for r, c in cells) for o0, o1 in offsets]
    assert compiled.count_paired(image, cells, offsets, stencil).tolist() == want


def test_rival_fits_take_any_sequence_of_starts_and_none():
    rng = np.random.default_rng(3)
    bases = rng.uniform(0, 128, (400, 2))
    matrix = rotation_matrix(5.0) - np.eye(2)
    center = np.array([60.0, 70.0])
    pairing = known_apart(bases, bases + (bases - center) @ matrix.T)
    starts = [center + 1.0, center - 1.5]
    by_list = fit_rotation_fields(pairing, starts, matrix)
    by_array = fit_rotation_fields(pairing, np.array(starts), matrix)
    assert [f.center.tolist() for f in by_list] == [f.center.tolist() for f in by_array]
    np.testing.assert_allclose(by_list[0].center, center, atol=1e-6)
    assert fit_rotation_fields(pairing, [], matrix) == []
    assert fit_rotation_fields(pairing, np.zeros((0, 2)), matrix) == []


def test_a_pairing_within_an_image_reads_off_it_what_its_dots_give():
    # Extent, pixel image and local counts read off the image equal those computed from
    # the dots: dots on the image's edges or away from them, one dot, one row.
    rng = np.random.default_rng(22)
    images = [rng.random((60, 80)) < 0.1, np.zeros((30, 40), bool), np.zeros((9, 9), bool),
              rng.random((1, 50)) < 0.3]
    images[1][5:20, 7:33] = rng.random((15, 26)) < 0.2
    images[2][4, 6] = True
    for image in images:
        points = np.argwhere(image).astype(np.float64)
        query = np.arange(0, len(points), 3)
        read = DotPairing.within(points, None, query, image=image)
        computed = DotPairing.within(points, None, query)
        for got, want in zip((*read.extent, *read.pixels, *read.window_counts),
                             (*computed.extent, *computed.pixels, *computed.window_counts),
                             strict=True):
            assert got.dtype == want.dtype
            np.testing.assert_array_equal(got, want)


def test_ring_evidence_refuses_a_field_that_is_not_one():
    rng = np.random.default_rng(3)
    dots = rng.uniform(0, 60, (200, 2))
    pairing = known_apart(dots, dots + 0.3, 5.0, (30.0, 30.0))
    matrix = rotation_matrix(5.0) - np.eye(2)
    assert ring_evidence(pairing, (30.0, 30.0), matrix).bases == 200
    for center, field in (((30.0, 30.0), np.eye(3)), ((1.0, 2.0, 3.0), matrix)):
        with pytest.raises(ValueError, match="must be a \\(row, col\\) pair and matrix 2 x 2"):
            ring_evidence(pairing, center, field)
    for center, field in (((np.nan, 30.0), matrix), ((30.0, 30.0), matrix * np.inf)):
        with pytest.raises(ValueError, match="must be finite"):
            ring_evidence(pairing, center, field)
    with pytest.raises(TypeError, match="array of numbers"):
        ring_evidence(pairing, "centre", matrix)


def test_a_reach_given_as_a_numpy_scalar_fits_as_the_number_does():
    from napari_moire.rings import fit_ring_center

    rng = np.random.default_rng(3)
    left = dots(rng, 300, whole=True)
    center = np.array([31.5, 40.0])
    pairing = known_apart(left, left + [0.0, -2.0], 5.0, center)
    start = center + [40.0, 2.0]
    expected = fit_ring_center(pairing, start, 5.0, reach=12)
    for reach in (np.array(12.0), np.float32(12.0), np.int64(12)):
        fit = fit_ring_center(pairing, start, 5.0, reach=reach)
        assert fit.center.tolist() == expected.center.tolist()
        assert fit.inliers == expected.inliers


def test_a_kept_pixel_answer_holds_wherever_its_probe_may_move():
    # rotation_fits keeps a base's answer on the pixels while _kept_nearest says it holds
    # (its prediction within the clearance _nearest_on_pixels gave, at any later
    # tolerance); a fresh lookup anywhere there must give the same answer (a dot below
    # the tolerance or none, no tie, the same pixel). Without the COVERAGE_MARGIN in the
    # clearance, probes near a half-pixel between two pixels move onto the tie.
    from numba import njit

    from napari_moire._compiled import kernels

    near = kernels("napari_moire")._nearest_on_pixels
    kept = kernels("napari_moire")._kept_nearest

    @njit(cache=False)
    def broken(pixels, at, p0, p1, tol, directions):
        found, tie, x0, x1, clear = near(pixels, at, p0, p1, tol, 0.5)
        if clear <= 0.0:
            return 0
        bad = 0
        for later in (tol, 1.0, 1.5, 0.5 * tol, tol + 0.4):
            length = clear if found else clear - later
            for k in range(directions.shape[0]):
                for fraction in (1.0, 1.0 - 1e-12, 0.999, 0.5):
                    m0 = directions[k, 0] * length * fraction
                    m1 = directions[k, 1] * length * fraction
                    held, below = kept(p0, p1, found, x0, x1, clear, p0 + m0, p1 + m1, later)
                    if not held:
                        continue
                    g, t, z0, z1, _ = near(pixels, at, p0 + m0, p1 + m1, later, 0.0)
                    if g != below or t or (g and (z0 != x0 or z1 != x1)):
                        bad += 1
        return bad

    rng = np.random.default_rng(11)
    turns = np.linspace(0, 2 * np.pi, 97)[:-1]
    around = np.column_stack([np.cos(turns), np.sin(turns)])
    failures = 0
    for _ in range(400):
        size, kind = int(rng.choice([16, 32, 64, 128])), rng.integers(3)
        if kind == 0:
            pixels = rng.random((size, size)) < rng.uniform(0.005, 0.3)
        elif kind == 1:
            pixels = np.zeros((size, size), bool)
            pixels[::rng.integers(1, 5), ::rng.integers(1, 5)] = True
        else:
            pixels = rng.random((size, size)) < 0.01
            c, r = rng.integers(0, size, 2), rng.integers(1, 6)
            pixels[max(0, c[0] - r):c[0] + r, max(0, c[1] - r):c[1] + r] = True
        at = rng.integers(-3, 400, 2).astype(np.float64) if rng.random() < 0.5 else np.zeros(2)
        held = np.argwhere(pixels) + at
        for _ in range(40):
            tol = float(rng.choice([1.0, 2.0, np.sqrt(2.0), np.sqrt(5.0), 0.5, 3.0,
                                    rng.uniform(0.2, 4.0)]))
            p = at + rng.uniform(-2, size + 2, 2)
            if rng.random() < 0.4:
                p = np.round(p * 2) / 2
            if rng.random() < 0.2:
                p = np.round(p * 4) / 4 + rng.choice([0, 1e-7, -1e-7, 5e-7], 2)
            towards = held - p
            distance = np.hypot(*towards.T)
            close = (distance < tol + 1) & (distance > 0)
            towards = towards[close] / distance[close, None]
            failures += broken(pixels, at, p[0], p[1], tol,
                               np.vstack([around, towards, -towards])) > 0
    assert failures == 0


def test_dots_of_two_kinds_pair_only_with_their_own_kind():
    """Left bright dots reappear as right dark ones (another disparity), the kinds' own
    dots are unrelated: only a pairing that ignores the kinds finds rings."""
    from napari_moire.disparity import measure_points

    rng = np.random.default_rng(5)
    shape, angle, wrong = (96, 96), 5.0, np.array([0.0, 3.0])
    center = (np.array(shape) - 1) / 2
    bright_left, dark_left, bright_right = (rng.uniform(8, 88, (250, 2)) for _ in range(3))
    dark_right = bright_left - wrong  # right(p) = left(p + wrong), across the kinds
    kinds = [(bright_left, bright_right), (dark_left, dark_right)]
    apart = measure_points(*kinds_apart(kinds, 8), angle, center, 8)
    ignored = measure_points(np.vstack([bright_left, dark_left]),
                             np.vstack([bright_right, dark_right]), angle, center, 8)
    assert ignored.found and ignored.vector == pytest.approx(wrong, abs=0.05)
    assert not apart.found and apart.reason.startswith("no rings")
    # Within the kinds the same dots answer: each kind's own right dots moved by +2 px.
    truth = np.array([0.0, 2.0])
    kinds = [(bright_left, bright_left - truth), (dark_left, dark_left - truth)]
    both = measure_points(*kinds_apart(kinds, 8), angle, center, 8)
    assert both.found and both.vector == pytest.approx(truth, abs=1e-6)
    assert both.support == pytest.approx(500, abs=5)


@pytest.mark.parametrize("shape", [(40, 120), (120, 40)])
def test_kinds_apart_keeps_each_kinds_offsets_and_moves_the_kinds_beyond_every_search(shape):
    rng = np.random.default_rng(1)
    reach = 10
    kinds = [(rng.uniform(0, shape, (30, 2)), rng.uniform(0, shape, (20, 2))) for _ in range(3)]
    left, right = kinds_apart(kinds, reach)
    assert len(left) == 90 and len(right) == 60
    step = left[30] - kinds[1][0][0]
    assert np.array_equal(left[30:60] - kinds[1][0], np.broadcast_to(step, (30, 2)))
    assert np.array_equal(right[20:40] - kinds[1][1], np.broadcast_to(step, (20, 2)))
    assert np.array_equal(left[:30], kinds[0][0]) and np.array_equal(right[:20], kinds[0][1])
    # along the longer axis (the shorter extent, which the rival search reads, is kept)
    assert step[np.argmin(shape)] == 0
    gap = step.max() - max(shape)  # least distance of two dots of different kinds
    assert gap > max(shape) + 6 * reach  # beyond a fit's reach from any of the kind's dots


def test_a_kind_moved_apart_measures_as_it_does_in_place():
    from napari_moire import random_dots
    from napari_moire.disparity import measure_points

    rng = np.random.default_rng(4)
    scene = random_dots((96, 130), seed=4)
    # sub-pixel dots, as blobs are (whole-pixel ones lie exactly on the tolerance, where
    # the rounding of other coordinates decides), 3 px apart
    left, right = (np.argwhere(view) + rng.normal(0, 0.2, (np.count_nonzero(view), 2))
                   for view in (scene[:, 10:106], scene[:, 13:109]))
    center = np.array([47.5, 47.5])
    none = np.zeros((0, 2))
    here = measure_points(left, right, 5.0, center, 14)
    moved = measure_points(*kinds_apart([(none, none), (left, right)], 14), 5.0, center, 14)
    assert here.found and moved.found
    # the same pairs, fit and rival starts; the partners' density, on whole-pixel cells
    # that the rotated partners moved by AV fall into otherwise, scales the chance level
    # (measured: 151.7 against 153.9 dots, the rival 0.102 against 0.099)
    assert moved.vector == pytest.approx(here.vector, abs=1e-9)
    assert moved.support == here.support
    assert moved.chance == pytest.approx(here.chance, rel=0.03)
    assert moved.second == pytest.approx(here.second, abs=0.01)
