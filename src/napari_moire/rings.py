"""Stage 3b: the ring system fitted on dot pairs, and the one rule that says it is real.

A rotation by A about a fixed point q* moves a dot at p to p + M(p − q*), with
M = A − I. Every dot whose partner is where that field puts it supports q*.
This module holds the three things every caller needs about such a field:

* **pairing** — where to look for each dot's partner (:class:`DotPairing`):
  among the dots of one superimposed image, or from one image's dots to the
  other's when the two are known apart;
* **fitting** — q* (and M when the rotation is unknown) by least squares over
  the pairs, iterated until the inliers no longer change (:func:`fit_rotation_field`);
* **deciding** — :class:`RingEvidence`: the fitted field must pair far more dots
  (:data:`SIGNIFICANCE`) than fields a few pixels of disparity away (the chance
  level measured on the same dots, so it follows their local density and
  clustering), by enough dots to matter (:data:`MIN_EXCESS`) and a fair share of
  them (:data:`MIN_CONFIDENCE`); and no second field may explain nearly as many
  (:data:`AMBIGUITY`; :func:`rival_peaks` gives where to look).

Every public function that says "found" (``find_ring_centers``' refinement,
``measure_disparity``, ``disparity_map``'s tiles, the CLI) decides with
:meth:`RingEvidence.reason`.

References
----------
.. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.2 (ring centres) and §3 (fixed points of a rotation).
.. [2] L. Glass, "Moiré effect from random dots", Nature 223, 578–580 (1969).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache

import cv2
import numpy as np
from scipy import fft as sfft
from scipy.spatial import cKDTree

from ._compiled import kernels
from ._validate import check_angle, check_positive
from .geometry import rotation_matrix

__all__ = [
    "AMBIGUITY",
    "MIN_CONFIDENCE",
    "MIN_EXCESS",
    "SIGNIFICANCE",
    "DotPairing",
    "RingEvidence",
    "RotationFit",
    "fit_ring_center",
    "fit_known_apart",
    "fit_known_apart_each",
    "fit_rotation_field",
    "has_partner",
    "kinds_apart",
    "known_apart",
    "offset_votes",
    "quick_fits",
    "ring_evidence",
    "rival_peaks",
]

#: Partner search radius (px) within one superimposed image: its dots pair among
#: themselves, and a wider radius finds chance partners for half of them.
TOLERANCE_WITHIN = 1.0
#: Partner search radius (px) when the two dot images are known apart: it covers
#: the rounding of both images and of the rotation without truncating it (a
#: truncated residual biases sub-pixel shifts).
TOLERANCE_BETWEEN = 1.5

#: Disparity offsets (px, whole pixels) of the rotation fields that give the chance
#: level: far enough that no true partner is hit (beyond 2 × TOLERANCE_BETWEEN), near
#: enough that the local dot density and clustering are the same, 16 of them in all
#: directions. They are whole pixels so that a field and its nulls sit alike on the
#: pixel lattice: dots at whole pixels have 9 lattice neighbours within 1.5 px of a
#: lattice-aligned prediction against 7.07 on average elsewhere, and nulls off the
#: lattice would make every whole-pixel disparity look 27 % better than chance.
NULL_OFFSETS = np.array([[5, 0], [0, 5], [-5, 0], [0, -5], [4, 4], [4, -4], [-4, 4], [-4, -4],
                         [6, 3], [3, 6], [-3, 6], [-6, 3], [-6, -3], [-3, -6], [3, -6], [6, -3]],
                        dtype=np.float64)


#: Scales of the displacement of null fields within one superimposed image: the same
#: rotation centre and direction, a partner at half or twice the distance.
NULL_SCALES = (0.5, 2.0)

#: Standard deviations of the chance count by which a ring system's support must
#: exceed it. The fits maximise support over a few thousand effectively distinct
#: candidate centres; 5 sigma keeps the look-elsewhere rate below 1e-3.
SIGNIFICANCE = 5.0
#: Dots that a ring system must pair beyond chance: no decision on a handful of dots.
MIN_EXCESS = 10.0
#: Least :attr:`RingEvidence.confidence`: the fraction of the dots not paired by chance
#: that a ring system must explain. On large images a fit that aligns edges pairs a
#: few per cent more than chance by many standard deviations without any rings; real
#: ring systems explain most of their dots (real stereo tiles: 0.3–1).
MIN_CONFIDENCE = 0.15
#: A second solution (another disparity, ≥ SECOND_APART px away) whose excess over
#: chance is at least this fraction of the best one makes the answer ambiguous
#: (repeated texture, or one edge that cannot say where along it the match is).
AMBIGUITY = 0.6
SECOND_APART = 3.0
#: Least displacement (px) of a dot whose partner is sought among the dots of its own
#: image (2 × TOLERANCE_WITHIN).
MIN_DISPLACEMENT = 2.0


@dataclass(frozen=True)
class DotPairing:
    """Where to look for the rotated partner of each dot.

    In a superimposed image every dot is a base and every dot a candidate
    partner (``base_index`` says which partner is the base itself, to skip it).
    When the two dot images are known apart, the bases are the unrotated dots
    and the partners the rotated ones, which removes the chance pairings of
    rotated dots with each other.
    """

    bases: np.ndarray
    partners: np.ndarray
    #: A k-d tree of the partners; None to build it when a search first needs it (dots
    #: known apart are searched on a grid or their lattice, and need it for ties only).
    tree: cKDTree | None
    base_index: np.ndarray | None = None
    tolerance: float = TOLERANCE_BETWEEN
    #: With bases and partners on whole pixels: the partners before their rotation, the
    #: rotation A and its centre c (``partners = A (unrotated − c) + c``).
    unrotated: tuple | None = None

    @classmethod
    def within(cls, points: np.ndarray, tree: cKDTree | None, query: np.ndarray,
               like: DotPairing | None = None, image: np.ndarray | None = None) -> DotPairing:
        """Pair the dots of one superimposed image among themselves; `like`: a pairing
        of the same `points` whose partners' grid, extent and counts are reused;
        `image`: the bool image whose ``np.argwhere`` the `points` are, from which the
        partners' :attr:`extent`, :attr:`pixels` and :attr:`window_counts` are read."""
        pairing = cls(points[query], points, tree, query, TOLERANCE_WITHIN)
        if like is not None and like.partners is points and like.tree is tree:
            for name in _OF_PARTNERS:
                if name in like.__dict__:  # computed there: the cached_property's value
                    pairing.__dict__[name] = like.__dict__[name]
        if image is not None and len(points):
            # What the properties compute from the points, read off the image instead
            # (the points are in row-major order: the first and last rows are theirs).
            columns = np.flatnonzero(image.any(axis=0))
            low = np.array([points[0, 0], columns[0]], dtype=np.int64)
            high = np.array([points[-1, 0], columns[-1]], dtype=np.int64)
            pairing.__dict__["extent"] = low.astype(np.float64), high.astype(np.float64)
            crop = image[low[0]:high[0] + 1, low[1]:high[1] + 1]
            if crop.size <= GRID_MOST:
                pairing.__dict__["pixels"] = np.ascontiguousarray(crop), low.astype(np.float64)
            half = DENSITY_WINDOW // 2
            grid = np.zeros(tuple(high - low + 2 * half + 3), dtype=np.uint8)
            grid[half + 1:half + 1 + crop.shape[0], half + 1:half + 1 + crop.shape[1]] = crop
            pairing.__dict__["window_counts"] = _box_counts(grid), low - half - 1
        return pairing

    @classmethod
    def between(cls, bases: np.ndarray, partners: np.ndarray, unrotated=None) -> DotPairing:
        """Pair each of `bases` with one of `partners` (the rotated image's dots)."""
        return cls(bases, partners, None, unrotated=unrotated)

    @cached_property
    def search_tree(self) -> cKDTree:
        """The k-d tree of the partners (:attr:`tree`, or built on first use)."""
        return cKDTree(self.partners) if self.tree is None else self.tree

    @cached_property
    def lattice(self):
        """The unrotated partners as a bool image with an empty border, its ``(row, col)``
        origin, A, c and A⁻¹; None unless bases and partners lie on whole pixels."""
        if self.unrotated is None or self.base_index is not None:
            return None
        points, rotation, center = self.unrotated
        if len(points) == 0 or len(self.bases) == 0 or not _whole(points) \
                or not _whole(self.bases):
            return None
        cells = points.astype(np.int64)
        origin = _least(cells) - LATTICE_BORDER
        image = np.zeros(tuple(_most(cells) - origin + LATTICE_BORDER + 1), dtype=bool)
        image[cells[:, 0] - origin[0], cells[:, 1] - origin[1]] = True
        return (image, origin, rotation.tolist(), tuple(center.tolist()),
                np.linalg.inv(rotation).tolist())

    @cached_property
    def lattice_index(self):
        """The flat cells of the :attr:`lattice` image that hold partners, sorted, and
        which partner each holds; None without a lattice or when a cell holds two."""
        if self.lattice is None:
            return None
        image, origin = self.lattice[:2]
        cells = self.unrotated[0].astype(np.int64) - origin
        flat = cells[:, 0] * image.shape[1] + cells[:, 1]
        if np.count_nonzero(image) != len(flat):
            return None
        order = np.argsort(flat)
        return flat[order], order

    @cached_property
    def base_cells(self) -> np.ndarray:
        """The bases' cells on the :attr:`lattice` image (``(row, col)``, int64)."""
        return self.bases.astype(np.int64) - self.lattice[1]

    @cached_property
    def extent(self):
        """The least and the greatest ``(row, col)`` of the partners."""
        return _least(self.partners), _most(self.partners)

    @cached_property
    def window_counts(self):
        """The partners' local counts (:data:`DENSITY_WINDOW` cells), computed once."""
        return _window_counts(self.partners)

    @cached_property
    def grid(self):
        """The partners binned in cells of :data:`GRID_CELL` px: their least ``(row,
        col)``, the grid's shape, and the partners of flat cell k,
        ``order[starts[k]:starts[k + 1]]``."""
        if self.on_grid and len(self.partners) < 2**31:  # finite, in int32 counts
            return kernels(__package__).partner_grid(self.partners, GRID_CELL)
        low = _least(self.partners)
        cells = np.floor((self.partners - low) / GRID_CELL).astype(np.int64)
        shape = _most(cells) + 1
        flat = cells[:, 0] * shape[1] + cells[:, 1]
        order = np.argsort(flat, kind="stable")
        # int32 while that counts the partners: the grid spans the image (its memory).
        starts = np.zeros(shape[0] * shape[1] + 1,
                          dtype=np.int32 if len(flat) < 2**31 else np.int64)
        np.cumsum(np.bincount(flat, minlength=shape[0] * shape[1]), out=starts[1:])
        return low, shape, starts, order

    def coverage(self, tol: float) -> tuple:
        """Where the partners decide a search within `tol` without one: cells of
        :data:`COVER_CELL` px marked by ``_kernels.coverage`` (made once per `tol`), their
        corner and size."""
        made = self.__dict__.setdefault("_coverage", {})  # frozen: as cached_property does
        if tol not in made:
            made[tol] = (*kernels(__package__).coverage(self.partners, float(tol), COVER_CELL),
                         COVER_CELL)
        return made[tol]

    @cached_property
    def pixels(self):
        """The partners on distinct whole pixels as a bool image, and the ``(row, col)``
        of its ``[0, 0]``; an empty image when they are not (or span more than
        :data:`GRID_MOST` pixels)."""
        none = np.zeros((0, 0), dtype=bool), np.zeros(2)
        if not len(self.partners):
            return none
        low, high = self.extent
        shape = high - low + 1
        if np.prod(shape) > GRID_MOST:
            return none
        cells = (self.partners - low).astype(np.int64)
        if np.any(low % 1) or not np.array_equal(cells, self.partners - low):
            return none
        pixels = np.zeros(tuple(shape.astype(np.int64)), dtype=bool)
        pixels[cells[:, 0], cells[:, 1]] = True
        if np.count_nonzero(pixels) != len(cells):  # two on one pixel
            return none
        return pixels, low.astype(np.float64)

    @cached_property
    def on_grid(self) -> bool:
        """Whether :meth:`find` searches the :attr:`grid` (partners over an extent of at
        most :data:`GRID_MOST` cells)."""
        if not len(self.partners):
            return False
        cells = np.floor((self.extent[1] - self.extent[0]) / GRID_CELL) + 1.0
        return bool(np.prod(cells) <= GRID_MOST)  # cells, not area: a line of dots has none

    def find(self, predicted: np.ndarray, tol: float, subset=slice(None)):
        """Mask of bases (in `subset`) with a partner within `tol`, and the partners.

        The nearest partner below `tol`, as the k-d tree finds it (none when that is
        the base itself): on the partners' grid of cells (:attr:`grid`), the tree
        deciding only between partners at exactly the same distance; by the tree alone
        where the grid would be too large (:attr:`on_grid`).
        """
        if self.on_grid:
            low, shape, starts, order = self.grid
            idx, even = kernels(__package__).nearest_in_grid(
                self.partners, starts, order, low, shape, GRID_CELL,
                np.ascontiguousarray(predicted, dtype=np.float64), tol)
            if even.any():
                near, nearest = self.search_tree.query(predicted[even], distance_upper_bound=tol)
                idx[even] = np.where(np.isfinite(near), nearest, -1)
            ok = idx >= 0
            if self.base_index is not None:
                ok &= idx != self.base_index[subset]
            return ok, self.partners[np.where(ok, idx, len(self.partners) - 1)]
        dist, idx = self.search_tree.query(predicted, distance_upper_bound=tol)
        ok = np.isfinite(dist)
        if self.base_index is not None:
            ok &= idx != self.base_index[subset]
        return ok, self.partners[np.minimum(idx, len(self.partners) - 1)]


