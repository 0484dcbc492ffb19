"""Contract of napari_moire.disparity: measure_disparity and depth_from_disparity."""

import dataclasses
import re

import numpy as np
import pytest
from skimage.data import camera
from skimage.transform import resize

from napari_moire import DisparityResult, depth_from_disparity, measure_disparity, random_dots
from napari_moire.disparity import _refits, across_scales, default_max_disparity, measure_points
from napari_moire.dots import BLOB_SCALES, dot_positions
from napari_moire.geometry import (
    disparity_from_fixed_point,
    fixed_point_from_disparity,
    image_center,
    rotation_matrix,
)
from napari_moire.synthetic import random_dot_stereo_pair


def shifted_pair(d, shape=(128, 128), seed=2, vertical=0):
    """right[y, x] == left[y + vertical, x + d]: disparity +d, vector (vertical, d)."""
    pad = 8
    scene = random_dots((shape[0] + 2 * pad, shape[1] + 2 * pad), 0.05, seed=seed)
    left = scene[pad : pad + shape[0], pad : pad + shape[1]]
    right = scene[pad + vertical : pad + vertical + shape[0], pad + d : pad + d + shape[1]]
    return left, right


@pytest.mark.parametrize("d", [-4, -1, 1, 2, 5])
def test_sign_convention_right_x_equals_left_x_plus_d(d, unchanged):
    left, right = shifted_pair(d)
    xs = np.arange(max(0, -d), min(128, 128 - d))
    np.testing.assert_array_equal(right[:, xs], left[:, xs + d])
    with unchanged(left, right):
        result = measure_disparity(left, right, angle=5.0)
    assert result.found, result.reason
    assert result.disparity == pytest.approx(d, abs=0.1)
    np.testing.assert_allclose(result.vector, [0.0, d], atol=0.1)
    # The centre is where METHOD.md's closed form puts it.
    c = image_center(left.shape)
    np.testing.assert_allclose(result.center, fixed_point_from_disparity((0, d), 5.0, c),
                               atol=1.5)
    np.testing.assert_array_equal(result.rotation_center, c)
    assert result.angle == 5.0 and result.support > result.chance


@pytest.mark.parametrize("vertical, d", [(2, 0), (-1, 3)])
def test_vertical_disparity_is_the_row_component_of_the_vector(vertical, d):
    left, right = shifted_pair(d, vertical=vertical, seed=3)
    result = measure_disparity(left, right, angle=5.0)
    np.testing.assert_allclose(result.vector, [vertical, d], atol=0.15)
    assert result.disparity == pytest.approx(d, abs=0.15)


def test_negative_angle_and_other_centre_give_the_same_disparity():
    left, right = shifted_pair(3)
    for angle, center in [(-5.0, None), (4.0, (50.0, 70.0))]:
        result = measure_disparity(left, right, angle=angle, center=center)
        assert result.disparity == pytest.approx(3, abs=0.1)


def test_result_is_a_frozen_dataclass():
    result = measure_disparity(*shifted_pair(2))
    assert isinstance(result, DisparityResult) and result.regions is None
    assert result.vector.shape == result.center.shape == (2,)
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.disparity = 0.0


def test_labels_give_regions_keyed_by_label_value():
    left, right = random_dot_stereo_pair((128, 128), 4, seed=5, split_row=64,
                                         bottom_disparity=1)
    labels = np.full((128, 128), 7, dtype=np.int32)
    labels[:64] = 3
    labels[:4] = 0  # background is not a region
    result = measure_disparity(left, right, angle=5.0, labels=labels)
    assert set(result.regions) == {3, 7}
    assert result.regions[3].disparity == pytest.approx(4, abs=0.1)
    assert result.regions[7].disparity == pytest.approx(1, abs=0.1)
    assert all(isinstance(r, DisparityResult) for r in result.regions.values())


def test_unrelated_images_give_nan_and_a_reason():
    # Seeds in a small ratio share dots (Park–Miller is linear in the seed): not 1, 2.
    a, b = random_dots((128, 128), seed=11), random_dots((128, 128), seed=12345)
    result = measure_disparity(a, b, angle=5.0)
    assert not result.found and result.reason.startswith("no ring")
    assert np.isnan(result.disparity)
    assert np.isnan(result.vector).all() and np.isnan(result.center).all()


