"""Image matching with circular Moiré patterns (the paper's §3), and the usual measures.

Dots of image `a` and dots of image `b` rotated by a small angle θ (3°) about the
image centre c are superimposed. When the two images are the same, every dot p
of `a` has its partner — the same dot of `b` after the rotation — at
p + M(p − c), M = A − I: displaced tangentially by θ·|p − c|, and the eye sees
rings centred on c. When the images differ, there are no rings.

Two ways to turn that into a score (``method``):

``"pairs"`` (default)
    Count the ring pairs themselves, at the centre and rotation that are known.
    Each dot p of `a` looks for its partner where the ring system at c puts it
    (direction *and* length θ·r); a partner d pixels from there weighs
    exp(−d² / 2·tolerance²), nothing beyond 3·tolerance. The mean weight
    ``paired`` is the fraction of `a`'s dots that find their partner. Because the
    program made the superposition it knows which dot came from which image, and
    pairs `a`'s dots with rotated `b`'s only: pairs within one image say nothing
    about similarity, and as the dots of a real image cluster along its edges (the
    3×3 Laplacian puts them there) such pairs would outnumber the true ones — in
    the superimposed image of two different faces, more than half of the dots
    have a "partner" where the rings would put it. ``chance`` is what a dot placed at
    random would get (the mean of `b`'s partner weight over the image), and the
    score ``(paired − chance) / (1 − chance)`` runs from 0 (chance) to 1 (the
    image with itself), whatever the texture of `b`, so galleries of sparse and
    busy images rank fairly. A match needs a score of at least `threshold`
    (0.3, the share of a perfect ring system that counts; the paper's 25 of 64
    windows is 0.39) and `min_significance` standard errors above chance; the
    standard error shrinks as 1/√dots, so the threshold rises for small images
    and low densities, where fewer dots make the score uncertain.
``"paper"``
    The paper's rule: the two-stage Hough transform of the superimposed image
    (local lines in 16×16 windows, 5°, votes along their normals, 20×20
    smoothing) and the accumulator count at the centre; a match when the
    accumulator's peak is at the centre and counts at least 25 lines for 64
    windows (the paper's 128×128 images), scaled with the image's windows.

Small shifts and rotations between the two images move the ring centre away
from c (a shift δ moves it |δ| / (2 sin(θ/2)) away, 19·|δ| at 3°), which the
paper's rule does not survive. ``"pairs"`` searches integer shifts up to
`max_shift` and rotations up to `max_rotation` and keeps the best alignment,
which it reports. Noise becomes dots under the Laplacian, so gray images are
averaged (`average`) before the conversion: the paper's enhancement stage.
Brightness and contrast changes do not change the dots: the Laplacian's
threshold is the quantile that gives the dot density.

The conventional measures of the paper's eqs. (2) and (3) are here too:
:func:`sum_abs_diff` and :func:`normalized_correlation`.
"""

from __future__ import annotations

import contextlib
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage

from ._validate import (
    MAX_DOT_FRACTION,
    as_gray_image,
    check_angle,
    check_fraction,
    check_int,
    check_options,
    check_positive,
    check_same_shape,
    check_sparse,
)
from .disparity import as_dots
from .geometry import image_center, rotation_matrix
from .hough import find_ring_centers
from .superimpose import rotate_dots

__all__ = [
    "MatchResult",
    "IdentifyResult",
    "BatchIdentifyResult",
    "NoiseExperimentResult",
    "METHODS",
    "match",
    "identify",
    "identify_many",
    "noise_experiment",
    "plot_noise_experiment",
    "image_files",
    "read_images",
    "add_noise",
    "sum_abs_diff",
    "normalized_correlation",
]

#: Scoring methods of :func:`match`.
METHODS = ("pairs", "paper")

#: Side of the mean filter applied to gray images before the Laplacian, per method:
#: the paper converts without it; the pair score averages 3×3 so that noise does
#: not become dots.
DEFAULT_AVERAGE = {"pairs": 3, "paper": 0}

#: The paper's detection threshold and the number of 16×16 windows of its 128×128
#: images; the "paper" threshold is scaled by windows / PAPER_WINDOWS.
PAPER_THRESHOLD = 25.0
PAPER_WINDOWS = 64

#: Default least ``"pairs"`` score for a match: the share of a perfect ring system,
#: beyond chance, that counts as rings.
PAIRS_THRESHOLD = 0.3

#: Fewer dots of `a` than this cannot support a decision.
MIN_DOTS = 20

#: Most dots of `a` paired (a regular subsample above it): the score's standard
#: error is then about 1/sqrt(4000) = 1.6 % of its range.
MAX_BASES = 4000

#: Image file name endings :func:`read_images` reads.
IMAGE_SUFFIXES = (".pgm", ".pbm", ".ppm", ".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")

#: Keyword options of :func:`match` that :func:`identify`, :func:`identify_many`
#: and :func:`noise_experiment` pass on.
MATCH_OPTIONS = ("method", "density", "average", "equalize", "conversion", "bits",
                 "tolerance", "max_shift", "max_rotation", "min_significance", "threshold",
                 "window", "angle_step", "smoothing")


