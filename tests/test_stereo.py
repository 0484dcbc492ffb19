"""Tests of the disparity map (napari_moire.stereo) on synthetic pairs with known disparities."""

import numpy as np
import pytest

from napari_moire.stereo import (
    DOT_METHODS,
    STATUS,
    DisparityMap,
    depth_map,
    disparity_map,
    stereo_dots,
    textured_stereo_pair,
)

SHAPE = (128, 256)


def two_planes(rows, cols):
    """Disparity 9.3 px on the left half, 23.6 px (far beyond the ring range) on the right."""
    return np.where(cols < SHAPE[1] / 2, 9.3, 23.6)


@pytest.fixture(scope="module")
def pair():
    return textured_stereo_pair(SHAPE, two_planes, seed=3)


@pytest.fixture(scope="module")
def result(pair):
    return disparity_map(*pair, tile=32, max_disparity=40)


def test_recovers_a_two_plane_field_with_large_disparities(result):
    truth = two_planes(*result.tile_centers.T)
    error = np.abs(result.tile_disparity - truth)[result.tile_valid]
    # Tiles straddling the step or too close to the left edge may be invalid, not wrong.
    assert result.tile_valid.mean() >= 0.5
    assert np.median(error) < 0.25
    assert error.max() < 0.8


def test_map_layout_and_types(pair, result):
    assert isinstance(result, DisparityMap) and not result.lazy
    assert result.disparity.shape == SHAPE and result.disparity.dtype == np.float64
    assert result.grid_shape == (4, 8)
    n = 32
    assert result.tile_centers.shape == (n, 2) and result.tile_bounds.shape == (n, 4)
    np.testing.assert_allclose(result.tile_centers[0], (15.5, 15.5))
    np.testing.assert_allclose(result.tile_centers[9], (32 + 15.5, 32 + 15.5))
    for name in ("tile_disparity", "tile_vertical", "tile_coarse", "tile_correlation",
                 "tile_confidence", "tile_dots", "tile_valid", "tile_status"):
        assert getattr(result, name).shape == (n,)
    assert result.tile_gradient.shape == (n, 2)
    # A half tile without rings leaves the gradient unknown, never the disparity.
    assert np.isfinite(result.tile_gradient[result.tile_valid]).all(axis=1).mean() >= 0.8
    assert np.isnan(result.tile_gradient[~result.tile_valid]).all()
    # The pixel map is each valid tile's value painted over the tile, NaN elsewhere.
    for k, (r0, c0, r1, c1) in enumerate(result.tile_bounds):
        block = result.disparity[r0:r1, c0:c1]
        if result.tile_valid[k]:
            assert np.all(block == result.tile_disparity[k])
        else:
            assert np.isnan(block).all() and np.isnan(result.tile_disparity[k])
    np.testing.assert_array_equal(result.valid, ~np.isnan(result.disparity))
    assert all(reason in STATUS for reason in result.tile_reasons)
    assert (np.asarray(result.tile_reasons)[result.tile_valid] == "valid").all()


def test_sign_convention_positive_when_right_is_left_moved_left():
    scene, _ = textured_stereo_pair((64, 200), 0.0, seed=5)
    left, right = scene[:, 30:158], scene[:, 13:141]  # right[:, x] == left[:, x - 17]
    negative = disparity_map(left, right, tile=32, min_disparity=-30, max_disparity=10)
    positive = disparity_map(right, left, tile=32, min_disparity=-10, max_disparity=30)
    np.testing.assert_allclose(negative.tile_disparity[negative.tile_valid], -17.0, atol=0.3)
    np.testing.assert_allclose(positive.tile_disparity[positive.tile_valid], 17.0, atol=0.3)
    assert negative.tile_valid.sum() >= 4 and positive.tile_valid.sum() >= 4


def test_sub_pixel_disparity_and_no_vertical_disparity():
    left, right = textured_stereo_pair((96, 192), 14.4, seed=7)
    result = disparity_map(left, right, tile=48, max_disparity=30)
    assert result.tile_valid.sum() >= 5
    assert np.all(np.abs(result.tile_disparity[result.tile_valid] - 14.4) < 0.1)
    assert np.all(np.abs(result.tile_vertical[result.tile_valid]) < 0.3)
    # A fronto-parallel scene: no gradient.
    assert np.all(np.abs(result.tile_gradient[result.tile_valid]) < 0.01)


