"""Match two images from the ring pairs of their Moiré pattern (the paper's §3), with a decision
whose false-accept rate is chosen.

Dots of image `a` and dots of image `b` rotated by θ (3°) about the image centre c are
superimposed. When the images are the same, every dot q of `a` has its partner — the
same dot of `b` after the rotation — at c + R_θ(q − c), and the eye sees rings
centred on c. When they differ, there are no rings.

``method="pairs"`` (default) counts the ring pairs. Each dot of `a` looks for its
partner where the ring system puts it, among the rotated dots of `b` of its kind
(bright or dark blobs of the 3×3 Laplacian over the local brightness, a Weber
contrast that an uneven light does not move); a partner d px away weighs
1 / (1 + (d/tolerance)²) (1.5 px; a robust kernel, see docs/matching.md). The mean
weight beyond its image-wide chance,
(paired − chance) / (1 − chance), is the *score* that ranks a gallery: 0 at chance, 1 for
an image with itself. For gray images the score is the mean of that at full size and,
with half its weight, at half size (2×2 means, their own dots, best over four times
the shifts and rotations): another photo of the same face moves its fine dots by more
than the tolerance and than the search, its coarse structure less (chosen on half of
the ORL and AR identities, see docs/matching.md).

The decision asks for *exact* partners (tolerance/2) beyond their *local* chance —
what a dot would get from `b`'s dots where they are but not exactly there, the
exact-partner map blurred over `tolerance`. The mean of weight minus local chance over
the dots of `a` is the *excess*: 0 at chance wherever the dots of both images crowd.
The best excess over small shifts and rotations is compared with

- the **null**: the excess at shifted-away alignments (2–4 px beyond the search),
  where no ring pair survives but the dots stay where they are. Its p-value, corrected
  for the number of alignments searched, must be at most the chosen false-accept rate
  `far`: rings beyond chance;
- a **noisy copy**: the excess that the cleaner image reaches against itself with the
  noisier one's extra noise (Immerkær's estimate). The *share*, excess / expected, is
  ≈ 1 for the same image under noise and small for similar but different images
  (two faces share where their dots are, not the dots themselves); it must be at least
  `threshold` (0.5): the rings are as strong as a copy's.

``method="paper"`` is the paper's rule: the two-stage Hough transform of the superimposed
image (16×16 windows, 5°, 20×20 smoothing) and a match when the accumulator's maximum is
at the centre and counts at least 25 lines per 64 windows that hold dots.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .._validate import as_gray_image, check_same_shape
from ..superimpose import superimpose
from ._pairs import Features, PairScores, features, pair_scores, probe, reference
from ._paper import PaperCount, decide_paper, paper_count
from ._settings import MIN_DOTS, PAIRS_THRESHOLD, Settings, settings

__all__ = ["MatchResult", "match"]


@dataclass(frozen=True, kw_only=True, eq=False)
class MatchResult:
    """The Moiré similarity of two images and the decision it supports.

    Attributes
    ----------
    found : bool
        The decision: the images match (also as ``is_match``).
    reason : str
        Why they do not match; ``""`` when they do.
    confidence : float
        1 − `p_value`: how surely the rings are beyond chance.
    score : float
        The similarity that ranks a gallery. ``"pairs"``: (paired − chance) /
        (1 − chance) at the best alignment, the share of a perfect ring system found
        beyond the image-wide chance (a partner d px away weighs
        1 / (1 + (d/`tolerance`)²)): 0 at chance, 1 for an image with itself. For gray
        images it is the weighed mean of that at full and at half size (there over
        four times the search), see the module docstring. NaN with fewer than 20 dots.
        ``"paper"``: the lines counted at the centre.
    share : float
        ``"pairs"``: `excess` / `expected`, ≈ 1 for the same image under noise, ≈ 0 at
        chance (NaN without enough dots): the statistic of the decision.
    threshold : float
        The least `share` (``"pairs"``) or count of lines (``"paper"``) for a match.
    p_value : float
        Chance of an excess this large at the best of the searched alignments if no
        ring pair were there (the shifted-away null; Bonferroni over the alignments).
    far : float
        The false-accept rate chosen: ``"pairs"`` needs ``p_value <= far``.
    significance : float
        Best excess above the null's mean, in the null's standard deviations.
    excess : float
        Mean over the dots of `a` of their partner weight minus its local chance, at
        the best alignment.
    expected : float
        The excess a copy of the cleaner image with the pair's extra noise reaches.
    noise : ndarray (2,)
        Estimated pixel noise (gray levels of the image scaled to 0–255) of `a` and `b`.
    dots : int
        Dots of `a` (bright and dark) that fall inside `b` at the best alignment.
    shift : ndarray (2,)
        ``(row, col)`` shift δ of the best alignment, ``b(p) ≈ a(p + δ)`` before `rotation`.
    rotation : float
        Rotation of `b` relative to `a` at the best alignment, degrees, counter-clockwise.
    accumulator_count : float
        The paper's count: local lines crossing at the centre (NaN where the Hough stage
        does not apply to these images).
    paper_windows : int
        Windows that hold dots, which set the paper rule's threshold.
    paper_needed : float
        Lines the paper's rule needs.
    method : str
    angle : float
        The Moiré rotation θ, degrees, counter-clockwise positive.
    center : ndarray (2,)
        ``(row, col)`` of the image centre, the rotation centre.
    moire : ndarray of bool
        The superimposed image ``superimpose(a_dots, b_dots, angle, center)`` (computed
        when read).
    """

    found: bool
    reason: str
    confidence: float
    score: float
    share: float
    threshold: float
    p_value: float
    far: float
    significance: float
    excess: float
    expected: float
    noise: np.ndarray
    dots: int
    shift: np.ndarray
    rotation: float
    accumulator_count: float
    paper_windows: int
    paper_needed: float
    method: str
    angle: float
    center: np.ndarray
    a_dots: np.ndarray
    b_dots: np.ndarray

    @property
    def is_match(self) -> bool:
        """The decision (the same as `found`)."""
        return self.found

    @functools.cached_property
    def moire(self) -> np.ndarray:
        return superimpose(self.a_dots, self.b_dots, self.angle, self.center)

    def to_records(self) -> list[dict]:
        """The comparison as one table row (the keys of :func:`match_record`)."""
        row = match_record(self.found, self.score, self.threshold, self.share,
                           self.significance, self.p_value, self.shift, self.rotation,
                           self.method, self.far)
        if self.reason:
            row["reason"] = self.reason
        return [row]

    def __repr__(self) -> str:
        return (f"MatchResult(found={self.found}, score={self.score:.3f}, "
                f"share={self.share:.3f}, threshold={self.threshold:.3f}, "
                f"p_value={self.p_value:.3g}, far={self.far:g}, "
                f"method={self.method!r}, reason={self.reason!r})")


def match_record(is_match, score, threshold, share, significance, p_value, shift,
                 rotation, method: str, far: float) -> dict:
    """One comparison as a table row, for every front end (CLI, widgets, CSV).

    Keys: ``is_match``, ``score``, ``threshold``, ``share``, ``significance``,
    ``p_value``, ``shift_row``, ``shift_col`` (px), ``rotation`` (degrees) and
    ``reason``: what the decision rested on. For ``"pairs"`` that is the share against
    its threshold once the rings are beyond chance (``p_value <= far``), e.g.
    ``"share 0.91 ≥ 0.50 needed, p = 1e-12, 16.0 σ above chance"``, or why there is no
    share (fewer than ``MIN_DOTS`` dots, NaN `score`; or a noisy copy that keeps no
    ring pairs); for ``"paper"`` the lines at the centre against those needed. Numbers
    are Python floats (NaN where not defined).
    """
    score, threshold, share = float(score), float(threshold), float(share)
    significance, p_value = float(significance), float(p_value)
    sign = "≥" if is_match else "<"
    if method == "paper":
        reason = f"{score:.1f} lines at the centre, {threshold:.1f} needed"
        if not is_match and score >= threshold:
            reason += "; the accumulator's strongest peak is elsewhere"
    elif not p_value <= far:
        reason = f"ring pairs not beyond chance: p = {p_value:.2g} > far = {far:g}"
    elif not np.isfinite(score):
        reason = (f"fewer than {MIN_DOTS} dots of a fall inside b at the best alignment: "
                  "too few to compare with a noisy copy")
    elif not np.isfinite(share):
        reason = ("a noisy copy keeps no ring pairs beyond chance (its expected excess is "
                  "not positive): no share to decide on")
    else:
        reason = f"share {share:.2f} {sign} {threshold:.2f} needed, p = {p_value:.2g}"
        if np.isfinite(significance):
            reason += f", {significance:.1f} σ above chance"
    return {"is_match": bool(is_match), "score": score, "threshold": threshold,
            "share": share, "significance": significance, "p_value": p_value,
            "shift_row": float(shift[0]), "shift_col": float(shift[1]),
            "rotation": float(rotation), "reason": reason}


def decide_pairs(pairs: PairScores, s: Settings) -> tuple[np.ndarray, float]:
    """The ``"pairs"`` decision for each compared image: enough dots, rings beyond chance,
    as strong as a copy's; and the least share it needs."""
    threshold = PAIRS_THRESHOLD if s.threshold is None else s.threshold
    with np.errstate(invalid="ignore"):
        found = (pairs.dots >= MIN_DOTS) & (pairs.p_value <= s.far) & (pairs.share >= threshold)
    return found, threshold


