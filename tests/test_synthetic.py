"""Contract of napari_moire.synthetic.random_dot_stereo_pair."""

import numpy as np
import pytest

from napari_moire.synthetic import random_dot_stereo_pair


def columns_match(left, right, d):
    """right[:, x] == left[:, x + d] wherever x + d is inside the image."""
    cols = left.shape[1]
    xs = np.arange(max(0, -d), min(cols, cols - d))
    return np.array_equal(right[:, xs], left[:, xs + d])


@pytest.mark.parametrize("d", [-5, -1, 0, 1, 3, 7])
def test_integer_disparity_is_an_exact_shift(d):
    left, right = random_dot_stereo_pair((64, 80), disparity=d, seed=3)
    assert left.dtype == right.dtype == bool
    assert left.shape == right.shape == (64, 80)
    assert columns_match(left, right, d)
    assert d == 0 or not columns_match(left, right, d + 1)


def test_density_and_reproducibility():
    left, right = random_dot_stereo_pair((128, 128), 2, density=0.1, seed=4)
    assert abs(left.mean() - 0.1) < 0.01 and abs(right.mean() - 0.1) < 0.01
    again = random_dot_stereo_pair((128, 128), 2, density=0.1, seed=4)
    np.testing.assert_array_equal(left, again[0])
    np.testing.assert_array_equal(right, again[1])
    assert not np.array_equal(left, random_dot_stereo_pair((128, 128), 2, seed=12345)[0])


def test_non_integer_disparity_renders_both_images_from_the_same_positions():
    left, right = random_dot_stereo_pair((128, 128), 2.5, density=0.05, seed=5)
    assert abs(left.mean() - 0.05) < 0.01
    # Half-pixel shift: each left dot reappears 2 or 3 columns to the left in the right image.
    rows, cols = np.nonzero(left[:, 8:-8])
    cols = cols + 8
    partners = right[rows, cols - 2] | right[rows, cols - 3]
    assert partners.mean() > 0.95


def test_split_row_gives_two_regions():
    left, right = random_dot_stereo_pair((64, 64), 4, seed=6, split_row=20,
                                         bottom_disparity=-2)
    assert columns_match(left[:20], right[:20], 4)
    assert columns_match(left[20:], right[20:], -2)
    top_only = random_dot_stereo_pair((64, 64), 3, seed=6, split_row=0)
    assert columns_match(*top_only, 0)  # split at 0: every row is "bottom", disparity 0


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(shape=(2, 3, 4)), ValueError, r"\(rows, cols\)"),
        (dict(shape=(0, 8)), ValueError, "shape"),
        (dict(disparity="a"), TypeError, "disparity must be a real number"),
        (dict(disparity=np.nan), ValueError, "finite"),
        (dict(disparity=1e12), ValueError, "smaller than the image width"),
        (dict(bottom_disparity=200, split_row=3), ValueError, "smaller than the image width"),
        (dict(density=0), ValueError, "density"),
        (dict(split_row=-3), ValueError, "split_row"),
        (dict(split_row=500), ValueError, "split_row"),
        (dict(split_row=3.5), TypeError, "split_row must be an integer"),
        (dict(seed=2.5), TypeError, "seed"),
    ],
)
def test_refuses_bad_parameters(kwargs, error, match):
    with pytest.raises(error, match=match):
        random_dot_stereo_pair(**{"shape": (32, 32), **kwargs})
