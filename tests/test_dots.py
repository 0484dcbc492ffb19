"""Contract of napari_moire.dots: Park–Miller draws, random dots, enhancement, to_dots."""

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.color import rgb2gray
from skimage.data import camera

from napari_moire import enhance, random_dots, to_dots
from napari_moire._compiled import kernels
from napari_moire.dots import (
    BLOB_SCALES,
    BLOB_SIGMA_COARSE,
    _gaussian_weights,
    blob_scales,
    dot_positions,
    park_miller_state,
    park_miller_uniform,
)

M = 2**31 - 1


def sequential_park_miller(n, x0):
    x, out = x0, []
    for _ in range(n):
        x = 16807 * x % M
        out.append(x / M)
    return np.array(out)


@pytest.fixture(scope="module")
def gray():
    return camera()[::4, ::4]  # 128x128 uint8


# --- park_miller_uniform ---------------------------------------------------------------


@pytest.mark.parametrize("state", [1, 2, 12345, M - 2])
def test_park_miller_equals_the_sequential_recurrence(state):
    n = 2 * 1024 + 17  # crosses the jump-ahead blocks
    np.testing.assert_array_equal(park_miller_uniform(n, state=state),
                                  sequential_park_miller(n, state))


def test_park_miller_minimal_standard_check_value():
    # Park & Miller (1988): from x_0 = 1 the 10000th state is 1043618065.
    assert round(park_miller_uniform(10000, state=1)[-1] * M) == 1043618065


@pytest.mark.parametrize("seed", [0, 1, 2, -7, M + 1, 2**70])
def test_park_miller_seed_is_hashed_to_a_valid_state(seed):
    state = park_miller_state(seed)
    assert 1 <= state <= M - 1
    np.testing.assert_array_equal(park_miller_uniform(50, seed),
                                  sequential_park_miller(50, state))


def test_neighbouring_seeds_give_unrelated_dot_images():
    # Used as states, seeds 1 and 2 would share half their dots (x -> 2x mod 1).
    a, b = random_dots((128, 128), seed=1), random_dots((128, 128), seed=2)
    assert (a & b).sum() / a.sum() < 0.08  # chance: 5 %


def test_park_miller_shapes_and_bad_arguments():
    assert park_miller_uniform(0, 1).shape == (0,)
    assert park_miller_uniform(3, np.int64(4)).dtype == np.float64
    with pytest.raises(ValueError, match="n must be >= 0"):
        park_miller_uniform(-1, 1)
    with pytest.raises(TypeError, match="seed must be an integer"):
        park_miller_uniform(3, 1.5)
    with pytest.raises(TypeError, match="seed must be an integer"):
        park_miller_uniform(3, True)
    with pytest.raises(TypeError, match="exactly one of seed"):
        park_miller_uniform(3)
    with pytest.raises(ValueError, match="state must be below"):
        park_miller_uniform(3, state=M)


# --- random_dots -------------------------------------------------------------------------


@pytest.mark.parametrize("density", [0.01, 0.05, 0.3, 0.9])
def test_random_dots_density_within_binomial_tolerance(density):
    dots = random_dots((200, 300), density=density, seed=4)
    n = dots.size
    assert dots.dtype == bool and dots.shape == (200, 300)
    assert abs(dots.mean() - density) < 4 * np.sqrt(density * (1 - density) / n)


def test_random_dots_is_the_park_miller_stream_in_row_major_order():
    dots = random_dots((7, 11), density=0.4, seed=99)
    expected = (sequential_park_miller(77, park_miller_state(99)) < 0.4).reshape(7, 11)
    np.testing.assert_array_equal(dots, expected)


def test_random_dots_reproducible_per_seed_and_different_across_seeds():
    a = random_dots((64, 64), seed=5)
    np.testing.assert_array_equal(a, random_dots((64, 64), seed=5))
    assert not np.array_equal(a, random_dots((64, 64), seed=6))
    unseeded = random_dots((64, 64))
    assert unseeded.dtype == bool and unseeded.shape == (64, 64)


def test_random_dots_stack_continues_the_stream():
    stack = random_dots((3, 16, 20), density=0.2, seed=8)
    assert stack.shape == (3, 16, 20)
    flat = random_dots((1, 3 * 16 * 20), density=0.2, seed=8).reshape(3, 16, 20)
    np.testing.assert_array_equal(stack, flat)
    assert not np.array_equal(stack[0], stack[1])


