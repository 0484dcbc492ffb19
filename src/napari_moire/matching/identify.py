"""Identification: a probe, or many probes in parallel with dask, ranked against a gallery."""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass, field

import numpy as np

from .._validate import check_int, check_options, check_progress
from ._pairs import Bank, bank, features, pair_scores
from ._pairs import probe as prepare_probe
from ._paper import decide_paper
from ._settings import MATCH_OPTIONS, Settings, settings
from .gallery import as_collection
from .score import decide_pairs, image_shape, match_record, pairs_reason, paper_of

__all__ = ["IdentifyResult", "BatchIdentifyResult", "PreparedGallery", "identify",
           "identify_many", "prepare_gallery"]


@dataclass(frozen=True, kw_only=True, eq=False)
class IdentifyResult:
    """A probe ranked against a gallery.

    Attributes
    ----------
    found : bool
        Whether the best-scoring gallery item is a match (also as ``identified``).
    reason : str
        Why the best item is not a match; ``""`` when it is.
    confidence : float
        1 − the best item's p-value.
    order : ndarray of int (G,)
        Gallery indices, best match first.
    scores : ndarray (G,)
        :attr:`MatchResult.score` of the probe against each gallery item, gallery order.
    is_match : ndarray of bool (G,)
        The match decision for each gallery item.
    shares : ndarray (G,)
        :attr:`MatchResult.share` per item (``"pairs"``: the decision's statistic), NaN
        where the ring pairs are not beyond chance (``p_values > far``: no match whatever
        the share, so the noisy copy it needs is not simulated).
    p_values : ndarray (G,)
        :attr:`MatchResult.p_value` per item.
    significance : ndarray (G,)
        Best excess above the shifted-away null, in its standard deviations.
    thresholds : ndarray (G,)
        What a match with each item needs: the least share (``"pairs"``), or the
        lines at the centre (``"paper"``).
    shifts : ndarray (G, 2)
        ``(row, col)`` shift of the best alignment with each item.
    rotations : ndarray (G,)
        Rotation (degrees, counter-clockwise) of the best alignment with each item.
    names : tuple of str
        A name per gallery item (file paths relative to the folder, or indices).
    far : float
        The false-accept rate of each decision.
    method : str
    """

    found: bool
    reason: str
    confidence: float
    order: np.ndarray
    scores: np.ndarray
    is_match: np.ndarray
    shares: np.ndarray
    p_values: np.ndarray
    significance: np.ndarray
    thresholds: np.ndarray
    shifts: np.ndarray
    rotations: np.ndarray
    names: tuple
    far: float
    method: str

    @property
    def best(self) -> int:
        """Index of the best-scoring gallery item."""
        return int(self.order[0])

    @property
    def identified(self) -> bool:
        """Whether the best-scoring gallery item is a match (the same as `found`)."""
        return self.found

    def to_records(self, top: int | None = None, probe: str | None = None,
                   names=None) -> list[dict]:
        """One row per gallery item, best first (at most `top`): the one serializer of a
        ranking, for the CLI (CSV, JSON), the widgets' tables and their CSV export.

        Keys: ``probe`` (when given), ``rank``, ``gallery`` (:attr:`names`, or
        `names`, e.g. layer names), then those of
        :func:`~napari_moire.matching.score.match_record`.
        """
        names = self.names if names is None else tuple(names)
        rows = []
        for rank, k in enumerate(self.order[:top], start=1):
            row = {} if probe is None else {"probe": probe}
            row.update(rank=rank, gallery=names[k])
            row.update(match_record(self.is_match[k], self.scores[k], self.thresholds[k],
                                    self.shares[k], self.significance[k], self.p_values[k],
                                    self.shifts[k], self.rotations[k], self.method,
                                    self.far))
            rows.append(row)
        return rows