def test_blank_dot_images_give_nan_and_a_reason():
    blank = np.zeros((64, 64), bool)
    result = measure_disparity(blank, blank)
    assert not result.found and np.isnan(result.disparity) and result.reason


@pytest.fixture(scope="module")
def camera_pair():
    scene = resize(camera().astype(np.float64), (256, 256), anti_aliasing=True)
    return scene[64:192, 64:192], scene[64:192, 66:194]  # disparity +2


@pytest.mark.parametrize("dtype, scale", [(np.float64, 1), (np.float32, 1), (np.uint8, 255),
                                          (np.uint16, 65535), (np.int32, 1000)])
def test_gray_images_of_every_dtype_go_through_to_dots(camera_pair, dtype, scale, unchanged):
    left, right = ((im * scale).astype(dtype) for im in camera_pair)
    with unchanged(left, right):
        result = measure_disparity(left, right, angle=5.0, average=3)
    assert result.disparity == pytest.approx(2, abs=0.15)


def test_read_only_float64_views_go_to_the_loops_compiled_for_writeable_arrays(camera_pair,
                                                                             unchanged):
    from numba import types

    from napari_moire._compiled import kernels

    left, right = (np.ascontiguousarray(im) for im in camera_pair)
    with unchanged(left, right):
        result = measure_disparity(left, right, angle=5.0)
    assert result.disparity == pytest.approx(2, abs=0.15)
    # a read-only argument would have compiled blob_dots again (seconds) for its type
    signatures = kernels("napari_moire").blob_dots.signatures
    arrays = [t for sig in signatures for t in sig if isinstance(t, types.Array)]
    assert arrays and all(t.mutable for t in arrays)


def test_rgb_images_are_converted_to_gray(camera_pair):
    left, right = (np.repeat(im[..., None], 3, axis=-1) for im in camera_pair)
    assert measure_disparity(left, right, average=3).disparity == pytest.approx(2, abs=0.15)


def test_stacks_give_one_result_per_slice():
    pairs = [shifted_pair(d, seed=s) for d, s in ((1, 1), (3, 2), (-2, 3))]
    left = np.stack([p[0] for p in pairs])
    right = np.stack([p[1] for p in pairs])
    results = measure_disparity(left, right, angle=5.0)
    assert isinstance(results, tuple) and len(results) == 3
    np.testing.assert_allclose([r.disparity for r in results], [1, 3, -2], atol=0.1)
    labels = np.ones((128, 128), int)  # one label image for every slice
    with_labels = measure_disparity(left, right, labels=labels)
    assert [set(r.regions) for r in with_labels] == [{1}] * 3
    with pytest.raises(ValueError, match="slices"):
        measure_disparity(left, right, labels=np.ones((2, 128, 128), int))


def test_dask_arrays_are_computed():
    da = pytest.importorskip("dask.array")
    left, right = shifted_pair(2)
    result = measure_disparity(da.from_array(left, chunks=64), da.from_array(right, chunks=64))
    assert result.disparity == pytest.approx(measure_disparity(left, right).disparity)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(angle=0.0), ValueError, "non-zero rotation"),
        (dict(density=1.5), ValueError, "density"),
        (dict(max_disparity=200), ValueError, "must not exceed the image"),
        (dict(max_disparity=0), ValueError, "max_disparity"),
        (dict(center=(np.nan, 1.0)), ValueError, "finite"),
        (dict(averag=3), TypeError, "unknown option averag"),
        (dict(labels=np.ones((10, 10), int)), ValueError, "labels"),
        (dict(labels=np.ones((128, 128))), TypeError, "integer label image"),
    ],
)
def test_measure_disparity_refuses_bad_parameters(kwargs, error, match):
    left, right = shifted_pair(2)
    with pytest.raises(error, match=match):
        measure_disparity(left, right, **kwargs)


@pytest.mark.parametrize(
    "left, right, error, match",
    [
        (random_dots((64, 64), seed=1), random_dots((64, 60), seed=1), ValueError, "same shape"),
        (np.ones((64, 64), bool), np.ones((64, 64), bool), ValueError, "100% dots"),
        (np.zeros((64, 64), complex), np.zeros((64, 64)), TypeError, "complex"),
        (np.full((64, 64), np.inf), np.zeros((64, 64)), ValueError, "NaN or infinite"),
    ],
)
def test_measure_disparity_refuses_bad_images(left, right, error, match):
    with pytest.raises(error, match=match):
        measure_disparity(left, right)


