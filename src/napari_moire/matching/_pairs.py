"""The ring-pair statistic of two dot images: partners, local chance, search, null, noise model.

In the superimposed image, a dot q of `a` has its ring partner — the same dot of `b`
after the Moiré rotation θ about c — at c + R_θ(q − c). The program made the
superposition and knows which dot came from which image, so it can look there among
the rotated dots of `b` only; the distance from that point to the nearest rotated dot
of `b` is the distance from q to the nearest dot of `b` (a rotation keeps distances).
Everything here is therefore computed in `a`'s frame, with exact dot positions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import fft, ndimage

from .._validate import as_gray_image, check_sparse
from ..disparity import as_dots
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
    score of a noisy copy.
    """

    channels: tuple
    gray: np.ndarray | None
    noise: float
    scale: float = 1.0
    cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def dots(self) -> np.ndarray:
        """All dots, any kind."""
        return np.logical_or.reduce(self.channels)

    @property
    def count(self) -> int:
        return int(sum(np.count_nonzero(c) for c in self.channels))


def features(image, name: str, s: Settings) -> Features:
    """Dots of one image: for a gray image the `density` strongest bright and dark blobs."""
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
    return Features(_gray_channels(gray, name, s), gray, noise_sigma(gray) * scale, scale)


def _gray_channels(gray: np.ndarray, name: str, s: Settings) -> tuple:
    bright = as_dots(gray, name, s.density, **s.to_dots)
    _check_dots(bright, name)
    if s.method == "paper" or s.to_dots.get("method", "highpass") != "highpass":
        return (bright,)
    return bright, as_dots(-gray, name, s.density, **s.to_dots)


def _check_dots(dots: np.ndarray, name: str) -> None:
    if dots.ndim != 2:
        raise ValueError(
            f"{name} has shape {dots.shape}: pass one 2-D image (or RGB/RGBA); "
            "for a stack of gallery images use identify"
        )
    check_sparse(dots, name)


@dataclass(frozen=True)
class Reference:
    """The `b` side prepared once: per kind of dot, its partner maps and their spectra.

    For a dot of `a` at p, the similarity map holds the weight exp(−d²/2·tolerance²)
    of the distance d to the nearest dot of `b` of its kind (0 beyond 3·tolerance);
    its mean over the image is the chance level of that weight. The excess map holds
    the weight of an exact partner minus its *local* chance (see :func:`_maps`): 0 on
    average wherever the dots of both images sit, which removes the chance
    coincidences of images whose dots crowd into the same places (a face on a plain
    background). ``spectra`` (2, kinds, ...): their conjugate Fourier transforms.
    """

    features: Features
    chance: np.ndarray  # (kinds,): mean of each similarity map
    spectra: np.ndarray


def _weight(dots: np.ndarray, tolerance: float) -> np.ndarray:
    """Partner weight exp(−d²/2·tolerance²) of the distance to the nearest dot, 0 beyond 3·tol."""
    if not dots.any():
        return np.zeros(dots.shape)
    distance = ndimage.distance_transform_edt(~dots)
    weight = np.exp(-0.5 * (distance / tolerance) ** 2)
    weight[distance > 3.0 * tolerance] = 0.0
    return weight