#: The properties of a :class:`DotPairing` that depend on its partners (and tree) alone.
_OF_PARTNERS = ("search_tree", "extent", "grid", "pixels", "on_grid", "window_counts")

#: Side (px) of the cells of :attr:`DotPairing.grid`, and their most: beyond, the tree.
GRID_CELL, GRID_MOST = 2.0, 2**22
#: Side (px) of the cells of :meth:`DotPairing.coverage`: on real 48-px tiles about a
#: fifth of them lie across a circle of 1.5 px about a partner (searched there), the
#: others answer by one lookup.
COVER_CELL = 0.5

#: Bases used (a regular subsample) to fit a centre: the fit has two to four
#: unknowns, and 6000 pairs pin the centre to ~0.1 px.
FIT_BASES = 6000


def _whole(values: np.ndarray) -> bool:
    """Whether every value is a whole number (``not np.any(values % 1)``, whose float
    remainder costs ten times as much; an infinity is not whole)."""
    return bool((np.floor(values) == values).all()) and not np.isinf(values).any()


def _least(points: np.ndarray) -> np.ndarray:
    """``points.min(axis=0)`` of ``(n, 2)`` points, column by column: numpy reduces an
    axis across two columns a pair of entries at a time, five times slower."""
    return np.array([points[:, 0].min(), points[:, 1].min()])


def _most(points: np.ndarray) -> np.ndarray:
    """``points.max(axis=0)`` of ``(n, 2)`` points, column by column (as :func:`_least`)."""
    return np.array([points[:, 0].max(), points[:, 1].max()])