def test_a_constant_image_has_no_dots_and_no_answer():
    result = measure_disparity(np.zeros((64, 64)), np.zeros((64, 64)))
    assert not result.found and np.isnan(result.disparity)
    assert result.reason.startswith("no rings: the left image has 0 dots")


def test_depth_formula():
    assert depth_from_disparity(10.0, focal_px=1000.0, baseline=100.0) == 10000.0
    assert depth_from_disparity(2.0, 500.0, 0.2, doffs=3.0) == pytest.approx(500 * 0.2 / 5)
    depth = depth_from_disparity([1.0, 0.0, -2.0, np.nan, 4.0], 100.0, 1.0, doffs=1.0)
    np.testing.assert_allclose(depth, [50.0, 100.0, np.nan, np.nan, 20.0])
    grid = depth_from_disparity(np.full((3, 4), 8, np.int16), 80.0, 2.0)
    assert grid.shape == (3, 4) and np.allclose(grid, 20.0)
    assert depth_from_disparity(np.float32(4), np.array(10.0), 1) == pytest.approx(2.5)


@pytest.mark.parametrize(
    "args, kwargs, error, match",
    [
        ((1.0, 0.0, 1.0), {}, ValueError, "focal_px must be > 0"),
        ((1.0, -5.0, 1.0), {}, ValueError, "focal_px must be > 0"),
        ((1.0, 1.0, 0.0), {}, ValueError, "baseline must be > 0"),
        ((1.0, 1.0, np.nan), {}, ValueError, "baseline must be finite"),
        ((1.0, 1.0, 1.0), dict(doffs=np.inf), ValueError, "doffs must be finite"),
        ((1.0, 1.0, 1.0), dict(doffs="a"), TypeError, "doffs must be a real number"),
        (("a", 1.0, 1.0), {}, TypeError, "numeric"),
        ((1j, 1.0, 1.0), {}, TypeError, "real"),
    ],
)
def test_depth_refuses_bad_input(args, kwargs, error, match):
    with pytest.raises(error, match=match):
        depth_from_disparity(*args, **kwargs)


@pytest.mark.parametrize("d", [3.0, 25.0])
def test_large_images_measure_small_and_large_disparities(d):
    # 768 px at 5°: the default search reaches 2 sin(2.5°) (543 + 384) ≈ 81 px.
    left, right = random_dot_stereo_pair((768, 768), d, seed=21)
    result = measure_disparity(left, right, angle=5.0)
    assert result.found
    assert abs(result.disparity - d) < 0.05


# --- progress, and stopping between the steps ------------------------------------------


def test_progress_reports_every_step_and_changes_nothing():
    left, right = random_dot_stereo_pair((128, 160), 3.0, seed=4)[:2]
    labels = np.ones(left.shape, np.int32)
    labels[64:] = 2
    calls = []
    result = measure_disparity(left, right, 5.0, labels, progress=lambda *a: calls.append(a))
    assert repr(result.to_records()) == repr(measure_disparity(left, right, 5.0,
                                                               labels).to_records())
    total = 3 + 2  # both images' dots, the whole image, two regions
    assert {t for _, t in calls} == {total}
    done = [d for d, _ in calls]
    assert done == sorted(done) and set(done) == set(range(1, total + 1))
    assert len(calls) > total  # pinged within each measurement too (votes, fit)
    moire = []
    measure_disparity(left, right, 5.0, estimator="moire", progress=lambda *a: moire.append(a))
    assert moire == [(1, 3), (2, 3), (3, 3)]


def test_progress_reaches_its_total_only_when_the_second_chances_are_done():
    """A refused gray pair goes through every second chance (the last one on the bright
    and dark dots); all of it belongs to the measurement's step, before its `done`."""
    rng = np.random.default_rng(3)
    left, right = rng.random((64, 64)), rng.random((64, 64))
    labels = np.ones(left.shape, np.int32)
    labels[32:] = 2
    calls = []
    result = measure_disparity(left, right, 5.0, labels, progress=lambda *a: calls.append(a))
    assert not result.found and result.reason.startswith("no rings")
    done = [d for d, _ in calls]
    assert done == sorted(done) and calls[-1] == (5, 5)
    assert done.count(5) == 1  # the last call only: none while the last region is measured
    assert done.count(2) > 10  # the whole image's parts, its second chances among them