@pytest.mark.parametrize(
    "shape, error, match",
    [
        ((0, 5), ValueError, "shape must be >= 1"),
        ((5,), ValueError, r"\(rows, cols\)"),
        ((1, 2, 3, 4), ValueError, r"\(rows, cols\)"),
        ((3.5, 4), TypeError, "integer"),
        ("ab", TypeError, "tuple"),
        (5, TypeError, "tuple"),
    ],
)
def test_random_dots_refuses_bad_shapes(shape, error, match):
    with pytest.raises(error, match=match):
        random_dots(shape)


@pytest.mark.parametrize("density", [0, 1, -0.1, 1.5, float("nan")])
def test_random_dots_refuses_densities_outside_the_open_unit_interval(density):
    with pytest.raises(ValueError, match="density"):
        random_dots((8, 8), density=density)


# --- enhance -----------------------------------------------------------------------------


def test_enhance_average_is_a_mean_filter(gray, unchanged):
    with unchanged(gray):
        out = enhance(gray, average=3)
    expected = ndimage.uniform_filter(gray.astype(np.float64), 3, mode="reflect")
    np.testing.assert_allclose(out, expected)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(enhance(gray, average=1), gray.astype(np.float64))


def test_enhance_equalize_spreads_the_histogram(gray):
    dark = (gray // 4).astype(np.uint8)  # values 0..63
    out = enhance(dark, equalize=True)
    assert out.min() >= 0 and out.max() <= 1 and out.max() - out.min() > 0.9
    flat = np.full((8, 8), 7.0)
    np.testing.assert_array_equal(enhance(flat, equalize=True), flat)  # nothing to equalise


def test_enhance_refuses_bad_options(gray):
    with pytest.raises(ValueError, match="average"):
        enhance(gray, average=-1)
    with pytest.raises(TypeError, match="average must be an integer"):
        enhance(gray, average=2.5)
    with pytest.raises(TypeError, match="equalize must be True or False"):
        enhance(gray, equalize="no")


# --- to_dots -----------------------------------------------------------------------------


@pytest.mark.parametrize("density", [0.01, 0.05, 0.2, 0.4])
def test_to_dots_highpass_has_exactly_the_requested_density_without_ties(rng, density):
    gray = rng.random((96, 112))
    dots = to_dots(gray, density=density)
    assert dots.dtype == bool and dots.shape == gray.shape
    assert dots.sum() == round(density * gray.size)


@pytest.mark.parametrize("density", [0.01, 0.05, 0.2])
def test_to_dots_highpass_leaves_out_pixels_tied_at_the_threshold(gray, density):
    # camera() is 8-bit: many Laplacian values tie; none of a tied level may be a dot
    # by position, so the density is at most the requested one, and close to it.
    dots = to_dots(gray, density=density)
    response = -ndimage.convolve(gray.astype(np.float64), [[0, 1, 0], [1, -4, 1], [0, 1, 0]],
                                 mode="reflect")
    assert dots.sum() <= round(density * gray.size)
    assert dots.sum() >= 0.7 * density * gray.size
    assert response[dots].min() > response[~dots].max()


def test_to_dots_puts_no_dots_on_flat_areas():
    # A textured patch on a plain background: dots only on the patch, however many
    # were asked for (flat pixels have no structure; ties would fill them by position).
    image = np.full((128, 128), 0.5)
    image[50:70, 50:75] = np.random.default_rng(3).random((20, 25))
    dots = to_dots(image, density=0.05)
    assert 0 < dots.sum() < 0.05 * image.size
    assert not dots[:45].any() and not dots[75:].any()


def test_to_dots_highpass_takes_the_strongest_negative_laplacian(gray):
    dots = to_dots(gray, density=0.05)
    laplacian = ndimage.convolve(gray.astype(np.float64), [[0, 1, 0], [1, -4, 1], [0, 1, 0]],
                                 mode="reflect")
    assert (-laplacian[dots]).min() >= (-laplacian[~dots]).max()


@pytest.mark.parametrize(
    "dtype", [np.uint8, np.uint16, np.int16, np.int32, np.int64, np.float32, np.float64]
)
def test_to_dots_accepts_every_real_dtype(gray, dtype, unchanged):
    image = (gray.astype(np.float64) * (3 if np.dtype(dtype).itemsize > 1 else 1)).astype(dtype)
    with unchanged(image):
        dots = to_dots(image, density=0.05)
    np.testing.assert_array_equal(dots, to_dots(gray.astype(np.float64) * 3, density=0.05))


def test_to_dots_accepts_bool_and_read_only_views(gray):
    mask = gray > 128
    assert 0 < to_dots(mask, density=0.05).sum() <= round(0.05 * gray.size)
    view = np.asfortranarray(gray)[::-1, ::2]
    view.flags.writeable = False
    np.testing.assert_array_equal(to_dots(view), to_dots(np.ascontiguousarray(view)))


def test_to_dots_rgb_goes_to_gray_with_the_luminance_weights(rng):
    rgb = rng.random((64, 80, 3))
    np.testing.assert_array_equal(to_dots(rgb), to_dots(rgb2gray(rgb)))
    alpha = rng.random((64, 80, 1))
    np.testing.assert_array_equal(to_dots(np.concatenate([rgb, alpha], axis=-1)), to_dots(rgb))
    rgb8 = (rgb * 255).astype(np.uint8)
    assert to_dots(rgb8).shape == (64, 80)


def test_to_dots_bitslice_takes_the_chosen_bit_planes():
    ramp = np.tile(np.arange(256, dtype=np.uint8), (4, 1))  # spans 0..255: no rescaling
    np.testing.assert_array_equal(to_dots(ramp, method="bitslice", bits=7), ramp >= 128)
    np.testing.assert_array_equal(to_dots(ramp, method="bitslice", bits=[0]), ramp % 2 == 1)
    np.testing.assert_array_equal(to_dots(ramp, method="bitslice", bits=(6, 7)), ramp >= 192)


def test_to_dots_bitslice_default_picks_the_planes_nearest_the_density(rng):
    noise = rng.integers(0, 256, (128, 128)).astype(np.uint8)
    noise[0, 0], noise[0, 1] = 0, 255
    dots = to_dots(noise, method="bitslice", density=0.12)
    assert abs(dots.mean() - 0.125) < 0.01  # three lowest planes all set: 1/8


def test_to_dots_stack_is_converted_slice_by_slice(gray, rng):
    stack = np.stack([gray, gray[::-1], gray.T])
    out = to_dots(stack, density=0.05)
    assert out.shape == stack.shape and out.dtype == bool
    for k in range(3):
        np.testing.assert_array_equal(out[k], to_dots(stack[k], density=0.05))
    rgb_stack = rng.random((2, 32, 40, 3))
    assert to_dots(rgb_stack).shape == (2, 32, 40)


def test_to_dots_takes_a_dask_array(gray):
    da = pytest.importorskip("dask.array")
    lazy = da.from_array(gray, chunks=32)
    np.testing.assert_array_equal(to_dots(lazy), to_dots(gray))


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(method="laplace"), ValueError, "method must be"),
        (dict(density=0.0), ValueError, "density"),
        (dict(density=1.0), ValueError, "density"),
        (dict(method="bitslice", bits=8), ValueError, "bit planes are 0"),
        (dict(method="bitslice", bits=[]), ValueError, "at least one bit plane"),
        (dict(method="bitslice", bits=1.5), TypeError, "bit plane must be an integer"),
    ],
)
def test_to_dots_refuses_bad_parameters(gray, kwargs, error, match):
    with pytest.raises(error, match=match):
        to_dots(gray, **kwargs)


