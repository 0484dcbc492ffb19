"""A textured stereo pair with a known sub-pixel disparity field (tests, demos, benchmarks)."""

from __future__ import annotations

import numpy as np

from .._validate import check_blob_scale, check_fraction, check_shape

__all__ = ["textured_stereo_pair"]


def textured_stereo_pair(shape, disparity, density: float = 0.05, blob_sigma: float = 1.2,
                         seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A gray stereo pair with a known (sub-pixel) disparity field, for tests and demos.

    Gaussian blobs (random positions, sizes and brightness) are drawn at
    real-valued positions p in the left image and at p − (0, d(p)) in the right,
    so ``right(x) = left(x + d)`` holds to sub-pixel precision.

    Parameters
    ----------
    shape : (rows, cols)
    disparity : float, ndarray of `shape`, or callable
        The disparity d = x_left − x_right, px: a constant, a map sampled at the
        nearest pixel of each blob, or ``disparity(rows, cols)`` on arrays of
        real-valued left positions.
    density : float, optional
        Blobs per pixel.
    blob_sigma : float, optional
        Mean blob radius (Gaussian sigma), px.
    seed : int, optional

    Returns
    -------
    left, right : ndarray of float64, `shape`, values in [0, 1]

    Examples
    --------
    >>> left, right = textured_stereo_pair((64, 96), 12.5, seed=0)
    >>> left.shape, right.shape
    ((64, 96), (64, 96))
    """
    try:
        rows, cols = (int(n) for n in shape)
    except (TypeError, ValueError):
        raise TypeError(f"shape must be a (rows, cols) pair, got {shape!r}") from None
    if min(rows, cols) < 1:
        raise ValueError(f"shape must be positive, got {shape!r}")
    density = check_fraction(density, "density")
    blob_sigma = check_blob_scale(blob_sigma, "blob_sigma", min(check_shape(shape)), "the image")
    rng = np.random.default_rng(seed)
    pad = 4 * blob_sigma
    if callable(disparity):
        field_of = disparity
    elif np.ndim(disparity) == 0:
        try:
            constant = float(disparity)
        except (TypeError, ValueError):
            raise TypeError(f"disparity must be a number, a map or a callable, "
                            f"got {disparity!r}") from None
        if not np.isfinite(constant):
            raise ValueError(f"disparity must be finite, got {constant}")
        field_of = lambda r, c: np.full(np.shape(r), constant)  # noqa: E731
    else:
        table = np.asarray(disparity, dtype=np.float64)
        if table.shape != (rows, cols):
            raise ValueError(f"a disparity map must have shape {(rows, cols)}, got {table.shape}")
        def field_of(r, c):
            return table[np.clip(np.rint(r).astype(int), 0, rows - 1),
                         np.clip(np.rint(c).astype(int), 0, cols - 1)]
    n = rng.poisson(density * (rows + 2 * pad) * (cols + 2 * pad))
    pos = rng.uniform([-pad, -pad], [rows + pad, cols + pad], size=(n, 2))
    d = np.asarray(field_of(pos[:, 0], pos[:, 1]), dtype=np.float64).reshape(n)
    if not np.isfinite(d).all():
        raise ValueError("the disparity field must be finite")
    sig = blob_sigma * rng.uniform(0.7, 1.3, n)
    amp = rng.uniform(0.3, 1.0, n)
    half = int(np.ceil(3 * sig.max()))
    grid = np.arange(-half, half + 1)

    def render(centers):
        image = np.zeros((rows + 2 * half, cols + 2 * half))
        base = np.floor(centers).astype(np.int64)
        dr = base[:, 0, None] + grid[None, :] - centers[:, 0, None]  # (n, k)
        dc = base[:, 1, None] + grid[None, :] - centers[:, 1, None]
        wr = np.exp(-0.5 * (dr / sig[:, None]) ** 2)
        wc = np.exp(-0.5 * (dc / sig[:, None]) ** 2)
        values = amp[:, None, None] * wr[:, :, None] * wc[:, None, :]
        rr = (base[:, 0, None] + grid[None, :] + half)[:, :, None]
        cc = (base[:, 1, None] + grid[None, :] + half)[:, None, :]
        rr, cc = np.broadcast_to(rr, values.shape), np.broadcast_to(cc, values.shape)
        inside = (rr >= 0) & (rr < image.shape[0]) & (cc >= 0) & (cc < image.shape[1])
        np.add.at(image, (rr[inside], cc[inside]), values[inside])
        return image[half : half + rows, half : half + cols]

    left = render(pos)
    right = render(pos - np.column_stack([np.zeros(n), d]))
    scale = max(1.0, float(np.percentile(left, 99.5)))
    return np.clip(left / scale, 0.0, 1.0), np.clip(right / scale, 0.0, 1.0)