def test_dots_on_a_finer_grid_are_more_precise():
    fractions = np.linspace(0.05, 0.95, 7)
    errors = {1: [], 2: []}
    for k, fraction in enumerate(fractions):
        left, right = textured_stereo_pair((64, 160), 11 + fraction, seed=20 + k)
        for factor in errors:
            result = disparity_map(left, right, tile=32, max_disparity=24, upsample=factor)
            errors[factor].extend(np.abs(result.tile_disparity[result.tile_valid] - 11 - fraction))
    assert len(errors[2]) >= 5 * len(fractions)
    assert np.median(errors[2]) < 0.05
    assert np.median(errors[2]) < 0.75 * np.median(errors[1])


def test_slanted_floor_needs_sheared_windows():
    # A floor: the disparity grows by 0.15 px per row (7 px over a 48 px tile),
    # far more than the Moiré pairing tolerates in one unsheared window.
    def floor(rows, cols):
        return 20.0 + 0.15 * (rows - 72.0)

    left, right = textured_stereo_pair((144, 240), floor, seed=9)
    sheared = disparity_map(left, right, tile=48, max_disparity=40)
    flat = disparity_map(left, right, tile=48, max_disparity=40, max_slant=0.0)
    truth = floor(*sheared.tile_centers.T)
    good = sheared.tile_valid
    assert good.sum() >= 9
    assert np.median(np.abs(sheared.tile_disparity - truth)[good]) < 0.15
    np.testing.assert_allclose(sheared.tile_gradient[good, 0], 0.15, atol=0.02)
    np.testing.assert_allclose(sheared.tile_gradient[good, 1], 0.0, atol=0.02)
    assert np.median(sheared.tile_confidence[good]) > 2 * np.nanmedian(flat.tile_confidence)


def test_horizontal_gradient_is_reported():
    def ramp(rows, cols):  # 1.4 px more disparity from a 48 px tile's left edge to its right
        return 14.0 + 0.03 * (cols - 120.0)

    left, right = textured_stereo_pair((96, 240), ramp, seed=4)
    result = disparity_map(left, right, tile=48, max_disparity=30)
    good = result.tile_valid
    assert good.sum() >= 6
    gradient = result.tile_gradient[good]
    assert abs(np.nanmean(gradient[:, 1]) - 0.03) < 0.004
    np.testing.assert_allclose(gradient[:, 1], 0.03, atol=0.012)
    assert abs(np.nanmean(gradient[:, 0])) < 0.006
    np.testing.assert_allclose(result.tile_disparity[good], ramp(*result.tile_centers[good].T),
                               atol=0.15)


def test_validity_follows_min_confidence(pair):
    loose = disparity_map(*pair, tile=32, max_disparity=40, min_confidence=0.0)
    measured = np.isfinite(loose.tile_confidence) & loose.tile_valid
    cut = float(np.median(loose.tile_confidence[measured]))
    strict = disparity_map(*pair, tile=32, max_disparity=40, min_confidence=cut)
    expected = measured & (loose.tile_confidence >= cut)
    assert 0 < expected.sum() < measured.sum()
    np.testing.assert_array_equal(strict.tile_valid, expected)
    weak = measured & ~expected
    assert (strict.tile_status[weak] == STATUS.index(STATUS[4])).all()


def test_unrelated_images_are_invalid_not_guessed(pair):
    left, right = pair
    rng = np.random.default_rng(0)
    scrambled = rng.permutation(right.ravel()).reshape(right.shape)
    result = disparity_map(left, scrambled, tile=32, max_disparity=40)
    assert result.tile_valid.sum() <= 1
    other, _ = textured_stereo_pair(SHAPE, two_planes, seed=4)  # another scene
    assert disparity_map(left, other, tile=32, max_disparity=40).tile_valid.sum() <= 1
    assert np.isnan(result.disparity[~result.valid]).all()