@dataclass(frozen=True, kw_only=True, eq=False)
class BatchIdentifyResult:
    """Many probes ranked against one gallery (:func:`identify_many`).

    Attributes
    ----------
    scores : ndarray (P, G)
        Score of probe i against gallery item j.
    is_match : ndarray of bool (P, G)
    shares : ndarray (P, G)
        The decision's statistic (:attr:`MatchResult.share`), NaN where the ring pairs
        are not beyond chance (see :attr:`IdentifyResult.shares`).
    order : ndarray of int (P, G)
        Row i: gallery indices, best first, for probe i.
    probe_names, gallery_names : tuple of str
    far : float
        The false-accept rate of each decision.
    method : str
    """

    scores: np.ndarray
    is_match: np.ndarray
    shares: np.ndarray
    order: np.ndarray
    probe_names: tuple
    gallery_names: tuple
    far: float
    method: str

    @property
    def best(self) -> np.ndarray:
        """Best gallery index for each probe, shape (P,)."""
        return self.order[:, 0].copy()

    def to_records(self, top: int | None = None, probe_names=None,
                   gallery_names=None) -> list[dict]:
        """One row per probe and gallery item, each probe's best first (at most `top`
        per probe): ``probe``, ``rank``, ``gallery``, ``is_match``, ``score``, ``share``
        (the keys of :meth:`IdentifyResult.to_records` that a batch holds), named by
        :attr:`probe_names` and :attr:`gallery_names` or the names given."""
        probes = self.probe_names if probe_names is None else tuple(probe_names)
        names = self.gallery_names if gallery_names is None else tuple(gallery_names)
        return [{"probe": probes[i], "rank": rank, "gallery": names[k],
                 "is_match": bool(self.is_match[i, k]), "score": float(self.scores[i, k]),
                 "share": float(self.shares[i, k])}
                for i in range(len(probes))
                for rank, k in enumerate(self.order[i, :top], start=1)]


def references(items, names, s: Settings, progress=None) -> Bank:
    """Prepare every gallery image once (dots, partner maps and their spectra);
    ``progress(0, len(items))`` after each step of it: each filter and each kind of an
    image's dots, each stage of its partner maps, its spectra and each stacked block
    (none is compared yet)."""
    ping = None if progress is None else lambda: progress(0, len(items))
    feats = []
    for item, label in zip(items, names, strict=True):
        f = features(item, f"gallery image {label}", s, ping)
        if f.channels[0].shape != s.shape:
            raise ValueError(
                f"gallery image {label} is {f.channels[0].shape[0]}x"
                f"{f.channels[0].shape[1]} px but the probe (or the first gallery image) is "
                f"{s.shape[0]}x{s.shape[1]}; all images must have the same size (crop or "
                "resize them)"
            )
        feats.append(f)
        if ping is not None:
            ping()
    return bank(feats, s, ping)


@dataclass(frozen=True, eq=False)
class PreparedGallery:
    """A gallery prepared once (:func:`prepare_gallery`) for many calls of :func:`identify`
    and :func:`identify_many`: its images' dots, partner maps and their spectra, stacked.

    Attributes
    ----------
    names : tuple of str
        A name per gallery image.
    settings : Settings
        The options of :func:`~napari_moire.match` it was prepared with (fixed).
    """

    names: tuple
    settings: Settings
    bank: Bank = field(repr=False)

    def __len__(self) -> int:
        return len(self.names)


def prepare_gallery(gallery, angle: float = 3.0, **options) -> PreparedGallery:
    """Prepare a gallery once, to identify many probes against it quickly.

    Parameters
    ----------
    gallery : array_like (G, rows, cols[, channels]), list of images, or folder path
        Images of one size (see :func:`identify`).
    angle : float, optional
        Moiré rotation θ, degrees, counter-clockwise positive (paper: 3).
    **options
        Any keyword option of :func:`~napari_moire.match`; they are fixed for every
        identification against this gallery.

    Returns
    -------
    PreparedGallery
        Pass it as the gallery of :func:`identify` or :func:`identify_many` (without
        options: they were chosen here).

    Notes
    -----
    The first probe at a noise level also simulates, for each gallery image, the
    noisy copy that sets the decision's expected excess; later probes at that level
    reuse it.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> images = [rng.integers(0, 256, (64, 64)).astype(np.uint8) for _ in range(3)]
    >>> prepared = prepare_gallery(images)
    >>> len(prepared), identify(images[1], prepared).best
    (3, 1)
    """
    check_options(options, MATCH_OPTIONS, "prepare_gallery")
    items, names = as_collection(gallery, "gallery")
    return _prepare(items, names, image_shape(items[0], f"gallery image {names[0]}"), angle,
                    options)