def pairs_reason(pairs: PairScores, k: int, s: Settings) -> str:
    """Why comparison `k` of `pairs` is not a ``"pairs"`` match; ``""`` when it is."""
    threshold = PAIRS_THRESHOLD if s.threshold is None else s.threshold
    dots, p_value = int(pairs.dots[k]), float(pairs.p_value[k])
    if dots < MIN_DOTS:
        return (f"no match: only {dots} dots of a fall inside b, at least {MIN_DOTS} are "
                "needed to tell rings from chance (a larger image or a higher density helps)")
    if not p_value <= s.far:
        return (f"no match: the ring pairs are not beyond chance (p = {p_value:.2g} at the "
                f"best of {s.alignments} alignments, {float(pairs.significance[k]):.1f} sd "
                f"above the shifted-away null; far = {s.far:g})")
    share = float(pairs.share[k])
    if not share >= threshold:
        return (f"no match: the rings are beyond chance (p = {p_value:.2g}) but weak: "
                f"{float(pairs.excess[k]):.1%} of the dots find their partner beyond local "
                f"chance, a noisy copy would give {float(pairs.expected[k]):.1%}; their share "
                f"{share:.2f} is below {threshold:.2f} (similar images, not the same one)")
    return ""


def paper_of(a: Features, b: Features, s: Settings) -> PaperCount:
    """The paper's count on the superimposed image of two images' dots."""
    return paper_count(superimpose(a.dots, b.dots, s.angle, s.center), s, True)


