"""The conventional similarity measures of the paper's eqs. (2) and (3)."""

from __future__ import annotations

import numpy as np

from .._validate import as_gray_image, check_same_shape

__all__ = ["sum_abs_diff", "normalized_correlation"]


def _two_images(a, b) -> tuple[np.ndarray, np.ndarray]:
    a = as_gray_image(a, "a", rescale=False)
    b = as_gray_image(b, "b", rescale=False)
    check_same_shape(a, b, ("a", "b"))
    return a, b


def _scale(a: np.ndarray, b: np.ndarray) -> float:
    """A common power-of-two scale that brings both images near 1 (exact in floating point)."""
    top = max(float(np.max(np.abs(a))), float(np.max(np.abs(b))))
    return float(2.0 ** np.frexp(top)[1]) if top > 0 and np.isfinite(top) else 1.0


def sum_abs_diff(a, b) -> float:
    """Sum of absolute differences D = Σ |a − b| (the paper's eq. 2); 0 for equal images.

    Computed on images scaled by a common power of two, so that differences of
    values near the float limit do not overflow.

    Raises
    ------
    ValueError
        When the sum itself exceeds the float range (normalise the images first).

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, eq. (2).

    Examples
    --------
    >>> sum_abs_diff([[0, 1], [2, 3]], [[1, 1], [2, 0]])
    4.0
    """
    a, b = _two_images(a, b)
    scale = _scale(a, b)
    with np.errstate(over="ignore"):
        total = float(np.abs(a / scale - b / scale).sum()) * scale
    if not np.isfinite(total):
        raise ValueError(
            "the sum of absolute differences exceeds the float range; normalise the images "
            "first (for example divide both by their largest absolute value)"
        )
    return total


def normalized_correlation(a, b) -> float:
    """Normalised correlation C = σ_ab / (σ_a σ_b) (the paper's eq. 3), in [−1, 1].

    Each image is scaled by a power of two near its largest deviation from its
    mean first, so values near 1e±300 neither overflow nor underflow. NaN when
    either image is constant (its correlation is undefined).

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, eq. (3).

    Examples
    --------
    >>> a = np.arange(16.0).reshape(4, 4)
    >>> normalized_correlation(a, 2 * a + 1), normalized_correlation(a, -a)
    (1.0, -1.0)
    >>> normalized_correlation(a * 1e-200, a * 1e200)
    1.0
    """
    a, b = _two_images(a, b)
    deviations = []
    for image in (a, b):
        d = image / _scale(image, image)
        d = d - d.mean()
        d = d / _scale(d, d)
        deviations.append(d)
    da, db = deviations
    denom = np.sqrt((da * da).sum() * (db * db).sum())
    if denom == 0:
        return float("nan")
    return float(np.clip((da * db).sum() / denom, -1.0, 1.0))
