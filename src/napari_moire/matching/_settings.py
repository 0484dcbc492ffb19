"""The options of :func:`~napari_moire.match`, checked once per image shape, and their defaults."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace

import numpy as np
from scipy import stats

from .._validate import (
    check_angle,
    check_fraction,
    check_int,
    check_positive,
)
from ..geometry import image_center

#: Scoring methods of :func:`~napari_moire.match`.
METHODS = ("pairs", "paper")

#: Default false-accept rate of the ``"pairs"`` decision: the largest p-value, under the
#: shifted-away null, of the best alignment that still counts as rings.
DEFAULT_FAR = 1e-6

#: Default least share of a noisy copy's exact ring pairs for a ``"pairs"`` match.
PAIRS_THRESHOLD = 0.5

#: Fewer dots of `a` than this cannot support a decision.
MIN_DOTS = 20

#: The decision counts exact partners: within this fraction of `tolerance`, beyond their
#: local chance (the exact-partner map blurred over `tolerance`).
EXACT_FRACTION = 0.5

#: The null alignments: shifts from max_shift + NULL_GAP to max_shift + NULL_GAP +
#: NULL_WIDTH px (Chebyshev), far enough that no partner of the searched ones counts.
NULL_GAP = 2
NULL_WIDTH = 2

#: Rotation steps move the image corners by at most this many pixels.
ROTATION_STEP_PX = 1.5

#: The score also compares the images at half size (2×2 means), where a dot stands for
#: coarser structure: weight of that coarse score against the full-size one's (chosen
#: on half of the ORL and AR identities, docs/matching.md).
COARSE_WEIGHT = 0.5

#: The coarse comparison searches this many times the shifts and rotations (in
#: full-size pixels and degrees): a change of pose moves a face by more than the
#: search that the decision needs.
COARSE_RANGE = 4

#: The ``"pairs"`` dots of a gray image are the strongest responses of the Laplacian
#: over the local brightness (a Weber contrast): the mean over LIGHTING_WINDOW px of the
#: enhanced image above its darkest level, plus LIGHTING_FLOOR of its range (which keeps
#: the darkest places from turning noise into dots). Light falling on a face multiplies
#: its gray levels, and the plain Laplacian's strongest responses crowd into the lit
#: side; over the local brightness each place's structure counts by its own contrast
#: (chosen on half of the ORL and AR identities, docs/matching.md).
LIGHTING_WINDOW = 9
LIGHTING_FLOOR = 0.01

#: Side of the mean filter before the Laplacian, per method: the paper's enhancement
#: stage ("averaging pixel distribution"), which keeps noise from becoming dots.
DEFAULT_AVERAGE = {"pairs": 3, "paper": 3}

#: Keyword options of :func:`~napari_moire.match` that :func:`~napari_moire.identify`,
#: :func:`~napari_moire.identify_many` and :func:`~napari_moire.noise_experiment` pass on.
MATCH_OPTIONS = ("method", "density", "average", "equalize", "conversion", "bits",
                 "tolerance", "max_shift", "max_rotation", "far", "min_significance",
                 "threshold", "window", "angle_step", "smoothing")


@dataclass(frozen=True)
class Settings:
    """Validated options of :func:`~napari_moire.match` for images of one shape.

    ``lighting``: (window, floor) of the contrast over the local brightness that the
    dots are made from (``"pairs"`` with the ``"highpass"`` conversion; None: the dots
    of :func:`~napari_moire.to_dots`). ``coarse``: the settings of the same comparison
    at half size, whose score counts
    with its ``weight`` in the score (None without one); ``null``: whether the
    shifted-away null is computed (not for the coarse score).
    """

    shape: tuple
    angle: float
    method: str
    density: float
    to_dots: dict
    tolerance: float
    max_shift: int
    rotations: tuple
    far: float
    threshold: float | None
    window: int
    angle_step: float
    smoothing: int
    lighting: tuple | None = None
    null: bool = True
    weight: float = 1.0
    coarse: Settings | None = None

    @property
    def center(self) -> np.ndarray:
        return image_center(self.shape)

    @property
    def reach(self) -> int:
        """Largest shift (px, each axis) whose score is computed: the search and, unless
        for the coarse score alone, the null."""
        return self.max_shift + (NULL_GAP + NULL_WIDTH if self.null else 0)

    @property
    def alignments(self) -> int:
        """Alignments searched: the multiplicity of the best one's p-value."""
        return (2 * self.max_shift + 1) ** 2 * len(self.rotations)


