"""Rotation about a point, and the fixed-point ⇄ disparity algebra.

Coordinates are ``(row, col)``. A positive angle rotates counter-clockwise on
screen (rows pointing down), as :func:`skimage.transform.rotate` does.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ._validate import as_point, check_angle, check_real, check_shape

__all__ = [
    "rotation_matrix",
    "rotate_points",
    "image_center",
    "fixed_point_from_disparity",
    "disparity_from_fixed_point",
]


def rotation_matrix(angle: float) -> np.ndarray:
    """2×2 matrix that rotates ``(row, col)`` vectors by `angle` degrees.

    Positive `angle` is counter-clockwise on screen (row axis pointing down).

    Examples
    --------
    >>> np.round(rotation_matrix(90.0) @ [0.0, 1.0], 6)  # +col (right) turns to -row (up)
    array([-1.,  0.])
    """
    t = np.deg2rad(check_real(angle, "angle"))
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s], [s, c]])


def rotate_points(points, angle: float, center) -> np.ndarray:
    """Rotate ``(row, col)`` points by `angle` degrees about `center`: A(p − c) + c.

    Examples
    --------
    >>> np.round(rotate_points([[2.0, 4.0]], 90.0, (2.0, 2.0)), 6) + 0.0  # right of c goes up
    array([[0., 2.]])
    """
    c = np.asarray(center, dtype=np.float64)
    return (np.asarray(points, dtype=np.float64).reshape(-1, 2) - c) @ rotation_matrix(angle).T + c


def image_center(shape) -> np.ndarray:
    """The ``(row, col)`` centre of an image of `shape`: ((rows-1)/2, (cols-1)/2).

    `shape` is ``(rows, cols)``, or an image's shape with channels after them.

    Examples
    --------
    >>> image_center((128, 128))
    array([63.5, 63.5])
    """
    if isinstance(shape, (str, bytes)) or not np.iterable(shape) or len(tuple(shape)) < 2:
        raise TypeError(f"shape must be an image shape (rows, cols, ...), got {shape!r}")
    rows, cols = check_shape(tuple(shape)[:2], "shape")
    return np.array([rows - 1.0, cols - 1.0]) / 2.0


def fixed_point_from_disparity(vector, angle: float, center) -> np.ndarray:
    """Where the rings of a rotated stereo pair are centred, for a disparity vector.

    With ``right(p) = left(p + δ)`` and the right image rotated by `angle` about
    `center` c, the ring centre is q* = c + (I − A⁻¹)⁻¹ δ (docs/method.md §4).

    Parameters
    ----------
    vector : (row, col)
        Disparity vector δ; horizontal disparity d is ``(0, d)``.
    angle : float
        Rotation in degrees, counter-clockwise positive.
    center : (row, col)
        Rotation centre.

    Returns
    -------
    ndarray, shape (2,)
        The fixed point, ``(row, col)``.

    Examples
    --------
    >>> q = fixed_point_from_disparity((0.0, 4.73), 5.0, (64.0, 64.0))
    >>> np.round(q - 64.0, 2)  # mostly perpendicular: 4.73 / (2 tan 2.5°) = 54.17
    array([54.17,  2.36])
    """
    angle = check_angle(angle)
    delta = as_point(vector, "vector")
    c = as_point(center, "center")
    return _fixed_point(delta, angle, c)


def _fixed_point(vector: np.ndarray, angle: float, center: np.ndarray) -> np.ndarray:
    """:func:`fixed_point_from_disparity` for a checked angle and float ``(2,)`` arrays."""
    return center + np.linalg.solve(_disparity_matrix(angle), vector)


def _fixed_points(vectors: np.ndarray, angle: float, center: np.ndarray) -> np.ndarray:
    """:func:`fixed_point_from_disparity` of each of the ``(n, 2)`` float `vectors`, for
    checked arguments: one call of the solver over the stack, which solves each vector
    as the single call does (bit for bit), without its per-call cost."""
    matrix = np.broadcast_to(_disparity_matrix(angle), (len(vectors), 2, 2))
    return center + np.linalg.solve(matrix, vectors[:, :, None])[:, :, 0]


def disparity_from_fixed_point(fixed_point, angle: float, center) -> np.ndarray:
    """The disparity vector δ = (I − A⁻¹)(q* − c) of a detected ring centre q*.

    Inverse of :func:`fixed_point_from_disparity`.

    Examples
    --------
    >>> q = fixed_point_from_disparity((0.0, 3.0), 5.0, (64.0, 64.0))
    >>> np.round(disparity_from_fixed_point(q, 5.0, (64.0, 64.0)), 9) + 0.0  # + 0.0: no -0.
    array([0., 3.])
    """
    angle = check_angle(angle)
    q = as_point(fixed_point, "fixed_point")
    c = as_point(center, "center")
    return _disparity(q, angle, c)


def _disparity(fixed_point: np.ndarray, angle: float, center: np.ndarray) -> np.ndarray:
    """:func:`disparity_from_fixed_point` for a checked angle and float ``(2,)`` arrays."""
    return _disparity_matrix(angle) @ (fixed_point - center)


@lru_cache(maxsize=64)
def _field_matrix(angle: float) -> np.ndarray:
    """M = A − I of the rotation by a checked `angle` (read-only): the rotation field's
    matrix, which a measurement passes to many fits."""
    matrix = rotation_matrix(angle) - np.eye(2)
    matrix.flags.writeable = False
    return matrix


@lru_cache(maxsize=64)
def _disparity_matrix(angle: float) -> np.ndarray:
    """I − A⁻¹ of the rotation by `angle` (read-only): a measurement converts many
    starts and fits at one angle."""
    matrix = np.eye(2) - np.linalg.inv(rotation_matrix(angle))
    matrix.flags.writeable = False
    return matrix