def _prepare(items, names, shape, angle, options: dict, progress=None) -> PreparedGallery:
    s = settings(shape, angle, **options)
    return PreparedGallery(names, s, references(items, names, s, progress))


def _prepared(gallery, shape, angle, options: dict, caller: str,
              progress=None) -> PreparedGallery:
    """The gallery as prepared: as given, or prepared now for images of `shape`."""
    check_options(options, MATCH_OPTIONS, caller)
    if not isinstance(gallery, PreparedGallery):
        items, names = as_collection(gallery, "gallery")
        return _prepare(items, names, shape, angle, options, progress)
    if options or angle != gallery.settings.angle:
        given = ", ".join([f"angle={angle}"] * (angle != gallery.settings.angle) + list(options))
        raise ValueError(
            f"{caller}: the gallery is prepared and its options are fixed (angle="
            f"{gallery.settings.angle}); leave out {given}, or prepare the gallery with them")
    return gallery


def score_probe(image, refs: Bank, s: Settings, progress=None, label: str = "probe",
                names=None) -> IdentifyResult:
    """Compare one probe image with a prepared gallery, all of it at once; `names` of the
    gallery items (default their indices)."""
    n = len(refs)
    ping = None if progress is None else lambda: progress(0, n)
    feats = features(image, label, s, ping)
    if feats.channels[0].shape != s.shape:
        raise ValueError(
            f"{label} is {feats.channels[0].shape[0]}x{feats.channels[0].shape[1]} px but the "
            f"gallery images are {s.shape[0]}x{s.shape[1]}; all images must have the same size"
        )
    if ping is not None:
        ping()
    side = prepare_probe(feats, s, ping)
    pairs = pair_scores(side, refs, s, progress if s.method == "pairs" else None,
                        every_share=False)
    if s.method == "pairs":
        is_match, threshold = decide_pairs(pairs, s)
        scores, thresholds = pairs.similarity, np.full(n, threshold)
        reasons = [pairs_reason(pairs, k, s) for k in range(n)]
    else:
        scores, thresholds = np.zeros(n), np.zeros(n)
        is_match, reasons = np.zeros(n, dtype=bool), [""] * n
        for k, other in enumerate(refs.features):
            paper = paper_of(feats, other, s)
            is_match[k], reasons[k] = decide_paper(paper, s)
            scores[k], thresholds[k] = paper.lines, paper.needed
            if progress is not None:
                progress(k + 1, n)
    order = ranking(scores)
    best = int(order[0])
    return IdentifyResult(
        found=bool(is_match[best]), reason=reasons[best],
        confidence=1.0 - float(pairs.p_value[best]), order=order, scores=scores,
        is_match=is_match, shares=pairs.share, p_values=pairs.p_value,
        significance=pairs.significance, thresholds=thresholds, shifts=pairs.shift,
        rotations=pairs.rotation,
        names=tuple(str(k) for k in range(n)) if names is None else tuple(names),
        far=s.far, method=s.method)


def ranking(scores: np.ndarray) -> np.ndarray:
    """Indices best first; ties keep gallery order; NaN (no score) last."""
    return np.argsort(-np.nan_to_num(scores, nan=-np.inf), kind="stable", axis=-1)