def compare(a: Features, b: Features, s: Settings) -> MatchResult:
    """One comparison of two images' features."""
    pairs = pair_scores(probe(a, s), reference(b, s), s)
    a_dots, b_dots = a.dots, b.dots
    p_value = float(pairs.p_value[0])
    if s.method == "pairs":
        paper = PaperCount(float("nan"), False, 0, float("nan"))
        found, threshold = decide_pairs(pairs, s)
        found, reason, score = bool(found[0]), pairs_reason(pairs, 0, s), pairs.similarity[0]
    else:
        paper = paper_of(a, b, s)
        found, reason = decide_paper(paper, s)
        threshold, score = paper.needed, paper.lines
    return MatchResult(
        found=bool(found), reason=reason, confidence=1.0 - p_value, score=float(score),
        share=float(pairs.share[0]), threshold=float(threshold), p_value=p_value, far=s.far,
        significance=float(pairs.significance[0]), excess=float(pairs.excess[0]),
        expected=float(pairs.expected[0]), noise=np.array([a.noise, b.noise]),
        dots=int(pairs.dots[0]), shift=pairs.shift[0], rotation=float(pairs.rotation[0]),
        accumulator_count=paper.lines, paper_windows=paper.windows, paper_needed=paper.needed,
        method=s.method, angle=s.angle, center=s.center, a_dots=a_dots, b_dots=b_dots)