@dataclass(frozen=True)
class MatchResult:
    """The Moiré similarity of two images and the decision it supports.

    Attributes
    ----------
    score : float
        ``"pairs"``: ``(paired − chance) / (1 − chance)`` at the best alignment,
        0 at chance and 1 for an image with itself. ``"paper"``: the accumulator
        count at the centre, in lines.
    is_match : bool
        The decision: ``score >= threshold``.
    center : ndarray (2,)
        ``(row, col)`` of the image centre, the rotation centre, where the rings
        of matching images are centred.
    threshold : float
        The score needed for a match, in the units of `score`.
    paired : float
        Fraction of the dots of `a` that find their ring partner in rotated `b`
        (Gaussian-weighted by the distance to where the ring system puts it), at
        the best alignment.
    chance : float
        The fraction a dot placed at random would get.
    significance : float
        ``(paired − chance)`` in standard errors of a chance score (NaN without dots).
    dots : int
        Dots of `a` that were paired (a regular subsample of at most 4000).
    shift : ndarray (2,)
        ``(row, col)`` shift δ of the best alignment: ``b(p) ≈ a(p + δ)``
        (before `rotation`). Unsearched, the rings of such a pair are centred at
        ``fixed_point_from_disparity(shift, angle, center)``, not at the centre.
    rotation : float
        Rotation of `b` relative to `a` at the best alignment, degrees,
        counter-clockwise positive on screen.
    accumulator_count : float
        The paper's score: local lines crossing at the centre, the maximum of the
        smoothed accumulator of `moire` within smoothing/2 of it (NaN when the
        image is smaller than a window or its dots too dense for the Hough stage).
    method : str
        ``"pairs"`` or ``"paper"``.
    angle : float
        The Moiré rotation θ, degrees, counter-clockwise positive.
    reason : str
        Why it is not a match; ``""`` when it is.
    moire : ndarray of bool
        The superimposed image ``a | rotate_dots(b, angle, center)``.
    """

    score: float
    is_match: bool
    center: np.ndarray
    threshold: float
    paired: float
    chance: float
    significance: float
    dots: int
    shift: np.ndarray
    rotation: float
    accumulator_count: float
    method: str
    angle: float
    reason: str
    moire: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class IdentifyResult:
    """A probe ranked against a gallery.

    Attributes
    ----------
    order : ndarray of int (G,)
        Gallery indices, best match first.
    scores : ndarray (G,)
        :attr:`MatchResult.score` of the probe against each gallery item, in gallery order.
    is_match : ndarray of bool (G,)
        The match decision for each gallery item.
    significance : ndarray (G,)
        Pair score above chance, in spreads (:attr:`MatchResult.significance`).
    thresholds : ndarray (G,)
        Score needed for a match with each item.
    shifts : ndarray (G, 2)
        ``(row, col)`` shift of the best alignment with each item.
    rotations : ndarray (G,)
        Rotation (degrees, counter-clockwise) of the best alignment with each item.
    names : tuple of str
        A name per gallery item (file paths relative to the folder, or indices).
    method : str
    """

    order: np.ndarray
    scores: np.ndarray
    is_match: np.ndarray
    significance: np.ndarray
    thresholds: np.ndarray
    shifts: np.ndarray
    rotations: np.ndarray
    names: tuple
    method: str

    @property
    def best(self) -> int:
        """Index of the best-scoring gallery item."""
        return int(self.order[0])

    @property
    def identified(self) -> bool:
        """Whether the best-scoring gallery item is a match."""
        return bool(self.is_match[self.best])


@dataclass(frozen=True)
class BatchIdentifyResult:
    """Many probes ranked against one gallery (:func:`identify_many`).

    Attributes
    ----------
    scores : ndarray (P, G)
        Score of probe i against gallery item j.
    is_match : ndarray of bool (P, G)
    order : ndarray of int (P, G)
        Row i: gallery indices, best first, for probe i.
    probe_names, gallery_names : tuple of str
    method : str
    """

    scores: np.ndarray
    is_match: np.ndarray
    order: np.ndarray
    probe_names: tuple
    gallery_names: tuple
    method: str

    @property
    def best(self) -> np.ndarray:
        """Best gallery index for each probe, shape (P,)."""
        return self.order[:, 0].copy()


@dataclass(frozen=True)
class NoiseExperimentResult:
    """Scores as a probe gets noisier (the paper's Figs. 10–11).

    Attributes
    ----------
    sigmas : ndarray (L,)
        Standard deviations of the added Gaussian noise, in gray levels of the image.
    seeds : ndarray (S,)
        Seeds of the noise generator, one noisy probe per seed and level.
    true_scores : ndarray (L, S)
        Score of the noisy probe against its own (clean) gallery image.
    best_other_scores : ndarray (L, S)
        Best score against any other gallery image.
    true_is_match : ndarray of bool (L, S)
        Whether the true pair is declared a match.
    false_matches : ndarray of int (L, S)
        Other gallery images declared a match.
    thresholds : ndarray (L, S)
        Score the true pair needed.
    probe : int
        Gallery index of the probe image.
    method : str
    """

    sigmas: np.ndarray
    seeds: np.ndarray
    true_scores: np.ndarray
    best_other_scores: np.ndarray
    true_is_match: np.ndarray
    false_matches: np.ndarray
    thresholds: np.ndarray
    probe: int
    method: str

    @property
    def rank1(self) -> np.ndarray:
        """Fraction of noisy probes whose own image scores highest, per noise level."""
        return (self.true_scores > self.best_other_scores).mean(axis=1)

    def table(self) -> list[dict]:
        """One row per noise level: means over the seeds, for printing or JSON."""
        return [
            {
                "sigma": float(s),
                "true_score": float(self.true_scores[k].mean()),
                "best_other_score": float(self.best_other_scores[k].mean()),
                "threshold": float(self.thresholds[k].mean()),
                "rank1": float(self.rank1[k]),
                "true_match_rate": float(self.true_is_match[k].mean()),
                "false_matches": float(self.false_matches[k].mean()),
            }
            for k, s in enumerate(self.sigmas)
        ]


# --------------------------------------------------------------------------- settings


@dataclass(frozen=True)
class _Settings:
    """Validated options of :func:`match` for images of one shape."""

    shape: tuple
    angle: float
    method: str
    density: float
    to_dots: dict
    tolerance: float
    max_shift: int
    rotations: tuple
    min_significance: float
    threshold: float | None
    window: int
    angle_step: float
    smoothing: int

    @property
    def center(self) -> np.ndarray:
        return image_center(self.shape)