def test_a_guess_as_far_as_the_kinds_are_apart_pairs_no_kind_with_another():
    """Right is left with its contrast inverted: its dark blobs are left's bright ones.
    The bright and dark dots' second chance must not pair them from a far `guess`."""
    from napari_moire.dots import blob_scales
    from napari_moire.rings import kinds_apart

    rng = np.random.default_rng(0)
    left = rng.random((48, 48))
    right = 1.0 - left
    bright, dark = ([blob_scales(v, (1.0,), 0.05, dark=kind)[0] for v in (left, right)]
                    for kind in (False, True))
    moved = kinds_apart([bright, dark], default_max_disparity(left.shape, 5.0))[0]
    apart = moved[len(bright[0])] - dark[0][0]  # how far apart without the guess
    assert not measure_disparity(left, right).found
    for guess in (-apart, apart):
        result = measure_disparity(left, right, guess=guess)
        assert not result.found, result.reason


def test_a_progress_callback_that_raises_stops_the_measurement():
    left, right = random_dot_stereo_pair((128, 160), 3.0, seed=4)[:2]

    class Stop(Exception):
        pass

    seen = []

    def stop_after_the_dots(done, total):
        seen.append(done)
        if done >= 2:
            raise Stop

    with pytest.raises(Stop):
        measure_disparity(left, right, 5.0, progress=stop_after_the_dots)
    assert seen == [1, 2]
    with pytest.raises(TypeError, match="progress must be a callable"):
        measure_disparity(left, right, 5.0, progress=3)


def test_a_pair_without_rival_peaks_is_measured():
    # sparse dots on a jittered 20-px grid leave the rival check no peak to fit
    rng = np.random.default_rng(1)
    grid = np.stack(np.meshgrid(np.arange(10, 290, 20), np.arange(10, 290, 20),
                                indexing="ij"), -1).reshape(-1, 2)
    grid = grid + rng.integers(-2, 3, grid.shape)
    left = np.zeros((300, 300), bool)
    left[grid[:, 0], grid[:, 1]] = True
    right = np.roll(left, -3, axis=1)  # right[:, x] == left[:, x + 3]
    result = measure_disparity(left, right, angle=5.0, max_disparity=6)
    assert result.found
    assert abs(result.disparity - 3.0) < 1e-6


# --- the answer of gray views, averaged over the scales of their dots (issue 9) ---------


def test_a_gray_pair_is_answered_by_the_mean_of_its_scales_weighted_by_their_excess(
        camera_pair):
    left, right = camera_pair
    c, reach = image_center(left.shape), default_max_disparity(left.shape, 5.0)
    result = measure_disparity(left, right, angle=5.0)
    one = measure_points(dot_positions(left), dot_positions(right), 5.0, c, reach)
    assert result.found and one.found
    fits = [one, *(measure_points(dot_positions(left, sigma=s), dot_positions(right, sigma=s),
                                  5.0, c, reach, guess=one.vector) for s in BLOB_SCALES[1:])]
    fits = [f for f in fits if f.found]
    assert len(fits) >= 3  # an average over several scales, not one
    expected = np.average([f.vector for f in fits], axis=0,
                          weights=[f.support - f.chance for f in fits])
    np.testing.assert_allclose(result.vector, expected, rtol=0, atol=1e-12)
    assert abs(result.disparity - one.disparity) > 1e-4  # the average moved the number
    np.testing.assert_allclose(result.center, fixed_point_from_disparity(result.vector, 5.0, c))
    assert f"averaged over the dots of {len(fits)} of {len(BLOB_SCALES)} scales" in result.reason
    # the decision and its evidence stay the fine scale's
    assert (result.support, result.chance, result.confidence) == (one.support, one.chance,
                                                                  one.confidence)
    assert result.disparity == pytest.approx(2, abs=0.05)


