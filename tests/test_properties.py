"""Property-based tests (hypothesis): invariants over random shapes, dtypes and parameters.

Whatever the input, a public function returns a result of the documented shape and
dtype or raises ValueError/TypeError; synthetic rotations and shifts are recovered.
"""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import napari_moire as nm
from napari_moire.geometry import disparity_from_fixed_point, fixed_point_from_disparity
from napari_moire.synthetic import random_dot_stereo_pair

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])

shapes = st.tuples(st.integers(1, 48), st.integers(1, 48))
densities = st.floats(0.005, 0.6)
seeds = st.integers(-(2**40), 2**40)
dtypes = st.sampled_from([np.uint8, np.uint16, np.int16, np.int32, np.int64, np.float32,
                          np.float64, np.bool_])


def _values(dtype):
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return st.floats(-1e6, 1e6, width=8 * dtype.itemsize)
    return hnp.from_dtype(dtype)


def gray_images(min_side=1, max_side=48):
    """Images of any real dtype: integers over their whole range, floats up to ±1e6."""
    return dtypes.flatmap(lambda dtype: hnp.arrays(
        dtype, st.tuples(st.integers(min_side, max_side), st.integers(min_side, max_side)),
        elements=_values(dtype)))


def clean(error) -> None:
    """The only exceptions bad input may raise, with a message."""
    assert isinstance(error, (ValueError, TypeError)), repr(error)
    assert str(error)


@FAST
@given(shapes, densities, seeds)
def test_random_dots_shape_dtype_density(shape, density, seed):
    dots = nm.random_dots(shape, density, seed=seed)
    assert dots.dtype == bool and dots.shape == shape
    n = dots.size
    assert abs(dots.mean() - density) <= 6 * np.sqrt(density * (1 - density) / n) + 1 / n
    np.testing.assert_array_equal(dots, nm.random_dots(shape, density, seed=seed))


@FAST
@given(gray_images(), st.floats(0.01, 0.99), st.sampled_from(["highpass", "bitslice"]))
def test_to_dots_gives_bool_of_the_requested_density_or_a_clean_error(image, density, method):
    before = image.copy()
    try:
        dots = nm.to_dots(image, method=method, density=density)
    except Exception as error:  # noqa: BLE001 - the property is about which ones
        clean(error)
        assert np.ptp(image.astype(np.float64)) == 0  # only constant images are refused
        return
    finally:
        np.testing.assert_array_equal(image, before)
    assert dots.dtype == bool and dots.shape == image.shape
    if method == "highpass":  # never more than asked; fewer on ties and flat areas
        assert dots.sum() <= min(max(round(density * image.size), 1), image.size - 1)


@FAST
@given(st.integers(1, 4), gray_images(min_side=5, max_side=24), st.floats(0.01, 0.5))
def test_to_dots_of_a_stack_is_a_stack_of_slices(count, image, density):
    stack = np.stack([image] * count)
    try:
        single = nm.to_dots(image, density=density)
    except ValueError:
        return  # a constant image
    out = nm.to_dots(stack, density=density)
    assert out.shape == stack.shape and out.dtype == bool
    assert all(np.array_equal(layer, single) for layer in out)


@FAST
@given(shapes, seeds, st.floats(-180, 180), st.tuples(st.floats(-100, 150), st.floats(-100, 150)),
       st.tuples(st.floats(-20, 20), st.floats(-20, 20)))
def test_rotate_dots_never_creates_dots(shape, seed, angle, center, shift):
    dots = nm.random_dots(shape, 0.1, seed=seed)
    out = nm.rotate_dots(dots, angle, center, shift)
    assert out.dtype == bool and out.shape == shape
    assert out.sum() <= dots.sum()


@FAST
@given(shapes, seeds, seeds, st.floats(0.5, 60) | st.floats(-60, -0.5))
def test_superimpose_contains_the_first_image(shape, seed_a, seed_b, angle):
    a = nm.random_dots(shape, 0.05, seed=seed_a)
    b = nm.random_dots(shape, 0.05, seed=seed_b)
    moire = nm.superimpose(a, b, angle)
    assert moire.dtype == bool and moire.shape == shape
    assert (moire >= a).all() and moire.sum() <= a.sum() + b.sum()


@SLOW
@given(seeds, st.floats(4.0, 8.0), st.booleans(),
       st.tuples(st.floats(16, 112), st.floats(16, 112)), st.floats(0.03, 0.08))