def _settings(shape, angle=3.0, *, method="pairs", density=0.05, average=None, equalize=False,
              conversion="highpass", bits=None, tolerance=1.5, max_shift=2, max_rotation=2.0,
              min_significance=5.0, threshold=None, window=16, angle_step=5.0,
              smoothing=20) -> _Settings:
    angle = check_angle(angle)
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    density = check_fraction(density, "density")
    average = DEFAULT_AVERAGE[method] if average is None else check_int(average, "average", 0)
    tolerance = check_positive(tolerance, "tolerance")
    if tolerance < 0.5:
        raise ValueError(
            f"tolerance must be at least 0.5 px (rotated dots are rounded to whole pixels), "
            f"got {tolerance}"
        )
    max_shift = check_int(max_shift, "max_shift", minimum=0)
    if 2 * max_shift + 1 > min(shape):
        raise ValueError(
            f"max_shift ({max_shift} px) is too large for a {shape[0]}x{shape[1]} image; "
            "use a shift well below the image size"
        )
    max_rotation = check_positive(max_rotation, "max_rotation", allow_zero=True)
    if max_rotation >= 45:
        raise ValueError(f"max_rotation must be below 45 degrees, got {max_rotation}")
    min_significance = check_positive(min_significance, "min_significance", allow_zero=True)
    if threshold is not None:
        threshold = check_positive(threshold, "threshold", allow_zero=True)
    window = check_int(window, "window", minimum=4)
    angle_step = check_positive(angle_step, "angle_step")
    smoothing = check_int(smoothing, "smoothing", minimum=1)
    to_dots = {"method": conversion, "average": average, "equalize": equalize}
    if bits is not None:
        to_dots["bits"] = bits
    return _Settings(tuple(shape), angle, method, density, to_dots, tolerance, max_shift,
                     _rotation_steps(shape, max_rotation, tolerance), min_significance,
                     threshold, window, angle_step, smoothing)


def _rotation_steps(shape, max_rotation: float, tolerance: float) -> tuple:
    """Rotations to search: steps that move the image corners by at most `tolerance`."""
    if max_rotation == 0:
        return (0.0,)
    reach = float(np.hypot(*shape[:2])) / 2.0
    step = np.rad2deg(tolerance / max(reach, 1.0))
    n = int(math.ceil(max_rotation / step - 1e-9))
    return tuple(float(v) for v in np.linspace(-max_rotation, max_rotation, 2 * n + 1))


def _shift_grid(max_shift: int) -> np.ndarray:
    g = np.arange(-max_shift, max_shift + 1, dtype=np.float64)
    return np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)


# --------------------------------------------------------------------------- core


def _dots(image, name: str, s: _Settings) -> np.ndarray:
    dots = as_dots(image, name, s.density, **s.to_dots)
    if dots.ndim != 2:
        raise ValueError(
            f"{name} has shape {np.shape(image)}: pass one 2-D image (or RGB/RGBA); "
            "for a stack of gallery images use identify"
        )
    check_sparse(dots, name)
    return dots


@dataclass(frozen=True)
class _Reference:
    """A gallery-side image prepared once: its dots rotated by θ, and their partner map.

    The partner map holds, for each pixel, the weight a dot of `a` predicted there
    gets: exp(−d² / 2·tolerance²) of the distance d to the nearest rotated dot of
    `b`, 0 beyond 3·tolerance. It is stored with a zero border of `pad` pixels so
    that shifted look-ups need no bounds checks.
    """

    rotated: np.ndarray
    partner_map: np.ndarray
    pad: int
    chance: float
    chance_var: float


def _reference(dots: np.ndarray, s: _Settings) -> _Reference:
    rotated = rotate_dots(dots, s.angle, s.center)
    if rotated.any():
        distance = ndimage.distance_transform_edt(~rotated)
        weights = np.exp(-0.5 * (distance / s.tolerance) ** 2)
        weights[distance > 3.0 * s.tolerance] = 0.0
    else:
        weights = np.zeros(rotated.shape)
    # Rotated predictions stray at most θ + max_rotation (radians) times the image's
    # half-diagonal outside it, then the shifts: the border covers both.
    stray = np.deg2rad(abs(s.angle) + max(map(abs, s.rotations))) * np.hypot(*s.shape) / 2
    pad = int(np.ceil(stray)) + s.max_shift + 2
    return _Reference(rotated, np.pad(weights, pad), pad, float(weights.mean()),
                      float(weights.var()))


