"""Contract of napari_moire.geometry: rotation, image centre, fixed point ⇄ disparity."""

import numpy as np
import pytest

from napari_moire.geometry import (
    disparity_from_fixed_point,
    fixed_point_from_disparity,
    image_center,
    rotation_matrix,
)


def test_rotation_matrix_is_a_rotation_counter_clockwise_on_screen():
    a = rotation_matrix(30.0)
    np.testing.assert_allclose(a @ a.T, np.eye(2), atol=1e-15)
    assert np.isclose(np.linalg.det(a), 1.0)
    # (row, col) with rows down: a vector pointing right (+col) turns up (-row).
    np.testing.assert_allclose(rotation_matrix(90.0) @ [0.0, 1.0], [-1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(rotation_matrix(90.0) @ [-1.0, 0.0], [0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(rotation_matrix(20.0) @ rotation_matrix(-5.0),
                               rotation_matrix(15.0), atol=1e-15)
    np.testing.assert_array_equal(rotation_matrix(0), np.eye(2))
    np.testing.assert_allclose(rotation_matrix(np.float32(10)), rotation_matrix(10.0), atol=1e-7)


@pytest.mark.parametrize("angle, error", [(np.nan, ValueError), (np.inf, ValueError),
                                          ("5", TypeError), (None, TypeError)])
def test_rotation_matrix_refuses_non_numbers(angle, error):
    with pytest.raises(error, match="angle"):
        rotation_matrix(angle)


def test_image_center():
    np.testing.assert_array_equal(image_center((128, 128)), [63.5, 63.5])
    np.testing.assert_array_equal(image_center((5, 8)), [2.0, 3.5])
    np.testing.assert_array_equal(image_center((5, 8, 3)), [2.0, 3.5])  # RGB shape
    with pytest.raises(TypeError, match="shape"):
        image_center("ab")
    with pytest.raises(TypeError, match="shape"):
        image_center((5,))
    with pytest.raises(ValueError, match="shape"):
        image_center((0, 5))


def test_paper_example_54_17_px_gives_4_73_px():
    # d = 2 tan(θ/2) Δy: a centre 54.17 px below the rotation centre at θ = 5°.
    c = np.array([64.0, 64.0])
    q = fixed_point_from_disparity((0.0, 4.73), 5.0, c)
    np.testing.assert_allclose(q - c, [54.17, 4.73 / 2], atol=0.005)
    assert np.isclose(2 * np.tan(np.deg2rad(2.5)) * 54.17, 4.73, atol=0.005)
    delta = disparity_from_fixed_point(c + [54.17, 4.73 / 2], 5.0, c)
    np.testing.assert_allclose(delta, [0.0, 4.73], atol=0.005)


@pytest.mark.parametrize("angle", [3.0, 5.0, -4.0, 30.0])
def test_fixed_point_disparity_round_trip(angle, rng):
    for _ in range(20):
        delta = rng.uniform(-10, 10, 2)
        c = rng.uniform(-50, 200, 2)
        q = fixed_point_from_disparity(delta, angle, c)
        np.testing.assert_allclose(disparity_from_fixed_point(q, angle, c), delta, atol=1e-9)
        # |δ| = 2 sin(θ/2) |q* − c|
        assert np.isclose(np.hypot(*delta),
                          2 * np.sin(np.deg2rad(abs(angle)) / 2) * np.hypot(*(q - c)))


def test_fixed_point_is_fixed_by_the_composite_map():
    # right(p) = left(p + δ), right rotated about c: a left dot at q reappears at
    # A(q − δ − c) + c; the fixed point maps to itself.
    delta, c, angle = np.array([1.5, -3.0]), np.array([40.0, 70.0]), 5.0
    q = fixed_point_from_disparity(delta, angle, c)
    np.testing.assert_allclose(rotation_matrix(angle) @ (q - delta - c) + c, q, atol=1e-9)


def test_zero_disparity_puts_the_centre_on_the_rotation_centre():
    np.testing.assert_allclose(fixed_point_from_disparity((0, 0), 5.0, (10.0, 20.0)), [10, 20])


@pytest.mark.parametrize(
    "args, error, match",
    [
        (((0, 1), 0.0, (0, 0)), ValueError, "non-zero rotation"),
        (((0, 1), 90.0, (0, 0)), ValueError, "non-zero rotation"),
        (((0, 1, 2), 5.0, (0, 0)), ValueError, r"\(row, col\) pair"),
        (("ab", 5.0, (0, 0)), TypeError, r"\(row, col\) pair of numbers"),
        (((0, 1), 5.0, (np.nan, 0)), ValueError, "finite"),
        (((0, 1), "5", (0, 0)), TypeError, "real number"),
    ],
)
def test_fixed_point_refuses_bad_input(args, error, match):
    with pytest.raises(error, match=match):
        fixed_point_from_disparity(*args)
    with pytest.raises(error, match=match):
        disparity_from_fixed_point(*args)
