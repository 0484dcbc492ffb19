"""Synthetic random-dot stereo pairs with known disparities (tests, benchmarks, samples)."""

from __future__ import annotations

import numpy as np

from ._validate import check_fraction, check_int, check_real, check_shape
from .dots import park_miller_uniform, random_dots

__all__ = ["random_dot_stereo_pair"]


def _render(rows: np.ndarray, cols: np.ndarray, shape) -> np.ndarray:
    r = np.rint(rows).astype(np.int64)
    c = np.rint(cols).astype(np.int64)
    inside = (r >= 0) & (r < shape[0]) & (c >= 0) & (c < shape[1])
    image = np.zeros(shape, dtype=bool)
    image[r[inside], c[inside]] = True
    return image


def random_dot_stereo_pair(
    shape=(128, 128),
    disparity=3.0,
    density: float = 0.05,
    seed: int | None = None,
    *,
    split_row: int | None = None,
    bottom_disparity: float = 0.0,
):
    """A random-dot stereo pair whose right image is the left one shifted.

    ``right[:, x] == left[:, x + d]``: the disparity is +d (d = x_left − x_right).
    Integer disparities shift a Park–Miller dot image exactly. Non-integer ones
    render both images from the same real-valued dot positions (Park–Miller
    uniforms), rounded to the nearest pixel, so the shift is exact before
    quantisation.

    Parameters
    ----------
    shape : (rows, cols)
    disparity : float
        Horizontal disparity d of the scene (of the top region with `split_row`);
        smaller in magnitude than the image width (else the images share nothing).
    density : float
        Dot density in (0, 1).
    seed : int, optional
        Generator seed; the same seed gives the same pair.
    split_row : int, optional
        Two regions, as in the paper's Table 2: rows above `split_row` (0 to
        ``rows``) have `disparity`, the rest `bottom_disparity`.
    bottom_disparity : float
        Disparity of the bottom region with `split_row`.

    Returns
    -------
    left, right : ndarray of bool

    Examples
    --------
    >>> left, right = random_dot_stereo_pair((64, 64), disparity=2, seed=1)
    >>> bool((right[:, :-2] == left[:, 2:]).all())
    True
    """
    rows, cols = check_shape(shape, "shape")
    density = check_fraction(density, "density")
    disparities = [check_real(disparity, "disparity"),
                   check_real(bottom_disparity, "bottom_disparity")]
    if max(abs(d) for d in disparities) >= cols:
        raise ValueError(
            f"disparities {disparities} must be smaller than the image width ({cols} px): "
            "the two images would share no content"
        )
    if split_row is not None:
        split_row = check_int(split_row, "split_row", minimum=0)
        if split_row > rows:
            raise ValueError(f"split_row must be between 0 and the rows ({rows}), got {split_row}")
    if seed is None:
        seed = int(np.random.SeedSequence().generate_state(1)[0])
    pad = int(np.ceil(max(abs(d) for d in disparities))) + 1
    if all(float(d).is_integer() for d in disparities):
        scene = random_dots((rows, cols + 2 * pad), density, seed)
        left = scene[:, pad : pad + cols]
        right_rows = []
        for d in disparities:
            shift = int(d)
            right_rows.append(scene[:, pad + shift : pad + shift + cols])
        right = right_rows[0].copy()
        if split_row is not None:
            right[split_row:] = right_rows[1][split_row:]
        return left.copy(), right
    n = int(round(density * rows * (cols + 2 * pad)))
    u = park_miller_uniform(2 * n, seed).reshape(n, 2)
    r = u[:, 0] * rows - 0.5
    c = u[:, 1] * (cols + 2 * pad) - 0.5 - pad
    d = np.full(n, disparities[0])
    if split_row is not None:
        d[np.rint(r) >= split_row] = disparities[1]
    return _render(r, c, (rows, cols)), _render(r, c - d, (rows, cols))