def _bases(dots: np.ndarray) -> np.ndarray:
    points = np.argwhere(dots).astype(np.float64)
    return points[:: max(1, -(-len(points) // MAX_BASES))]


@dataclass(frozen=True)
class _PairScore:
    """The pair statistics of the best alignment."""

    paired: float
    chance: float
    sd: float
    dots: int
    shift: np.ndarray
    rotation: float

    @property
    def score(self) -> float:
        return (self.paired - self.chance) / (1.0 - self.chance) if self.dots else np.nan

    @property
    def significance(self) -> float:
        return (self.paired - self.chance) / self.sd if self.sd > 0 else np.nan


def _pair_score(bases: np.ndarray, ref: _Reference, s: _Settings) -> _PairScore:
    """Pair the dots of `a` (`bases`) with rotated `b` at every searched alignment; the best.

    A dot of `a` at q appears in `b` rotated by φ and shifted by δ (``b(p) = a(p + δ)``
    for φ = 0) at c + R_φ(q − c) − δ, so in the rotated `b` at
    c + R_{θ+φ}(q − c) − t with t = R_θ δ. The search runs over whole-pixel t, so
    every shift reuses the bilinear weights of its rotation's predictions.
    """
    shifts = _shift_grid(s.max_shift)
    if len(bases) == 0:
        return _PairScore(0.0, ref.chance, 0.0, 0, np.zeros(2), 0.0)
    rows, cols = s.shape[:2]
    width = ref.partner_map.shape[1]
    flat_map = ref.partner_map.ravel()
    turns = np.stack([rotation_matrix(s.angle + phi) for phi in s.rotations])
    predicted = np.einsum("rij,nj->rni", turns, bases - s.center) + s.center  # (R, N, 2)
    corner = np.floor(predicted)
    fr, fc = np.moveaxis(predicted - corner, -1, 0)  # (R, N): bilinear weights, every shift
    t_rows = shifts[:, 0].astype(np.int64)[None, :, None]
    t_cols = shifts[:, 1].astype(np.int64)[None, :, None]
    r0 = corner[..., 0].astype(np.int64)[:, None] - t_rows  # (R, S, N)
    c0 = corner[..., 1].astype(np.int64)[:, None] - t_cols
    pr = predicted[..., 0][:, None] - t_rows
    pc = predicted[..., 1][:, None] - t_cols
    inside = (pr >= -0.5) & (pr <= rows - 0.5) & (pc >= -0.5) & (pc <= cols - 0.5)
    index = np.clip((r0 + ref.pad) * width + c0 + ref.pad, 0, flat_map.size - width - 2)
    fr, fc = fr[:, None], fc[:, None]
    weights = (flat_map[index] * ((1 - fr) * (1 - fc)) + flat_map[index + 1] * ((1 - fr) * fc)
               + flat_map[index + width] * (fr * (1 - fc))
               + flat_map[index + width + 1] * (fr * fc))
    counted = inside.sum(axis=-1)  # (R, S)
    paired = np.where(inside, weights, 0.0).sum(axis=-1) / np.maximum(counted, 1)
    k_rot, k_shift = np.unravel_index(int(np.argmax(paired)), paired.shape)
    dots = int(counted[k_rot, k_shift])
    shift = np.linalg.solve(rotation_matrix(s.angle), shifts[k_shift])
    sd = np.sqrt(ref.chance_var / dots) if dots else 0.0
    return _PairScore(float(paired[k_rot, k_shift]), ref.chance, float(sd), dots, shift,
                      s.rotations[k_rot])


def _windows(shape, window: int) -> int:
    return -(-int(shape[0]) // window) * -(-int(shape[1]) // window)


def _paper_threshold(s: _Settings) -> float:
    if s.threshold is not None:
        return s.threshold
    return PAPER_THRESHOLD * _windows(s.shape, s.window) / PAPER_WINDOWS


def _accumulator_count(moire: np.ndarray, s: _Settings, required: bool):
    """The paper's score: the accumulator's maximum within smoothing/2 of the centre.

    Returns ``(count, at_centre)``: `at_centre` tells whether that is the strongest
    peak of the whole accumulator. ``(NaN, False)`` when the Hough stage does not
    apply (the image is smaller than a window, or the superimposed dots are too
    dense) and `required` is False; when it is True, find_ring_centers says why.
    """
    if not required and (min(moire.shape) < s.window or moire.mean() > MAX_DOT_FRACTION):
        return np.nan, False
    rings = find_ring_centers(moire, max_centers=1, window=s.window, angle_step=s.angle_step,
                              smoothing=s.smoothing, threshold=0.0, refine=False)
    acc = rings.accumulator
    grid = [np.asarray(rings.accumulator_origin)[k] + rings.accumulator_scale * np.arange(n)
            for k, n in enumerate(acc.shape)]
    near = np.hypot(grid[0][:, None] - s.center[0],
                    grid[1][None, :] - s.center[1]) <= max(s.smoothing / 2.0,
                                                           rings.accumulator_scale)
    count = float(acc[near].max())
    return count, bool(count >= acc.max())


def _pairs_threshold(pairs: _PairScore, s: _Settings) -> float:
    """Least score for a match: `threshold`, raised where too few dots make it uncertain."""
    floor = PAIRS_THRESHOLD if s.threshold is None else s.threshold
    if pairs.chance >= 1.0:
        return np.inf
    return max(floor, s.min_significance * pairs.sd / (1.0 - pairs.chance))


def _decide_pairs(pairs: _PairScore, s: _Settings) -> tuple[bool, float, str]:
    if pairs.dots < MIN_DOTS:
        return False, np.nan, (
            f"no match: only {pairs.dots} dots of a could be paired, at least {MIN_DOTS} are "
            "needed to tell rings from chance (a larger image or a higher density helps)"
        )
    threshold = _pairs_threshold(pairs, s)
    if pairs.score >= threshold:
        return True, threshold, ""
    return False, threshold, (
        f"no match: at the best alignment {pairs.paired:.1%} of the dots find their ring "
        f"partner, {pairs.chance:.1%} would by chance; the score {pairs.score:.3f} is below "
        f"the {threshold:.3f} needed"
    )


def _decide_paper(count: float, at_centre: bool, s: _Settings) -> tuple[bool, float, str]:
    threshold = _paper_threshold(s)
    if count < threshold:
        return False, threshold, (
            f"no match: {count:.1f} local lines cross at the centre, {threshold:.1f} are needed"
        )
    if not at_centre:
        return False, threshold, (
            "no match: the accumulator's strongest peak is not at the centre "
            f"(within {s.smoothing / 2:g} px of row {s.center[0]:.1f}, col {s.center[1]:.1f})"
        )
    return True, threshold, ""


def match(
    a,
    b,
    angle: float = 3.0,
    *,
    method: str = "pairs",
    density: float = 0.05,
    average: int | None = None,
    equalize: bool = False,
    conversion: str = "highpass",
    bits=None,
    tolerance: float = 1.5,
    max_shift: int = 2,
    max_rotation: float = 2.0,
    threshold: float | None = None,
    min_significance: float = 5.0,
    window: int = 16,
    angle_step: float = 5.0,
    smoothing: int = 20,
) -> MatchResult:
    """Decide whether two images match from the rings of their Moiré pattern.

    The dots of `b` are rotated by `angle` about the image centre and
    superimposed on the dots of `a`; rings centred on the centre mean a match
    (the module docstring explains both scoring methods).

    Parameters
    ----------
    a, b : array_like, 2-D (or RGB/RGBA), same shape
        Bool arrays are dot images; any other real image is converted with
        :func:`~napari_moire.to_dots` (3×3 Laplacian at `density`, after a mean
        filter of `average` px). Neither is modified.
    angle : float, optional
        Moiré rotation θ, degrees, counter-clockwise positive on screen (paper: 3).
    method : {"pairs", "paper"}, optional
        ``"pairs"``: the share of the dots whose ring partner is present, beyond
        chance, best over small shifts and rotations. ``"paper"``: the paper's
        accumulator count at the centre and its threshold; no search.
    density : float, optional
        Dot density for gray images (paper: 0.05).
    average : int, optional
        Mean filter side (px) before the Laplacian, the enhancement that keeps
        noise from becoming dots; default 3 for ``"pairs"``, 0 (none) for ``"paper"``.
    equalize, conversion, bits : optional
        Histogram equalisation, ``"highpass"`` or ``"bitslice"`` conversion, and
        bit planes, as in :func:`~napari_moire.to_dots` (`conversion` is its `method`).
    tolerance : float, optional
        Scale (px) of the Gaussian weight of a partner's distance from where the
        ring system puts it; partners beyond 3·`tolerance` do not count. Larger
        values forgive small deformations (another photo of a face), smaller ones
        resist noise better.
    max_shift : int, optional
        Largest shift (px, each axis) searched between `a` and `b` (``"pairs"``).
    max_rotation : float, optional
        Largest rotation (degrees) searched between `a` and `b` (``"pairs"``), in
        steps that move the image corners by at most `tolerance`.
    threshold : float, optional
        Least score for a match. ``"pairs"``: default 0.3; it is raised to
        `min_significance` standard errors above chance when few dots make the
        score uncertain. ``"paper"``: default 25 lines per 64 windows (the
        paper's 128×128 images), scaled by the number of `window` × `window`
        windows of the image.
    min_significance : float, optional
        Standard errors of a chance score by which ``paired`` must exceed chance
        (``"pairs"``).
    window, angle_step, smoothing : optional
        The Hough stage (paper: 16 px, 5°, 20 px), which gives ``accumulator_count``.

    Returns
    -------
    MatchResult
        ``.score``, ``.is_match``, ``.center`` (row, col), ``.threshold`` and what
        the decision rested on (``.paired``, ``.chance``, ``.significance``,
        ``.accumulator_count``, the alignment ``.shift`` and ``.rotation``), with a
        ``.reason`` when it is not a match.

    Raises
    ------
    ValueError
        For images of different shapes, constant gray images, dot images that are
        not sparse, or impossible options.

    Examples
    --------
    >>> from napari_moire.samples import face_set
    >>> faces = face_set(probe_index=2, noise_sigma=10.0)  # ORL faces; probe: face 2 + noise
    >>> same = match(faces.probe, faces.gallery[2])
    >>> same.is_match, same.center
    (True, array([55.5, 45.5]))
    >>> other = match(faces.probe, faces.gallery[0])
    >>> other.is_match, other.reason.startswith("no match")
    (False, True)
    >>> bool(same.score > other.score)
    True
    """
    s, a_dots, b_dots = _match_inputs(a, b, angle, method=method, density=density,
                                      average=average, equalize=equalize,
                                      conversion=conversion, bits=bits, tolerance=tolerance,
                                      max_shift=max_shift, max_rotation=max_rotation,
                                      min_significance=min_significance, threshold=threshold,
                                      window=window, angle_step=angle_step, smoothing=smoothing)
    ref = _reference(b_dots, s)
    moire = a_dots | ref.rotated
    pairs = _pair_score(_bases(a_dots), ref, s)
    count, at_centre = _accumulator_count(moire, s, required=s.method == "paper")
    if s.method == "pairs":
        is_match, thr, reason = _decide_pairs(pairs, s)
        score = pairs.score
    else:
        is_match, thr, reason = _decide_paper(count, at_centre, s)
        score = count
    return MatchResult(float(score), bool(is_match), s.center, float(thr), pairs.paired,
                       pairs.chance, float(pairs.significance), pairs.dots, pairs.shift,
                       float(pairs.rotation), count, s.method, s.angle, reason, moire)


def _match_inputs(a, b, angle, **options):
    s = _settings(_image_shape(a, "a"), angle, **options)
    a_dots = _dots(a, "a", s)
    b_dots = _dots(b, "b", s)
    check_same_shape(a_dots, b_dots, ("a", "b"))
    return s, a_dots, b_dots


def _image_shape(image, name: str) -> tuple:
    """The (rows, cols) an image will have as dots, checked the way to_dots checks it."""
    arr = np.asarray(image)
    if arr.dtype == bool:
        if arr.ndim != 2:
            raise ValueError(f"{name} must be a 2-D dot image, got shape {arr.shape}")
        if arr.size == 0:
            raise ValueError(f"{name} is empty (shape {arr.shape}); pass a non-empty image")
        return arr.shape
    return as_gray_image(arr, name).shape


# --------------------------------------------------------------------------- galleries


def _natural_key(text: str):
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", text)]


def image_files(folder) -> list:
    """The image files under `folder` (recursively), in natural order of their relative paths.

    Natural order sorts ``s2`` before ``s10``. File name endings: ``IMAGE_SUFFIXES``.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     for name in ("s10.png", "s2.pgm", "notes.txt"):
    ...         _ = (Path(folder) / name).write_bytes(b"")
    ...     [p.name for p in image_files(folder)]
    ['s2.pgm', 's10.png']
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder} is not a folder; pass a folder of image files")
    files = sorted((p for p in folder.rglob("*")
                    if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES),
                   key=lambda p: _natural_key(p.relative_to(folder).as_posix()))
    if not files:
        raise ValueError(
            f"{folder} holds no image files ({', '.join(IMAGE_SUFFIXES)}); check the path"
        )
    return files


def read_images(folder) -> tuple[list, tuple]:
    """Read every image file under `folder` (see :func:`image_files`).

    Parameters
    ----------
    folder : str or Path
        A folder of PGM, PNG, TIFF, JPEG or BMP files (sub-folders too, e.g. one
        per person).

    Returns
    -------
    images : list of ndarray
    names : tuple of str
        Each file's path relative to `folder`, with ``/`` separators.

    Examples
    --------
    >>> import tempfile, imageio.v3 as iio
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     for k in (10, 2):
    ...         iio.imwrite(f"{folder}/face{k}.png", np.full((8, 8), k, np.uint8))
    ...     images, names = read_images(folder)
    >>> names, images[0].shape
    (('face2.png', 'face10.png'), (8, 8))
    """
    import imageio.v3 as iio

    folder = Path(folder)
    files = image_files(folder)
    images = []
    for path in files:
        try:
            images.append(np.asarray(iio.imread(path)))
        except Exception as exc:  # imageio raises many types for undecodable files
            raise ValueError(f"{path}: cannot read it as an image ({exc})") from None
    return images, tuple(p.relative_to(folder).as_posix() for p in files)


def _as_collection(images, name: str) -> tuple[list, tuple]:
    """A gallery (or probe set) as a list of images and their names."""
    if isinstance(images, (str, Path)):
        return read_images(images)
    if isinstance(images, (list, tuple)):
        items = list(images)
    elif hasattr(images, "__array__"):
        arr = np.asarray(images)
        if arr.ndim not in (3, 4):
            raise ValueError(
                f"{name} as an array must be a stack (images, rows, cols) or "
                f"(images, rows, cols, channels), got shape {arr.shape}; for one image "
                "use match, or wrap it in a list"
            )
        items = list(arr)
    else:
        raise TypeError(
            f"{name} must be a stack of images, a list of images or a folder path, "
            f"got {type(images).__name__}"
        )
    if not items:
        raise ValueError(f"{name} is empty; pass at least one image")
    return items, tuple(str(k) for k in range(len(items)))


def _references(items, names, s: _Settings) -> list:
    refs = []
    for item, label in zip(items, names, strict=True):
        dots = _dots(item, f"gallery image {label}", s)
        if dots.shape != s.shape[:2]:
            raise ValueError(
                f"gallery image {label} is {dots.shape[0]}x{dots.shape[1]} px but the probe is "
                f"{s.shape[0]}x{s.shape[1]}; all images must have the same size "
                "(crop or resize them)"
            )
        refs.append(_reference(dots, s))
    return refs


@dataclass(frozen=True)
class _Row:
    scores: np.ndarray
    is_match: np.ndarray
    significance: np.ndarray
    thresholds: np.ndarray
    shifts: np.ndarray
    rotations: np.ndarray


def _score_probe(probe, refs: list, s: _Settings, progress=None, label: str = "probe") -> _Row:
    """Score one probe image against prepared gallery references."""
    dots = _dots(probe, label, s)
    if dots.shape != s.shape[:2]:
        raise ValueError(
            f"{label} is {dots.shape[0]}x{dots.shape[1]} px but the gallery images are "
            f"{s.shape[0]}x{s.shape[1]}; all images must have the same size"
        )
    bases = _bases(dots)
    n = len(refs)
    out = _Row(np.zeros(n), np.zeros(n, dtype=bool), np.full(n, np.nan), np.zeros(n),
               np.zeros((n, 2)), np.zeros(n))
    for k, ref in enumerate(refs):
        pairs = _pair_score(bases, ref, s)
        out.significance[k] = pairs.significance
        out.shifts[k] = pairs.shift
        out.rotations[k] = pairs.rotation
        if s.method == "pairs":
            out.is_match[k], out.thresholds[k], _ = _decide_pairs(pairs, s)
            out.scores[k] = pairs.score
        else:
            count, at_centre = _accumulator_count(dots | ref.rotated, s, required=True)
            out.is_match[k], out.thresholds[k], _ = _decide_paper(count, at_centre, s)
            out.scores[k] = count
        if progress is not None:
            progress(k + 1, n)
    return out


def _ranking(scores: np.ndarray) -> np.ndarray:
    """Indices best first; ties keep gallery order."""
    return np.argsort(-scores, kind="stable", axis=-1)


def identify(probe, gallery, angle: float = 3.0, *, progress=None, **options) -> IdentifyResult:
    """Rank the images of a gallery by their Moiré similarity to a probe.

    Parameters
    ----------
    probe : array_like, 2-D (or RGB/RGBA)
        The image to identify (a dot image if bool).
    gallery : array_like (G, rows, cols[, channels]), list of images, or folder path
        Images of the probe's size. A folder is read with :func:`read_images`
        (PGM, PNG, TIFF, ...; sub-folders too).
    angle : float, optional
        Moiré rotation θ, degrees, counter-clockwise positive (paper: 3).
    progress : callable, optional
        ``progress(done, total)`` after each gallery image.
    **options
        Any keyword option of :func:`match` (``method``, ``average``, ``tolerance``,
        ``max_shift``, ...).

    Returns
    -------
    IdentifyResult
        ``.order`` (gallery indices, best first), ``.scores`` (gallery order),
        ``.is_match``, ``.names``; ``.best`` and ``.identified``.

    Examples
    --------
    >>> from napari_moire.samples import face_set
    >>> faces = face_set(probe_index=3, noise_sigma=20.0)
    >>> result = identify(faces.probe, faces.gallery)
    >>> result.best, faces.names[result.best], bool(result.identified)
    (3, 's4', True)
    >>> int(result.is_match.sum())
    1
    """
    check_options(options, MATCH_OPTIONS, "identify")
    items, names = _as_collection(gallery, "gallery")
    s = _settings(_image_shape(probe, "probe"), angle, **options)
    refs = _references(items, names, s)
    row = _score_probe(probe, refs, s, progress)
    return IdentifyResult(_ranking(row.scores), row.scores, row.is_match, row.significance,
                          row.thresholds, row.shifts, row.rotations, names, s.method)


def _score_chunk(probes: list, labels: list, refs: list, s: _Settings) -> tuple:
    rows = [_score_probe(p, refs, s, label=f"probe {name}")
            for p, name in zip(probes, labels, strict=True)]
    return np.stack([r.scores for r in rows]), np.stack([r.is_match for r in rows])


def identify_many(
    probes,
    gallery,
    angle: float = 3.0,
    *,
    scheduler: str = "threads",
    num_workers: int | None = None,
    client=None,
    chunk_size: int | None = None,
    progress: bool = True,
    **options,
) -> BatchIdentifyResult:
    """Rank a gallery for many probes at once, in parallel with dask.

    The gallery is prepared once (dots, rotation, KD-tree); the probes are split
    into chunks, one dask task each.

    Parameters
    ----------
    probes : array_like (P, rows, cols[, channels]), list of images, or folder path
    gallery : array_like (G, rows, cols[, channels]), list of images, or folder path
        All images of one size (see :func:`identify`).
    angle : float, optional
        Moiré rotation θ, degrees, counter-clockwise positive.
    scheduler : {"threads", "processes", "synchronous"}, optional
        Local dask scheduler (ignored with `client`).
    num_workers : int, optional
        Local workers; default the number of cores.
    client : dask.distributed.Client or str, optional
        A client, or the address of a scheduler (``"tcp://host:8786"``) to connect
        to for this call; the work then runs on that cluster.
    chunk_size : int, optional
        Probes per task; default about four tasks per worker.
    progress : bool, optional
        Show a progress bar (dask's, on stderr; distributed's draws on stdout,
        which is redirected to stderr here).
    **options
        Any keyword option of :func:`match`.

    Returns
    -------
    BatchIdentifyResult
        ``.scores`` and ``.is_match`` (P, G), ``.order`` (P, G) best first, ``.best``.

    Examples
    --------
    >>> from napari_moire.samples import face_set
    >>> faces = face_set()
    >>> batch = identify_many(faces.second_photos, faces.gallery, scheduler="synchronous",
    ...                       progress=False)
    >>> batch.scores.shape, batch.best.shape
    ((5, 5), (5,))
    """
    import dask

    check_options(options, MATCH_OPTIONS, "identify_many")
    if scheduler not in ("threads", "processes", "synchronous"):
        raise ValueError(
            f"scheduler must be 'threads', 'processes' or 'synchronous', got {scheduler!r}; "
            "for a cluster pass client="
        )
    probe_items, probe_names = _as_collection(probes, "probes")
    items, names = _as_collection(gallery, "gallery")
    s = _settings(_image_shape(probe_items[0], f"probe {probe_names[0]}"), angle, **options)
    refs = _references(items, names, s)
    if num_workers is not None:
        num_workers = check_int(num_workers, "num_workers", minimum=1)
    workers = num_workers or _cores()
    if chunk_size is None:
        chunk_size = max(1, -(-len(probe_items) // (4 * workers)))
    chunk_size = check_int(chunk_size, "chunk_size", minimum=1)
    starts = range(0, len(probe_items), chunk_size)
    chunks = [(probe_items[i:i + chunk_size], list(probe_names[i:i + chunk_size]))
              for i in starts]
    if client is not None:
        parts = _run_distributed(client, chunks, refs, s, progress)
    else:
        shared = dask.delayed(refs, traverse=False)
        tasks = [dask.delayed(_score_chunk, pure=True)(p, n, shared, s) for p, n in chunks]
        with _local_progress(progress):
            parts = dask.compute(*tasks, scheduler=scheduler, num_workers=num_workers)
    scores = np.concatenate([p[0] for p in parts])
    is_match = np.concatenate([p[1] for p in parts])
    return BatchIdentifyResult(scores, is_match, _ranking(scores), probe_names, names, s.method)


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def _local_progress(show: bool):
    if not show:
        return contextlib.nullcontext()
    from dask.diagnostics import ProgressBar

    return ProgressBar(out=sys.stderr)


def _run_distributed(client, chunks, refs, s: _Settings, show: bool) -> list:
    from distributed import Client, progress

    own = isinstance(client, str)
    if own:
        client = Client(client)
    elif not isinstance(client, Client):
        raise TypeError(
            f"client must be a dask.distributed.Client or a scheduler address, got {client!r}"
        )
    try:
        shared = client.scatter(refs, broadcast=True)
        futures = [client.submit(_score_chunk, p, n, shared, s, pure=False) for p, n in chunks]
        if show:
            with contextlib.redirect_stdout(sys.stderr):
                progress(futures)
                print()
        return client.gather(futures)
    finally:
        if own:
            client.close()


# --------------------------------------------------------------------------- noise experiment

#: Noise levels of :func:`noise_experiment`: Gaussian σ in gray levels (8-bit images).
DEFAULT_SIGMAS = (0.0, 5.0, 10.0, 20.0, 30.0, 40.0, 60.0, 80.0)

#: The paper's noise levels 1-20 come from an image editor's "add noise" with no
#: calibration given. Read as uniform noise of ±level % of 255, a level is
#: 2.55 / sqrt(3) = 1.47 gray levels of standard deviation (an assumption, see
#: docs/matching.md): the paper's limit, level 14, is then σ ≈ 21.
SIGMA_PER_PAPER_LEVEL = 2.55 / math.sqrt(3.0)


def add_noise(image, sigma: float, seed: int) -> np.ndarray:
    """`image` plus Gaussian noise of `sigma` gray levels; integer images stay in range.

    Examples
    --------
    >>> noisy = add_noise(np.full((4, 4), 250, np.uint8), 20.0, seed=0)
    >>> noisy.dtype, int(noisy.max()) <= 255
    (dtype('uint8'), True)
    """
    arr = np.asarray(image)
    sigma = check_positive(sigma, "sigma", allow_zero=True)
    noisy = arr.astype(np.float64) + np.random.default_rng(seed).normal(0.0, sigma, arr.shape)
    if np.issubdtype(arr.dtype, np.integer):
        info = np.iinfo(arr.dtype)
        return np.clip(np.rint(noisy), info.min, info.max).astype(arr.dtype)
    return noisy


def noise_experiment(
    gallery,
    probe: int = 0,
    sigmas=DEFAULT_SIGMAS,
    seeds=(0, 1, 2),
    angle: float = 3.0,
    *,
    progress=None,
    **options,
) -> NoiseExperimentResult:
    """Score a noisier and noisier copy of one gallery image against the whole gallery.

    The paper's Figs. 10–11: the probe is gallery image `probe` plus Gaussian noise;
    the score of the true pair should stay above that of every other image.

    Parameters
    ----------
    gallery : array_like (G, rows, cols), list of images, or folder path
        At least two images.
    probe : int, optional
        Gallery index of the image that is made noisy.
    sigmas : sequence of float, optional
        Noise standard deviations, gray levels of the image (0–255 for 8-bit).
        ``SIGMA_PER_PAPER_LEVEL`` (1.47) relates them to the paper's levels 1–20
        under an assumption spelt out in docs/matching.md.
    seeds : sequence of int, optional
        One noisy probe per seed and level.
    angle : float, optional
        Moiré rotation θ, degrees, counter-clockwise positive.
    progress : callable, optional
        ``progress(done, total)`` after each noisy probe.
    **options
        Any keyword option of :func:`match`.

    Returns
    -------
    NoiseExperimentResult
        ``.true_scores`` and ``.best_other_scores`` (levels × seeds), ``.rank1``,
        ``.table()``; plot it with :func:`plot_noise_experiment`.

    Examples
    --------
    >>> from napari_moire.samples import face_set
    >>> result = noise_experiment(face_set().gallery, probe=1, sigmas=(0, 20), seeds=(0,))
    >>> result.rank1
    array([1., 1.])
    """
    check_options(options, MATCH_OPTIONS, "noise_experiment")
    items, names = _as_collection(gallery, "gallery")
    if len(items) < 2:
        raise ValueError("the gallery needs at least two images (the probe's and another)")
    probe = check_int(probe, "probe", minimum=0)
    if probe >= len(items):
        raise ValueError(f"probe must be a gallery index below {len(items)}, got {probe}")
    sigmas = np.array([check_positive(v, "sigma", allow_zero=True) for v in np.ravel(sigmas)])
    seeds = np.array([check_int(v, "seed", minimum=0) for v in np.ravel(seeds)], dtype=np.int64)
    if not len(sigmas) or not len(seeds):
        raise ValueError("give at least one noise level (sigmas) and one seed")
    s = _settings(_image_shape(items[probe], "probe"), angle, **options)
    refs = _references(items, names, s)
    shape = (len(sigmas), len(seeds))
    true_scores, others, thresholds = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    true_match, false_matches = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.int64)
    rest = np.arange(len(items)) != probe
    done = 0
    for i, sigma in enumerate(sigmas):
        for j, seed in enumerate(seeds):
            noisy = add_noise(items[probe], sigma, int(seed))
            row = _score_probe(noisy, refs, s, label="noisy probe")
            true_scores[i, j] = row.scores[probe]
            others[i, j] = row.scores[rest].max()
            thresholds[i, j] = row.thresholds[probe]
            true_match[i, j] = row.is_match[probe]
            false_matches[i, j] = int(row.is_match[rest].sum())
            done += 1
            if progress is not None:
                progress(done, sigmas.size * seeds.size)
    return NoiseExperimentResult(sigmas, seeds, true_scores, others, true_match, false_matches,
                                 thresholds, probe, s.method)


def plot_noise_experiment(result: NoiseExperimentResult, path=None, title: str | None = None):
    """Plot the true-pair and best-other scores against the noise level.

    Uses matplotlib's Agg canvas directly (no pyplot, no GUI backend).

    Parameters
    ----------
    result : NoiseExperimentResult
    path : str or Path, optional
        Write the figure there (PNG by the suffix).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> from napari_moire.samples import face_set
    >>> result = noise_experiment(face_set().gallery, sigmas=(0, 40), seeds=(0,))
    >>> figure = plot_noise_experiment(result)
    >>> figure.axes[0].get_xlabel()
    'Gaussian noise σ (gray levels)'
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not isinstance(result, NoiseExperimentResult):
        raise TypeError(f"result must be a NoiseExperimentResult, got {type(result).__name__}")
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    x = result.sigmas
    for values, label, color in ((result.true_scores, "true pair", "tab:green"),
                                 (result.best_other_scores, "best other image", "tab:red")):
        ax.plot(x, values.mean(axis=1), "o-", color=color, label=label)
        if values.shape[1] > 1:
            ax.fill_between(x, values.min(axis=1), values.max(axis=1), color=color, alpha=0.2)
    ax.plot(x, result.thresholds.mean(axis=1), "--", color="0.4", label="match threshold")
    ax.set_xlabel("Gaussian noise σ (gray levels)")
    unit = "ring pairs beyond chance" if result.method == "pairs" else "lines at the centre"
    ax.set_ylabel(f"score ({unit})")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    top = ax.secondary_xaxis("top", functions=(lambda v: v / SIGMA_PER_PAPER_LEVEL,
                                               lambda v: v * SIGMA_PER_PAPER_LEVEL))
    top.set_xlabel("paper's noise level (if level = uniform ±level % of 255)")
    n = result.true_scores.shape[1]
    ax.set_title(title or f"Moiré matching ({result.method}) vs noise, {n} seed(s) per level")
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


# --------------------------------------------------------------------------- eqs. (2), (3)


def _two_images(a, b) -> tuple[np.ndarray, np.ndarray]:
    a = as_gray_image(a, "a")
    b = as_gray_image(b, "b")
    check_same_shape(a, b, ("a", "b"))
    return a, b


def sum_abs_diff(a, b) -> float:
    """Sum of absolute differences D = Σ |a − b| (the paper's eq. 2); 0 for equal images.

    Examples
    --------
    >>> sum_abs_diff([[0, 1], [2, 3]], [[1, 1], [2, 0]])
    4.0
    """
    a, b = _two_images(a, b)
    return float(np.abs(a - b).sum())


def normalized_correlation(a, b) -> float:
    """Normalised correlation C = σ_ab / (σ_a σ_b) (the paper's eq. 3), in [−1, 1].

    NaN when either image is constant (its correlation is undefined).

    Examples
    --------
    >>> a = np.arange(16.0).reshape(4, 4)
    >>> normalized_correlation(a, 2 * a + 1), normalized_correlation(a, -a)
    (1.0, -1.0)
    """
    a, b = _two_images(a, b)
    da, db = a - a.mean(), b - b.mean()
    denom = np.sqrt((da * da).sum() * (db * db).sum())
    if denom == 0:
        return float("nan")
    return float(np.clip((da * db).sum() / denom, -1.0, 1.0))