@pytest.mark.parametrize(
    "image, error, match",
    [
        (np.zeros((16, 16)), ValueError, "constant"),
        (np.full((16, 16), 255, np.uint8), ValueError, "constant"),
        (np.full((16, 16), np.nan), ValueError, "NaN"),
        (np.zeros((0, 16)), ValueError, "empty"),
        (np.arange(10.0), ValueError, "2-D"),
        (np.zeros((16, 16), complex), TypeError, "complex"),
        (np.array([["a", "b"]]), TypeError, "real numbers"),
        (None, TypeError, "image array"),
        ([[1, 2], [3]], TypeError, "image array"),
        (np.zeros((2, 3, 16, 16)), ValueError, "more than one axis"),
    ],
)
def test_to_dots_refuses_bad_images(image, error, match):
    with pytest.raises(error, match=match):
        to_dots(image)


# --- dot_positions: sub-pixel blob positions --------------------------------------------


def test_blob_positions_find_a_blob_between_pixels():
    # Measured: at most 0.03 px off on Gaussian blobs (σ 1.2 px); a position rounded
    # to its pixel is up to 0.5 px off.
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:24, 0:24]
    errors = []
    for centre in rng.uniform(10, 13, (40, 2)):
        blob = np.exp(-((yy - centre[0]) ** 2 + (xx - centre[1]) ** 2) / (2 * 1.2**2))
        (found,) = dot_positions(blob, density=0.001)
        errors.append(found - centre)
    assert np.abs(errors).max() < 0.06