def test_detected_centre_of_a_synthetic_rotation(seed, angle, clockwise, center, density):
    angle = -angle if clockwise else angle
    dots = nm.random_dots((128, 128), density, seed=seed)
    moire = nm.superimpose(dots, dots, angle, center)
    # Below the paper's threshold of 25: centres near a corner collect ~20 lines.
    rings = nm.find_ring_centers(moire, angle=angle, threshold=10)
    assert rings.found, rings.reason
    assert np.hypot(*(rings.centers[0] - center)) < 1.0


@SLOW
@given(seeds, st.integers(-4, 4), st.floats(4.0, 6.0), st.floats(0.03, 0.08))
def test_measured_disparity_of_a_synthetic_shift(seed, d, angle, density):
    left, right = random_dot_stereo_pair((96, 96), d, density, seed=seed)
    result = nm.measure_disparity(left, right, angle)
    assert result.found, result.reason
    assert abs(result.disparity - d) < 0.15
    assert abs(result.vector[0]) < 0.15


@FAST
@given(st.tuples(st.floats(-20, 20), st.floats(-20, 20)), st.floats(0.5, 60) | st.floats(-60, -0.5),
       st.tuples(st.floats(-500, 500), st.floats(-500, 500)))
def test_fixed_point_round_trip(vector, angle, center):
    q = fixed_point_from_disparity(vector, angle, center)
    np.testing.assert_allclose(disparity_from_fixed_point(q, angle, center), vector, atol=1e-6)


@FAST
@given(hnp.arrays(np.float64, st.integers(0, 20), elements=st.floats(-100, 100)),
       st.floats(1e-3, 1e4), st.floats(1e-3, 1e4), st.floats(-50, 50))
def test_depth_is_positive_where_defined_and_nan_elsewhere(disparity, focal, baseline, doffs):
    depth = nm.depth_from_disparity(disparity, focal, baseline, doffs)
    total = disparity + doffs
    assert depth.shape == disparity.shape
    assert (depth[total > 0] > 0).all() and np.isnan(depth[total <= 0]).all()


# --- anything at all in, only ValueError / TypeError out ------------------------------------

anything = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.floats(), st.text(max_size=4),
    st.complex_numbers(), st.tuples(st.floats(), st.floats()), st.lists(st.integers(), max_size=3),
)
images = st.one_of(
    gray_images(),
    hnp.arrays(hnp.scalar_dtypes(), hnp.array_shapes(min_dims=0, max_dims=4, max_side=6)),
    anything,
)


@FAST
@given(images)
def test_any_image_gives_dots_or_a_clean_error(image):
    for function in (nm.to_dots, nm.enhance):
        try:
            function(image)
        except Exception as error:  # noqa: BLE001
            clean(error)


@FAST
@given(images, st.floats(allow_nan=True) | anything)
def test_any_dot_image_and_angle_superimpose_or_a_clean_error(image, angle):
    try:
        nm.superimpose(image, image, angle)
    except Exception as error:  # noqa: BLE001
        clean(error)


@SLOW
@given(st.fixed_dictionaries({}, optional={
    "max_centers": anything | st.integers(-2, 5),
    "window": anything | st.integers(-2, 80),
    "angle_step": anything | st.floats(-10, 60),
    "smoothing": anything | st.integers(-2, 60),
    "threshold": anything | st.floats(-5, 60),
    "max_displacement": anything | st.floats(-5, 40),
    "margin": st.integers(-5, 200) | anything,
    "bin_size": st.integers(-1, 20) | anything,
    "angle": anything | st.floats(-100, 100),
    "refine": anything,
}))
def test_any_detection_parameters_give_a_result_or_a_clean_error(kwargs):
    dots = nm.random_dots((64, 64), 0.05, seed=3)
    moire = nm.superimpose(dots, dots, 5.0)
    try:
        rings = nm.find_ring_centers(moire, **kwargs)
    except Exception as error:  # noqa: BLE001
        clean(error)
        return
    assert rings.centers.shape == (len(rings), 2) and len(rings.scores) == len(rings)
    assert rings.found or rings.reason


@SLOW
@given(images, images, st.fixed_dictionaries({}, optional={
    "angle": anything | st.floats(-100, 100), "density": anything | st.floats(-1, 2),
    "center": anything, "labels": images, "window": st.integers(-2, 40) | anything,
}))
def test_any_pair_gives_a_disparity_or_a_clean_error(left, right, kwargs):
    try:
        result = nm.measure_disparity(left, right, **kwargs)
    except Exception as error:  # noqa: BLE001
        clean(error)
        return
    results = result if isinstance(result, tuple) else (result,)
    for r in results:
        assert r.found == np.isfinite(r.disparity)
        assert r.found or r.reason

