"""Stage 4: disparity and depth from the ring centre of a rotated stereo pair."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ._validate import (
    as_dot_image,
    as_gray_image,
    as_point,
    check_angle,
    check_center_inside,
    check_fraction,
    check_int,
    check_options,
    check_positive,
    check_progress,
    check_real,
    check_sparse,
    check_unmasked,
    gray_values,
    image_extent,
    slice_by_slice,
)
from .dots import (
    BLOB_SCALES,
    BLOB_SIGMA,
    BLOB_SIGMA_COARSE,
    _blobs,
    _enhanced_gray,
    dot_positions,
    to_dots,
)
from .geometry import (
    _disparity,
    _field_matrix,
    _fixed_point,
    _fixed_points,
    disparity_from_fixed_point,
    image_center,
    rotation_matrix,
)
from .hough import (
    PEAK_ESTIMATORS,
    check_estimator,
    default_threshold,
    detect_and_refine,
    detection_params,
)
from .rings import (
    AMBIGUITY,
    MIN_EXCESS,
    SECOND_APART,
    SIGNIFICANCE,
    TOLERANCE_BETWEEN,
    OffsetVotes,
    RingEvidence,
    RotationFit,
    _evidences,
    fit_known_apart_each,
    fit_ring_center,
    fit_rotation_fields,
    kinds_apart,
    known_apart,
    offset_votes,
    ring_evidence,
    rival_peaks,
)
from .superimpose import Moire, dot_cells

__all__ = ["DisparityResult", "measure_disparity", "depth_from_disparity", "as_dots"]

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
        The ring centre (fixed point), ``(row, col)``, of `vector` (for gray views the
        disparity averaged over dot scales); NaN when not found.
    score : float
        Left–right dot pairs voting for the centre (the fixed-point accumulator at
        its peak); NaN with `guess`.
    support : int
        Left-image dots whose rotated right-image partner is where the fitted
        rotation puts it (on the dots of the scale that found the rings).
    chance : float
        Partners found by chance (the same rotation field moved a few pixels
        aside); see :class:`~napari_moire.rings.RingEvidence`.
    found : bool
        Whether rings were found and the answer is unambiguous.
    reason : str
        Why not, when ``found`` is False; else what the decision rested on (for gray
        views, ending with over how many dot scales the answer was averaged).
    angle : float
        The rotation used, degrees, counter-clockwise positive.
    rotation_center : ndarray (2,)
        The point the right image was rotated about, ``(row, col)``.
    regions : dict or None
        With ``labels``: label value → :class:`DisparityResult` of that region.
    significance : float
        ``(support − chance)`` in standard deviations of the chance count.
    confidence : float
        Fraction of the dots not paired by chance that the ring system explains,
        in [0, 1] (:attr:`~napari_moire.rings.RingEvidence.confidence`).
    second : float
        Excess of the strongest other disparity relative to the best one's (0: no
        rival; at :data:`~napari_moire.rings.AMBIGUITY` and above, not found).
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
    significance: float = 0.0
    confidence: float = 0.0
    second: float = 0.0
    estimator: str = "pairs"

    def to_records(self, camera=None) -> list[dict]:
        """Table rows: one per region with ``labels``, else one for the whole image.

        The one serializer of a measurement, shared by the CLI (JSON), the widgets'
        tables and their CSV export. Keys: ``region`` (label value, or ``"whole
        image"``), ``disparity`` (px), ``depth`` and ``unit`` (with a `camera`: any
        object with ``focal_px``, ``baseline``, ``doffs`` and ``unit``, e.g.
        :class:`~napari_moire.samples.CameraParameters`), ``found``, ``vertical``
        (px), ``center_row``, ``center_col`` (the ring centre), ``confidence``,
        ``significance``, ``support``, ``chance``, ``score``, ``estimator``,
        ``angle`` and ``reason``. Numbers are Python floats, NaN where not found.

        A scene of several regions has no single disparity: with regions, only
        theirs are given.

        Examples
        --------
        >>> from napari_moire import random_dots
        >>> scene = random_dots((128, 160), seed=2)
        >>> (row,) = measure_disparity(scene[:, 10:138], scene[:, 13:141]).to_records()
        >>> row["region"], round(row["disparity"], 1), row["found"], row["estimator"]
        ('whole image', 3.0, True, 'pairs')
        """
        entries = self.regions.items() if self.regions else [("whole image", self)]
        return [result._record(region, camera) for region, result in entries]

    def _record(self, region, camera) -> dict:
        row = {"region": region, "disparity": float(self.disparity)}
        if camera is not None:
            row["depth"] = float(depth_from_disparity(self.disparity, camera.focal_px,
                                                      camera.baseline, camera.doffs))
            row["unit"] = str(camera.unit)
        row.update({
            "found": bool(self.found), "vertical": float(self.vector[0]),
            "center_row": float(self.center[0]), "center_col": float(self.center[1]),
            "confidence": float(self.confidence), "significance": float(self.significance),
            "support": int(self.support), "chance": float(self.chance),
            "score": float(self.score), "estimator": self.estimator,
            "angle": float(self.angle), "reason": self.reason,
        })
        return row


#: Options of :func:`to_dots` that measure_disparity passes on.
TO_DOTS_OPTIONS = ("method", "average", "equalize", "bits")


@slice_by_slice("image", combine="stack", rgb=True)
def as_dots(image, name: str, density: float = 0.05, **to_dots_options) -> np.ndarray:
    """Bool images are dot images already; anything else goes through :func:`to_dots`.

    A stack ``(slices, rows, cols[, channels])`` gives a bool stack.
    """
    arr = np.asarray(check_unmasked(image, name))
    if arr.dtype == bool:
        return as_dot_image(arr, name)
    return to_dots(as_gray_image(arr, name), density=density, **to_dots_options)


def _points(image, name: str, density: float, to_dots_options: dict):
    """The dots of one view as ``(row, col)`` points, the view's shape, and the view as an
    array (None unless it gives "blobs" dots).

    A bool image is a dot image already; any other image gives its "blobs" dots at
    scale BLOB_SIGMA with sub-pixel positions (or those of the `to_dots` method asked
    for). The view is checked here, once per measurement: the blobs of other scales
    come from its gray values again (``gray_values``: a float64 view is read, not copied).
    """
    arr = np.asarray(check_unmasked(image, name))
    if arr.dtype == bool:
        dots = as_dot_image(arr, name)
        check_sparse(dots, name)
        return dot_cells(dots).astype(np.float64), dots.shape, None
    gray = as_gray_image(arr, name, copy=False)
    options = {"method": "blobs", **to_dots_options}
    if options["method"] != "blobs":
        return dot_positions(gray, density=density, **options), gray.shape, None
    return _blob_points(gray, density, to_dots_options, [BLOB_SIGMA])[0], gray.shape, arr


def _blob_points(gray, density: float, to_dots_options: dict, sigmas,
                 dark: bool = False) -> tuple:
    """The "blobs" dots at each of `sigmas` of the gray image of a view that :func:`_points`
    checked, made together (as :func:`~napari_moire.dots.blob_scales` makes them, without
    its checks); with `dark`, its dark blobs."""
    return _blobs(_enhanced_gray(gray, to_dots_options.get("average", 0),
                                 to_dots_options.get("equalize", False)), sigmas, density,
                  dark)


#: Largest image (pixels) measured at once: about 1 GiB of working memory (the gray
#: image, its blob response and the dots), which a laptop has to spare.
MAX_PIXELS = 4096 * 4096

#: Most disparity (px) searched by default, whatever the angle and size: the search
#: costs time with the square of the range. Pass ``max_disparity`` to reach further.
MAX_DEFAULT_DISPARITY = 64


def default_max_disparity(shape, angle: float) -> int:
    """Largest |δ| (px, each coordinate) searched by default: the disparities whose
    ring centre lies within the image or half its size beyond its edges, where the
    paper's accumulator would see it (|q* − c| = |δ| / (2 sin(θ/2)), docs/method.md §4),
    at most half the image and ``MAX_DEFAULT_DISPARITY``."""
    rows, cols = shape[:2]
    rho = np.hypot(rows, cols) / 2.0 + max(rows, cols) / 2.0
    reach = 2.0 * np.sin(np.deg2rad(abs(angle)) / 2.0) * rho
    return int(max(2, min(np.ceil(reach), max(rows, cols) // 2, MAX_DEFAULT_DISPARITY)))


def _not_found(reason, angle, center, evidence=None, score=np.nan, second=0.0):
    ev = evidence if evidence is not None else RingEvidence.none()
    nan2 = np.full(2, np.nan)
    return DisparityResult(disparity=np.nan, vector=nan2, center=nan2.copy(), score=score,
                           support=ev.support, chance=ev.chance, found=False, reason=reason,
                           angle=angle, rotation_center=center.copy(),
                           significance=ev.significance, confidence=ev.confidence,
                           second=second)


#: Partner radius (px) of the blend check: half of TOLERANCE_BETWEEN, so that two
#: solutions farther apart than TOLERANCE_BETWEEN do not share partners. One fit between
#: two solutions less than SECOND_APART apart (two surfaces 2 px apart, a period-2
#: texture), which the rival check does not see, pairs the dots of both within
#: TOLERANCE_BETWEEN but no more than chance within half of it, where the pairs of a
#: single shift, or of a slanted surface about its middle, stay
#: (benchmarks/study_adversarial.py).
BLEND_TOLERANCE = TOLERANCE_BETWEEN / 2


def _blended(pairing, best: RotationFit, angle, center) -> list:
    """The two solutions (disparity vectors) that `best` blends, or [] when it is one.

    Only an answer whose dots pair no more than chance within BLEND_TOLERANCE is
    suspect (noise that spreads the pairs of one solution can do that too); it is
    refitted within BLEND_TOLERANCE from 1 px to each side of it, and blends two
    solutions where two of those fits pass SIGNIFICANCE there at least TOLERANCE_BETWEEN
    apart.
    """
    if ring_evidence(pairing, best.center, best.matrix, tol=BLEND_TOLERANCE).excess > 0:
        return []
    sharp = replace(pairing, tolerance=BLEND_TOLERANCE)
    found = _disparity(best.center, angle, center)
    starts = found + np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]])
    solutions = [_disparity(fit.center, angle, center)
                 for fit in fit_rotation_fields(sharp, _fixed_points(starts, angle, center),
                                                best.matrix)
                 if fit.inliers and ring_evidence(sharp, fit.center, fit.matrix).significance
                 >= SIGNIFICANCE]
    for k, a in enumerate(solutions):
        for b in solutions[k + 1:]:
            if np.hypot(*(a - b)) >= TOLERANCE_BETWEEN:
                return [a, b]
    return []


#: How a refusal for a rival (:func:`_rival`, :data:`~napari_moire.rings.AMBIGUITY`)
#: begins.
RIVAL = "ambiguous: another disparity"


def _rival(pairing, left_points, votes: OffsetVotes, best: RotationFit, angle, center,
           whole_tile: bool = False) -> tuple:
    """How nearly a second solution explains the dots: the largest excess over chance,
    relative to `best`'s, of the fits that converge at least SECOND_APART px away, and
    that fit's disparity vector (None without one).

    They start from the other peaks of the votes, and from the best disparity plus
    each strong repeat of the left image within itself (a repeated texture makes an
    alias there even beyond the search range). The repeats are looked for up to twice
    the search range, and with `whole_tile` also up to half the dots' extent (the
    longest period that leaves two copies overlapping by half; no longer than that
    either way): the strongest repeats of the wider search are others than the near
    ones it also holds. A fit started on the halo that the dots' regular spacing leaves around the
    answer falls back onto it, or pairs no more than chance.
    """
    found = _disparity(best.center, angle, center)
    extent = min(np.ptp(left_points[:, 0]), np.ptp(left_points[:, 1]))
    reaches = [min(2 * votes.reach, int(extent // 2))] + [int(extent // 2)] * whole_tile
    repeats = [rival_peaks(offset_votes(left_points, left_points, max(votes.reach, reach),
                                        most=1000), (0.0, 0.0)) for reach in reaches]
    starts = np.concatenate([rival_peaks(votes, found), *(found + r for r in repeats)])
    centers, seen = [], set()
    for fit in fit_rotation_fields(pairing, _fixed_points(starts, angle, center), best.matrix):
        if not fit.inliers or fit.center.tobytes() in seen:  # starts that met: one answer
            continue
        seen.add(fit.center.tobytes())
        if np.hypot(*(_disparity(fit.center, angle, center) - found)) >= SECOND_APART:
            centers.append(fit.center)
    if not centers:
        return 0.0, None
    # The rivals' evidence in one compiled call.
    ratios = [evidence.excess / best.evidence.excess for evidence in _evidences(
        pairing, np.array(centers), best.matrix, pairing.tolerance)]
    strongest = int(np.argmax(ratios))
    return max(0.0, ratios[strongest]), _disparity(centers[strongest], angle, center)


#: Least significance (sd) with which the fine dots must pair at the coarse dots' answer
#: for it to stand: noise moves many fine dots, but at the true disparity those it leaves
#: still pair beyond chance, where an answer the coarse dots found in the outline of a
#: texture (two patches of one shape) leaves them at chance.
FINE_AGREEMENT = 2.0


#: The refusals of the fine dots after which :func:`measure_disparity` gives gray views
#: their second chances: no rings, and a rival. Under sensor noise the rival is mostly
#: one of an answer the noise weakened (its excess 0.68–0.77 of the answer's), which the
#: coarser dots, with far fewer chance pairs, find without one
#: (benchmarks/study_sensor_noise.py).
RETRIED = ("no rings", RIVAL)

#: The scales of the second chances, in turn: BLOB_SIGMA_COARSE first (its Laplacian of
#: Gaussian passes the least pixel noise), then the other scales of BLOB_SCALES from
#: fine to coarse; each scale's dots sit on other detail, and noise moves them apart.
SECOND_SCALES = (BLOB_SIGMA_COARSE,
                 *(s for s in BLOB_SCALES if s not in (BLOB_SIGMA, BLOB_SIGMA_COARSE)))


def _fine_dots_agree(left_points, right_points, coarse: DisparityResult, angle, center) -> bool:
    """Whether the fine dots pair beyond chance (FINE_AGREEMENT) under the coarse answer."""
    evidence = ring_evidence(known_apart(left_points, right_points, angle, center),
                             coarse.center, rotation_matrix(angle) - np.eye(2))
    return evidence.significance >= FINE_AGREEMENT


#: Farthest (px) a scale's fit may land from the answer to count in its average: one
#: farther measures another solution (another surface of the tile, a repetition), not
#: the same one better. On the real tiles of the development scenes the accepted fits lie
#: a median 0.08 px from the answer, 99 % within 0.37 px (benchmarks/study_scale_agreement.py).
SCALE_AGREEMENT = 0.5


def _refits(scale_points, start, matrix, angle: float, center) -> list:
    """For each scale's ``(left_points, right_points)``, the ring centre fitted from
    `start` (M = `matrix`) on its dots, with its evidence; None where the acceptance rule
    refuses it. All in one compiled call (:func:`~napari_moire.rings.fit_known_apart_each`).

    What :func:`measure_points` decides from a ``guess``, without what only its answer
    needs (the messages, the result).
    """
    enough = [k for k, (left, right) in enumerate(scale_points)
              if min(len(left), len(right)) >= MIN_EXCESS]
    fits = [None] * len(scale_points)
    for k, fit in zip(enough, fit_known_apart_each([scale_points[k] for k in enough], angle,
                                                   center, start, matrix), strict=True):
        fits[k] = fit if fit.evidence.accepted else None
    return fits


def across_scales(result: DisparityResult, scale_points, angle: float, center,
                  ping=None, own: bool = True) -> DisparityResult:
    """`result` with its disparity averaged over fits on the dots of other scales.

    The ring centre is fitted again from `result`'s answer on the left and right dots of
    each other scale (`scale_points`, pairs of ``(row, col)`` arrays, e.g. the blobs of
    the other scales of :data:`~napari_moire.dots.BLOB_SCALES`), without the search; the
    fits that the acceptance rule accepts and that land within :data:`SCALE_AGREEMENT` of
    the answer are averaged with `result`, each weighted by its dots paired beyond chance:
    the mean offset of all their pairs, as one fit of the pooled pairs would give it. A fit
    farther away measures another solution (another surface, a repetition) and is left
    out rather than blended into a number no scale measured. The decision, its evidence
    and the confidence stay `result`'s; only the number is refined.

    On real views, what moves a scale's answer is mostly shared by all of its pairs (the
    two views' photometric and sampling differences act alike on nearby dots), not each
    dot's localisation; the dots of another scale sit on other detail, so the average
    over scales removes part of it (docs/benchmarks.md, the real-tiles ablation).

    Parameters
    ----------
    result : DisparityResult
        A found answer, on the dots of one scale (one not found is returned as it is).
    scale_points : sequence of (left_points, right_points)
        The dots of the other scales.
    angle, center
        As for :func:`measure_points`.
    ping : callable, optional
        Called after the fits.
    own : bool, optional
        Whether `result`'s own answer counts in the average; False: the number is
        that of the fits on `scale_points` alone (`result`'s where none is accepted),
        for an answer found on other dots than those of `scale_points` (the bright
        and dark blobs of :func:`measure_disparity`'s last second chance).

    Returns
    -------
    DisparityResult
        The averaged ``disparity``, ``vector`` and ``center``; ``reason`` says over how
        many scales.
    """
    if not result.found:
        return result
    ping = _nothing if ping is None else ping
    angle, center = check_angle(angle), as_point(center, "center")
    start = _fixed_point(result.vector, angle, center)
    vectors, weights = ([result.vector], [result.support - result.chance]) if own else ([], [])
    fits = _refits(scale_points, start, _field_matrix(angle), angle, center)
    ping()
    for fit in fits:
        if fit is None:
            continue
        vector = _disparity(fit.center, angle, center)
        if np.hypot(*(vector - result.vector)) <= SCALE_AGREEMENT:
            vectors.append(vector)
            weights.append(fit.evidence.excess)
    if not vectors:
        return replace(result, reason=f"{result.reason}; no fit on the dots of the "
                                      f"{len(scale_points)} scales accepts it")
    weights = np.array(weights, dtype=np.float64)
    vector = (np.array(vectors) * weights[:, None]).sum(axis=0) / weights.sum()  # np.average
    return replace(result, disparity=float(vector[1]), vector=vector,
                   center=_fixed_point(vector, angle, center),
                   reason=f"{result.reason}; averaged over the dots of {len(vectors)} of "
                          f"{len(scale_points) + own} scales")


def _nothing() -> None:
    """The ping of a measurement nobody follows."""


@dataclass
class _Steps:
    """``progress(done, total)`` of :func:`measure_disparity`: `finished` after each of
    its `total` steps, `ping` (the same `done`) between the parts of a step."""

    progress: Callable[[int, int], object] | None
    total: int
    done: int = 0

    def ping(self) -> None:
        if self.progress is not None:
            self.progress(self.done, self.total)

    def finished(self) -> None:
        self.done += 1
        self.ping()


def measure_points(left_points, right_points, angle: float, center, max_disparity: int,
                   guess=None, ping=None, *, whole_tile: bool = False) -> DisparityResult:
    """Measure the disparity of two dot sets (``(row, col)``, sub-pixel allowed).

    The right dots are rotated by `angle` about `center`; every left–right pair of
    dots at most `max_disparity` apart votes for the fixed point that would explain
    it (:func:`~napari_moire.rings.offset_votes`); the fixed point is fitted on the
    pairs from the strongest vote (:func:`~napari_moire.rings.fit_ring_center`) and
    accepted by :meth:`~napari_moire.rings.RingEvidence.reason`, unless another
    disparity explains nearly as many dots (:data:`~napari_moire.rings.AMBIGUITY`),
    the answer blends two solutions less than ``SECOND_APART`` apart (:func:`_blended`)
    or it lies on the edge of the search range. The rival of a repeated texture is
    looked for at the repeats of the left dots up to twice `max_disparity`, and with
    `whole_tile` at every repeat the dots can show (:func:`_rival`; for the answers
    of :func:`measure_disparity`'s second chances, on dots that find no answer
    otherwise). ``ping()``, when given, is called between these steps (the votes,
    the fit, the rival check).
    """
    ping = _nothing if ping is None else ping
    angle, center = check_angle(angle), as_point(center, "center")
    left_points = np.asarray(left_points, dtype=np.float64).reshape(-1, 2)
    right_points = np.asarray(right_points, dtype=np.float64).reshape(-1, 2)
    for name, pts in (("left", left_points), ("right", right_points)):
        if len(pts) < MIN_EXCESS:
            return _not_found(f"no rings: the {name} image has {len(pts)} dots, at least "
                              f"{MIN_EXCESS:g} are needed", angle, center)
    pairing = known_apart(left_points, right_points, angle, center)
    score, second = np.nan, 0.0
    if guess is None:
        votes = offset_votes(left_points, right_points, max_disparity)
        ping()
        start, score = votes.best()
        if np.abs(start).max() >= max_disparity:
            fit = fit_ring_center(pairing, _fixed_point(start, angle, center), angle)
            return _not_found(
                f"no answer: the best disparity ({start[1]:+.0f}, vertical {start[0]:+.0f} px) "
                f"lies on the edge of the search range (±{max_disparity} px); a larger "
                "max_disparity or angle reaches further", angle, center, fit.evidence, score)
    else:
        start = as_point(guess, "guess")
    fit = fit_ring_center(pairing, _fixed_point(start, angle, center), angle, reach=np.inf)
    ping()
    ev = fit.evidence
    reason = ev.reason()
    if reason:
        return _not_found(reason, angle, center, ev, score)
    if guess is None:
        second, rival = _rival(pairing, left_points, votes, fit, angle, center, whole_tile)
    if second >= AMBIGUITY:
        found = _disparity(fit.center, angle, center)
        both = (f" ({rival[1]:+.1f}, vertical {rival[0]:+.1f} px, against {found[1]:+.1f}, "
                f"vertical {found[0]:+.1f} px)") if whole_tile else ""
        return _not_found(
            f"{RIVAL}{both} pairs {100 * second:.0f} % as many dots beyond chance "
            "(repeated texture, or a single edge); no single answer", angle, center, ev, score,
            second)
    blended = _blended(pairing, fit, angle, center)
    if blended:
        (ra, ca), (rb, cb) = blended
        return _not_found(
            f"ambiguous: a blend of two disparities less than {SECOND_APART:g} px apart "
            f"({ca:+.1f}, vertical {ra:+.1f} px and {cb:+.1f}, vertical {rb:+.1f} px: two "
            f"surfaces, or a fine repeated texture), each beyond chance within "
            f"{BLEND_TOLERANCE:g} px where the answer between them is not", angle, center, ev,
            score, second)
    vector = _disparity(fit.center, angle, center)
    return DisparityResult(
        disparity=float(vector[1]), vector=vector, center=fit.center.copy(), score=score,
        support=ev.support, chance=ev.chance, found=True,
        reason=(f"rings: {ev.support} of {ev.bases} dots paired, {ev.chance:.1f} by chance "
                f"({ev.significance:.0f} sd)"),
        angle=angle, rotation_center=center.copy(), significance=ev.significance,
        confidence=ev.confidence, second=second)


def measure_moire(moire: Moire, estimator: str, threshold: float) -> DisparityResult:
    """Disparity from the ring centre of a superimposed dot image alone (no dot origins).

    :func:`~napari_moire.find_ring_centers` on the `moire` image with its rotation
    known and `estimator` (``"moire"``, ``"subpixel-peak"`` or ``"paper"``); the
    peak estimators accept the rings when the peak has `threshold` lines, the
    ``"moire"`` fit by the one acceptance rule (:class:`~napari_moire.rings.RingEvidence`).
    """
    angle, center = moire.angle, moire.center
    params = detection_params(moire.shape, max_centers=1, threshold=threshold, angle=angle,
                              estimator=estimator)
    rings = detect_and_refine(moire.image, params)
    if not rings.found:
        result = _not_found(rings.reason, angle, center, score=float(rings.accumulator.max()))
        return replace(result, estimator=estimator)
    q = rings.centers[0]
    vector = disparity_from_fixed_point(q, angle, center)
    evidence = ("" if estimator in PEAK_ESTIMATORS else
                f", {rings.support[0]} dots paired, {rings.chance[0]:.1f} by chance "
                f"({rings.significance[0]:.0f} sd)")
    return DisparityResult(
        disparity=float(vector[1]), vector=vector, center=q.copy(), score=float(rings.scores[0]),
        support=int(rings.support[0]), chance=float(rings.chance[0]), found=True,
        reason=f"rings: {rings.scores[0]:.1f} lines cross at the centre{evidence}",
        angle=angle, rotation_center=np.asarray(center, dtype=np.float64).copy(),
        significance=float(rings.significance[0]), confidence=float(rings.confidence[0]),
        estimator=estimator)


@slice_by_slice("left", "right", combine="tuple", rgb=True, broadcast=("labels",))
def measure_disparity(
    left,
    right,
    angle: float = 5.0,
    labels=None,
    *,
    center=None,
    density: float = 0.05,
    max_disparity: int | None = None,
    guess=None,
    estimator: str = "pairs",
    threshold: float | None = None,
    progress=None,
    **to_dots_options,
) -> DisparityResult:
    """Measure the disparity of a stereo pair from its circular Moiré rings.

    The right image's dots are rotated by `angle` about `center` and superimposed
    on the left one's; the rings' centre q* is found and the disparity vector
    follows in closed form, δ = (I − A⁻¹)(q* − c) (docs/method.md §4), for any
    direction of δ.

    Parameters
    ----------
    left, right : array_like, 2-D, same shape
        Bool arrays are taken as dot images; any other real image (RGB too) is
        converted with :func:`to_dots` at `density`. Dots must cover at most half
        of each image. Two stacks ``(slices, rows, cols[, channels])`` of the same
        length are measured slice by slice: a tuple of results, one per slice, is
        returned.
    angle : float, optional
        Rotation in degrees, counter-clockwise positive (paper: 5); any angle with
        0 < |angle| < 90 works, since the two dot sets are known apart.
    labels : array_like of int, optional
        A label image (0 = background), e.g. a napari Labels layer: each region
        is measured on its own and reported in ``.regions``. With stacks, one 2-D
        label image for every slice, or a stack of them.
    center : (row, col), optional
        Rotation centre; default the image centre.
    density : float, optional
        Dot density for gray inputs.
    max_disparity : int, optional
        Largest |δ| searched, px in each coordinate; default the disparities whose
        ring centre lies within the image or half its size beyond its edges
        (:func:`default_max_disparity`: 14 px for a 128² pair at 5°, at most 64 px).
        An answer on the edge of that range is no answer.
    guess : (row, col), optional
        A disparity vector known to within about a pixel (e.g. from a coarse
        search): the ring centre is fitted from where that disparity puts it,
        without the search (``.score`` is NaN, and no ambiguity check is made);
        ``"pairs"`` only.
    estimator : {"pairs", "moire", "subpixel-peak", "paper"}, optional
        How the ring centre is estimated (``.estimator`` says which ran; see
        Notes): ``"pairs"`` (default) uses the dots known apart; the others see
        only the superimposed image, as :func:`find_ring_centers` does.
    threshold : float, optional
        For the Hough-based estimators: least number of local lines crossing at
        the centre; default the estimator's, as for :func:`find_ring_centers`
        (:data:`~napari_moire.hough.THRESHOLDS`: the paper's 25 for ``"paper"``
        and ``"subpixel-peak"``, where it is the decision; 5 for ``"moire"``,
        where it only gates candidates). Not used by ``"pairs"``.
    progress : callable, optional
        ``progress(done, total)`` after each step: the dots of the left image, of
        the right one, and the measurement of the whole image and of each region
        (``total`` = 3 + regions); within a ``"pairs"`` measurement also between its
        parts (the votes, the fit, the check for a rival; for gray views also while
        the dots of the other scales are made and after their fits), with the
        same ``done``.
        A callback that raises stops the call there (the exception propagates),
        e.g. to cancel it from a GUI. Stacks report per slice.
    **to_dots_options
        ``method``, ``average``, ``equalize``, ``bits`` for :func:`to_dots`.

    Returns
    -------
    DisparityResult
        ``.disparity`` (d = x_left − x_right, px; NaN with a ``.reason`` when no
        rings are found or the answer is ambiguous), ``.vector`` (row, col),
        ``.center``, ``.confidence``, and ``.regions`` when `labels` is given.

    Notes
    -----
    The ladder of estimators, from the paper's to the most informed; each gives a
    centre q*, and δ = (I − A⁻¹)(q* − c) follows the same way:

    - ``"paper"``: the paper's algorithm [1]_ on the superimposed image: per
      16×16 window the strongest line of a (ρ, θ) line Hough at 5°, its normal
      voted into an image-sized accumulator smoothed 20×20, q* the integer
      argmax, rings declared at 25 lines. Use it to reproduce the paper; its
      local lines are mostly chance alignments (docs/reproduction.md).
    - ``"subpixel-peak"``: the same accumulator, q* the centroid of its upper
      half near the peak; removes the grid quantisation only.
    - ``"moire"``: q* (θ given) fitted by least squares to the dot pairs that
      the rotation about it explains, the superimposed dots pairing among
      themselves. The right choice when only the Moiré image exists (a napari
      layer holding the superposition).
    - ``"pairs"``: below; the most accurate, when the two images are at hand.

    Because the dots of each image are known apart, every left dot p and right
    dot r at most `max_disparity` apart give one vote for the fixed point
    c + (I − A⁻¹)⁻¹(p − r) — the normal-vote accumulator of the paper with each
    vote exact. The centre is then fitted on all pairs that the rotation about it
    explains (:func:`~napari_moire.rings.fit_ring_center`); algebraically the fit is
    the mean offset p − r of those pairs, mapped to the fixed point. The answer
    is accepted by the one acceptance rule (:class:`~napari_moire.rings.RingEvidence`:
    5 sd and 10 dots beyond a chance level measured on the same dots) and refused
    as ambiguous when another disparity, or a repeat of the left image within
    itself, explains :data:`~napari_moire.rings.AMBIGUITY` as many dots.

    Gray views are measured on their σ = 1 px blob dots (:func:`dot_positions`);
    where these find no rings or a rival (with ``"pairs"`` and the ``"blobs"``
    method; :data:`RETRIED`), the measurement is made again on the blobs of each
    other scale of :data:`~napari_moire.dots.BLOB_SCALES` in turn
    (:data:`SECOND_SCALES`: σ = 2 px first, whose Laplacian of Gaussian passes an
    eighth of the pixel noise, then 1.19 to 1.68 px): sensor noise moves the fine
    blobs of a weakly textured view between the two images, not the coarse ones. An
    answer stands where the fine dots pair beyond chance under it
    (:data:`FINE_AGREEMENT`). Where none does, once more on the bright and the dark
    σ = 1 px blobs together, each paired only with its own kind
    (:func:`~napari_moire.rings.kinds_apart`), with their own σ = 2 px retry where
    they find no rings. The same acceptance rule and checks decide every time, but
    the rival of a second chance is looked for at every repeat the tile shows (up to
    half its extent, ``measure_points(whole_tile=True)``): their fewer dots on a
    sparse periodic texture moved beyond the search range otherwise answer an alias.
    ``.reason`` says which dots gave the answer; a refusal gives the σ = 1 px dots'
    reason and evidence, except that where these find no rings and a second chance
    meets a rival, the tile is refused as ambiguous by that rival, named with the
    answer it rivals (benchmarks/study_sensor_noise.py; on real stereo tiles with 2
    gray levels of noise the second chances answer about one tile in six, and leave
    one in twenty unanswered; docs/benchmarks.md). Once found, the answer of gray views is
    fitted again, from where it is, on the blobs of each scale of
    :data:`~napari_moire.dots.BLOB_SCALES` (σ = 1 to 2 px in quarter octaves), and the
    accepted fits within :data:`SCALE_AGREEMENT` of the answer are averaged, weighted by
    their dots beyond chance (``across_scales``; for an answer of the bright and dark
    dots, the bright fits alone):
    what the two views' differences put into all pairs of one scale alike is partly
    independent from scale to scale. The decision and its evidence stay those of the
    scale that found the rings.

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
           KOMMIT 2002, §3.1–3.2.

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
    density = check_fraction(density, "density")
    check_options(to_dots_options, TO_DOTS_OPTIONS, "measure_disparity (passed to to_dots)")
    check_progress(progress)
    extent = image_extent(left)
    if extent is not None and extent[0] * extent[1] > MAX_PIXELS:  # refuse before any work
        raise ValueError(
            f"measure_disparity takes images of up to {MAX_PIXELS / 1e6:.1f} Mpx at once, this "
            f"one is {extent[0]}x{extent[1]} ({extent[0] * extent[1] / 1e6:.1f} Mpx); crop the "
            "region of interest or downsample the pair (disparity_map works block by block)")
    labels = None if labels is None else np.asarray(labels)
    values = _label_values(labels, extent)  # also refused before any work
    steps = _Steps(progress, 3 + len(values))
    left_points, shape, left_view = _points(left, "left", density, to_dots_options)
    steps.finished()
    right_points, right_shape, right_view = _points(right, "right", density, to_dots_options)
    steps.finished()
    if shape != right_shape:
        raise ValueError(f"left {shape} and right {right_shape} must have the same shape")
    c = image_center(shape) if center is None else check_center_inside(center, shape)
    if max_disparity is None:
        max_disparity = default_max_disparity(shape, angle)
    max_disparity = check_int(max_disparity, "max_disparity", minimum=1)
    if max_disparity > max(shape):
        raise ValueError(f"max_disparity ({max_disparity} px) must not exceed the image size "
                         f"({shape[0]}x{shape[1]})")
    if guess is not None:
        guess = as_point(guess, "guess")
    estimator = check_estimator(estimator)
    if estimator == "pairs" and (threshold is not None):
        raise ValueError("threshold applies to the Hough-based estimators ('moire', "
                         "'subpixel-peak', 'paper'), not to 'pairs'")
    if guess is not None and estimator != "pairs":
        raise ValueError(f"guess works with estimator='pairs' only, got {estimator!r}")
    if threshold is None and estimator != "pairs":
        threshold = default_threshold(estimator)

    # Gray views measured with "blobs" dots get second chances on other dots, and their
    # answer averaged over the blobs of BLOB_SCALES; each scale's dots (bright, or dark:
    # the key's second entry) are made once, when a measurement first needs them, those
    # of the scales needed at once together.
    gray_blobs = estimator == "pairs" and left_view is not None and right_view is not None
    scales = {(BLOB_SIGMA, False): (left_points, right_points)}

    def points_at(sigmas, dark=False):
        missing = [s for s in sigmas if (s, dark) not in scales]
        if missing:
            views = []
            for view in (left_view, right_view):
                steps.ping()
                views.append(_blob_points(gray_values(view, copy=False), density,
                                          to_dots_options, missing, dark))
            scales.update(zip([(s, dark) for s in missing], zip(*views, strict=True),
                              strict=True))
        return [scales[s, dark] for s in sigmas]

    def coarser(fine: DisparityResult, fine_points, retries, rivals: list) -> tuple:
        """The first of the dots `retries` (``(sigma, (left, right))``) whose answer
        the `fine_points` agree with (:func:`_fine_dots_agree`), and its σ; `fine`
        and None where none is. A retry refused for a rival (over the whole tile) is
        appended to `rivals`."""
        for sigma, (coarse_left, coarse_right) in retries:
            retry = measure_points(coarse_left, coarse_right, angle, c, max_disparity, guess,
                                   steps.ping, whole_tile=True)
            retry = replace(retry, reason=f"{retry.reason}, on the coarse dots (σ = "
                                          f"{sigma:.3g} px; the fine ones: {fine.reason})")
            if retry.found and _fine_dots_agree(*fine_points, retry, angle, c):
                return retry, sigma
            if retry.reason.startswith(RIVAL):
                rivals.append(retry)
        return fine, None

    def measure(mask=None):
        def inside(points):
            if mask is None:
                return points
            cells = np.rint(points).astype(np.int64)
            return points[mask[cells[:, 0], cells[:, 1]]]

        lp, rp = inside(left_points), inside(right_points)
        if estimator != "pairs":
            result = measure_moire(Moire.from_points(lp, rp, shape, angle, c), estimator,
                                   threshold)
        else:
            result = measure_points(lp, rp, angle, c, max_disparity, guess, steps.ping)
        found_at = BLOB_SIGMA
        if gray_blobs and result.reason.startswith(RETRIED):
            # Second chances: the bright blobs of each other scale in turn, then the bright
            # and the dark blobs together, each kind paired only with its own.
            retries = zip(SECOND_SCALES, [tuple(map(inside, pair))
                                          for pair in points_at(SECOND_SCALES)], strict=True)
            rivals = []
            result, found_at = coarser(result, (lp, rp), retries, rivals)
            if found_at is None:  # averaged over the scales' bright dots where found
                result = both_kinds(result, inside, rivals)
                if not result.found and not result.reason.startswith(RIVAL) and rivals:
                    result = rivals[0]  # no rings on the fine dots, a rival on others
                steps.finished()
                return result
        if gray_blobs and result.found:
            others = [tuple(map(inside, pair))
                      for pair in points_at([s for s in BLOB_SCALES if s != found_at])]
            result = across_scales(result, others, angle, c, steps.ping)
        steps.finished()
        return result

    def both_kinds(fine: DisparityResult, inside, rivals: list) -> DisparityResult:
        """The last second chance: the bright and the dark blobs of BLOB_SIGMA paired each
        with its own kind (:func:`~napari_moire.rings.kinds_apart`; twice the independent
        evidence where noise weakens each), with their own coarse retry on those of
        BLOB_SIGMA_COARSE where they find no rings; an answer's number fitted again on the
        bright blobs of every scale of BLOB_SCALES; `fine` where there is none (its
        reason: the evidence of the dots every measurement rests on), a refusal for a
        rival appended to `rivals`."""
        # The fits start from `guess` where given: the kinds apart beyond it too.
        reach = max_disparity if guess is None else max(max_disparity,
                                                        int(np.ceil(np.abs(guess).max())))

        def typed(sigma):
            ((bl, br),), ((dl, dr),) = points_at([sigma]), points_at([sigma], dark=True)
            return kinds_apart([(inside(bl), inside(br)), (inside(dl), inside(dr))], reach)

        points = typed(BLOB_SIGMA)
        answer = measure_points(*points, angle, c, max_disparity, guess, steps.ping,
                                whole_tile=True)
        kinds_rivals = []
        if answer.reason.startswith("no rings"):
            answer = coarser(answer, points, [(BLOB_SIGMA_COARSE, typed(BLOB_SIGMA_COARSE))],
                             kinds_rivals)[0]
        elif answer.reason.startswith(RIVAL):
            kinds_rivals.append(answer)
        rivals.extend(replace(r, reason=f"{r.reason}, on the bright and dark dots (the bright "
                                        f"ones: {fine.reason})") for r in kinds_rivals)
        if not answer.found:
            return fine
        answer = replace(answer, reason=f"{answer.reason}, on the bright and dark dots (the "
                                        f"bright ones: {fine.reason})")
        bright = [tuple(map(inside, pair)) for pair in points_at(BLOB_SCALES)]
        return across_scales(answer, bright, angle, c, steps.ping, own=False)

    result = measure()
    if labels is None:
        return result
    regions = {v: measure(labels == v) for v in values}
    return replace(result, regions=regions)


def _label_values(labels: np.ndarray | None, shape) -> list[int]:
    """The region values (non-zero labels) of a label image of the images' `shape`
    (none without `labels`); `shape` None when the images' own checks will refuse them."""
    if labels is None or shape is None:
        return []
    if labels.shape != shape:
        raise ValueError(f"labels {labels.shape} must have the shape of the images {shape}")
    if not (np.issubdtype(labels.dtype, np.integer) or labels.dtype == bool):
        raise TypeError(f"labels must be an integer label image, got dtype {labels.dtype}")
    return [int(v) for v in np.unique(labels) if v != 0]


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