@pytest.mark.parametrize("quarters", [1, 2, 3])
def test_blob_positions_follow_a_sub_pixel_shift_of_a_photo(quarters):
    # The camera photo sampled 4x coarser from columns shifted by quarter pixels: a
    # blob's partner is the shift away. Measured: per pair, median error 0.12-0.16 px;
    # over all pairs 0.06 px at most (the parabola vertex pulls positions slightly
    # towards whole pixels). Rounded positions err by 0.25 or 0.5 px per pair.
    image = camera().astype(np.float64)

    def sampled(offset):
        return image[:, offset:offset + 496].reshape(128, 4, 124, 4).mean(axis=(1, 3))

    base, shifted = sampled(0), sampled(quarters)  # shifted[:, x] = base[:, x + quarters/4]
    left, right = dot_positions(base), dot_positions(shifted)
    shift = np.array([0.0, quarters / 4])
    dist, idx = cKDTree(right).query(left - shift, distance_upper_bound=0.75)
    paired = np.isfinite(dist)
    offsets = left[paired] - right[idx[paired]]
    assert paired.sum() > 400
    assert np.median(np.abs(offsets[:, 1] - shift[1])) < 0.2
    assert np.abs(offsets.mean(axis=0) - shift).max() < 0.1


def test_coarse_blobs_are_fewer_and_sigma_is_checked():
    gray = rgb2gray(camera()[::4, ::4]) if camera().ndim == 3 else camera()[::4, ::4] / 255.0
    fine = dot_positions(gray, density=0.2)
    coarse = dot_positions(gray, density=0.2, sigma=BLOB_SIGMA_COARSE)
    assert 0 < len(coarse) < len(fine)  # density 0.2 takes every maximum at either scale
    response = -ndimage.gaussian_laplace(gray, BLOB_SIGMA_COARSE)
    cells = np.rint(coarse).astype(int)
    assert (response[cells[:, 0], cells[:, 1]] > 0).all()
    for bad in (0, -1.0):
        for image, method in [(gray, "blobs"), (gray, "highpass"), (gray > 0.5, "blobs")]:
            with pytest.raises(ValueError, match="sigma"):
                dot_positions(image, method=method, sigma=bad)


# --- the blob response, and the dots of several scales at once -------------------------


def test_the_blob_response_is_ndimage_s_laplacian_of_gaussian_bit_for_bit():
    # Every size from one pixel (the reflection of a line shorter than the kernel wraps
    # several times), magnitudes from 1e-3 to 1e3, whole and fractional values.
    loops = kernels("napari_moire")

    def negative_log(image, sigma):  # blob_dots' response, row by row
        image = np.ascontiguousarray(image, dtype=np.float64)
        smooth, second = _gaussian_weights(sigma)
        lines, out = loops._log_lines(image.shape[1], smooth), np.empty(image.shape)
        for r in range(image.shape[0]):
            loops._log_row(image, r, smooth, second, lines, out[r])
        return out

    rng = np.random.default_rng(3)
    for trial in range(60):
        shape = (int(rng.integers(1, 40)), int(rng.integers(1, 40)))
        image = rng.normal(size=shape) * 10.0 ** rng.uniform(-3, 3)
        image = np.round(image) if trial % 3 == 0 else image
        for sigma in (*BLOB_SCALES, 0.1, 0.2, 0.6, 3.5):  # 0.1: one tap, 0.2: three
            expected = -ndimage.gaussian_laplace(image, sigma, mode="reflect")
            assert np.array_equal(negative_log(image, sigma), expected), (shape, sigma)
    view = rng.normal(size=(40, 60))[:, ::2]  # not contiguous: the same values
    assert np.array_equal(negative_log(view, 1.5), -ndimage.gaussian_laplace(view, 1.5))


