"""The ring-pair statistic of two dot images: partners, local chance, search, null, noise model.

In the superimposed image, a dot q of `a` has its ring partner — the same dot of `b`
after the Moiré rotation θ about c — at c + R_θ(q − c). The program made the
superposition and knows which dot came from which image, so it can look there among
the rotated dots of `b` only; the distance from that point to the nearest rotated dot
of `b` is the distance from q to the nearest dot of `b` (a rotation keeps distances).
Everything here is therefore computed in `a`'s frame, with exact dot positions.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy import fft, ndimage, special

from .._validate import as_gray_image, check_sparse
from ..disparity import as_dots
from ..dots import _LAPLACIAN, _select_top, enhance
from ..geometry import rotation_matrix
from ._settings import EXACT_FRACTION, MIN_DOTS, NULL_GAP, Settings

#: The high-pass kernel of Immerkær's noise estimate (difference of two Laplacians).
_NOISE_KERNEL = np.array([[1.0, -2.0, 1.0], [-2.0, 4.0, -2.0], [1.0, -2.0, 1.0]])

#: Noise levels (gray levels) at which the expected score of a noisy copy is simulated:
#: the pair's level is rounded to the nearest, so that galleries reuse the simulation.
_NOISE_GRID = np.concatenate([[0.0], 2.0 ** np.arange(0.0, 8.01, 0.25)])

#: Seed of the simulated noise (the expected score is a property of the image, not a draw).
_NOISE_SEED = 0


def noise_sigma(gray: np.ndarray) -> float:
    """Pixel-noise standard deviation of a gray image (Immerkær's fast estimate).

    Notes
    -----
    σ = sqrt(π/2) · mean|I ∗ N| / 6 with N the 3×3 difference of two Laplacians, over
    the interior. Fine texture counts as noise too, which is what matters here: it
    is what turns into dots that a copy does not share.

    References
    ----------
    .. [1] J. Immerkær, "Fast noise variance estimation", Computer Vision and Image
       Understanding 64(2), 300–302, 1996.
    """
    if min(gray.shape) < 3:
        return 0.0
    response = ndimage.convolve(gray, _NOISE_KERNEL, mode="reflect")[1:-1, 1:-1]
    return float(np.sqrt(np.pi / 2.0) * np.abs(response).mean() / 6.0)


@dataclass(frozen=True)
class Features:
    """An image as dots: bright and dark dots of a gray image, or a given dot image.

    ``channels`` holds one bool image per kind of dot; partners are looked for among
    dots of the same kind. ``gray`` (None for dot images), ``noise`` (gray levels of
    the image stretched to 0–255) and ``scale`` (that stretch) feed the expected
    score of a noisy copy. ``coarse``: the dots of the image at half size, for the
    coarse score (None for dot images, or without a coarse score).
    """

    channels: tuple
    gray: np.ndarray | None
    noise: float
    scale: float = 1.0
    coarse: Features | None = None
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def dots(self) -> np.ndarray:
        """All dots, any kind."""
        return np.logical_or.reduce(self.channels)

    @property
    def count(self) -> int:
        return int(sum(np.count_nonzero(c) for c in self.channels))


def features(image, name: str, s: Settings, step=None) -> Features:
    """Dots of one image: for a gray image the `density` strongest bright and dark blobs;
    ``step()``, if given, after each filter and after the bright ones (a fraction of a
    second each at 2048²)."""
    arr = np.asarray(image)
    if arr.dtype == bool:
        dots = as_dots(arr, name)
        _check_dots(dots, name)
        return Features((dots,), None, 0.0)
    gray = as_gray_image(arr, name)
    if not np.all(np.isfinite(gray)):
        raise ValueError(f"{name} holds NaN or infinite values; replace them first")
    span = float(np.ptp(gray))
    # Noise in gray levels of the image stretched to 0-255: the dots do not depend on
    # the scale, and a copy's noise is then comparable across images.
    scale = 255.0 / span if span > 0 else 1.0
    coarse = None if s.coarse is None else Features(
        _gray_channels(half_size(gray), f"{name} at half size", s.coarse, step), None, 0.0)
    return Features(_gray_channels(gray, name, s, step), gray, noise_sigma(gray) * scale,
                    scale, coarse)


def half_size(gray: np.ndarray) -> np.ndarray:
    """The image at half size: means of 2×2 pixels (an odd last row or column is dropped)."""
    rows, cols = gray.shape[0] // 2, gray.shape[1] // 2
    return gray[: 2 * rows, : 2 * cols].reshape(rows, 2, cols, 2).mean(axis=(1, 3))


def _gray_channels(gray: np.ndarray, name: str, s: Settings, step=None) -> tuple:
    """The kinds of dot of a gray image: with ``s.lighting``, the `density` strongest
    bright and dark blobs of :func:`contrast_response`; else the dots of ``to_dots``."""
    if s.lighting is None:
        dots = as_dots(gray, name, s.density, **s.to_dots)
        _check_dots(dots, name)
        return (dots,)
    response = contrast_response(gray, name, s.to_dots, *s.lighting, step=step)
    if step is not None:
        step()
    bright = _select_top(response, s.density)
    _check_dots(bright, name)
    if step is not None:
        step()
    return bright, _select_top(-response, s.density)


def contrast_response(gray: np.ndarray, name: str, to_dots: dict, window: int,
                      floor: float, step=None) -> np.ndarray:
    """The paper's Laplacian of the enhanced image over its local brightness.

    Parameters
    ----------
    gray : ndarray, 2-D
    name : str
        The image's name in error messages.
    to_dots : dict
        ``average`` and ``equalize`` of the enhancement (:func:`~napari_moire.dots.enhance`).
    window : int
        Side (px) of the mean filter that gives the local brightness.
    floor : float
        Added to the brightness, as a fraction of the enhanced image's range.
    step : callable, optional
        Called after the enhancement and after the Laplacian (progress and Cancel checks:
        each filter takes a fraction of a second at 2048²).

    Returns
    -------
    ndarray of float64
        −(3×3 Laplacian of the enhanced image) / (its local mean − its minimum + `floor` ×
        its range): positive on bright blobs, negative on dark ones.

    Notes
    -----
    Light multiplies gray levels: under an uneven light a blob's Laplacian scales
    with the light falling on it, so the strongest responses of the plain Laplacian
    crowd into the lit side of a face and other photos of it, lit otherwise, put
    their dots elsewhere. Divided by the local brightness (a Weber contrast), each
    place's structure counts by its own contrast. An image's offset and scale
    (brightness, contrast) do not change it.

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §2 (averaging, then the Laplacian high-pass filter).

    Examples
    --------
    A spot 50 % brighter than its surroundings, under a light 3 times as strong on the
    right as on the left, gives nearly the same response on both sides (the plain
    Laplacian's differ by the light's ratio):

    >>> light = np.linspace(0.0, 8.0, 9)[None, :].repeat(9, axis=0)
    >>> image = light.copy()
    >>> image[4, 2] *= 1.5
    >>> image[4, 6] *= 1.5
    >>> r = contrast_response(image, "image", {"average": 0}, 3, 0.01)
    >>> plain = -ndimage.laplace(image)
    >>> round(float(r[4, 2] / r[4, 6]), 2), round(float(plain[4, 2] / plain[4, 6]), 2)
    (0.97, 0.33)
    """
    smooth = enhance(gray, average=to_dots.get("average", 0),
                     equalize=to_dots.get("equalize", False))
    span = float(np.ptp(smooth))
    if span == 0:
        raise ValueError(f"{name} is constant (blank or saturated): it has no structure to "
                         "turn into dots")
    if step is not None:
        step()
    laplacian = -ndimage.convolve(smooth, _LAPLACIAN, mode="reflect")
    if step is not None:
        step()
    light = ndimage.uniform_filter(smooth, window, mode="reflect") - smooth.min() + floor * span
    return laplacian / light


def _check_dots(dots: np.ndarray, name: str) -> None:
    if dots.ndim != 2:
        raise ValueError(
            f"{name} has shape {dots.shape}: pass one 2-D image (or RGB/RGBA); "
            "for a stack of gallery images use identify"
        )
    check_sparse(dots, name)


def _distance(dots: np.ndarray) -> np.ndarray:
    """Distance (px) from every pixel to the nearest dot (infinite without dots): the exact
    Euclidean distance transform.

    OpenCV's, in float32 (its last bit depends on the buffers' alignment); the squared
    distance between pixels is a whole number, so it is rounded and the root taken in
    float64: the same numbers as scipy's ``distance_transform_edt``, in half the time.
    """
    if not dots.any():
        return np.full(dots.shape, np.inf)
    far = np.ascontiguousarray(~dots, dtype=np.uint8)
    approx = cv2.distanceTransform(far, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64)
    return np.sqrt(np.rint(approx * approx))


@functools.lru_cache(maxsize=8)
def _border_norm(shape: tuple, tolerance: float) -> np.ndarray:
    """The Gaussian blur of an image of ones (zero outside): what the blur keeps at the border."""
    norm = ndimage.gaussian_filter(np.ones(shape), tolerance, mode="constant")
    norm.flags.writeable = False
    return norm


def _weight(distance: np.ndarray, tolerance: float) -> np.ndarray:
    """Partner weight exp(−d²/2·tolerance²) of the distance to the nearest dot, 0 beyond 3·tol."""
    weight = np.exp(-0.5 * (distance / tolerance) ** 2)
    weight[distance > 3.0 * tolerance] = 0.0
    return weight


def _maps(dots: np.ndarray, tolerance: float, step=None) -> tuple[np.ndarray, np.ndarray]:
    """(similarity map, excess map) of one kind of dot; ``step()``, if given, after the
    distance transform and after the blur.

    The similarity map is the robust partner weight 1 / (1 + (d/tolerance)²) of the
    distance d to the nearest dot: a Cauchy kernel, whose slow tail still credits
    partners moved by a change of pose or expression (different photos of a face;
    chosen over the Gaussian weight on half of the ORL and AR identities, see
    docs/matching.md). The excess map is the Gaussian weight of an exact partner
    (EXACT_FRACTION · tolerance) minus its local chance: that weight blurred over
    `tolerance`, what a dot gets from `b`'s dots where they are but not exactly there.
    """
    distance = _distance(dots)
    exact = _weight(distance, EXACT_FRACTION * tolerance)
    if step is not None:
        step()
    local = (ndimage.gaussian_filter(exact, tolerance, mode="constant")
             / _border_norm(dots.shape, float(tolerance)))
    if step is not None:
        step()
    return 1.0 / (1.0 + (distance / tolerance) ** 2), exact - local


def canvas(s: Settings) -> tuple:
    """FFT shape: circular correlation is exact for the shifts computed (up to `reach`) when
    the canvas exceeds the image by the reach and by the stray of rotated dots.

    The batched products cost in proportion to the canvas, the FFTs (once per image
    and probe rotation) little: the next 11-smooth size, closer than a 5-smooth one.
    """
    stray = int(np.ceil(np.deg2rad(max(map(abs, s.rotations))) * np.hypot(*s.shape) / 2))
    return tuple(fft.next_fast_len(n + s.reach + stray + 2, real=False) for n in s.shape)


def _spectrum(image: np.ndarray, size: tuple) -> np.ndarray:
    return fft.rfft2(image.astype(np.float32), size, workers=1)


@functools.lru_cache(maxsize=8)
def _window_transform(size: tuple, reach: int) -> tuple[np.ndarray, np.ndarray]:
    """The inverse real 2-D DFT restricted to shifts −reach..reach: (rows, columns) factors.

    A real image x with half spectrum X (rfft2 on `size`) is, at the window's shifts,
    ``x[δr, δc] = Re(Σ_fr rows[δr, fr] Σ_fc X[fr, fc] cols[fc, δc])``: the full sum over
    the row frequencies and twice the non-redundant column frequencies (once for 0 and
    Nyquist). Two matrix products instead of an inverse FFT of the whole canvas, of
    which only (2·reach + 1)² values are wanted.
    """
    k = np.arange(-reach, reach + 1)
    half = size[1] // 2 + 1
    twice = np.full(half, 2.0)
    twice[0] = 1.0
    if size[1] % 2 == 0:
        twice[-1] = 1.0
    cols = twice[:, None] * np.exp(2j * np.pi * np.outer(np.arange(half), k) / size[1])
    rows = np.exp(2j * np.pi * np.outer(k, np.arange(size[0])) / size[0])
    return (rows / size[0]).astype(np.complex64), (cols / size[1]).astype(np.complex64)


#: Bytes of the intermediate products of one block of gallery images in :func:`pair_scores`.
_BLOCK_BYTES = 2 ** 25

#: Largest probe kernel of the batched products (bytes); beyond it, one FFT per image.
_KERNEL_BYTES = 2 ** 27


@dataclass(frozen=True)
class Bank:
    """The `b` sides (gallery images) prepared once, stacked for batched comparisons.

    Per kind of dot, an image's similarity map holds the weight 1 / (1 + (d/tolerance)²)
    of the distance d to the nearest dot of `b` of its kind; its mean over the image is
    the chance level of that weight. The excess map holds
    the weight of an exact partner minus its *local* chance (see :func:`_maps`): 0 on
    average wherever the dots of both images sit, which removes the chance
    coincidences of images whose dots crowd into the same places (a face on a plain
    background). ``blocks``: their conjugate half spectra, laid out for the matrix
    products of :func:`pair_scores` — per block of images an array
    (row frequencies, images × maps, kinds × column frequencies); the coarse bank
    (the images at half size, ``coarse``) holds the similarity maps only.
    """

    features: tuple
    chance: np.ndarray  # (images, kinds): mean of each similarity map
    blocks: tuple
    maps: int = 2  # per image in the blocks: similarity and excess, or similarity alone
    coarse: Bank | None = None

    def __len__(self) -> int:
        return len(self.features)


def block_size(s: Settings) -> int:
    """Gallery images per block of :func:`pair_scores` (its unit of progress too).

    One image per block (the FFT of each comparison) where the probe's kernel of the
    batched products (two kinds of dots at most) would exceed ``_KERNEL_BYTES``: on
    large images it costs more to make, and to hold, than the comparisons it saves,
    and a block of them would report no progress for seconds.
    """
    size = canvas(s)
    width = 2 * s.reach + 1
    kernel = size[0] * 2 * (size[1] // 2 + 1) * len(s.rotations) * width * 8
    if kernel > _KERNEL_BYTES:
        return 1
    per_image = size[0] * 2 * len(s.rotations) * width * 8
    return int(max(1, min(64, _BLOCK_BYTES // per_image)))


def bank(items, s: Settings, on_image=None) -> Bank:
    """Prepare images (their :class:`Features`) as the `b` of comparisons: a gallery;
    ``on_image()``, if given, within and after each kind of an image's partner maps, after
    its spectra and after each block is stacked. With ``s.coarse``, the images at half
    size too (``Bank.coarse``), when every image has them."""
    size = canvas(s)
    items = tuple(items)
    chance, blocks = [], []
    step = block_size(s)
    kept = (0, 1) if s.null else (0,)
    for start in range(0, len(items), step):
        spectra = []
        for feats in items[start:start + step]:
            maps = _own_maps(feats, s, on_image)
            chance.append([m[0].mean() for m in maps])
            spectra.append([[_spectrum(m[k], size) for m in maps] for k in kept])
            if on_image is not None:
                on_image()
        # (images, maps, kinds, fr, fc) -> (fr, images * maps, kinds * fc)
        stack = np.conj(np.array(spectra, dtype=np.complex64))
        n, _, kinds, rows, cols = stack.shape
        blocks.append(np.ascontiguousarray(
            stack.transpose(3, 0, 1, 2, 4).reshape(rows, n * len(kept), kinds * cols)))
        if on_image is not None:
            on_image()
    coarse = None
    if s.coarse is not None and all(f.coarse is not None for f in items):
        coarse = bank([f.coarse for f in items], s.coarse, on_image)
    return Bank(items, np.array(chance, dtype=np.float64), tuple(blocks), len(kept), coarse)


def reference(feats: Features, s: Settings) -> Bank:
    """Prepare one image as the `b` of comparisons (a gallery of one)."""
    return bank([feats], s)


@dataclass(frozen=True)
class Probe:
    """The `a` side prepared once: its dots at every searched rotation, as spectra."""

    features: Features
    spectra: np.ndarray  # (rotations, kinds, ...): rfft2 of the splatted dots
    inside: np.ndarray  # (rotations, kinds, S, S): dots of `a` that land inside `b`, per shift
    coarse: Probe | None = None  # the image at half size
    cache: dict = field(default_factory=dict, repr=False, compare=False)


def _splat(points: np.ndarray, size: tuple) -> np.ndarray:
    """Bilinear splat of (row, col) points into a circular canvas."""
    base = np.floor(points).astype(np.int64)
    f = points - base
    image = np.zeros(size[0] * size[1])
    for dr, dc, w in ((0, 0, (1 - f[:, 0]) * (1 - f[:, 1])), (0, 1, (1 - f[:, 0]) * f[:, 1]),
                      (1, 0, f[:, 0] * (1 - f[:, 1])), (1, 1, f[:, 0] * f[:, 1])):
        index = ((base[:, 0] + dr) % size[0]) * size[1] + (base[:, 1] + dc) % size[1]
        image += np.bincount(index, weights=w, minlength=image.size)
    return image.reshape(size)


def _window_index(size: tuple, reach: int) -> tuple:
    k = np.arange(-reach, reach + 1)
    return np.ix_(k % size[0], k % size[1])


def probe(feats: Features, s: Settings, step=None) -> Probe:
    """Prepare one image as the `a` of comparisons (a probe); ``step()``, if given, after
    each FFT of each searched rotation (a large probe takes seconds)."""
    size = canvas(s)
    frame = np.zeros(size, dtype=np.float32)
    frame[: s.shape[0], : s.shape[1]] = 1.0
    frame_spectrum = np.conj(_spectrum(frame, size))
    points = [np.argwhere(c).astype(np.float64) for c in feats.channels]
    rows, cols = _window_index(size, s.reach)
    # filled in place: stacking the rotations at the end would copy them all at once
    # (a GB, seconds without a step, at 2048²)
    spectra = np.empty((len(s.rotations), len(points), size[0], size[1] // 2 + 1),
                       dtype=frame_spectrum.dtype)
    inside = np.empty((len(s.rotations), len(points), *rows.shape[:1], cols.shape[1]),
                      dtype=frame.dtype)
    for k, phi in enumerate(s.rotations):
        turn = rotation_matrix(phi)
        for kind, p in enumerate(points):
            spectra[k, kind] = _spectrum(_splat((p - s.center) @ turn.T + s.center, size), size)
            if step is not None:
                step()
        inside[k] = fft.irfft2(spectra[k] * frame_spectrum, size, workers=1)[..., rows, cols]
        if step is not None:
            step()
    coarse = None
    if s.coarse is not None and feats.coarse is not None:
        coarse = probe(feats.coarse, s.coarse, step)
    return Probe(feats, spectra, inside, coarse)


def _kernel(a: Probe, s: Settings) -> np.ndarray:
    """`a`'s spectra times the column factor of :func:`_window_transform`, laid out
    (row frequencies, kinds × column frequencies, rotations × window columns) so that
    one matrix product per row frequency correlates a block of gallery images."""
    if "kernel" not in a.cache:
        _, col_factor = _window_transform(canvas(s), s.reach)
        n_rot, kinds, fr, fc = a.spectra.shape
        kernel = np.empty((fr, kinds, fc, n_rot, col_factor.shape[1]), dtype=np.complex64)
        np.multiply(a.spectra.transpose(2, 1, 3, 0)[..., None], col_factor[:, None, :],
                    out=kernel)
        a.cache["kernel"] = kernel.reshape(fr, kinds * fc, -1)
    return a.cache["kernel"]


@dataclass(frozen=True, kw_only=True)
class PairScores:
    """The ring-pair statistics of a probe against each image of a :class:`Bank`
    (see :class:`~napari_moire.MatchResult`); arrays of one value per image."""

    similarity: np.ndarray
    excess: np.ndarray
    expected: np.ndarray
    significance: np.ndarray
    p_value: np.ndarray
    dots: np.ndarray
    shift: np.ndarray  # (images, 2)
    rotation: np.ndarray

    @functools.cached_property
    def share(self) -> np.ndarray:
        """Excess relative to a noisy copy's: ≈ 1 for the same image (NaN without dots)."""
        usable = (self.dots >= MIN_DOTS) & (self.expected > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(usable, self.excess / np.where(usable, self.expected, 1.0), np.nan)


def _correlate(a: Probe, block: np.ndarray, maps: int, s: Settings, step=None) -> np.ndarray:
    """Window of the cross-correlation of `a`'s dots with each map of a block of images:
    (maps, images, rotations, S, S); ``step()``, if given, after each rotation of a
    single image (a large one takes seconds).

    One image (a single :func:`~napari_moire.match`): the product of the spectra and an
    inverse FFT of the canvas. A block: the matrix products of :func:`_window_transform`,
    which compute only the window and pay for `a`'s kernel once per probe.
    """
    size = canvas(s)
    width = 2 * s.reach + 1
    fr, n_maps, _ = block.shape
    n = n_maps // maps
    if n == 1:
        spectra = block.reshape(fr, maps, *a.spectra.shape[1:2], -1).transpose(1, 2, 0, 3)
        rows, cols = _window_index(size, s.reach)
        window = []
        for turned in a.spectra:  # one rotation at a time: `step` between them
            product = (turned[None] * spectra).sum(axis=1)  # (maps, fr, fc)
            window.append(fft.irfft2(product, size, workers=1)[..., rows, cols])
            if step is not None:
                step()
        return np.stack(window, axis=1).astype(np.float64)[:, None]
    row_factor, _ = _window_transform(size, s.reach)
    partial = np.matmul(block, _kernel(a, s))  # (fr, images * maps, rotations * δc)
    window = (row_factor @ partial.reshape(fr, -1)).real.astype(np.float64)
    window = window.reshape(width, n, maps, len(s.rotations), width)
    return window.transpose(2, 1, 3, 0, 4)


def _search(a: Probe, b: Bank, s: Settings, progress=None) -> tuple:
    """Similarity score and excess (None for a bank of similarity maps alone) at every
    searched and null alignment, (images, rotations, S, S), block by block;
    ``progress(done, total)`` after each block (and, repeating the count done, after
    each rotation of a block of one image).

    The score is (paired − chance) / (1 − chance): the share of a perfect ring system
    found beyond the image-wide chance (0 at chance, 1 for an image with itself).
    """
    parts, done = [], 0
    for block in b.blocks:
        step = None if progress is None else functools.partial(progress, done, len(b))
        parts.append(_correlate(a, block, b.maps, s, step))
        done += parts[-1].shape[1]
        if progress is not None:
            progress(done, len(b))
    weight, *excess = np.concatenate(parts, axis=1)
    inside = a.inside.sum(axis=1)
    count = np.maximum(inside, 1e-6)
    chance = np.tensordot(b.chance, a.inside, axes=(1, 1)) / count
    paired = weight / count
    similarity = (paired - chance) / np.maximum(1.0 - chance, 1e-9)
    return similarity, (excess[0] / count if excess else None)


def _best_similarity(a: Probe, b: Bank, s: Settings, similarity: np.ndarray,
                     progress=None) -> np.ndarray:
    """The score of each image of `b`: the best similarity over the searched alignments,
    and with the coarse comparison (the images at half size, a wider search) when both
    sides have it, the mean of the two weighed by the coarse one's ``weight``;
    ``progress(len(b), len(b))`` after each block of the coarse comparison (it comes
    after the full-size one: a callback that raises stops it there too).

    A change of expression or pose moves a face's fine dots by more than the
    tolerance; at half size a dot stands for coarser structure, which moves less
    (relative to the dots) and is searched over a wider range.
    """
    searched, _ = _masks(s)
    top = similarity[:, :, searched].reshape(len(b), -1).max(axis=1)
    if a.coarse is None or b.coarse is None:
        return top
    done = None if progress is None else (lambda *_: progress(len(b), len(b)))
    coarse = _best_similarity(a.coarse, b.coarse, s.coarse,
                              _search(a.coarse, b.coarse, s.coarse, done)[0])
    return (top + s.coarse.weight * coarse) / (1.0 + s.coarse.weight)


def _masks(s: Settings) -> tuple[np.ndarray, np.ndarray]:
    """Shifts searched, and the shifted-away null's (Chebyshev distance beyond the gap)."""
    k = np.arange(-s.reach, s.reach + 1)
    chebyshev = np.maximum(np.abs(k)[:, None], np.abs(k)[None, :])
    return chebyshev <= s.max_shift, chebyshev >= s.max_shift + NULL_GAP


def pair_scores(a: Probe, b: Bank, s: Settings, progress=None,
                every_share: bool = True) -> PairScores:
    """Best alignment of `a` with each image of `b`: its similarity score, its excess and
    significance against the shifted-away null, and the excess a noisy copy would reach
    (``progress(done, total)`` after each block of images).

    With ``every_share=False`` the noisy copy is simulated only where the decision needs
    it, for rings beyond chance (``p_value <= far``, enough dots); elsewhere `expected`
    and `share` are NaN. In a gallery that is all but a few images, and the simulation
    costs more than the comparison.
    """
    similarity, excess = _search(a, b, s, progress)
    n = len(b)
    searched, null = _masks(s)
    flat = np.where(searched, excess, -np.inf).reshape(n, -1)
    k_rot, r, c = np.unravel_index(np.argmax(flat, axis=1), excess.shape[1:])
    best = excess[np.arange(n), k_rot, r, c]
    ring = excess[:, :, null].reshape(n, -1)
    spread = ring.std(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(spread > 0, (best - ring.mean(axis=1)) / spread, np.nan)
    tail = np.where(np.isfinite(z), 0.5 * special.erfc(z / math.sqrt(2.0)), 1.0)
    inside = np.rint(a.inside[k_rot, :, r, c].sum(axis=1)).astype(np.int64)
    top = _best_similarity(a, b, s, similarity, progress)
    p_value = np.minimum(1.0, s.alignments * tail)
    wanted = np.ones(n, dtype=bool) if every_share else (inside >= MIN_DOTS) & (p_value <= s.far)
    expected = np.array([expected_excess(a.features, f, s) if w else np.nan
                         for f, w in zip(b.features, wanted, strict=True)])
    return PairScores(similarity=np.where(inside >= MIN_DOTS, top, np.nan), excess=best,
                      expected=expected, significance=z,
                      p_value=p_value, dots=inside,
                      shift=np.stack([r, c], axis=1).astype(np.float64) - s.reach,
                      rotation=np.asarray(s.rotations)[k_rot])


def expected_excess(a: Features, b: Features, s: Settings) -> float:
    """The excess a copy of the cleaner image would reach with the noisier one's noise.

    The pair's extra noise is sqrt(σ_noisy² − σ_clean²) (Immerkær estimates), rounded to
    a grid; the cleaner image plus that much Gaussian noise (a fixed seed) is scored
    against itself at the true alignment. Dot images (no gray levels) are their own copy.
    """
    clean = a if a.noise <= b.noise else b
    extra = float(np.sqrt(max(b.noise ** 2 - a.noise ** 2, a.noise ** 2 - b.noise ** 2)))
    level = float(_NOISE_GRID[np.argmin(np.abs(_NOISE_GRID - extra))])
    key = ("expected", level, _dot_key(s))
    if key not in clean.cache:
        if clean.gray is None or level == 0:
            copy = clean
        else:
            noise = (level / clean.scale) * _unit_noise(clean.gray.shape)
            copy = Features(_gray_channels(clean.gray + noise, "copy", s), None, 0.0)
        clean.cache[key] = _excess_at_identity(copy, [m[1] for m in _own_maps(clean, s)])
    return clean.cache[key]


@functools.lru_cache(maxsize=4)
def _unit_noise(shape: tuple) -> np.ndarray:
    """Standard normal noise of the fixed seed, drawn once per image shape (a gallery's
    copies differ by their scale only, as draws of ``normal(0, σ)`` with that seed do)."""
    noise = np.random.default_rng(_NOISE_SEED).standard_normal(shape)
    noise.flags.writeable = False
    return noise


def _dot_key(s: Settings) -> tuple:
    """What the dots and their maps depend on (the cache key of a Features)."""
    options = tuple(sorted((k, str(v)) for k, v in s.to_dots.items()))
    return s.method, s.density, s.tolerance, options, s.lighting


def _own_maps(feats: Features, s: Settings, step=None) -> tuple:
    """The partner maps of each kind of dots of `feats` (cached); ``step()``, if given,
    within and after each kind's (most of a second at 2048²)."""
    key = ("maps", _dot_key(s))
    if key not in feats.cache:
        maps = []
        for channel in feats.channels:
            maps.append(_maps(channel, s.tolerance, step))
            if step is not None:
                step()
        feats.cache[key] = tuple(maps)
    return feats.cache[key]


def _excess_at_identity(copy: Features, maps: tuple) -> float:
    total = sum(float(m[c].sum()) for c, m in zip(copy.channels, maps, strict=True))
    return total / max(copy.count, 1)