def test_blank_images_give_a_typed_nothing():
    blank = np.zeros((64, 128))
    result = disparity_map(blank, blank, tile=32, max_disparity=20)
    assert not result.tile_valid.any() and np.isnan(result.disparity).all()
    assert set(result.tile_status.tolist()) <= {STATUS.index(s) for s in STATUS[1:4]}


def test_disparity_beyond_the_range_is_flagged(pair):
    left, right = pair
    result = disparity_map(left, right, tile=32, max_disparity=15)
    right_half = result.tile_centers[:, 1] > SHAPE[1] / 2 + 16
    assert not result.tile_valid[right_half].any()


def test_label_regions_get_one_disparity_each(pair):
    left, right = pair
    labels = np.zeros(SHAPE, dtype=np.int32)
    labels[16:112, 48:120] = 3
    labels[16:112, 150:250] = 7
    result = disparity_map(left, right, max_disparity=40, labels=labels)
    assert result.labels.tolist() == [3, 7] and result.grid_shape is None
    assert result.tile_valid.all()
    np.testing.assert_allclose(result.tile_disparity, [9.3, 23.6], atol=0.2)
    assert np.isnan(result.disparity[labels == 0]).all()
    assert np.all(result.disparity[labels == 7] == result.tile_disparity[1])


def test_inputs_are_not_modified_and_any_dtype_works(pair):
    left, right = pair
    left8 = (left * 255).astype(np.uint8)
    right_rgb = np.repeat((right * 255).astype(np.uint8)[..., None], 3, axis=2)
    before = left8.copy(), right_rgb.copy()
    result = disparity_map(left8, right_rgb, tile=32, max_disparity=40)
    np.testing.assert_array_equal(left8, before[0])
    np.testing.assert_array_equal(right_rgb, before[1])
    assert result.tile_valid.mean() >= 0.45


def test_progress_is_reported_per_tile(pair):
    calls = []
    disparity_map(pair[0][:64, :96], pair[1][:64, :96], tile=32, max_disparity=20,
                  progress=lambda done, total: calls.append((done, total)))
    assert calls == [(k, 6) for k in range(1, 7)]


@pytest.mark.parametrize(
    "kwargs, error",
    [
        (dict(tile=4), ValueError),
        (dict(tile=2.5), TypeError),
        (dict(max_disparity=1, min_disparity=0), ValueError),
        (dict(angle=0.0), ValueError),
        (dict(dots="edges"), ValueError),
        (dict(upsample=0), ValueError),
        (dict(upsample=8), ValueError),
        (dict(upsample=1.5), TypeError),
        (dict(max_slant=-0.1), ValueError),
        (dict(max_slant=2.0), ValueError),
        (dict(density=1.5), ValueError),
        (dict(min_confidence=-1.0), ValueError),
        (dict(chunks="big"), TypeError),
    ],
)
def test_bad_parameters_are_rejected(pair, kwargs, error):
    with pytest.raises(error):
        disparity_map(*pair, **kwargs)


def test_bad_images_are_rejected(pair):
    left, right = pair
    with pytest.raises(ValueError, match="same shape"):
        disparity_map(left, right[:, :-1])
    with pytest.raises(ValueError, match="NaN"):
        disparity_map(np.where(left > 0.5, np.nan, left), right)
    with pytest.raises(TypeError):
        disparity_map("left.png", right)
    with pytest.raises(ValueError, match="2-D"):
        disparity_map(np.stack([left, left]), np.stack([right, right]))


def test_dask_result_is_lazy_and_identical(pair, result):
    da = pytest.importorskip("dask.array")
    left, right = pair
    lazy = disparity_map(da.from_array(left, chunks=64), da.from_array(right, chunks=64),
                         tile=32, max_disparity=40)
    assert lazy.lazy and isinstance(lazy.disparity, da.Array)
    assert lazy.disparity.shape == SHAPE
    computed = lazy.compute(scheduler="threads")
    assert not computed.lazy
    for name in ("disparity", "tile_disparity", "tile_confidence", "tile_status"):
        np.testing.assert_array_equal(getattr(computed, name), getattr(result, name))
    # NumPy input with chunks= takes the same route, with other chunk sizes.
    rechunked = disparity_map(left, right, tile=32, max_disparity=40, chunks=(96, 160))
    np.testing.assert_array_equal(rechunked.compute().tile_disparity, result.tile_disparity)


