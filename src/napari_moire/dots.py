"""Stage 1: gray images to (pseudo-)random dot images."""

from __future__ import annotations

from functools import cache

import numpy as np
from scipy import ndimage

from ._compiled import kernels
from ._validate import (
    as_dot_image,
    as_gray_image,
    check_average,
    check_flag,
    check_fraction,
    check_int,
    check_positive,
    check_shape,
    slice_by_slice,
)

__all__ = ["random_dots", "to_dots", "dot_positions", "blob_scales", "enhance",
           "park_miller_uniform", "park_miller_state", "two_valued_dots"]

_PM_MODULUS = 2**31 - 1
_PM_MULTIPLIER = 16807
_PM_BLOCK = 1024


def park_miller_state(seed: int) -> int:
    """The Park–Miller start state x_0 in [1, 2^31 - 2] for an integer `seed`.

    The seed goes through the SplitMix64 finaliser first: the generator is linear
    in its state (x_0 = 2 gives the stream of x_0 = 1 doubled, mod 1), so
    neighbouring seeds used as states would give strongly correlated dot images.

    Examples
    --------
    >>> park_miller_state(1), park_miller_state(2)
    (1294668924, 2046307919)
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer, got {seed!r}")
    mask = 2**64 - 1
    z = (int(seed) + 0x9E3779B97F4A7C15) & mask
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
    z ^= z >> 31
    return z % (_PM_MODULUS - 1) + 1


def park_miller_uniform(n: int, seed: int | None = None, *, state: int | None = None):
    """Draw `n` uniforms in (0, 1) from the Park–Miller minimal standard generator.

    The multiplicative congruential method x_{k+1} = 16807 x_k mod (2^31 - 1),
    u_k = x_k / (2^31 - 1), computed with jump-ahead blocks so it is vectorised
    but gives exactly the sequential stream.

    Parameters
    ----------
    n : int
        Number of draws.
    seed : int, optional
        Any integer, hashed to the start state (:func:`park_miller_state`).
    state : int, optional
        The start state x_0 itself, in [1, 2^31 - 2] (instead of `seed`).

    Returns
    -------
    ndarray of float64, shape (n,)

    Examples
    --------
    >>> park_miller_uniform(3, state=1)  # x = 16807, 282475249, 1622650073
    array([7.82636926e-06, 1.31537788e-01, 7.55605322e-01])
    """
    n = check_int(n, "n", minimum=0)
    if (seed is None) == (state is None):
        raise TypeError("give exactly one of seed (any integer) or state (the start state)")
    if state is None:
        x0 = park_miller_state(seed)
    else:
        x0 = check_int(state, "state", minimum=1)
        if x0 >= _PM_MODULUS:
            raise ValueError(f"state must be below 2^31 - 1, got {x0}")
    m, a, b = _PM_MODULUS, _PM_MULTIPLIER, _PM_BLOCK
    within = np.empty(b, dtype=np.int64)  # a^1 .. a^b
    within[0] = a
    for i in range(1, b):
        within[i] = within[i - 1] * a % m
    step = int(within[-1])  # a^b
    n_blocks = -(-n // b)
    starts = np.empty(max(n_blocks, 1), dtype=np.int64)  # x_0 * a^(b j)
    starts[0] = x0
    for j in range(1, n_blocks):
        starts[j] = starts[j - 1] * step % m
    states = (starts[:n_blocks, None] * within[None, :]) % m
    return states.ravel()[:n] / m


def random_dots(shape, density: float = 0.05, seed: int | None = None) -> np.ndarray:
    """Make a random-dot image with the paper's multiplicative congruential method.

    Pixel ``k`` (row-major order) is a dot when the k-th Park–Miller draw
    (x ← 16807·x mod 2^31−1, see :func:`park_miller_uniform`) is below `density`.

    Parameters
    ----------
    shape : tuple of int
        ``(rows, cols)`` of the image, or ``(slices, rows, cols)`` for a stack (the
        stream runs on from one slice to the next, so every slice differs).
    density : float, optional
        Expected fraction of dot pixels, in (0, 1).
    seed : int, optional
        Any integer, hashed to the generator's start state
        (:func:`park_miller_state`); the same seed always gives the same image,
        different seeds unrelated ones. ``None`` draws one from the operating system.

    Returns
    -------
    dots : ndarray of bool, shape `shape`

    Examples
    --------
    >>> dots = random_dots((128, 128), density=0.05, seed=1)
    >>> dots.dtype, dots.shape
    (dtype('bool'), (128, 128))
    >>> bool(abs(dots.mean() - 0.05) < 0.01)
    True
    >>> random_dots((4, 32, 32), seed=1).shape  # a stack of four different slices
    (4, 32, 32)
    """
    shape = check_shape(shape, "shape", ndims=(2, 3))
    density = check_fraction(density, "density")
    if seed is None:
        seed = int(np.random.SeedSequence().generate_state(1)[0])
    uniform = park_miller_uniform(int(np.prod(shape)), seed)
    return (uniform < density).reshape(shape)


@slice_by_slice("image", combine="stack", rgb=True)
def enhance(image, average: int = 0, equalize: bool = False) -> np.ndarray:
    """Enhance a gray image before conversion: averaging and histogram equalisation.

    Parameters
    ----------
    image : array_like, 2-D (or RGB/RGBA, 3 or 4 channels last)
        Any real dtype. A stack ``(slices, rows, cols[, channels])`` is enhanced
        slice by slice into a stack.
    average : int, optional
        Side of the square mean filter in pixels (0 or 1: no averaging). Averaging
        suppresses pixel noise, which the Laplacian would otherwise turn into dots.
    equalize : bool, optional
        Apply histogram equalisation (``skimage.exposure.equalize_hist``).

    Returns
    -------
    enhanced : ndarray of float64
        Same shape as the (gray) input.

    Examples
    --------
    >>> enhance(np.arange(16.0).reshape(4, 4), average=3).shape
    (4, 4)
    """
    return _enhanced(image, average, equalize)


def _enhanced(image, average: int, equalize: bool) -> np.ndarray:
    """:func:`enhance` of one image (2-D or RGB; a stack is refused as not an image)."""
    return _enhanced_gray(as_gray_image(image), average, equalize)


def _enhanced_gray(gray: np.ndarray, average: int, equalize: bool) -> np.ndarray:
    """:func:`_enhanced` of a checked float64 gray image, which it only reads (`gray`
    itself without averaging and equalisation)."""
    average = check_average(average, gray.shape)
    equalize = check_flag(equalize, "equalize")
    if average > 1:
        gray = ndimage.uniform_filter(gray, size=average, mode="reflect")
    if equalize:
        from skimage.exposure import equalize_hist

        if np.ptp(gray) > 0:
            gray = equalize_hist(gray, nbins=256)
    return gray


def _select_top(response: np.ndarray, density: float) -> np.ndarray:
    """The `density` fraction of pixels with the highest positive response, fewer where
    the image cannot give them.

    Pixels tied at the threshold are all left out (a tie carries no ranking: picking
    some of them by position would put the same block of dots at the same place in
    two unrelated images), and so are pixels with no response at all (flat areas).
    """
    n = response.size
    k = min(max(int(round(density * n)), 1), n - 1)
    flat = response.ravel()
    threshold = np.partition(flat, n - k)[n - k]
    dots = flat > threshold
    if np.count_nonzero(flat >= threshold) - k <= 0:  # no tie straddles the threshold
        dots = flat >= threshold
    floor = 1e-9 * float(np.abs(flat).max())
    return (dots & (flat > floor)).reshape(response.shape)


_LAPLACIAN = np.array([[0.0, 1.0, 0.0], [1.0, -4.0, 1.0], [0.0, 1.0, 0.0]])


#: The ways :func:`to_dots` turns a gray image into dots.
DOT_METHODS = ("highpass", "blobs", "bitslice")
#: Scale (px) of the Laplacian of Gaussian whose maxima are the "blobs" dots.
BLOB_SIGMA = 1.0
#: The coarser scale (px) of the "blobs" dots that :func:`~napari_moire.measure_disparity`
#: falls back on when the BLOB_SIGMA dots find no rings: its response to pixel noise is
#: an eighth of BLOB_SIGMA's (the LoG's gain for white noise falls as σ⁻³, a smooth
#: texture's as σ⁻²), so its dots stay where sensor noise moves the fine ones.
BLOB_SIGMA_COARSE = 2.0
#: The scales (px) of the "blobs" dots over which :func:`~napari_moire.measure_disparity`
#: averages its answer: BLOB_SIGMA to BLOB_SIGMA_COARSE in quarter octaves. The dots of
#: each scale sit on other detail, so the errors that the views' differences put into all
#: of one scale's pairs at once are partly independent from scale to scale.
BLOB_SCALES = tuple(float(s) for s in np.geomspace(BLOB_SIGMA, BLOB_SIGMA_COARSE, 5))


@cache
def _gaussian_weights(sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """The 1-D kernels of ``ndimage.gaussian_filter1d`` at `sigma` (its default truncation)
    of order 0 and 2: its responses to a unit impulse, which are its weights exactly."""
    radius = int(4.0 * sigma + 0.5)
    impulse = np.zeros(2 * radius + 1)
    impulse[radius] = 1.0
    return tuple(ndimage.gaussian_filter1d(impulse, sigma, order=order, mode="constant")
                 for order in (0, 2))


def _loop_array(gray: np.ndarray) -> np.ndarray:
    """`gray` as the writeable C-ordered float64 array that ``blob_dots`` is compiled for
    (a copy only where it is not): a read-only view would compile the loop once more."""
    return np.require(gray, np.float64, "CW")


def _blob_positions(gray: np.ndarray, density: float, sigma: float = BLOB_SIGMA) -> np.ndarray:
    """Sub-pixel ``(row, col)`` of the strongest maxima of −LoG(`sigma`) (that of
    ``ndimage.gaussian_laplace`` bit for bit, at least their eight neighbours, above 1e-9
    of its largest magnitude; ties at the threshold all left out): the vertex of the
    parabola through the response about each along its column and along its row.

    One compiled pass over the rows (``blob_dots``) that holds three rows of the
    response, not the whole of it, and writes the maxima into an array with room for an
    eighth of the pixels (white noise has 7 % maxima at σ = 1 px, fewer at coarser
    scales), grown in the pass where there are more: every flat area of positive gray
    level is a plateau of tied maxima (ndimage's truncated kernels do not sum to 0).
    """
    gray = _loop_array(gray)
    weights = _gaussian_weights(float(sigma))
    wanted = max(int(round(density * gray.size)), 1)
    found, n = kernels(__package__).blob_dots(gray, *weights, wanted, gray.size // 8 + 1)
    return found[:n, 1:].copy()


def dot_positions(image, method: str = "blobs", density: float = 0.05, *, average: int = 0,
                  equalize: bool = False, bits=None, sigma: float = BLOB_SIGMA) -> np.ndarray:
    """The dots of a gray image as ``(row, col)`` positions, sub-pixel for ``"blobs"``.

    Bool images are dot images already: their dots' pixel positions. Otherwise
    the dots of :func:`to_dots` with the same parameters, where ``"blobs"`` places
    each dot at the vertex of a parabola through the response around its maximum
    (along rows and along columns), so that dots of two views of one surface
    correspond to a fraction of a pixel.

    Parameters
    ----------
    image : array_like, 2-D
        A gray (or RGB) image, or a bool dot image.
    method, density, average, equalize, bits : optional
        As for :func:`to_dots`.
    sigma : float, optional
        Scale (px) of the Laplacian of Gaussian of ``"blobs"``: :data:`BLOB_SIGMA` by
        default, :data:`BLOB_SIGMA_COARSE` for dots that hold under pixel noise (fewer,
        on coarser detail).

    Returns
    -------
    ndarray (N, 2) of float64

    Examples
    --------
    >>> from skimage.data import camera
    >>> points = dot_positions(camera()[::4, ::4], density=0.02)
    >>> points.shape[1], bool((points % 1 != 0).any())
    (2, True)
    >>> len(points), len(dot_positions(camera()[::4, ::4], density=0.02, sigma=BLOB_SIGMA_COARSE))
    (328, 235)
    """
    arr = np.asarray(image)
    sigma = check_positive(sigma, "sigma")
    if arr.dtype == bool:
        return np.argwhere(as_dot_image(arr, "image")).astype(np.float64)
    if method != "blobs":
        return np.argwhere(to_dots(arr, method, density, average=average, equalize=equalize,
                                   bits=bits)).astype(np.float64)
    return blob_scales(arr, (sigma,), density, average=average, equalize=equalize)[0]


def blob_scales(image, sigmas, density: float = 0.05, *, average: int = 0,
                equalize: bool = False, dark: bool = False) -> tuple:
    """The ``"blobs"`` dots of a gray image at each scale of `sigmas`, the image checked
    and enhanced once: ``dot_positions(image, density=density, sigma=s, average=average,
    equalize=equalize)`` for each ``s``, bit for bit; with `dark`, the dark blobs instead
    (the maxima of +LoG: the bright blobs of the enhanced image negated).

    Parameters
    ----------
    image : array_like, 2-D
        A gray (or RGB) image.
    sigmas : sequence of float
        Scales (px) of the Laplacian of Gaussian, e.g. :data:`BLOB_SCALES`.
    density, average, equalize : optional
        As for :func:`dot_positions`.
    dark : bool, optional
        The dark blobs (:func:`~napari_moire.measure_disparity` pairs them among
        themselves when the bright ones find no answer).

    Returns
    -------
    tuple of ndarray (N, 2) of float64
        One per scale, in the order of `sigmas`.

    Examples
    --------
    >>> from skimage.data import camera
    >>> gray = camera()[::4, ::4]
    >>> scales = blob_scales(gray, BLOB_SCALES, density=0.02)
    >>> [len(points) for points in scales]  # the coarsest has fewer maxima than asked for
    [328, 328, 328, 328, 235]
    >>> bool(np.array_equal(scales[2], dot_positions(gray, density=0.02, sigma=BLOB_SCALES[2])))
    True
    """
    sigmas = [check_positive(s, "sigma") for s in sigmas]
    density = check_fraction(density, "density")
    dark = check_flag(dark, "dark")
    return _blobs(_enhanced_gray(as_gray_image(image, copy=False), average, equalize), sigmas,
                  density, dark)


def _blobs(gray: np.ndarray, sigmas, density: float, dark: bool = False) -> tuple:
    """:func:`blob_scales` of an enhanced gray image (:func:`_enhanced_gray`), for checked
    `sigmas`, `density` and `dark`."""
    if np.ptp(gray) == 0 or min(gray.shape) < 3:
        return tuple(np.zeros((0, 2)) for _ in sigmas)
    gray = _loop_array(-gray if dark else gray)  # once for all scales (a tile is a view)
    return tuple(_blob_positions(gray, density, s) for s in sigmas)


@slice_by_slice("image", combine="stack", rgb=True)
def to_dots(
    image,
    method: str = "highpass",
    density: float = 0.05,
    *,
    average: int = 0,
    equalize: bool = False,
    bits=None,
) -> np.ndarray:
    """Convert a gray image to a pseudo-random dot image.

    Parameters
    ----------
    image : array_like, 2-D (or RGB/RGBA, 3 or 4 channels last, converted to gray)
        Any real dtype. A stack ``(slices, rows, cols[, channels])`` is converted
        slice by slice (each slice at `density`) into one bool stack; a gray
        stack's images must therefore be wider than 4 px (else the last axis reads
        as channels).
    method : {"highpass", "blobs", "bitslice"}
        ``"blobs"``: one dot per bright blob, at the local maxima of a
        Laplacian-of-Gaussian (σ = 1 px) response, the strongest `density`
        fraction of them (see :func:`dot_positions`, which gives their sub-pixel
        positions). ``"highpass"``: 3×3 Laplacian, then the pixels with the strongest
        negative Laplacian (bright, sharp detail) become dots; the threshold is
        the quantile that gives `density`. Pixels with no response (flat areas)
        and pixels tied at the threshold never become dots, so an image with
        large flat areas or few gray levels gets fewer dots than asked for: dots
        only where the image has structure. ``"bitslice"``: the image is
        scaled to 8 bits and a pixel is a dot when all chosen bit planes are set.
    density : float, optional
        Target fraction of dots, in (0, 1). With ``"bitslice"`` and ``bits=None``
        the set of lowest bit planes whose dot density is closest to it is chosen.
    average, equalize : optional
        Enhancement before conversion, see :func:`enhance`.
    bits : int or sequence of int, optional
        Bit planes (0 = least significant) for ``"bitslice"``.

    Returns
    -------
    dots : ndarray of bool, same (gray) shape as `image`; ``(slices, rows, cols)`` for a stack

    Raises
    ------
    ValueError
        For an unknown method, a density outside (0, 1), or an image with no
        contrast (a constant image has no structure to turn into dots).

    Examples
    --------
    >>> from skimage.data import camera
    >>> dots = to_dots(camera()[::4, ::4], density=0.05)
    >>> dots.shape, round(float(dots.mean()), 3)
    ((128, 128), 0.05)
    >>> to_dots(np.stack([camera()[:64, :64], camera()[64:128, :64]])).shape
    (2, 64, 64)
    """
    if method not in DOT_METHODS:
        raise ValueError(f"method must be one of {', '.join(map(repr, DOT_METHODS))}, "
                         f"got {method!r}")
    density = check_fraction(density, "density")
    gray = enhance(image, average=average, equalize=equalize)
    if np.ptp(gray) == 0:
        raise ValueError(
            "the image is constant (blank or saturated): it has no structure to turn "
            "into dots; use random_dots for a synthetic pattern"
        )
    if method == "highpass":
        response = -ndimage.convolve(gray, _LAPLACIAN, mode="reflect")
        return _select_top(response, density)
    if method == "blobs":
        dots = np.zeros(gray.shape, dtype=bool)
        cells = np.rint(_blob_positions(gray, density)).astype(np.int64)
        dots[cells[:, 0], cells[:, 1]] = True
        return dots

    lo, hi = gray.min(), gray.max()
    levels = np.round((gray - lo) / (hi - lo) * 255).astype(np.uint8)
    planes = [(levels >> b) & 1 for b in range(8)]
    if bits is None:
        candidates = []
        combined = np.ones(levels.shape, dtype=bool)
        for b in range(8):
            combined = combined & (planes[b] == 1)
            candidates.append(combined.copy())
        return min(candidates, key=lambda d: abs(d.mean() - density))
    bits = [bits] if np.isscalar(bits) else list(bits)
    if not bits:
        raise ValueError("bits must name at least one bit plane (0-7)")
    dots = np.ones(levels.shape, dtype=bool)
    for b in bits:
        b = check_int(b, "bit plane", minimum=0)
        if b > 7:
            raise ValueError(f"bit planes are 0 (least significant) to 7, got {b}")
        dots &= planes[b] == 1
    return dots


def two_valued_dots(image) -> np.ndarray | None:
    """The dots of a dot image stored with two values (0/1, 0/255 files), else None.

    The rarer value marks the dots (a dot image is mostly background), so white dots
    on black and black dots on white read alike; with as many of each, the higher
    value. The one rule of the CLI and the widgets for such files and layers.

    Examples
    --------
    >>> two_valued_dots(np.array([[255, 0, 255], [255, 255, 255]])).astype(int)
    array([[0, 1, 0],
           [0, 0, 0]])
    >>> two_valued_dots(np.arange(4.0)) is None
    True
    """
    arr = np.asarray(image)
    if arr.dtype == bool or arr.ndim != 2:
        return None
    values, counts = np.unique(arr, return_counts=True)
    if len(values) != 2:
        return None
    return arr == values[0 if counts[0] < counts[1] else 1]
