"""Stage 2: rotate one dot image and overlay it on another."""

from __future__ import annotations

import numpy as np

from ._validate import (
    as_dot_image,
    as_point,
    check_angle,
    check_real,
    check_same_shape,
    slice_by_slice,
)
from .geometry import image_center, rotate_points

__all__ = ["rotate_dots", "superimpose"]


@slice_by_slice("dots", combine="stack")
def rotate_dots(dots, angle: float = 5.0, center=None, shift=(0.0, 0.0)) -> np.ndarray:
    """Rotate a dot image about `center`, then shift it, moving every dot whole.

    Each dot at p goes to the nearest pixel of A(p − c) + c + shift (forward
    nearest-neighbour mapping), so dots stay single dots: none is duplicated and
    none is smeared. Dots that land outside the image are dropped.

    Parameters
    ----------
    dots : array_like of bool (or 0/1), 2-D
        A stack ``(slices, rows, cols)`` is rotated slice by slice.
    angle : float, optional
        Degrees, counter-clockwise positive on screen (as ``skimage.transform.rotate``).
    center : (row, col), optional
        Rotation centre; default the image centre ((rows-1)/2, (cols-1)/2).
    shift : (row, col), optional
        Translation applied after the rotation, in pixels.

    Returns
    -------
    ndarray of bool, same shape as `dots`

    Examples
    --------
    >>> a = np.zeros((5, 5), bool); a[2, 4] = True
    >>> np.argwhere(rotate_dots(a, 90.0))  # right of centre goes up
    array([[0, 2]])
    """
    dots = as_dot_image(dots, "dots")
    angle = check_real(angle, "angle")
    c = image_center(dots.shape) if center is None else as_point(center, "center")
    s = as_point(shift, "shift")
    points = np.argwhere(dots).astype(np.float64)
    moved = np.rint(rotate_points(points, angle, c) + s)
    # Compare as floats before the cast: far-away centres or shifts overflow int64.
    inside = (
        (moved[:, 0] >= 0)
        & (moved[:, 0] < dots.shape[0])
        & (moved[:, 1] >= 0)
        & (moved[:, 1] < dots.shape[1])
    )
    idx = moved[inside].astype(np.int64)
    out = np.zeros(dots.shape, dtype=bool)
    out[idx[:, 0], idx[:, 1]] = True
    return out


@slice_by_slice("a", "b", combine="stack")
def superimpose(a, b, angle: float = 5.0, center=None, shift=(0.0, 0.0)) -> np.ndarray:
    """Overlay dot image `a` with dot image `b` rotated by `angle` about `center`.

    The Moiré (Glass) image: ``a | rotate_dots(b, angle, center, shift)``.

    Parameters
    ----------
    a, b : array_like of bool (or 0/1), 2-D, same shape
        Dot images, e.g. from :func:`to_dots` or :func:`random_dots`. Two stacks
        ``(slices, rows, cols)`` of the same length are superimposed slice by
        slice into a stack.
    angle : float, optional
        Rotation of `b` in degrees, counter-clockwise positive on screen;
        the paper uses 5° for disparity and 3° for matching.
    center : (row, col), optional
        Rotation centre; default the image centre.
    shift : (row, col), optional
        Translation of `b` after the rotation, in pixels.

    Returns
    -------
    ndarray of bool
        The superimposed dot image (a stack for stacks).

    Examples
    --------
    >>> from napari_moire import random_dots
    >>> a = random_dots((128, 128), seed=3)
    >>> moire = superimpose(a, a, angle=5.0)
    >>> moire.shape, moire.dtype
    ((128, 128), dtype('bool'))
    """
    a = as_dot_image(a, "a")
    b = as_dot_image(b, "b")
    check_same_shape(a, b, ("a", "b"))
    check_angle(angle)
    return a | rotate_dots(b, angle, center, shift)