def blob_positions_from_ndimage(image, density, sigma):
    """The blob dots from ndimage's −LoG with numpy: the interior 3 × 3 maxima above 1e-9
    of the response's largest magnitude, the strongest ``round(density · pixels)`` of them
    (all those tied at the threshold left out unless all fit), each moved to the vertices
    of the parabolas through the response about it along its column and its row."""
    response = -ndimage.gaussian_laplace(np.asarray(image, dtype=np.float64), sigma)
    peak = response == ndimage.maximum_filter(response, size=3, mode="nearest")
    peak &= response > 1e-9 * np.abs(response).max()
    peak[[0, -1], :] = peak[:, [0, -1]] = False
    rows, cols = np.nonzero(peak)
    values = response[rows, cols]
    wanted = max(int(round(density * response.size)), 1)
    if wanted < len(values):
        threshold = np.sort(values)[::-1][wanted - 1]
        keep = values > threshold
        if np.count_nonzero(values >= threshold) <= wanted:
            keep = values >= threshold
        rows, cols = rows[keep], cols[keep]

    def vertex(before, at, after):
        curvature = before - 2.0 * at + after
        with np.errstate(divide="ignore", invalid="ignore"):
            offset = np.where(curvature < 0, 0.5 * (before - after) / curvature, 0.0)
        return np.clip(offset, -0.5, 0.5)

    at = response[rows, cols]
    return np.column_stack([
        rows + vertex(response[rows - 1, cols], at, response[rows + 1, cols]),
        cols + vertex(response[rows, cols - 1], at, response[rows, cols + 1])])


def test_blob_dots_are_those_of_ndimage_s_response_bit_for_bit(gray):
    # The compiled pass holds three rows of the response and room for an eighth of the
    # pixels as maxima; a checkerboard's white squares are maxima (tied with their
    # diagonal neighbours), half the pixels: the pass is made again with room for all.
    rng = np.random.default_rng(5)
    yy, xx = np.mgrid[0:40, 0:50]
    board = ((yy + xx) % 2).astype(float)
    images = [gray, rng.random((33, 70)), np.round(rng.random((48, 48)) * 4), board,
              -((xx - 20.0) ** 2) - (yy - 20.0) ** 2, rng.random((3, 9)), rng.random((2, 9))]
    for image in images:
        for sigma in (*BLOB_SCALES, 0.1, 0.6, 3.5):
            for density in (0.001, 0.05, 0.9):
                expected = blob_positions_from_ndimage(image, density, sigma)
                points = dot_positions(image, density=density, sigma=sigma)
                assert np.array_equal(points, expected), (image.shape, sigma, density)
    assert len(dot_positions(board, density=0.9, sigma=0.6)) > board.size / 8


def test_blob_dots_leave_out_maxima_at_or_below_a_billionth_of_the_largest_response():
    # A spike of 1e8 over noise of 1e-3: the noise's maxima (about a hundred) are below
    # 1e-9 of the spike's response. At sigma 0.1 (one tap) the response is the image
    # times a constant, so the spike's column alone holds the largest magnitude: in the
    # last three columns of 43, those that _largest_magnitude reads one at a time.
    rng = np.random.default_rng(8)
    for shape, spike, sigma in [((40, 40), (20, 20), 1.0), ((40, 43), (20, 41), 0.1)]:
        image = rng.random(shape) * 1e-3
        image[spike] = 1e8
        points = dot_positions(image, density=0.5, sigma=sigma)
        assert np.array_equal(np.rint(points), [spike]), (shape, sigma)
        assert len(dot_positions(image[:, :spike[1] - 2], density=0.5, sigma=sigma)) > 20
    # A maximum exactly at the floor (1e-9 of the largest) is left out: with one tap
    # 1 · w and 1e9 · w are a billionth apart exactly.
    image = np.zeros((20, 20))
    image[5, 5], image[14, 14] = 1.0, 1e9
    assert np.array_equal(dot_positions(image, density=0.5, sigma=0.1), [[14.0, 14.0]])
    image[5, 5] = 1.0 + 2.0**-40  # just above it: kept
    assert np.array_equal(dot_positions(image, density=0.5, sigma=0.1),
                          [[5.0, 5.0], [14.0, 14.0]])


def test_blob_dots_refuse_a_stack_and_say_to_pass_one_slice():
    rng = np.random.default_rng(9)
    for stack in (np.zeros((3, 20, 20)), rng.random((2, 20, 20, 3))):  # gray, RGB
        for convert in (lambda a: dot_positions(a), lambda a: blob_scales(a, BLOB_SCALES)):
            with pytest.raises(ValueError, match="pass one slice of a stack at a time"):
                convert(stack)