def identify(probe, gallery, angle: float = 3.0, *, progress=None, **options) -> IdentifyResult:
    """Rank the images of a gallery by their Moiré similarity to a probe.

    Parameters
    ----------
    probe : array_like, 2-D (or RGB/RGBA)
        The image to identify (a dot image if bool).
    gallery : array_like (G, rows, cols[, channels]), list, folder path, or PreparedGallery
        Images of the probe's size. A folder is read with
        :func:`~napari_moire.matching.read_images` (PGM, PNG, TIFF, ...; sub-folders too).
        A gallery from :func:`prepare_gallery` is not prepared again (then give no
        options and its `angle`).
    angle : float, optional
        Moiré rotation θ, degrees, counter-clockwise positive (paper: 3).
    progress : callable, optional
        ``progress(done, total)``: ``(0, total)`` after each step of preparing the
        gallery images (not for a prepared gallery) and the probe (its dots, each
        searched rotation), then ``(done, total)`` after each block of gallery
        images compared (each image for ``method="paper"``, and for images so large that
        one comparison is already a block), and ``(total, total)`` after each block of
        the score's half-size comparison. A callback that raises stops the call there.
    **options
        Any keyword option of :func:`~napari_moire.match` (``method``, ``far``,
        ``max_shift``, ...).

    Returns
    -------
    IdentifyResult
        ``.order`` (gallery indices, best first), ``.scores`` (gallery order),
        ``.is_match``, ``.p_values``, ``.names``; ``.best`` and ``.found``.

    References
    ----------
    .. [1] S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications",
       KOMMIT 2002, §3.3 (a probe compared with every image of a face gallery).

    Examples
    --------
    >>> from napari_moire.samples import face_set
    >>> faces = face_set(probe_index=3, noise_sigma=20.0)
    >>> result = identify(faces.probe, faces.gallery)
    >>> result.best, faces.names[result.best], result.found
    (3, 'D', True)
    >>> int(result.is_match.sum())
    1
    """
    check_progress(progress)
    prepared = _prepared(gallery, image_shape(probe, "probe"), angle, options, "identify",
                         progress)
    s, names = prepared.settings, prepared.names
    return score_probe(probe, prepared.bank, s, progress, names=names)


def _score_chunk(probes: list, labels: list, refs: list, s: Settings) -> tuple:
    rows = [score_probe(p, refs, s, label=f"probe {name}")
            for p, name in zip(probes, labels, strict=True)]
    return tuple(np.stack([getattr(r, name) for r in rows])
                 for name in ("scores", "is_match", "shares"))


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

    The gallery is prepared once (dots, partner maps and their spectra); the probes are split
    into chunks, one dask task each.

    Parameters
    ----------
    probes : array_like (P, rows, cols[, channels]), list of images, or folder path
    gallery : array_like (G, rows, cols[, channels]), list, folder path, or PreparedGallery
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
    >>> batch = identify_many(faces.retakes, faces.gallery, scheduler="synchronous",
    ...                       progress=False)
    >>> batch.scores.shape, batch.best.shape
    ((5, 5), (5,))
    """
    import dask

    if scheduler not in ("threads", "processes", "synchronous"):
        raise ValueError(
            f"scheduler must be 'threads', 'processes' or 'synchronous', got {scheduler!r}; "
            "for a cluster pass client="
        )
    probe_items, probe_names = as_collection(probes, "probes")
    prepared = _prepared(gallery, image_shape(probe_items[0], f"probe {probe_names[0]}"), angle,
                         options, "identify_many")
    s, names, refs = prepared.settings, prepared.names, prepared.bank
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
    scores, is_match, shares = (np.concatenate([p[k] for p in parts]) for k in range(3))
    return BatchIdentifyResult(scores=scores, is_match=is_match, shares=shares,
                               order=ranking(scores),
                               probe_names=probe_names, gallery_names=names, far=s.far,
                               method=s.method)


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def _local_progress(show: bool):
    if not show:
        return contextlib.nullcontext()
    from dask.diagnostics import ProgressBar

    return ProgressBar(out=sys.stderr)


def _run_distributed(client, chunks, refs, s: Settings, show: bool) -> list:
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