def image_shape(image, name: str) -> tuple:
    """The (rows, cols) an image will have as dots, checked the way to_dots checks it."""
    arr = np.asarray(image)
    if arr.dtype == bool:
        if arr.ndim != 2:
            raise ValueError(f"{name} must be a 2-D dot image, got shape {arr.shape}")
        if arr.size == 0:
            raise ValueError(f"{name} is empty (shape {arr.shape}); pass a non-empty image")
        return arr.shape
    return as_gray_image(arr, name).shape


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
    max_rotation: float = 1.0,
    far: float = 1e-6,
    threshold: float | None = None,
    min_significance: float | None = None,
    window: int = 16,
    angle_step: float = 5.0,
    smoothing: int = 20,
) -> MatchResult:
    """Decide whether two images match from the ring pairs of their Moiré pattern.

    The dots of `b` are rotated by `angle` about the image centre and superimposed on
    the dots of `a`; ring pairs beyond chance, as many as a noisy copy would show,
    mean a match (the module docstring of :mod:`napari_moire.matching.score` explains
    the statistic, its null and the paper's rule).

    Parameters
    ----------
    a, b : array_like, 2-D (or RGB/RGBA), same shape
        Bool arrays are dot images; any other real image is converted to dots after a
        mean filter of `average` px: for ``"pairs"`` the `density` strongest bright and
        the `density` strongest dark blobs of the 3×3 Laplacian over the local
        brightness (:func:`~napari_moire.matching._pairs.contrast_response`), for
        ``"paper"`` (or another `conversion`) the dots of :func:`~napari_moire.to_dots`.
        Neither is modified.
    angle : float, optional
        Moiré rotation θ, degrees, counter-clockwise positive on screen (paper: 3).
    method : {"pairs", "paper"}, optional
        ``"pairs"``: ring pairs beyond chance, best over small shifts and rotations.
        ``"paper"``: the paper's accumulator count at the centre; no search.
    density : float, optional
        Dot density of each kind of dot for gray images (paper: 0.05).
    average : int, optional
        Mean filter side (px) before the Laplacian, the paper's enhancement stage that
        keeps noise from becoming dots; default 3.
    equalize, conversion, bits : optional
        Histogram equalisation, ``"highpass"`` or ``"bitslice"`` conversion (then one
        kind of dot), and bit planes, as in :func:`~napari_moire.to_dots`.
    tolerance : float, optional
        Scale (px) of the weight 1 / (1 + (d/`tolerance`)²) of a partner's distance d
        from where the ring system puts it, for the `score`; the decision weighs exact
        partners with a Gaussian of half of it (0 beyond 3 of those), against their
        local chance over `tolerance`.
    max_shift : int, optional
        Largest shift (px, each axis) searched between `a` and `b` (``"pairs"``).
    max_rotation : float, optional
        Largest rotation (degrees, at most 10) searched, in steps that move the image
        corners by at most 1.5 px.
    far : float, optional
        False-accept rate of the ``"pairs"`` decision: the largest p-value of the best
        alignment under the shifted-away null (default 1e-6).
    threshold : float, optional
        Least score for a match. ``"pairs"``: the share of a noisy copy's ring pairs,
        default 0.5. ``"paper"``: lines, default 25 per 64 windows that hold dots.
    min_significance : float, optional
        Deprecated: use `far`. If given, ``norm.sf(min_significance)`` applies when it
        is stricter than `far`.
    window, angle_step, smoothing : optional
        The paper's Hough stage (16 px, 5°, 20 px), for ``"paper"``.

    Returns
    -------
    MatchResult
        ``.found`` (also ``.is_match``), ``.reason``, ``.score``, ``.share``, ``.threshold``,
        ``.p_value`` and ``.far``, and what the decision rested on.

    Raises
    ------
    ValueError
        For images of different shapes, constant gray images, dot images that are not
        sparse, or impossible options.

    Notes
    -----
    The partner of a dot q of `a` among the rotated dots of `b` is at c + R_θ(q − c);
    its distance to the nearest rotated dot of `b` equals the distance from q to the
    nearest dot of `b`, so the score does not depend on θ (the superimposed image
    `moire` shows the rings for the eye). Searching shifts δ moves the ring centre by
    |δ| / (2 sin(θ/2)); the search is what lets small misalignments match.

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3 (matching from Moiré rings; the paper's rule is
       ``method="paper"``).
    .. [2] J. Immerkær, "Fast noise variance estimation", CVIU 64(2), 1996 (the noise
       of the copy).

    Examples
    --------
    >>> from napari_moire.samples import face_set
    >>> faces = face_set(probe_index=2, noise_sigma=10.0)  # five faces; probe: face 2 + noise
    >>> same = match(faces.probe, faces.gallery[2])
    >>> same.found, same.center, bool(same.p_value <= same.far)
    (True, array([49.5, 49.5]), True)
    >>> other = match(faces.probe, faces.gallery[0])
    >>> other.found, other.reason.startswith("no match")
    (False, True)
    """
    s = settings(image_shape(a, "a"), angle, method=method, density=density, average=average,
                 equalize=equalize, conversion=conversion, bits=bits, tolerance=tolerance,
                 max_shift=max_shift, max_rotation=max_rotation, far=far,
                 min_significance=min_significance, threshold=threshold, window=window,
                 angle_step=angle_step, smoothing=smoothing)
    fa = features(a, "a", s)
    fb = features(b, "b", s)
    check_same_shape(fa.channels[0], fb.channels[0], ("a", "b"))
    return compare(fa, fb, s)