def _maps(dots: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """(similarity map, excess map) of one kind of dot.

    The similarity map is the partner weight at `tolerance`. The excess map is the
    weight of an exact partner (EXACT_FRACTION · tolerance) minus its local chance:
    that weight blurred over `tolerance`, what a dot gets from `b`'s dots where they
    are but not exactly there.
    """
    exact = _weight(dots, EXACT_FRACTION * tolerance)
    norm = ndimage.gaussian_filter(np.ones(dots.shape), tolerance, mode="constant")
    local = ndimage.gaussian_filter(exact, tolerance, mode="constant") / norm
    return _weight(dots, tolerance), exact - local


def canvas(s: Settings) -> tuple:
    """FFT shape: circular correlation is exact for the shifts computed (up to `reach`) when
    the canvas exceeds the image by the reach and by the stray of rotated dots."""
    stray = int(np.ceil(np.deg2rad(max(map(abs, s.rotations))) * np.hypot(*s.shape) / 2))
    return tuple(fft.next_fast_len(n + s.reach + stray + 2, real=True) for n in s.shape)


def _spectrum(image: np.ndarray, size: tuple) -> np.ndarray:
    return fft.rfft2(image.astype(np.float32), size, workers=1)


def reference(feats: Features, s: Settings) -> Reference:
    """Prepare one image as the `b` of comparisons (a gallery image)."""
    size = canvas(s)
    maps = _own_maps(feats, s)
    spectra = [[_spectrum(m[k], size) for m in maps] for k in (0, 1)]
    return Reference(feats, np.array([m[0].mean() for m in maps]), np.conj(np.array(spectra)))


@dataclass(frozen=True)
class Probe:
    """The `a` side prepared once: its dots at every searched rotation, as spectra."""

    features: Features
    spectra: np.ndarray  # (rotations, kinds, ...): rfft2 of the splatted dots
    inside: np.ndarray  # (rotations, kinds, S, S): dots of `a` that land inside `b`, per shift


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


def probe(feats: Features, s: Settings) -> Probe:
    """Prepare one image as the `a` of comparisons (a probe)."""
    size = canvas(s)
    frame = np.zeros(size, dtype=np.float32)
    frame[: s.shape[0], : s.shape[1]] = 1.0
    frame_spectrum = np.conj(_spectrum(frame, size))
    points = [np.argwhere(c).astype(np.float64) for c in feats.channels]
    spectra = []
    for phi in s.rotations:
        turn = rotation_matrix(phi)
        spectra.append([_spectrum(_splat((p - s.center) @ turn.T + s.center, size), size)
                        for p in points])
    spectra = np.array(spectra)
    inside = fft.irfft2(spectra * frame_spectrum, size, workers=1)
    rows, cols = _window_index(size, s.reach)
    return Probe(feats, spectra, inside[..., rows, cols])


@dataclass(frozen=True, kw_only=True)
class PairScore:
    """The ring-pair statistics of one comparison (see :class:`~napari_moire.MatchResult`)."""

    similarity: float
    excess: float
    expected: float
    significance: float
    p_value: float
    dots: int
    shift: np.ndarray
    rotation: float

    @property
    def share(self) -> float:
        """Excess relative to a noisy copy's: ≈ 1 for the same image (NaN without dots)."""
        if self.dots < MIN_DOTS or not self.expected > 0:
            return float("nan")
        return self.excess / self.expected


def _search(a: Probe, b: Reference, s: Settings) -> tuple[np.ndarray, np.ndarray]:
    """Similarity score and excess at every searched and null alignment, (rotations, S, S).

    The score is (paired − chance) / (1 − chance): the share of a perfect ring system
    found beyond the image-wide chance (0 at chance, 1 for an image with itself).
    """
    size = canvas(s)
    product = (a.spectra[None] * b.spectra[:, None]).sum(axis=2)  # (maps, rotations, ...)
    rows, cols = _window_index(size, s.reach)
    weight, excess = fft.irfft2(product, size, workers=1)[..., rows, cols]
    inside = a.inside.sum(axis=1)
    count = np.maximum(inside, 1e-6)
    chance = np.tensordot(b.chance, a.inside, axes=(0, 1)) / count
    paired = weight / count
    return (paired - chance) / np.maximum(1.0 - chance, 1e-9), excess / count


def _masks(s: Settings) -> tuple[np.ndarray, np.ndarray]:
    """Shifts searched, and the shifted-away null's (Chebyshev distance beyond the gap)."""
    k = np.arange(-s.reach, s.reach + 1)
    chebyshev = np.maximum(np.abs(k)[:, None], np.abs(k)[None, :])
    return chebyshev <= s.max_shift, chebyshev >= s.max_shift + NULL_GAP


def pair_score(a: Probe, b: Reference, s: Settings) -> PairScore:
    """Best alignment of `a` with `b`: its similarity score, its excess and significance
    against the shifted-away null, and the excess a noisy copy would reach."""
    similarity, excess = _search(a, b, s)
    searched, null = _masks(s)
    k_rot, r, c = np.unravel_index(int(np.argmax(np.where(searched, excess, -np.inf))),
                                   excess.shape)
    best = float(excess[k_rot, r, c])
    ring = excess[:, null]
    spread = float(ring.std())
    z = (best - float(ring.mean())) / spread if spread > 0 else float("nan")
    tail = 0.5 * math.erfc(z / math.sqrt(2.0)) if np.isfinite(z) else 1.0
    inside = int(round(float(a.inside[k_rot, :, r, c].sum())))
    best_similarity = float(similarity[:, searched].max()) if inside >= MIN_DOTS else np.nan
    return PairScore(similarity=best_similarity, excess=best,
                     expected=expected_excess(a.features, b.features, s), significance=z,
                     p_value=min(1.0, s.alignments * tail), dots=inside,
                     shift=np.array([r, c], dtype=np.float64) - s.reach,
                     rotation=s.rotations[k_rot])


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
            noise = np.random.default_rng(_NOISE_SEED).normal(0.0, level / clean.scale,
                                                              clean.gray.shape)
            copy = Features(_gray_channels(clean.gray + noise, "copy", s), None, 0.0)
        clean.cache[key] = _excess_at_identity(copy, [m[1] for m in _own_maps(clean, s)])
    return clean.cache[key]


def _dot_key(s: Settings) -> tuple:
    """What the dots and their maps depend on (the cache key of a Features)."""
    options = tuple(sorted((k, str(v)) for k, v in s.to_dots.items()))
    return s.method, s.density, s.tolerance, options


def _own_maps(feats: Features, s: Settings) -> tuple:
    key = ("maps", _dot_key(s))
    if key not in feats.cache:
        feats.cache[key] = tuple(_maps(c, s.tolerance) for c in feats.channels)
    return feats.cache[key]


def _excess_at_identity(copy: Features, maps: tuple) -> float:
    total = sum(float(m[c].sum()) for c, m in zip(copy.channels, maps, strict=True))
    return total / max(copy.count, 1)