def every_nth(n: int, most: int) -> np.ndarray:
    """Indices 0..n-1 thinned to at most `most` by a regular stride (spatially even)."""
    return np.arange(0, n, max(1, -(-n // most)))


def _thinned(points: np.ndarray, most: int) -> np.ndarray:
    """``points[every_nth(len(points), most)]`` for the compiled loops, which only read
    it: `points` themselves where none is left out."""
    return points if len(points) <= most else points[every_nth(len(points), most)]


def known_apart(bases, partners, angle: float | None = None, center=None) -> DotPairing:
    """The pairing of unrotated `bases` with rotated `partners` (``(row, col)`` dots),
    at most :data:`FIT_BASES` bases (a regular subsample).

    With `angle` and `center`, `partners` are the other image's dots before the
    rotation, rotated here by `angle` about `center`; the pairing then knows them
    on their pixel lattice, which makes the chance level fast for bool inputs.
    """
    bases = np.asarray(bases, dtype=np.float64).reshape(-1, 2)
    partners = np.asarray(partners, dtype=np.float64).reshape(-1, 2)
    unrotated = None
    if angle is not None:
        center = np.asarray(center, dtype=np.float64)
        unrotated = (partners, rotation_matrix(angle), center)
        partners = _transformed(partners - center, unrotated[1]) + center
    return DotPairing.between(bases[every_nth(len(bases), FIT_BASES)], partners, unrotated)


def kinds_apart(kinds, reach: int) -> tuple[np.ndarray, np.ndarray]:
    """The dots of two views, of several kinds, as one left and one right dot set in
    which a dot pairs only with dots of its own kind.

    Each kind's dots (both views') are moved by the same vector V_k along the longer
    axis of the dots' extent, far enough that no search of a measurement reaches from one
    kind to another. Nothing else changes: a rotation by A about c maps a dot moved by V
    to its image moved by AV, so a right dot r + V predicted from a left dot p + V
    satisfies A(p + V − c) − A(r + V − c) = A(p − r) — the offsets, votes, fits, ring
    centres, the chance pairs (the same dots a few pixels aside) and the rival starts of
    the dots of each kind are those of the kind alone, pooled over the kinds. Only the
    partners' local density, which scales the chance level (:class:`RingEvidence`), is
    counted on whole-pixel cells that the rotated partners, moved by AV, fall into
    differently: the chance level of a kind moved apart is that of the kind binned
    otherwise (about 1 % off in the tests).

    Parameters
    ----------
    kinds : sequence of (left_points, right_points)
        The ``(row, col)`` dots of each kind in the left and the right view (e.g. the
        bright and the dark blobs).
    reach : int
        The measurement's largest disparity (px, each coordinate): its search range,
        or its fits' start (a ``guess``) where that lies farther.

    Returns
    -------
    left_points, right_points : ndarray (N, 2), (K, 2)
        The dots of every kind, kind after kind, each kind moved by its V_k.

    Notes
    -----
    V_k = k · (2 (s + 3 reach) + 64) px, s the largest extent of the dots: a pair of two
    kinds is then more than twice the extent and the reach apart, beyond the reach of
    the offset votes and of the search for a repeat within one view (2 · `reach`, or half
    the extent), of the fits' drift from their starts (at most 1.5 px in each of 11
    iterations), the null fields' offsets (≤ 6.7 px) and the partner-density window. The
    dots' extent across the moved axis, which caps the search for a repeat, is that of
    the kinds in place.

    Examples
    --------
    >>> bright = np.array([[10.0, 10.0]]), np.array([[10.0, 12.0]])
    >>> dark = np.array([[20.0, 30.0]]), np.array([[20.0, 32.0]])
    >>> left, right = kinds_apart([bright, dark], reach=4)
    >>> left[1] - [20.0, 30.0], right[1] - [20.0, 32.0]
    (array([  0., 132.]), array([  0., 132.]))
    """
    sets = [[np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in pair] for pair in kinds]
    every = np.concatenate([p for pair in sets for p in pair] + [np.zeros((0, 2))])
    span = np.ptp(every, axis=0) if len(every) else np.zeros(2)
    axis = int(np.argmax(span))
    step = np.zeros(2)
    step[axis] = 2.0 * (float(np.ceil(span.max())) + 3 * int(reach)) + 64.0
    return tuple(np.concatenate([pair[view] + k * step for k, pair in enumerate(sets)]
                                + [np.zeros((0, 2))]) for view in (0, 1))


@dataclass(frozen=True)
class RingEvidence:
    """How strongly a rotation field is supported by the dots, against chance.

    Attributes
    ----------
    support : int
        Bases whose partner is where the field puts it.
    chance : float
        What a field that explains nothing pairs: the mean count of the fields
        whose disparity differs by each of ``NULL_OFFSETS`` (same dots, same
        clustering), scaled up where the partners are denser around the field's
        predictions than around theirs (a textured patch on a plain background);
        within one superimposed image, at least the count with every displacement
        halved or doubled (``NULL_SCALES``: concentric edges, not a Glass pattern).
    spread : float
        Standard deviation of the chance count, √chance (Poisson; at least 1). Its
        spread over the offsets is not used: along an edge the offsets hit more
        dots than across it, a systematic difference that the rival-solution test
        judges over the whole search range instead (:func:`rival_peaks`).
    bases : int
        Dots tested.
    """

    support: int
    chance: float
    spread: float
    bases: int

    @classmethod
    def none(cls, bases: int = 0) -> RingEvidence:
        """No field (nothing to test)."""
        return cls(0, 0.0, 1.0, bases)

    @property
    def excess(self) -> float:
        """Dots paired beyond chance."""
        return self.support - self.chance

    @property
    def significance(self) -> float:
        """The excess in standard deviations of the chance count."""
        return self.excess / self.spread

    @property
    def confidence(self) -> float:
        """Fraction of the dots not paired by chance that the field explains, in [0, 1]:
        (support − chance) / (bases − chance); 1 when every dot has its partner."""
        room = self.bases - self.chance
        return float(min(max(self.excess / room, 0.0), 1.0)) if room > 0 else 0.0

    @property
    def accepted(self) -> bool:
        """Whether these are real rings (see :meth:`reason`)."""
        return not self.reason()

    def reason(self) -> str:
        """``""`` when the rings are real, else why not (the one acceptance rule)."""
        if self.bases == 0:
            return "no rings: there are no dots to pair"
        if self.significance < SIGNIFICANCE:
            return (f"no rings: the best ring centre pairs {self.support} of {self.bases} dots, "
                    f"not significantly more than the {self.chance:.1f} ± {self.spread:.1f} "
                    f"paired by chance ({self.significance:.1f} sd, {SIGNIFICANCE:g} needed)")
        if self.excess < MIN_EXCESS:
            return (f"no rings: the best ring centre pairs only {self.excess:.1f} dots beyond "
                    f"chance ({MIN_EXCESS:g} needed): too few dots to decide")
        if self.confidence < MIN_CONFIDENCE:
            return (f"no rings: the best ring centre explains only {100 * self.confidence:.0f} % "
                    f"of the dots that chance does not ({100 * MIN_CONFIDENCE:.0f} % needed)")
        return ""

    def to_record(self) -> dict:
        """The evidence as a flat dict (for tables and JSON)."""
        return {"support": int(self.support), "chance": float(self.chance),
                "significance": float(self.significance), "confidence": self.confidence}


def ring_evidence(pairing: DotPairing, center, matrix, tol: float | None = None) -> RingEvidence:
    """Support of the rotation field about `center` with ``M = matrix``, against chance.

    Parameters
    ----------
    pairing : DotPairing
    center : (row, col)
        The fixed point q*.
    matrix : ndarray (2, 2)
        M = A − I, so that a base p has its partner at p + M(p − q*).
    tol : float, optional
        Partner search radius; default the pairing's own.

    Returns
    -------
    RingEvidence
    """
    tol = pairing.tolerance if tol is None else check_positive(tol, "tol")
    center, matrix = _field(center, matrix)
    return _evidences(pairing, center[None], matrix, tol)[0]


def _evidences(pairing: DotPairing, centers: np.ndarray, matrix: np.ndarray,
               tol: float) -> list:
    """:func:`ring_evidence` of the field about each of `centers` (``(k, 2)`` floats, one
    M = `matrix`, both checked), those that the compiled loop counts in one call."""
    bases = pairing.bases
    if len(bases) == 0 or len(pairing.partners) == 0:
        return [RingEvidence.none(len(bases))] * len(centers)
    shifts = _null_shifts(matrix.tobytes())
    if pairing.base_index is not None:
        found = [_evidence_within(pairing, center, matrix, tol, shifts) for center in centers] \
            if pairing.on_grid else [None] * len(centers)
    else:
        found = [None if compiled is None else
                 _evidence(int(compiled[0][0]), _null_mean(compiled[0]), *compiled[1],
                           len(bases))
                 for compiled in _compiled_evidence(pairing, centers, matrix, tol, shifts)]
    return [_searched_evidence(pairing, center, matrix, tol, shifts) if evidence is None
            else evidence for center, evidence in zip(centers, found, strict=True)]


def _searched_evidence(pairing: DotPairing, center, matrix, tol: float, shifts) -> RingEvidence:
    """:func:`ring_evidence` by the partner searches of :meth:`DotPairing.find` (where the
    compiled loops do not decide)."""
    bases = pairing.bases
    displacement = _transformed(bases - center, matrix)
    if pairing.base_index is not None:
        # Within one image a dot moved by less than MIN_DISPLACEMENT lands on its own
        # clump (edge dots are neighbours): no evidence of a rotation either way.
        moved = np.hypot(displacement[:, 0], displacement[:, 1]) >= MIN_DISPLACEMENT
        pairing = DotPairing(bases[moved], pairing.partners, pairing.search_tree,
                             pairing.base_index[moved], pairing.tolerance)
        bases, displacement = pairing.bases, displacement[moved]
        if len(bases) == 0:
            return RingEvidence.none()
    predicted = bases + displacement
    counts = _count_partners(pairing,
                             predicted[None] + np.vstack([[0.0, 0.0], shifts])[:, None], tol)
    chance = float(counts[1:].mean())
    if pairing.base_index is not None:
        # Dots chained along a circle about q pair with their neighbours under any
        # rotation about q; the dipoles of a Glass pattern have one length, θ·r.
        scales = np.asarray(NULL_SCALES, dtype=np.float64)[:, None, None]
        chance = max(chance, float(np.mean(_count_partners(pairing, bases + scales * displacement,
                                                           tol))))
    return _evidence(int(counts[0]), chance, *_partner_density(pairing, predicted, shifts),
                     len(bases))


def _field(center, matrix) -> tuple[np.ndarray, np.ndarray]:
    """`center` (row, col) and `matrix` (2 x 2) of a rotation field as finite float
    arrays, or a ValueError that says what they must be."""
    try:
        center = np.asarray(center, dtype=np.float64)
        matrix = np.asarray(matrix, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError("center must be a (row, col) pair and matrix a 2 x 2 array of "
                        "numbers") from None
    if center.shape != (2,) or matrix.shape != (2, 2):
        raise ValueError(f"center must be a (row, col) pair and matrix 2 x 2 (M = A - I), "
                         f"got shapes {center.shape} and {matrix.shape}")
    if not all(math.isfinite(v) for v in (*center.tolist(), *matrix.ravel().tolist())):
        raise ValueError("center and matrix must be finite")
    return center, matrix


@lru_cache(maxsize=64)
def _null_shifts(matrix: bytes) -> np.ndarray:
    """How the predictions of the null fields move, for M given by its bytes (a
    measurement asks for one M many times; not to be written to)."""
    # A field with disparity δ + k predicts A(p − δ − k − c) + c: the predictions move by −A k.
    shifts = -NULL_OFFSETS @ (np.frombuffer(matrix).reshape(2, 2) + np.eye(2)).T
    shifts.flags.writeable = False
    return shifts


@lru_cache(maxsize=64)
def _inverse(matrix: bytes) -> np.ndarray:
    """M⁻¹ of the 2 × 2 M given by its bytes (not to be written to)."""
    inverse = np.linalg.inv(np.frombuffer(matrix).reshape(2, 2))
    inverse.flags.writeable = False
    return inverse


def _null_mean(counts: np.ndarray) -> float:
    """``counts[1:].mean()`` of a field's counts and its nulls' (whole numbers: their sum
    is exact, and so the same mean), without ``mean``'s per-call cost."""
    return float(counts[1:].sum()) / (len(counts) - 1)


def _evidence(support: int, chance: float, at_field: float, at_nulls: float,
              bases: int) -> RingEvidence:
    """The evidence of a field with `support` and the nulls' `chance`, given the partners'
    density at the field's predictions and at the nulls' (:func:`_partner_density`)."""
    # The offsets move predictions off a small textured patch onto empty background;
    # scale their count by how much denser the partners are where the field predicts.
    if at_nulls > 0:
        chance = max(chance, chance * at_field / at_nulls)
    return RingEvidence(support, chance, math.sqrt(max(chance, 1.0)), bases)


#: Side (px) of the window over which the partners' local density is measured.
DENSITY_WINDOW = 9


def _count_partners(pairing: DotPairing, probes: np.ndarray, tol: float) -> np.ndarray:
    """For each field in `probes` ``(fields, bases, 2)``, how many bases have a partner
    within `tol` of their prediction: one search (:meth:`DotPairing.find`) for all
    fields."""
    fields, n = probes.shape[:2]
    subset = slice(None) if pairing.base_index is None else np.tile(np.arange(n), fields)
    ok = pairing.find(probes.reshape(-1, 2), tol, subset)[0]
    return ok.reshape(fields, n).sum(axis=1).astype(np.float64)


def _evidence_within(pairing: DotPairing, center, matrix, tol: float, shifts):
    """:func:`ring_evidence` within one image by the compiled loop ``within_evidence``
    on the dots' grid (or their pixels): the same counts and densities; None where a base's own dot
    ties with its nearest other (the k-d tree decides)."""
    window, origin = pairing.window_counts
    counts, moved, sums = kernels(__package__).within_evidence(
        pairing.bases, pairing.base_index.astype(np.int64), pairing.partners,
        _grid_or_none(pairing, pairing.pixels), *pairing.pixels,
        np.asarray(center, dtype=np.float64), matrix, float(tol), MIN_DISPLACEMENT,
        np.vstack([np.zeros((1, 2)), shifts]),
        np.asarray(NULL_SCALES, dtype=np.float64), window, origin.astype(np.float64),
        *pairing.extent)
    if moved == 0:
        return RingEvidence.none()
    if not len(counts):
        return None
    fields = len(shifts) + 1
    counts = counts.astype(np.float64)
    chance = max(float(counts[1:fields].mean()), float(counts[fields:].mean()))
    cells = DENSITY_WINDOW**2
    return _evidence(int(counts[0]), chance, float(sums[0]) / cells,
                     float(sums[1:].sum()) / cells / len(shifts), moved)


def _compiled_evidence(pairing: DotPairing, centers, matrix, tol: float, shifts) -> list:
    """For the field about each of `centers` (``(k, 2)``), the counts of
    :func:`_count_partners` for it and its nulls and the densities of
    :func:`_partner_density`, by the compiled loop ``fields_evidence`` (all in one call):
    searches on the partners' grid (dots known apart), or lookups in their pixel
    lattice when the field is its rotation (to 1e-12); None without either, or when a
    lattice point lies within 1e-9 px of the tolerance.

    Rotated back by A⁻¹, a base p has its partner r where ``|p − k − r − δ| <= tol``,
    δ = (I − A⁻¹)(q − c) the field's disparity and k the null's offset: with p, k
    and r on whole pixels, the partner offsets m = p − k − r that qualify are the
    few lattice points within `tol` of δ, the same for every base and every null.
    """
    on_lattice = _is_lattice_rotation(pairing, matrix)
    if pairing.base_index is not None or not (on_lattice or pairing.on_grid):
        return [None] * len(centers)
    fixed, after = _evidence_arguments(pairing, on_lattice, float(tol))
    decided, counts, sums = kernels(__package__).fields_evidence(
        *fixed, np.ascontiguousarray(centers, dtype=np.float64).reshape(-1, 2), matrix,
        float(tol), _FIELD_AND_NULLS, shifts, *after)
    cells = DENSITY_WINDOW**2
    counts = counts.astype(np.float64)
    return [(counts[k], (float(sums[k, 0]) / cells,
                         float(sums[k, 1:].sum()) / cells / len(shifts))) if ok else None
            for k, ok in enumerate(decided.tolist())]


def _evidence_arguments(pairing: DotPairing, on_lattice: bool, tol: float) -> tuple:
    """What ``fields_evidence`` reads of the pairing (before and after the fields'
    arguments), for its lattice or its grid and `tol`: made once per pairing and `tol`
    (a measurement tests many fields on one pairing)."""
    made = pairing.__dict__.setdefault("_evidence_arguments", {})  # as coverage does
    if (on_lattice, tol) not in made:
        window, origin = pairing.window_counts
        if on_lattice:
            lattice = pairing.lattice
            where = (True, lattice[0], pairing.base_cells)
            rotation = (np.array(lattice[3]), np.array(lattice[4]))
            cover = _NO_COVER
        else:
            where, rotation = _OFF_LATTICE_EVIDENCE
            cover = _cover(pairing, tol)
        made[on_lattice, tol] = ((*where, pairing.bases, pairing.partners,
                                  _grid_or_none(pairing), cover, *rotation),
                                 (window, origin.astype(np.float64), *pairing.extent))
    return made[on_lattice, tol]


def _lattice_stencil(pairing: DotPairing, center, matrix, tol: float):
    """The partner offsets m = p − r (whole pixels) within `tol` of the field's
    disparity δ on the pairing's lattice, nearest first, their distances to δ, and
    the groups of equal distances (within 1e-9) they fall in; None when the pairing
    has no lattice, the field is not its rotation (to 1e-12), or a lattice point lies
    within 1e-9 px of `tol`."""
    if not _is_lattice_rotation(pairing, matrix):
        return None
    c, inverse = pairing.lattice[3:]
    # In Python floats: the same sums as the arrays', without numpy's per-call cost.
    q0, q1 = float(center[0]) - c[0], float(center[1]) - c[1]
    d0 = q0 - (inverse[0][0] * q0 + inverse[0][1] * q1)
    d1 = q1 - (inverse[1][0] * q0 + inverse[1][1] * q1)
    m, dist, group = kernels(__package__).stencil_cells(d0, d1, float(tol))
    return (m, dist, group) if len(m) else None


def _grid_or_none(pairing: DotPairing, pixels=None) -> tuple:
    """The partners' :attr:`~DotPairing.grid` and its cell size for the compiled loops,
    or an empty one (no cells) when :meth:`DotPairing.find` does not search it or the
    loops look the partners up in their `pixels` image instead (not built then)."""
    if pairing.on_grid and (pixels is None or not pixels[0].size):
        return (*pairing.grid, GRID_CELL)
    return (np.zeros(2), np.ones(2, dtype=np.int64), np.zeros(0, dtype=np.int32),
            np.zeros(0, dtype=np.int64), GRID_CELL)


def _is_lattice_rotation(pairing: DotPairing, matrix) -> bool:
    """Whether the pairing has a :attr:`~DotPairing.lattice` and M = `matrix` is its
    rotation's A − I (to 1e-12)."""
    if pairing.lattice is None:
        return False
    (m00, m01), (m10, m11) = np.asarray(matrix, dtype=np.float64).tolist()
    (r00, r01), (r10, r11) = pairing.lattice[2]
    return all(abs(x) <= 1e-12 for x in (m00 + 1.0 - r00, m01 + 0.0 - r01, m10 + 0.0 - r10,
                                         m11 + 1.0 - r11))


#: What the compiled loops get for the lattice they do not read (dots off whole pixels):
#: ``where`` and ``rotation`` of :func:`_compiled_evidence` and :func:`_compiled_fits`.
_OFF_LATTICE_EVIDENCE = ((False, np.zeros((1, 1), dtype=bool), np.zeros((0, 2), dtype=np.int64)),
                         (np.zeros(2), np.eye(2)))
_OFF_LATTICE_FITS = ((np.zeros((1, 1), dtype=bool), np.zeros(2), np.zeros((0, 2), dtype=np.int64)),
                     (np.eye(2), np.zeros(2), np.eye(2)))

#: No :meth:`DotPairing.coverage` (cells of size 0): every search is made.
_NO_COVER = (np.zeros((1, 1), dtype=np.uint8), np.zeros(2), 0.0)


def _cover(pairing: DotPairing, tol: float) -> tuple:
    """The partners' :meth:`~DotPairing.coverage` for `tol` where it costs less than the
    searches it saves (dots known apart, at most twice as many partners as bases: its
    cells cost about as much per partner as the searches per base), else none."""
    if pairing.base_index is None and len(pairing.partners) <= 2 * len(pairing.bases):
        return pairing.coverage(tol)
    return _NO_COVER


#: The field's own offset (0, 0) and the nulls', as whole pixels.
_FIELD_AND_NULLS = np.vstack([[0, 0], NULL_OFFSETS.astype(np.int64)])


def _lattice_partners(pairing: DotPairing, centers, matrices, tol: float, predicted,
                      subset=slice(None)) -> list:
    """``pairing.find(predicted[k], tol, subset)`` for the predicted partners of the
    field about each of `centers` (with M = ``matrices[k]``) of the bases in `subset`,
    by lookups on the partners' lattice: the same masks and the same partners; None
    for a field without a lattice, with a partner cell on a whole pixel twice, or where
    `tol` could decide (:func:`_lattice_stencil`). Bases whose nearest partners lie
    within 1e-9 px of one distance, where the tree's rounding decides, are left to
    the tree.

    Rotated back by A⁻¹, the prediction of a base p is p − δ, so its candidates are the
    cells p − m of the stencil m, the same for every base, and the nearest that holds
    a partner is the first of them in the stencil's order.
    """
    index = pairing.lattice_index
    stencils = [None if index is None else _lattice_stencil(pairing, c, mat, tol)
                for c, mat in zip(centers, matrices, strict=True)]
    out = [None] * len(stencils)
    live = [k for k, stencil in enumerate(stencils) if stencil is not None]
    if not live:
        return out
    width = max(len(stencils[k][0]) for k in live)
    m = np.zeros((len(live), width, 2), dtype=np.int64)
    group = np.zeros((len(live), width), dtype=np.int64)
    for row, k in enumerate(live):
        cells, _, groups = stencils[k]
        m[row, :len(cells)], group[row, :len(cells)] = cells, groups
    lengths = np.array([len(stencils[k][0]) for k in live], dtype=np.int64)
    chosen, tied = kernels(__package__).first_partners(
        pairing.lattice[0], pairing.base_cells[subset], m, lengths, group, *index)
    for row, k in enumerate(live):
        ok, partner = chosen[row] >= 0, pairing.partners[chosen[row]]
        if tied[row].any():
            ok[tied[row]], partner[tied[row]] = pairing.find(predicted[k][tied[row]], tol)
        out[k] = ok, partner
    return out


def _transformed(vectors: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``vectors @ matrix.T`` for ``(n, 2)`` vectors, each entry ``v0·m[r, 0] + v1·m[r, 1]``
    rounded as written, on every machine and as the compiled loops compute it (a
    BLAS's matrix product may fuse the multiply and add, or not, by CPU)."""
    return vectors[:, :1] * matrix[:, 0] + vectors[:, 1:2] * matrix[:, 1]


#: Empty cells around the lattice image of :attr:`DotPairing.lattice` (a stencil of
#: partner offsets within 1.5 px of a disparity spans at most 4 whole pixels; the
#: lookups of ``_kernels`` find nothing beyond the image either).
LATTICE_BORDER = 5


def _partner_density(pairing: DotPairing, predicted: np.ndarray, shifts: np.ndarray):
    """Total local density of the partners at the predictions, and its mean over the
    predictions moved by each of `shifts` (0, 0 when the extent is too large to grid)."""
    low, high = pairing.extent
    least, most = _least(predicted), _most(predicted)
    lo = np.floor(np.minimum(np.minimum(low, least), least + _least(shifts))).astype(int) - 1
    hi = np.ceil(np.maximum(np.maximum(high, most), most + _most(shifts))).astype(int) + 2
    if np.prod((hi - lo).astype(float)) > 2**26:  # far-flung predictions: offsets alone
        return 0.0, 0.0
    window, origin = pairing.window_counts
    sums = kernels(__package__).window_sums(window, origin.astype(np.float64), predicted,
                                            np.vstack([np.zeros((1, 2)), shifts]))
    cells = DENSITY_WINDOW**2
    return float(sums[0]) / cells, float(sums[1:].sum()) / cells / len(shifts)


def _window_counts(partners: np.ndarray):
    """Partners in the DENSITY_WINDOW × DENSITY_WINDOW cells around each pixel cell, over
    the partners' extent with an empty border, and the ``(row, col)`` cell of ``[0, 0]``:
    by the compiled running sums of ``_kernels._box_counts`` (exact; as bytes where they
    fit, as the loops that read them were compiled for), else (sums beyond uint16, dots
    not finite) by :func:`_filtered_window_counts`."""
    if len(partners) and np.isfinite(partners).all():
        window, origin = kernels(__package__)._box_counts(partners, DENSITY_WINDOW // 2)
        if window.size:
            return window.astype(np.uint8) if window.max() < 256 else window, origin
    return _filtered_window_counts(partners)


def _filtered_window_counts(partners: np.ndarray):
    """:func:`_window_counts` by ``cv2.boxFilter`` of the partners' counts per pixel."""
    half = DENSITY_WINDOW // 2
    cells = np.rint(partners).astype(np.int64)
    origin = _least(cells) - half - 1
    shape = _most(cells) - origin + half + 2
    flat, count = np.unique((cells[:, 0] - origin[0]) * shape[1] + cells[:, 1] - origin[1],
                            return_counts=True)
    if count.max() * DENSITY_WINDOW**2 >= 2**16:  # more than uint16 can count
        grid = np.zeros(tuple(shape), dtype=np.float32)
        depth = cv2.CV_32F
    else:
        grid = np.zeros(tuple(shape), dtype=np.uint8 if count.max() < 256 else np.uint16)
        depth = cv2.CV_8U if count.max() * DENSITY_WINDOW**2 < 256 else cv2.CV_16U
    grid.ravel()[flat] = count
    return _box_counts(grid, depth), origin


def _box_counts(grid: np.ndarray, depth: int = cv2.CV_8U) -> np.ndarray:
    """The sums of `grid` over the DENSITY_WINDOW × DENSITY_WINDOW cells about each cell
    (none beyond it), of `depth` (bytes: at most one partner a cell)."""
    return cv2.boxFilter(grid, depth, (DENSITY_WINDOW, DENSITY_WINDOW), normalize=False,
                         borderType=cv2.BORDER_CONSTANT)


@dataclass(frozen=True)
class RotationFit:
    """A rotation field p ↦ p + M(p − center) fitted on dot pairs."""

    center: np.ndarray
    matrix: np.ndarray
    inliers: int
    evidence: RingEvidence | None = None


def _similarity(a: float, b: float) -> np.ndarray:
    return np.array([[a, -b], [b, a]])


def _solve_field(base: np.ndarray, offset: np.ndarray, matrix: np.ndarray, fit_matrix: bool,
                 inverse=None):
    """Least-squares (q, M) from pairs ``offset = M (base − q)``; None when degenerate.
    `inverse`: M⁻¹ when known (M is not fitted)."""
    if not fit_matrix:
        inverse = np.linalg.inv(matrix) if inverse is None else inverse
        return (base - _transformed(offset, inverse)).mean(axis=0), matrix
    # o = M p - t with M = [[a, -b], [b, a]]: linear in (a, b, t_r, t_c).
    design = np.zeros((2 * len(base), 4))
    design[0::2, 0] = base[:, 0]
    design[0::2, 1] = -base[:, 1]
    design[0::2, 2] = -1.0
    design[1::2, 0] = base[:, 1]
    design[1::2, 1] = base[:, 0]
    design[1::2, 3] = -1.0
    sol, *_ = np.linalg.lstsq(design, offset.ravel(), rcond=None)
    m_new = _similarity(sol[0], sol[1])
    if abs(np.linalg.det(m_new)) < 1e-12:
        return None
    return np.linalg.solve(m_new, sol[2:]), m_new


def fit_rotation_field(pairing: DotPairing, center, matrix, fit_matrix: bool, reach: float,
                       iterations: int = 8, with_evidence: bool = True) -> RotationFit:
    """Fit q* (and M when `fit_matrix`) so that dots p have partners at p + M(p − q*).

    The first iterations use only the bases near the start point (where the field
    moves dots by at most `reach`, 2 × and 4 × `reach`), then all of them, with hard
    inliers and equal weights (residual-dependent weights would lock onto the
    start point), until the centre moves by less than 0.001 px.

    Returns
    -------
    RotationFit
        ``inliers`` 0 when the fit failed (fewer than 6 pairs); with
        `with_evidence`, the :class:`RingEvidence` at the fitted field.
    """
    (fit,) = _fit_fields(pairing, [center], [matrix], fit_matrix, reach, iterations)
    if not with_evidence:
        return fit
    evidence = ring_evidence(pairing, fit.center, fit.matrix) if fit.inliers else \
        RingEvidence.none(len(pairing.bases))
    return replace(fit, evidence=evidence)


def fit_rotation_fields(pairing: DotPairing, centers, matrix, iterations: int = 8) -> list:
    """Fit the fixed point from each of many starts, for one known rotation.

    The fits of ``fit_rotation_field(pairing, center, matrix, False, np.inf,
    iterations, with_evidence=False)`` for each of `centers` (the rival solutions of
    :func:`~napari_moire.measure_disparity`), with the partner searches of all of them
    together in each iteration.

    Parameters
    ----------
    pairing : DotPairing
        The bases and their partners (two images', or one image's within itself).
    centers : sequence of (row, col)
        Start points.
    matrix : ndarray (2, 2)
        M = A − I of the rotation.
    iterations : int
        Iterations over all bases after the three first ones.

    Returns
    -------
    list of RotationFit
        One per start, without evidence; ``inliers`` 0 where the fit failed.
    """
    return _fit_fields(pairing, centers, [matrix] * len(centers), False, np.inf, iterations)


def _fit_fields(pairing: DotPairing, centers, matrices, fit_matrix: bool, reach: float,
                iterations: int) -> list:
    """The fits of :func:`fit_rotation_field` (without evidence) from each of `centers`
    and `matrices`: in one compiled pass for one known rotation of dots known apart
    (:func:`_compiled_fits`), else with their partner searches together in each
    iteration (:func:`_searched_fits`)."""
    schedule = [(reach, 1.5), (2 * reach, 1.5), (4 * reach, 1.5)] + \
        [(np.inf, pairing.tolerance)] * iterations
    fits = [None] * len(centers)
    if len(centers) and not fit_matrix:
        fits = _compiled_fits(pairing, centers, matrices, schedule)
    left = [k for k, fit in enumerate(fits) if fit is None]
    if left:
        searched = _searched_fits(pairing, [centers[k] for k in left],
                                  [matrices[k] for k in left], fit_matrix, schedule)
        for k, fit in zip(left, searched, strict=True):
            fits[k] = fit
    return fits


def _compiled_fits(pairing: DotPairing, centers, matrices, schedule) -> list:
    """The fits of :func:`_searched_fits` for a known rotation by the compiled loop
    ``rotation_fits``: the same searches on the partners' grid (within one image, a
    base's own dot no partner), or lookups on their lattice, where two partners lie
    at exactly one distance (as from a whole-pixel start) the k-d tree's answer, and
    an iteration with a stencil point on the tolerance made by :func:`_searched_fits`;
    the loop goes on from there. All None
    without a lattice or a grid, or for several rotations."""
    # a copy: writeable whatever the caller's (a read-only one is another compiled variant)
    matrix = np.array(matrices[0], dtype=np.float64) if len(matrices) else None
    on_lattice = matrix is not None and pairing.lattice_index is not None and \
        _is_lattice_rotation(pairing, matrix)
    if not (on_lattice or pairing.on_grid) or \
            any(mat is not matrices[0] and not np.array_equal(mat, matrix) for mat in matrices):
        return [None] * len(centers)
    radii, tols = _schedule_arrays(tuple((float(r), float(t)) for r, t in schedule))
    fixed = _fit_arguments(pairing, on_lattice, float(tols[-1]))
    inverse = _inverse(matrix.tobytes())
    points = np.array([np.asarray(c, dtype=np.float64) for c in centers]).reshape(-1, 2)
    inliers = np.zeros(len(points), dtype=np.int64)
    first = np.zeros(len(points), dtype=np.int64)
    state = np.zeros(len(points), dtype=np.int64)
    todo, answers, given = np.arange(len(points)), np.zeros(0, dtype=np.int64), None
    while len(todo):
        given = np.zeros((len(todo), 2), dtype=np.int64) if given is None else given
        q, count, code, at, ties = kernels(__package__).rotation_fits(
            *fixed, points[todo], inliers[todo], matrix, inverse, radii, tols, first[todo],
            answers, given)
        points[todo], inliers[todo], state[todo] = q, count, code
        resume, found, ends = [], [], []
        waiting = code >= 2
        rows = (np.flatnonzero(waiting).tolist(), todo[waiting].tolist(),
                at[waiting].tolist()) if waiting.any() else ((), (), ())
        tree_answers = _tree_answers(pairing, [
            (pairing.bases[ties[row]], points[j], tols[it])
            for row, j, it in zip(*rows, strict=True) if code[row] == 2], matrix)
        for row, j, it in zip(*rows, strict=True):
            first[j] = it
            if code[row] == 2:
                found.append(tree_answers.pop(0))
                ends.append(sum(map(len, found)))
                resume.append(j)
                continue
            (step,) = _searched_fits(pairing, [points[j]], [matrix], False, schedule[it:it + 1])
            moved = float(np.hypot(*(step.center - points[j])))
            points[j], inliers[j], state[j] = step.center, step.inliers, 0 if step.inliers else 1
            if step.inliers and it + 1 < len(schedule) and \
                    not (schedule[it][0] == np.inf and moved < 1e-3):
                first[j] = it + 1
                found.append(np.zeros(0, dtype=np.int64))
                ends.append(sum(map(len, found)))
                resume.append(j)
        todo = np.array(resume, dtype=np.int64)
        answers = np.concatenate(found) if found else np.zeros(0, dtype=np.int64)
        given = np.array([[0, *ends[:-1]], ends], dtype=np.int64).T.copy() if ends else None
    return [RotationFit(q.copy(), matrix.copy(), 0 if code else int(count))
            for q, count, code in zip(points, inliers.tolist(), state.tolist(), strict=True)]


def _tree_answers(pairing: DotPairing, waiting: list, matrix: np.ndarray) -> list:
    """For each ``(bases, q, tol)`` of `waiting`, the partner of each of the bases under
    the field about q with M = `matrix` as :meth:`DotPairing.find` gives it (-1: none
    within `tol`), from the k-d tree: one query per tolerance for all of them."""
    probes = [pts + _transformed(pts - q, matrix) for pts, q, _ in waiting]
    answers = [None] * len(waiting)
    for tol in dict.fromkeys(tol for _, _, tol in waiting):
        ks = [k for k, (_, _, t) in enumerate(waiting) if t == tol]
        near, nearest = pairing.search_tree.query(np.concatenate([probes[k] for k in ks]),
                                                  distance_upper_bound=tol)
        chosen = np.where(np.isfinite(near), nearest, -1)
        ends = np.cumsum([len(probes[k]) for k in ks]).tolist()
        for k, start, end in zip(ks, [0, *ends[:-1]], ends, strict=True):
            answers[k] = chosen[start:end]
    return answers


@lru_cache(maxsize=16)
def _schedule_arrays(schedule: tuple) -> tuple:
    """The radii and the tolerances of a fit's iterations (``(radius, tol)`` pairs) as
    two float arrays, made once per schedule (not to be written to; writeable, as the
    compiled loops were compiled for)."""
    radii, tols = np.array(schedule, dtype=np.float64).T.copy()
    return radii, tols


def _fit_arguments(pairing: DotPairing, on_lattice: bool, tol: float) -> tuple:
    """What ``rotation_fits`` reads of the pairing, for its lattice or its grid, the
    coverage for the fits' last tolerance `tol`: made once per pairing and `tol`."""
    made = pairing.__dict__.setdefault("_fit_arguments", {})  # as coverage does
    if (on_lattice, tol) not in made:
        if on_lattice:
            lattice = pairing.lattice
            where = (lattice[0], lattice[1].astype(np.float64), pairing.base_cells)
            rotation = tuple(np.array(x) for x in lattice[2:])
        else:
            where, rotation = _OFF_LATTICE_FITS
        selves = np.zeros(0, dtype=np.int64) if pairing.base_index is None else \
            pairing.base_index.astype(np.int64)
        pixels = pairing.pixels if pairing.base_index is not None and pairing.on_grid else \
            (np.zeros((0, 0), dtype=bool), np.zeros(2))
        # The searches on the grid skip what the coverage of the last tolerance rules out.
        cover = (_NO_COVER if on_lattice else _cover(pairing, tol)) + (tol,)
        made[on_lattice, tol] = (on_lattice, *where, pairing.bases, pairing.partners, selves,
                                 _grid_or_none(pairing, pixels), cover, *pixels, *rotation)
    return made[on_lattice, tol]


def _searched_fits(pairing: DotPairing, centers, matrices, fit_matrix: bool,
                   schedule) -> list:
    """The fits of :func:`_fit_fields` over the iterations of `schedule` (``(radius,
    tol)``), their partner searches together in each iteration: in one lookup on the
    partners' lattice where that gives the tree's answer (bool inputs), else in one
    :meth:`DotPairing.find` (the partners' grid, or the tree within one image)."""
    pts = pairing.bases
    qs = [np.asarray(c, dtype=np.float64).copy() for c in centers]
    ms = [np.asarray(mat, dtype=np.float64).copy() for mat in matrices]
    inverses = {}  # M⁻¹ by the id of M, when M is not fitted (ms keeps every M alive)
    inliers = [0] * len(qs)
    failed = [False] * len(qs)
    active = list(range(len(qs)))
    for radius, tol in schedule:
        if not active:
            break
        near, predicted = {}, {}
        for j in active:
            disp = _transformed(pts - qs[j], ms[j])
            if radius == np.inf:
                near[j], predicted[j] = slice(None), pts + disp
            else:
                near[j] = np.flatnonzero(np.hypot(disp[:, 0], disp[:, 1]) <= radius)
                predicted[j] = pts[near[j]] + disp[near[j]]
        # Fields over all the bases are looked up together, the others one by one.
        batches = [[j for j in active if radius == np.inf]] if radius == np.inf else \
            [[j] for j in active]
        pairs = {}
        for batch in batches:
            found = [None] * len(batch) if fit_matrix else _lattice_partners(
                pairing, [qs[j] for j in batch], [ms[j] for j in batch], tol,
                [predicted[j] for j in batch], near[batch[0]])
            pairs.update(zip(batch, found, strict=True))
        searched = [j for j in active if pairs[j] is None]
        if searched:
            ends = np.cumsum([len(predicted[j]) for j in searched]).tolist()
            subset = slice(None) if pairing.base_index is None else \
                np.concatenate([np.arange(len(pts))[near[j]] for j in searched])
            ok, partner = pairing.find(np.concatenate([predicted[j] for j in searched]), tol,
                                       subset)
            for j, start, end in zip(searched, [0, *ends[:-1]], ends, strict=True):
                pairs[j] = ok[start:end], partner[start:end]
        still = []
        for j in active:
            ok, partner = pairs[j]
            count = int(ok.sum())
            base = pts[near[j]][ok]
            if not fit_matrix and id(ms[j]) not in inverses:
                inverses[id(ms[j])] = np.linalg.inv(ms[j])
            solved = _solve_field(base, partner[ok] - base, ms[j], fit_matrix,
                                  None if fit_matrix else inverses[id(ms[j])]) \
                if count >= 6 else None
            if solved is None:
                failed[j] = True
                continue
            moved = float(np.hypot(*(solved[0] - qs[j])))
            (qs[j], ms[j]), inliers[j] = solved, count
            if not (radius == np.inf and moved < 1e-3):
                still.append(j)
        active = still
    return [RotationFit(q, m, 0 if bad else count)
            for q, m, count, bad in zip(qs, ms, inliers, failed, strict=True)]


#: The radii and tolerances of :func:`_fit_fields`' iterations for a reach of ∞ (the
#: default 8 after the first three) between dots known apart, for :func:`fit_known_apart`.
_KNOWN_APART_SCHEDULE = np.array([(np.inf, 1.5)] * 3 + [(np.inf, TOLERANCE_BETWEEN)] * 8).T.copy()
_KNOWN_APART_SCHEDULE.flags.writeable = False


def fit_known_apart(bases, partners, angle: float, center, start, matrix) -> RotationFit:
    """The fit of ``fit_rotation_field(known_apart(bases, partners, angle, center), start,
    matrix, False, np.inf)``, with its evidence, in one compiled call where the dots lie
    off whole pixels (``_kernels.known_apart_fit``: the same pairing, fit and evidence,
    bit for bit, without a :class:`DotPairing` and its set-up in numpy); by those calls
    where the pairing would decide another way (dots on whole pixels, a grid too large
    or not finite, two partners at exactly one distance, window counts beyond 16 bits).

    Parameters
    ----------
    bases, partners : ndarray (N, 2), (K, 2)
        ``(row, col)`` dots of the unrotated and of the rotated image, the latter before
        the rotation.
    angle : float
        The rotation, degrees, counter-clockwise positive.
    center : (row, col)
        Its centre.
    start : (row, col)
        Start point of the fit.
    matrix : ndarray (2, 2)
        M = A − I of the rotation.

    Returns
    -------
    RotationFit
        As :func:`fit_rotation_field` gives it.
    """
    return fit_known_apart_each([(bases, partners)], angle, center, start, matrix)[0]


def fit_known_apart_each(point_pairs, angle: float, center, start, matrix) -> list:
    """:func:`fit_known_apart` of each ``(bases, partners)`` of `point_pairs` (e.g. the
    dots of several scales of one view pair), from one start: those the compiled loop
    decides in one call (``_kernels.known_apart_fits``), each as on its own.

    Parameters
    ----------
    point_pairs : sequence of (bases, partners)
        One pair of dot sets per fit, as for :func:`fit_known_apart`.
    angle, center, start, matrix
        As for :func:`fit_known_apart`, shared by the fits.

    Returns
    -------
    list of RotationFit
        One per pair, with its evidence.
    """
    pairs = [(np.asarray(bases, dtype=np.float64).reshape(-1, 2),
              np.asarray(partners, dtype=np.float64).reshape(-1, 2))
             for bases, partners in point_pairs]
    center = np.asarray(center, dtype=np.float64)
    start = np.ascontiguousarray(start, dtype=np.float64).reshape(2)
    matrix = np.asarray(matrix, dtype=np.float64)
    subsamples = [_thinned(bases, FIT_BASES) for bases, _ in pairs]
    key = matrix.tobytes()
    decided, q, inliers, counts, sums = kernels(__package__).known_apart_fits(
        *_stacked(subsamples), *_stacked([partners for _, partners in pairs]),
        rotation_matrix(angle), center, start, matrix, _inverse(key), *_KNOWN_APART_SCHEDULE,
        GRID_CELL, float(GRID_MOST), _FIELD_AND_NULLS, _null_shifts(key), DENSITY_WINDOW // 2)
    counts, cells, nulls = counts.astype(np.float64), DENSITY_WINDOW**2, len(NULL_OFFSETS)
    fits = []
    for k, ((bases, partners), subsample) in enumerate(zip(pairs, subsamples, strict=True)):
        if not decided[k]:
            fits.append(fit_rotation_field(known_apart(bases, partners, angle, center), start,
                                           matrix, False, np.inf))
        elif not inliers[k]:
            fits.append(RotationFit(q[k].copy(), matrix.copy(), 0,
                                    RingEvidence.none(len(subsample))))
        else:
            fits.append(RotationFit(q[k].copy(), matrix.copy(), int(inliers[k]), _evidence(
                int(counts[k, 0]), _null_mean(counts[k]), float(sums[k, 0]) / cells,
                float(sums[k, 1:].sum()) / cells / nulls, len(subsample))))
    return fits


def _stacked(points: list) -> tuple:
    """``(row, col)`` point sets as one array and the ends of each set in it."""
    ends = np.zeros(len(points) + 1, dtype=np.int64)
    np.cumsum([len(p) for p in points], out=ends[1:])
    return np.concatenate(points) if points else np.zeros((0, 2)), ends


def fit_ring_center(pairing: DotPairing, start, angle: float, reach: float = 12.0) -> RotationFit:
    """Refine a ring centre from a start point, for a known rotation.

    Parameters
    ----------
    pairing : DotPairing
        E.g. ``known_apart(np.argwhere(left), np.argwhere(rotated_right))``.
    start : (row, col)
        Start point, within about ten pixels of the centre at 5° (the fit
        converges while the rotation field it predicts is off by under a pixel).
    angle : float
        The rotation, degrees, counter-clockwise positive.
    reach : float
        Displacement (px) out to which the first iterations look for partners.

    Returns
    -------
    RotationFit
        ``.center`` and ``.evidence`` (decide with ``.evidence.reason()``).
    """
    m = rotation_matrix(check_angle(angle)) - np.eye(2)
    return fit_rotation_field(pairing, np.asarray(start, dtype=np.float64), m, False, reach)


def quick_fits(pairing: DotPairing, starts, matrices, fit_matrix: bool, reach: float) -> list:
    """For each of `starts`, the best supported of one-iteration fits from it, one per
    start matrix of its own (``matrices[k]`` for ``starts[k]``).

    The cheap screen of candidate centres before their full fits: each M0 of
    ``matrices[k]`` (M = A − I) starts :func:`fit_rotation_field` for one iteration
    without the evidence; the fit with the most inliers wins (the first on a tie). All
    are fitted together (:func:`_fit_fields`), each the one it would be alone.

    Returns
    -------
    list of RotationFit or None
        None for a start from which no fit pairs a dot.
    """
    flat = [(k, m0) for k, mats in enumerate(matrices) for m0 in mats]
    fits = _fit_fields(pairing, [starts[k] for k, _ in flat], [m0 for _, m0 in flat],
                       fit_matrix, reach, 1) if flat else []
    best = [None] * len(starts)
    for (k, _), fit in zip(flat, fits, strict=True):
        if fit.inliers and (best[k] is None or fit.inliers > best[k].inliers):
            best[k] = fit
    return best


def has_partner(points: np.ndarray, tree: cKDTree, fit: RotationFit) -> np.ndarray:
    """Mask of the dots of one superimposed image whose partner under `fit`'s field is
    among them (within :data:`TOLERANCE_WITHIN`); `tree` is a tree of `points`."""
    predicted = points + _transformed(points - fit.center, fit.matrix)
    dist, idx = tree.query(predicted, distance_upper_bound=TOLERANCE_WITHIN)
    return np.isfinite(dist) & (idx != np.arange(len(points)))


@dataclass(frozen=True)
class OffsetVotes:
    """Votes of dot pairs for the offset between two dot sets (a 2-D histogram).

    ``counts[i, j]`` counts the (base, partner) pairs with ``base − partner``
    within half a pixel of ``(i − reach, j − reach)``, summed over the 3 × 3 cells
    around it (the pairing tolerance).
    """

    counts: np.ndarray
    reach: int

    def offset(self, cell) -> np.ndarray:
        """The ``(row, col)`` offset of a cell."""
        return np.asarray(cell, dtype=np.float64) - self.reach

    def best(self) -> tuple[np.ndarray, float]:
        """The most voted offset and its votes."""
        flat = int(np.argmax(self.counts))
        return self.offset(divmod(flat, self.counts.shape[1])), float(self.counts.flat[flat])

    @property
    def background(self) -> float:
        """The typical count of an offset that explains nothing (the median cell)."""
        flat = self.counts.ravel()
        if flat.size % 2 == 0:  # not from offset_votes (2 reach + 1 cells a side)
            return float(np.median(flat))
        # The middle of an odd number of counts, as np.median takes it, without its cost.
        return float(np.partition(flat, flat.size // 2)[flat.size // 2])


def offset_votes(bases, partners, reach: int, most: int = 3000) -> OffsetVotes:
    """Histogram of the offsets ``base − partner`` of all pairs at most `reach` apart.

    For two views of one scene, ``right(p) = left(p + δ)`` puts each left dot's
    partner at p − δ: the offsets of true pairs pile up at δ, those of chance
    pairs spread evenly. With a known rotation each such offset is one vote for a
    fixed point (:func:`~napari_moire.geometry.fixed_point_from_disparity`), so
    this is the normal-vote accumulator of the paper with the dots known apart.

    Parameters
    ----------
    bases, partners : ndarray (N, 2), (K, 2)
        ``(row, col)`` dots; at most `most` bases are used (a regular subsample).
    reach : int
        Largest offset (px, each coordinate).

    Returns
    -------
    OffsetVotes
    """
    reach = int(reach)
    itself = bases is partners
    bases = np.asarray(bases, dtype=np.float64).reshape(-1, 2)
    bases = _thinned(bases, most)
    partners = np.asarray(partners, dtype=np.float64).reshape(-1, 2)
    # All of a dot set against itself: each pair's offset o has its reverse's −o, so the
    # rows of offsets >= 0 are counted and mirrored into the others.
    upper = itself and len(bases) == len(partners)
    side = 2 * reach + 1
    counts = np.zeros((side, side))
    if len(bases) and len(partners):
        cells = _whole_pixel_offsets(bases, partners, reach, upper=upper)
        if cells is None:
            cells = kernels(__package__).offset_counts(bases, partners, reach, upper)
        cells = cells.reshape(side, side)
        if upper:
            cells[:reach] = cells[reach + 1:][::-1, ::-1]
        # uniform_filter(cells, 3, mode="constant") * 9, without scipy's per-call cost
        counts = kernels(__package__).vote_box(cells)
    return OffsetVotes(counts, reach)


#: Rough costs (ns) of the three ways to the offset histogram of whole-pixel dots, per
#: gathered window cell, per enumerated pair, and per FFT cell and doubling (2-core Xeon):
#: :func:`offset_votes` takes the cheapest; all three count exactly.
WINDOW_COST, PAIR_COST, FFT_COST = 0.05, 6.0, 1.5
#: Largest grid (cells) whose offset histogram :func:`_offsets_by_fft` computes: its
#: float32 transforms then count exactly (rounding error < 0.05 with at most 3000
#: bases) in about 16 bytes per cell.
FFT_CELLS = 2**19


def _whole_pixel_offsets(bases: np.ndarray, partners: np.ndarray, reach: int,
                         way: str | None = None, upper: bool = False):
    """The histogram of the offsets ``base − partner`` within ``[−reach, reach]`` (flat,
    row-major) when the dots lie on whole pixels, by the cheapest of ``"windows"``,
    ``"fft"`` and ``"pairs"`` (or by `way`); None for sub-pixel dots (the pairs then).
    With `upper`, the rows of negative row offsets may be left 0 (the fft fills them)."""
    if not (_whole(bases) and _whole(partners)):
        return None
    lo = np.minimum(_least(bases), _least(partners)).astype(np.int64)
    extent = np.maximum(_most(bases), _most(partners)).astype(np.int64) - lo + 1
    side = 2 * reach + 1
    windows = float(len(bases)) * side * side
    # Lags up to ± reach do not wrap around a grid of extent + reach.
    grid = tuple(sfft.next_fast_len(int(n) + reach, real=True) for n in extent)
    cells = float(np.prod(grid))
    costs = {"windows": WINDOW_COST * windows,
             "pairs": PAIR_COST * windows * len(partners) / float(np.prod(extent)),
             "fft": FFT_COST * cells * np.log2(cells) if cells <= FFT_CELLS else np.inf}
    way = min(costs, key=costs.get) if way is None else way
    if way == "fft":
        return _offsets_by_fft(bases - lo, partners - lo, reach, grid)
    if way == "windows":
        return _offsets_by_windows(bases - lo, partners - lo, reach, extent, upper)
    return kernels(__package__).offset_counts(bases, partners, reach, upper)


def _count_image(points: np.ndarray, shape, dtype) -> np.ndarray:
    """Points (whole pixels, within `shape`) counted per pixel."""
    cells = points.astype(np.int64)
    image = np.zeros(shape, dtype=dtype)
    image[cells[:, 0], cells[:, 1]] = 1
    if np.count_nonzero(image) < len(cells):  # a pixel holds several points
        image = np.zeros(shape, dtype=np.result_type(dtype, np.int32))
        np.add.at(image, (cells[:, 0], cells[:, 1]), 1)
    return image


def _offsets_by_fft(bases: np.ndarray, partners: np.ndarray, reach: int, grid):
    """The offset histogram of whole-pixel dots (from (0, 0)) by the cross-correlation
    of the two dot images on a `grid` of at least their extent + `reach`."""
    spectrum = sfft.rfft2(_count_image(bases, grid, np.float32))
    spectrum *= np.conj(sfft.rfft2(_count_image(partners, grid, np.float32)))
    correlation = sfft.irfft2(spectrum, grid, overwrite_x=True)  # [o]: base − partner = o
    lags = np.arange(-reach, reach + 1)
    return np.rint(correlation[np.ix_(lags % grid[0], lags % grid[1])]).astype(np.int64).ravel()


def _offsets_by_windows(bases: np.ndarray, partners: np.ndarray, reach: int, extent,
                        upper: bool = False):
    """The offset histogram of whole-pixel dots (from (0, 0), within `extent`): the
    partners in the window of ``2 reach + 1`` px about each base, summed over the bases
    (with `upper`, the rows of row offsets >= 0 only, the others 0)."""
    side = 2 * reach + 1
    loops = kernels(__package__)
    # Empty columns on the right for the loop's rows of whole vectors.
    shape = (int(extent[0]) + 2 * reach, int(extent[1]) + 2 * reach + loops.window_width(side)
             - side)
    image = _count_image(partners + reach, shape, np.uint8)
    # The window at b holds the partners at b − reach … b + reach: offset reach − k at [k].
    counts = loops.window_totals(image, bases.astype(np.int64), side,
                                 reach + 1 if upper else side)
    return counts[::-1, ::-1].ravel()



def rival_peaks(votes: OffsetVotes, best, most: int = 3) -> np.ndarray:
    """Offsets of the strongest local maxima of `votes` at least ``SECOND_APART`` px
    from `best`, strongest first: where a second solution would start from."""
    best = np.asarray(best, dtype=np.float64)
    # the 3 × 3 maxima (0 outside) above the background, the far ones, in one compiled call
    return kernels(__package__).rival_offsets(votes.counts, votes.background, votes.reach,
                                              float(best[0]), float(best[1]), SECOND_APART,
                                              int(most))
