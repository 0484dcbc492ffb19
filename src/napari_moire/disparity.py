"""Stage 4: disparity and depth from the ring centre of a rotated stereo pair."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ._validate import (
    as_dot_image,
    as_gray_image,
    as_point,
    check_angle,
    check_fraction,
    check_options,
    check_positive,
    check_real,
    check_same_shape,
    check_sparse,
    slice_by_slice,
)
from .dots import to_dots
from .geometry import disparity_from_fixed_point, fixed_point_from_disparity, image_center
from .hough import (
    PEAK_ESTIMATORS,
    RingCenters,
    check_estimator,
    detect_and_refine,
    detection_params,
    fit_ring_center,
    known_apart,
)
from .superimpose import rotate_dots

__all__ = ["DisparityResult", "measure_disparity", "depth_from_disparity", "as_dots"]

#: A ring centre counts only when this many standard deviations more dots than
#: chance are paired by the fitted rotation (Poisson noise on the chance count).
RING_SIGNIFICANCE = 5.0


@dataclass(frozen=True)
class DisparityResult:
    """Disparity measured from the ring centre of a rotated stereo pair.

    Attributes
    ----------
    disparity : float
        d = x_left − x_right in pixels (positive for a scene in front of the
        cameras); NaN when no rings were found.
    vector : ndarray (2,)
        The disparity vector δ as ``(row, col)`` (``right(p) = left(p + δ)``);
        its row component is the vertical disparity. NaN when not found.
    center : ndarray (2,)
        The ring centre (fixed point), ``(row, col)``; NaN when not found.
    score : float
        Local lines crossing at the centre (accumulator count); NaN with `guess`.
    support : int
        Left-image dots whose rotated right-image partner is where the fitted
        rotation puts it.
    chance : float
        Partners found by chance (predictions moved 4.5 px aside); the rings are
        accepted when ``support`` exceeds it by ``RING_SIGNIFICANCE`` standard
        deviations.
    found : bool
        Whether rings were found.
    reason : str
        Why not, when ``found`` is False.
    angle : float
        The rotation used, degrees, counter-clockwise positive.
    rotation_center : ndarray (2,)
        The point the right image was rotated about, ``(row, col)``.
    regions : dict or None
        With ``labels``: label value → :class:`DisparityResult` of that region.
    rings : RingCenters
        The full detection (accumulator, local lines), for display.
    estimator : str
        The centre estimator that ran (see :func:`measure_disparity`).
    """

    disparity: float
    vector: np.ndarray
    center: np.ndarray
    score: float
    support: int
    chance: float
    found: bool
    reason: str
    angle: float
    rotation_center: np.ndarray
    regions: dict | None = None
    rings: RingCenters | None = field(default=None, repr=False)
    estimator: str = "pairs"


#: Options of :func:`to_dots` that measure_disparity passes on.
TO_DOTS_OPTIONS = ("method", "average", "equalize", "bits")


@slice_by_slice("image", combine="stack", rgb=True)
def as_dots(image, name: str, density: float = 0.05, **to_dots_options) -> np.ndarray:
    """Bool images are dot images already; anything else goes through :func:`to_dots`.

    A stack ``(slices, rows, cols[, channels])`` gives a bool stack.
    """
    arr = np.asarray(image)
    if arr.dtype == bool:
        return as_dot_image(arr, name)
    return to_dots(as_gray_image(arr, name), density=density, **to_dots_options)


def _significant(support: int, chance: float) -> bool:
    return support > chance + RING_SIGNIFICANCE * np.sqrt(max(chance, 1.0))


def _central_box(shape, center, params, angle):
    """Rows/cols around `center` holding every ring a disparity under the pair-search
    reach can make (its centre within reach / (2 sin(θ/2)), its rings as far again),
    or None when that box is not much smaller than the image."""
    reach = 2.0 * params.max_displacement / (2.0 * np.sin(np.deg2rad(abs(angle)) / 2.0))
    half = int(np.ceil(reach)) + params.window
    if 2 * half >= 0.75 * min(shape):
        return None
    r0, c0 = (max(0, int(round(v)) - half) for v in center)
    return r0, min(shape[0], r0 + 2 * half), c0, min(shape[1], c0 + 2 * half)


def _detect(moire, left_points, rotated_points, angle, center, detect) -> RingCenters:
    """Ring centres of the Moiré image, the final fit pairing left with rotated dots.

    Large images are searched first in the box around `center` where the rings of
    small disparities lie (the fit still uses every dot); the whole image only
    when no significant rings are found there.
    """
    params = detection_params(moire.shape, max_centers=1, angle=angle, **detect)
    box = _central_box(moire.shape, center, params, angle)
    if box is not None:
        r0, r1, c0, c1 = box
        offset = np.array([r0, c0], dtype=np.float64)
        crop = moire[r0:r1, c0:c1]
        crop_params = replace(detection_params(crop.shape, max_centers=1, angle=angle, **detect),
                              max_displacement=params.max_displacement)
        rings = detect_and_refine(crop, crop_params,
                                  known_apart(left_points - offset, rotated_points - offset))
        if rings.found and _significant(int(rings.support[0]), float(rings.chance[0])):
            lines = replace(rings.lines, positions=rings.lines.positions + offset)
            origin = tuple(np.asarray(rings.accumulator_origin) + offset)
            return replace(rings, centers=rings.centers + offset, accumulator_origin=origin,
                           lines=lines)
    return detect_and_refine(moire, params, known_apart(left_points, rotated_points))


def _measure_dots(left, right, angle, center, detect, guess=None) -> DisparityResult:
    rotated = rotate_dots(right, angle, center)
    # The two dot sets are known apart here: the final fit pairs left dots with
    # rotated right dots only, which removes chance pairings within each image.
    left_points, rotated_points = np.argwhere(left), np.argwhere(rotated)
    nan2 = np.full(2, np.nan)
    rings = None
    if guess is None:
        rings = _detect(left | rotated, left_points, rotated_points, angle, center, detect)
        if not rings.found:
            return DisparityResult(np.nan, nan2, nan2.copy(), float(rings.accumulator.max()), 0,
                                   0.0, False, rings.reason, angle, center.copy(), None, rings)
        q, support, chance = rings.centers[0], int(rings.support[0]), float(rings.chance[0])
        score = float(rings.scores[0])
    else:
        start = fixed_point_from_disparity(guess, angle, center)
        q, support, chance = fit_ring_center(known_apart(left_points, rotated_points), start,
                                             angle, detect["max_displacement"] or 12.0)
        score = np.nan
    if not _significant(support, chance):
        reason = (f"no rings: the best centre pairs {support} dots, not significantly more "
                  f"than the {chance:.0f} expected by chance")
        return DisparityResult(np.nan, nan2, nan2.copy(), score, support, chance, False, reason,
                               angle, center.copy(), None, rings)
    vector = disparity_from_fixed_point(q, angle, center)
    return DisparityResult(float(vector[1]), vector, q.copy(), score, support, chance, True, "",
                           angle, center.copy(), None, rings)


def _measure_moire(left, right, angle, center, detect, estimator) -> DisparityResult:
    """Disparity from the ring centre of the superimposed image alone (no dot origins)."""
    moire = left | rotate_dots(right, angle, center)
    params = detection_params(moire.shape, max_centers=1, angle=angle, estimator=estimator,
                              **detect)
    rings = detect_and_refine(moire, params)
    nan2 = np.full(2, np.nan)
    if not rings.found:
        return DisparityResult(np.nan, nan2, nan2.copy(), float(rings.accumulator.max()), 0, 0.0,
                               False, rings.reason, angle, center.copy(), None, rings, estimator)
    q, score = rings.centers[0], float(rings.scores[0])
    support, chance = int(rings.support[0]), float(rings.chance[0])
    if estimator == "moire" and not _significant(support, chance):
        reason = (f"no rings: the best centre pairs {support} dots, not significantly more "
                  f"than the {chance:.0f} expected by chance")
        return DisparityResult(np.nan, nan2, nan2.copy(), score, support, chance, False, reason,
                               angle, center.copy(), None, rings, estimator)
    vector = disparity_from_fixed_point(q, angle, center)
    return DisparityResult(float(vector[1]), vector, q.copy(), score, support, chance, True, "",
                           angle, center.copy(), None, rings, estimator)


@slice_by_slice("left", "right", combine="tuple", rgb=True, broadcast=("labels",))
def measure_disparity(
    left,
    right,
    angle: float = 5.0,
    labels=None,
    *,
    center=None,
    density: float = 0.05,
    threshold: float | None = None,
    window: int = 16,
    angle_step: float = 5.0,
    smoothing: int = 20,
    max_displacement: float | None = None,
    guess=None,
    estimator: str = "pairs",
    **to_dots_options,
) -> DisparityResult:
    """Measure the disparity of a stereo pair from its circular Moiré rings.

    The right image is rotated by `angle` about `center` and superimposed on the
    left one; the rings' centre q* is found (:func:`find_ring_centers` with the
    rotation known), and the disparity vector follows in closed form,
    δ = (I − A⁻¹)(q* − c) (METHOD.md §3), for any direction of δ.

    Parameters
    ----------
    left, right : array_like, 2-D, same shape
        Bool arrays are taken as dot images; any other real image (RGB too) is
        converted with :func:`to_dots` at `density`. Dots must cover at most half
        of each image. Two stacks ``(slices, rows, cols[, channels])`` of the same
        length are measured slice by slice: a tuple of results, one per slice, is
        returned.
    angle : float, optional
        Rotation in degrees, counter-clockwise positive (paper: 5). Larger angles
        reach larger disparities: the centre lies |δ| / (2 sin(θ/2)) from `center`.
    labels : array_like of int, optional
        A label image (0 = background), e.g. a napari Labels layer: each region
        is measured on its own and reported in ``.regions``. With stacks, one 2-D
        label image for every slice, or a stack of them.
    center : (row, col), optional
        Rotation centre; default the image centre.
    density : float, optional
        Dot density for gray inputs.
    threshold : float, optional
        Least number of local lines crossing at a candidate centre. For
        ``"pairs"`` and ``"moire"`` it only gates candidates (default 5, lower
        than the paper's 25): the rings are then confirmed by the dots
        themselves, the fitted rotation pairing ``RING_SIGNIFICANCE`` (5)
        standard deviations more dots than chance. For ``"paper"`` and
        ``"subpixel-peak"`` it is the paper's decision (default 25).
    window, angle_step, smoothing, max_displacement : optional
        Passed to :func:`find_ring_centers`.
    guess : (row, col), optional
        A disparity vector known to within about a pixel (e.g. from a coarse
        search): the ring centre is then fitted from where that disparity puts
        it, without the Hough search (``.score`` is NaN); ``"pairs"`` only.
    estimator : {"pairs", "moire", "subpixel-peak", "paper"}, optional
        How the ring centre is estimated (``.estimator`` says which ran):
        ``"pairs"`` (default) fits the rotation field on pairs of a left dot and
        a rotated right dot, the dot origins being known here; ``"moire"`` fits
        it on the superimposed image alone, as :func:`find_ring_centers` does;
        ``"paper"`` is the line-Hough accumulator's peak (the paper's method),
        ``"subpixel-peak"`` its centroid. See Notes.
    **to_dots_options
        ``method``, ``average``, ``equalize``, ``bits`` for :func:`to_dots`.

    Returns
    -------
    DisparityResult
        ``.disparity`` (d = x_left − x_right, px; NaN with a ``.reason`` when no
        rings are found), ``.vector`` (row, col), ``.center``, ``.score``, and
        ``.regions`` when `labels` is given.

    Notes
    -----
    Every estimator gives a centre q*; the disparity follows from it the same
    way. They differ in what they know and compute:

    - ``"paper"``: the integer argmax of the box-smoothed count of local-line
      normals [1]_. Its error is that of the peak (the local lines of a line
      Hough of two dozen dots are often chance alignments) times 2 tan(θ/2).
      Use it to reproduce the paper.
    - ``"subpixel-peak"``: the centroid of the same accumulator's upper half
      near the peak; it removes the grid quantisation only.
    - ``"moire"``: the rotation field p ↦ p + M(p − q*) fitted by least squares
      on the pairs it explains among the superimposed dots (each dot may be the
      rotated one). The right choice when only the Moiré image exists.
    - ``"pairs"``: the same fit with each left dot paired only with a rotated
      right dot. With M known it is q* = mean(p − M⁻¹ o) over the pairs of offset
      o, i.e. the mean displacement of the matched dots: the most accurate.

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §2.1 and §3.2.

    Examples
    --------
    >>> from napari_moire import random_dots
    >>> scene = random_dots((128, 160), seed=2)
    >>> left, right = scene[:, 10:138], scene[:, 13:141]  # right[:, x] == left[:, x + 3]
    >>> result = measure_disparity(left, right, angle=5.0)
    >>> round(result.disparity, 1)
    3.0
    """
    angle = check_angle(angle)
    estimator = check_estimator(estimator)
    if guess is not None and estimator != "pairs":
        raise ValueError(f"guess works with estimator='pairs' only, got {estimator!r}")
    if threshold is None:
        threshold = 25.0 if estimator in PEAK_ESTIMATORS else 5.0
    density = check_fraction(density, "density")
    check_options(to_dots_options, TO_DOTS_OPTIONS, "measure_disparity (passed to to_dots)")
    left_dots = as_dots(left, "left", density, **to_dots_options)
    right_dots = as_dots(right, "right", density, **to_dots_options)
    check_same_shape(left_dots, right_dots, ("left", "right"))
    check_sparse(left_dots, "left (as dots)")
    check_sparse(right_dots, "right (as dots)")
    c = image_center(left_dots.shape) if center is None else as_point(center, "center")
    detect = dict(window=window, angle_step=angle_step, smoothing=smoothing,
                  threshold=threshold, max_displacement=max_displacement)
    if guess is not None:
        guess = as_point(guess, "guess")

    def measure(left_part, right_part):
        if estimator == "pairs":
            return _measure_dots(left_part, right_part, angle, c, detect, guess)
        return _measure_moire(left_part, right_part, angle, c, detect, estimator)

    result = measure(left_dots, right_dots)
    if labels is None:
        return result
    labels = np.asarray(labels)
    if labels.shape != left_dots.shape:
        raise ValueError(
            f"labels {labels.shape} must have the shape of the images {left_dots.shape}"
        )
    if not (np.issubdtype(labels.dtype, np.integer) or labels.dtype == bool):
        raise TypeError(f"labels must be an integer label image, got dtype {labels.dtype}")
    regions = {}
    for value in np.unique(labels):
        if value == 0:
            continue
        mask = labels == value
        regions[int(value)] = measure(left_dots & mask, right_dots & mask)
    return DisparityResult(**{**result.__dict__, "regions": regions})


def depth_from_disparity(disparity, focal_px: float, baseline: float, doffs: float = 0.0):
    """Depth Z = f·B / (d + doffs) from disparity.

    Parameters
    ----------
    disparity : float or array_like
        Disparity d = x_left − x_right in pixels (NaN allowed: no depth there).
    focal_px : float
        Focal length in pixels, > 0.
    baseline : float
        Distance between the camera centres, > 0; the depth comes out in its unit.
    doffs : float, optional
        Difference of the principal points' x coordinates (Middlebury ``doffs``), px.

    Returns
    -------
    float or ndarray
        Depth in the unit of `baseline`; NaN where d + doffs <= 0 (at or beyond
        infinity) or where `disparity` is NaN.

    Examples
    --------
    >>> depth_from_disparity(10.0, focal_px=1000.0, baseline=100.0)
    10000.0
    >>> depth_from_disparity([0.0, 50.0], 994.978, 193.001, doffs=31.086).round(1)
    array([6177.4, 2368.2])
    """
    focal_px = check_positive(focal_px, "focal_px")
    baseline = check_positive(baseline, "baseline")
    doffs = check_real(doffs, "doffs")
    d = np.asarray(disparity)
    if d.dtype == object or not (np.issubdtype(d.dtype, np.number) or d.dtype == bool):
        raise TypeError(f"disparity must be numeric, got dtype {d.dtype}")
    if np.issubdtype(d.dtype, np.complexfloating):
        raise TypeError("disparity must be real, got a complex array")
    total = d.astype(np.float64) + doffs
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(total > 0, focal_px * baseline / np.where(total > 0, total, 1.0), np.nan)
    return float(depth) if depth.ndim == 0 else depth