def test_blob_scales_are_the_dots_of_each_scale_in_the_order_asked(gray):
    sigmas = BLOB_SCALES[::-1]
    scales = blob_scales(gray, sigmas, density=0.2)
    assert len(scales) == len(sigmas)
    for sigma, points in zip(sigmas, scales, strict=True):
        assert np.array_equal(points, dot_positions(gray, density=0.2, sigma=sigma))
        response = -ndimage.gaussian_laplace(gray.astype(np.float64), sigma)
        cells = np.rint(points).astype(int)
        assert (response[cells[:, 0], cells[:, 1]] > 0).all()  # on bright blobs of σ
    assert len(scales[0]) < len(scales[-1])  # coarser scales have fewer maxima
    # the enhancement is applied once, to every scale
    smoothed = blob_scales(gray, sigmas[:2], density=0.05, average=3, equalize=True)
    enhanced = enhance(gray, average=3, equalize=True)
    for sigma, points in zip(sigmas[:2], smoothed, strict=True):
        assert np.array_equal(points, dot_positions(enhanced, density=0.05, sigma=sigma))
        assert not np.array_equal(points, dot_positions(gray, density=0.05, sigma=sigma))


def test_dark_blobs_are_the_bright_blobs_of_the_enhanced_image_negated(gray):
    dark = blob_scales(gray, BLOB_SCALES[:2], density=0.05, average=3, dark=True)
    negated = -enhance(gray, average=3)
    for sigma, points in zip(BLOB_SCALES[:2], dark, strict=True):
        assert np.array_equal(points, dot_positions(negated, density=0.05, sigma=sigma))
        response = ndimage.gaussian_laplace(enhance(gray, average=3), sigma)
        cells = np.rint(points).astype(int)
        assert (response[cells[:, 0], cells[:, 1]] > 0).all()  # on dark blobs of σ
    # not the bright ones, and a flag must be one
    bright = blob_scales(gray, BLOB_SCALES[:1], density=0.05, average=3)[0]
    assert not np.isin(np.rint(dark[0]) @ [1, 10**6], np.rint(bright) @ [1, 10**6]).any()
    with pytest.raises(TypeError, match="dark must be True or False"):
        blob_scales(gray, (1.0,), dark="yes")


def test_blob_scales_of_a_flat_image_are_empty_and_bad_scales_are_refused():
    flat = blob_scales(np.full((20, 20), 7.0), BLOB_SCALES[:3])
    assert [points.shape for points in flat] == [(0, 2)] * 3
    with pytest.raises(ValueError, match="sigma"):
        blob_scales(np.eye(20), (1.0, 0.0))
    with pytest.raises(ValueError, match="density"):
        blob_scales(np.eye(20), (1.0,), density=1.5)
    for call in (lambda s: blob_scales(s, (1.0,)), lambda s: dot_positions(s)):
        with pytest.raises(ValueError, match="one slice of a stack"):
            call(np.random.default_rng(0).random((3, 20, 20)))


class _Numpy1:
    """numpy as version 1 (which pyproject allows) takes a copy argument: np.array refuses
    ``copy=None`` and reads False as "if needed", np.asarray has none."""

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def array(obj, *args, copy=True, **kwargs):
        if copy is None:
            raise ValueError("NoneType copy mode not allowed.")
        return np.array(obj, *args, copy=copy or None, **kwargs)

    @staticmethod
    def asarray(obj, dtype=None, order=None):
        return np.asarray(obj, dtype, order)


def test_gray_images_convert_with_numpy_1_and_float64_views_are_only_read(gray, monkeypatch,
                                                                          unchanged):
    from napari_moire import _validate

    image = gray.astype(np.float64)
    want = blob_scales(image, BLOB_SCALES[:2])
    monkeypatch.setattr(_validate, "np", _Numpy1())
    for kind in (image, image.astype(np.uint8), image[:, ::-1], np.dstack([image] * 3)):
        with unchanged(kind):
            assert _validate.as_gray_image(kind, copy=False).shape == image.shape
            copy = _validate.as_gray_image(kind)
        assert not np.shares_memory(copy, kind)
    assert _validate.as_gray_image(image, copy=False) is image
    with unchanged(image):
        got = blob_scales(image, BLOB_SCALES[:2])
    for points, expected in zip(got, want, strict=True):
        assert np.array_equal(points, expected)