def test_scales_without_rings_are_left_out_and_the_others_count_by_their_excess():
    left, right = shifted_pair(3)
    c = image_center(left.shape)
    result = measure_disparity(left, right, angle=5.0)
    assert result.found and "averaged" not in result.reason  # dot images: one scale
    points = [np.argwhere(im).astype(np.float64) for im in (left, right)]
    unrelated = (np.argwhere(random_dots(left.shape, seed=9)).astype(np.float64), points[1])
    elsewhere = [np.argwhere(im).astype(np.float64) for im in shifted_pair(-4)]
    a_pixel_off = [np.argwhere(im).astype(np.float64) for im in shifted_pair(4)]
    assert measure_points(*a_pixel_off, 5.0, c, 14, guess=result.vector).found
    kept = across_scales(result, [unrelated, elsewhere, a_pixel_off], 5.0, c)
    assert kept.vector.tolist() == result.vector.tolist() and kept.center.tolist() == \
        result.center.tolist()
    assert "averaged over the dots of 1 of 4 scales" in kept.reason
    # a scale whose fit from the answer is accepted and agrees counts, by its excess
    near = (points[0], points[1] - [0.0, 0.3])  # d = 3.3
    moved = across_scales(result, [near], 5.0, c)
    fit = measure_points(*near, 5.0, c, 14, guess=result.vector)
    weights = np.array([result.support - result.chance, fit.support - fit.chance])
    assert fit.found and 3 < moved.disparity < 3.3
    assert moved.disparity == pytest.approx(
        (weights * [result.disparity, fit.disparity]).sum() / weights.sum(), abs=1e-12)
    assert (moved.found, moved.support, moved.confidence) == (True, result.support,
                                                              result.confidence)


@pytest.mark.parametrize(("call", "message"), [
    (lambda pts, res, c: measure_points(*pts, 5.0, c, 14, guess=(0.0, np.nan)),
     "guess must be finite"),
    (lambda pts, res, c: measure_points(*pts, 5.0, c, 14, guess=(1.0, 2.0, 3.0)),
     "guess must be a (row, col) pair"),
    (lambda pts, res, c: across_scales(res, [pts], 91.0, c), "angle must be"),
    (lambda pts, res, c: across_scales(res, [pts], 0.0, c), "angle must be"),
    (lambda pts, res, c: across_scales(res, [pts], 5.0, (np.nan, 1.0)), "center must be finite"),
    (lambda pts, res, c: across_scales(res, [pts], 5.0, (1.0, 2.0, 3.0)),
     "center must be a (row, col) pair"),
])
def test_the_measurements_of_dot_sets_refuse_a_bad_guess_angle_or_centre(call, message):
    left, right = shifted_pair(3)
    c = image_center(left.shape)
    result = measure_disparity(left, right, angle=5.0)
    points = [np.argwhere(im).astype(np.float64) for im in (left, right)]
    with pytest.raises(ValueError, match=re.escape(message)):
        call(points, result, c)


def test_the_refit_of_a_scale_decides_and_measures_as_measure_points_from_the_answer(
        camera_pair):
    left, right = camera_pair
    c, reach = image_center(left.shape), default_max_disparity(left.shape, 5.0)
    answer = measure_points(dot_positions(left), dot_positions(right), 5.0, c, reach)
    start = fixed_point_from_disparity(answer.vector, 5.0, c)
    matrix = rotation_matrix(5.0) - np.eye(2)
    unrelated = dot_positions(np.random.default_rng(4).normal(size=left.shape))
    cases = [(dot_positions(left, sigma=s), dot_positions(right, sigma=s)) for s in BLOB_SCALES]
    cases += [(dot_positions(left), unrelated), (dot_positions(left)[:9], dot_positions(right))]
    decided = []
    for points, fit in zip(cases, _refits(cases, start, matrix, 5.0, c), strict=True):
        expected = measure_points(*points, 5.0, c, reach, guess=answer.vector)
        decided.append(fit is not None)
        assert decided[-1] == expected.found
        if fit is not None:
            assert disparity_from_fixed_point(fit.center, 5.0, c).tolist() == \
                expected.vector.tolist()
            assert fit.evidence.excess == expected.support - expected.chance
    assert decided[:len(BLOB_SCALES)] == [True] * len(BLOB_SCALES)
    assert decided[len(BLOB_SCALES):] == [False, False]  # unrelated dots; too few dots


def test_a_result_not_found_is_not_averaged():
    left, right = shifted_pair(3)
    nothing = measure_disparity(left, random_dots(left.shape, seed=11), angle=5.0)
    points = [np.argwhere(im).astype(np.float64) for im in (left, right)]
    assert not nothing.found
    assert across_scales(nothing, [points], 5.0, image_center(left.shape)) is nothing