def settings(shape, angle=3.0, *, method="pairs", density=0.05, average=None, equalize=False,
             conversion="highpass", bits=None, tolerance=1.5, max_shift=2, max_rotation=1.0,
             far=DEFAULT_FAR, min_significance=None, threshold=None, window=16,
             angle_step=5.0, smoothing=20) -> Settings:
    """Check every option of :func:`~napari_moire.match` and return them as one record."""
    angle = check_angle(angle)
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    density = check_fraction(density, "density")
    average = DEFAULT_AVERAGE[method] if average is None else check_int(average, "average", 0)
    tolerance = check_positive(tolerance, "tolerance")
    if tolerance < 0.5:
        raise ValueError(
            f"tolerance must be at least 0.5 px (dot positions are whole pixels), got {tolerance}"
        )
    max_shift = check_int(max_shift, "max_shift", minimum=0)
    if 2 * (max_shift + NULL_GAP + NULL_WIDTH) + 1 > min(shape):
        raise ValueError(
            f"max_shift ({max_shift} px) is too large for a {shape[0]}x{shape[1]} image (the "
            f"null needs shifts up to max_shift + {NULL_GAP + NULL_WIDTH}); use a smaller shift"
        )
    max_rotation = check_positive(max_rotation, "max_rotation", allow_zero=True)
    if max_rotation > 10:
        raise ValueError(f"max_rotation must be at most 10 degrees, got {max_rotation}")
    far = _far(far, min_significance)
    if threshold is not None:
        threshold = check_positive(threshold, "threshold", allow_zero=True)
    window = check_int(window, "window", minimum=4)
    angle_step = check_positive(angle_step, "angle_step")
    smoothing = check_int(smoothing, "smoothing", minimum=1)
    to_dots = {"method": conversion, "average": average, "equalize": equalize}
    if bits is not None:
        to_dots["bits"] = bits
    lighting = ((LIGHTING_WINDOW, LIGHTING_FLOOR)
                if method == "pairs" and conversion == "highpass" else None)
    fine = Settings(tuple(shape[:2]), angle, method, density, to_dots, tolerance, max_shift,
                    rotation_steps(shape, max_rotation), far, threshold, window, angle_step,
                    smoothing, lighting)
    return replace(fine, coarse=coarse_settings(fine))


def coarse_settings(s: Settings) -> Settings | None:
    """Settings of the coarse score (images at half size), or None where there is none.

    Only ``"pairs"`` scores gray images at two sizes; the half-size comparison
    searches COARSE_RANGE times the shifts and rotations (as many rotations as the
    full-size search: the half-size image moves half as many pixels per degree), and
    computes no null (the decision rests on the full-size comparison). None when the
    half-size image cannot hold that search, or MIN_DOTS dots of a kind at the density.
    """
    shape = (s.shape[0] // 2, s.shape[1] // 2)
    max_shift = int(math.ceil(COARSE_RANGE * s.max_shift / 2))
    if (s.method != "pairs" or COARSE_WEIGHT == 0 or 2 * max_shift + 1 > min(shape)
            or s.density * shape[0] * shape[1] < MIN_DOTS):
        return None
    rotations = tuple(sorted({float(np.clip(COARSE_RANGE * v, -10.0, 10.0)) for v in s.rotations}))
    return replace(s, shape=shape, max_shift=max_shift, rotations=rotations, null=False,
                   weight=COARSE_WEIGHT)


def _far(far, min_significance) -> float:
    far = check_positive(far, "far")
    if not far < 1:
        raise ValueError(f"far (a false-accept rate) must lie in (0, 1), got {far}")
    if min_significance is not None:
        k = check_positive(min_significance, "min_significance", allow_zero=True)
        warnings.warn("min_significance is deprecated: choose the false-accept rate `far` "
                      f"instead (min_significance={k:g} is far={stats.norm.sf(k):.3g}; the "
                      "stricter of the two applies)", DeprecationWarning, stacklevel=4)
        far = min(far, float(stats.norm.sf(k)))
    return float(far)


def rotation_steps(shape, max_rotation: float) -> tuple:
    """Rotations to search: steps that move the image corners by at most ROTATION_STEP_PX."""
    if max_rotation == 0:
        return (0.0,)
    reach = float(np.hypot(*shape[:2])) / 2.0
    step = np.rad2deg(ROTATION_STEP_PX / max(reach, 1.0))
    n = int(math.ceil(max_rotation / step - 1e-9))
    return tuple(float(v) for v in np.linspace(-max_rotation, max_rotation, 2 * n + 1))