def test_dask_distributed_cluster_gives_the_same_map(pair, result):
    distributed = pytest.importorskip("distributed")
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2,
                            dashboard_address=None) as client:
        lazy = disparity_map(*pair, tile=32, max_disparity=40, chunks=128)
        computed = lazy.compute()
        assert client.status == "running"
    np.testing.assert_array_equal(computed.tile_disparity, result.tile_disparity)


def test_depth_map_follows_the_calibration(result):
    depth = depth_map(result, focal_px=1000.0, baseline=100.0, doffs=5.0)
    expected = 1000.0 * 100.0 / (result.tile_disparity + 5.0)
    np.testing.assert_allclose(depth.tile_depth, expected)
    np.testing.assert_allclose(depth.tile_points[:, 0], expected)
    k = int(np.flatnonzero(result.tile_valid)[0])
    row, col = result.tile_centers[k]
    z = expected[k]
    center = (np.array(SHAPE) - 1) / 2
    np.testing.assert_allclose(depth.tile_points[k, 1:],
                               [(row - center[0]) * z / 1000, (col - center[1]) * z / 1000])
    assert depth.depth.shape == SHAPE
    assert np.isnan(depth.depth[~result.valid]).all()
    with pytest.raises(ValueError):
        depth_map(result, focal_px=-1.0, baseline=100.0)
    with pytest.raises(TypeError):
        depth_map(result.disparity, focal_px=1.0, baseline=1.0)


def test_depth_map_of_a_lazy_map_is_lazy(pair):
    da = pytest.importorskip("dask.array")
    lazy = disparity_map(*pair, tile=32, max_disparity=40, chunks=128)
    depth = depth_map(lazy, focal_px=1000.0, baseline=100.0)
    assert isinstance(depth.depth, da.Array)
    eager = depth_map(lazy.compute(), focal_px=1000.0, baseline=100.0)
    np.testing.assert_array_equal(depth.depth.compute(), eager.depth)
    np.testing.assert_array_equal(np.asarray(depth.tile_points), eager.tile_points)


def test_stereo_dots_density_and_methods(pair):
    left = pair[0]
    for method in DOT_METHODS:
        dots = stereo_dots(left, density=0.04, dots=method)
        assert dots.dtype == bool and dots.shape == SHAPE
        assert 0 < dots.mean() <= 0.04 + 1 / dots.size
    assert stereo_dots(left, density=0.04, dots="highpass").mean() == pytest.approx(0.04, abs=1e-3)
    for method in ("blobs", "corners"):
        isolated = stereo_dots(left, density=0.2, dots=method)
        # Local maxima: no two dots touch horizontally or vertically.
        assert not (isolated[:, 1:] & isolated[:, :-1]).any()
        assert not (isolated[1:] & isolated[:-1]).any()


def test_stereo_dots_on_a_finer_grid_sit_on_the_blobs():
    image = np.zeros((40, 40))
    image[10, 10] = image[25, 30] = 1.0
    image[25, 31] = 1.0  # a blob two pixels wide: its centre is between them
    fine = stereo_dots(image, density=2 / 1600, upsample=2)
    assert fine.shape == (80, 80)
    # Fine pixel i covers image row (i - 0.5) / 2: the centres 10 and 30.5 fall on 20.5 and 61.5,
    # between fine pixels; the dot is the nearer one, within half a fine pixel.
    dots = np.argwhere(fine) / 2.0 - 0.25
    expected = np.array([[10.0, 10.0], [25.0, 30.5]])
    assert np.abs(np.sort(dots, axis=0) - expected).max() <= 0.25


def test_textured_pair_follows_the_convention():
    left, right = textured_stereo_pair((48, 160), 6.0, seed=1)
    # right[:, x] == left[:, x + 6] away from the edges.
    np.testing.assert_allclose(right[:, 20:140], left[:, 26:146], atol=1e-9)
    with pytest.raises(ValueError):
        textured_stereo_pair((48, 160), np.zeros((3, 3)))
