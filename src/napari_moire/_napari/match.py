"""Match on layers: a probe layer against one or many candidate layers (the paper's §3).

The ranking and the yes/no decisions are :func:`napari_moire.identify`'s; the
Moiré image of the probe with its best candidate (:func:`napari_moire.match`)
is added so the rings (or their absence) can be seen. :func:`match_work`
estimates what a search costs before it starts.
"""

from __future__ import annotations

import re
from dataclasses import replace

from .. import identify, match
from ..matching._pairs import features
from ..matching._settings import rotation_steps, settings
from ..matching.score import image_shape
from ..superimpose import superimpose
from .layers import StageOutput, image_array
from .results import best_candidate_layer
from .steps import check_cancelled, core_defaults, run_steps

__all__ = ["match_steps", "match_layers", "match_work", "best_moire", "CORE",
           "BYTES_PER_ROTATION_PIXEL", "SECONDS_PER_ROTATION_PIXEL"]

#: Defaults of :func:`napari_moire.match`, which the widget and the functions start from.
CORE = core_defaults(match)

#: Cost of the ring-pair search per (searched rotation × image pixel): peak bytes and
#: seconds, the upper end of what benchmarks/bench_widgets.py measures (its table of the
#: Match widget's search cost; tests/_qt check the bytes against tracemalloc).
BYTES_PER_ROTATION_PIXEL = 17.0
SECONDS_PER_ROTATION_PIXEL = 2.0e-7


def match_work(shape, n_candidates: int, *, method: str = CORE["method"],
               density: float = CORE["density"], tolerance: float = CORE["tolerance"],
               max_shift: int = CORE["max_shift"],
               max_rotation: float = CORE["max_rotation"]) -> tuple[float, float]:
    """Estimated peak memory (bytes) and time (seconds) of identifying a probe of `shape`.

    The ring-pair search correlates the images once per searched rotation (FFTs of
    the image size, whatever the shift range): both grow with rotations × pixels,
    one candidate at a time; the paper method does no search.
    """
    if method != "pairs":
        return 0.0, 0.0
    work = len(rotation_steps(tuple(shape[:2]), float(max_rotation))) * shape[0] * shape[1]
    return BYTES_PER_ROTATION_PIXEL * work, SECONDS_PER_ROTATION_PIXEL * work * (n_candidates + 1)


def _options(method, density, average, tolerance, max_shift, max_rotation, min_significance,
             threshold) -> dict:
    """Keyword options of ``identify`` / ``match``; None keeps the core's default."""
    options = {"method": method, "density": density, "tolerance": tolerance,
               "max_shift": max_shift, "max_rotation": max_rotation,
               "min_significance": min_significance}
    if average is not None:
        options["average"] = average
    if method == "paper" and threshold is not None:
        options["threshold"] = threshold
    return options


def best_moire(probe, candidate, angle: float, options: dict):
    """``match(probe, candidate, angle, **options).moire`` without the search: the
    probe's dots and the candidate's rotated by `angle` about the image centre (the
    ranking has compared them already; a second search would hold Cancel up)."""
    # the dots only: not the half-size ones the score also uses
    s = replace(settings(image_shape(probe, "probe"), angle, **options), coarse=None)
    a = features(probe, "probe", s, check_cancelled).dots
    check_cancelled()
    b = features(candidate, "candidate", s, check_cancelled).dots
    return superimpose(a, b, angle, s.center)


def _with_layer_names(exc, probe, candidates, images, angle, options):
    """`exc` of the core, saying which layer it is about.

    The core numbers the gallery ("gallery image k") or does not name the image at
    all (e.g. a blank one): the layer at fault is then found by matching each image
    on its own, without the search (quick).
    """
    def name(found):
        k = int(found.group(1))
        return f"candidate layer {candidates[k].name!r}" if k < len(candidates) else found[0]

    message = re.sub(r"gallery image (\d+)", name, str(exc))
    if message != str(exc):
        return type(exc)(message)
    quick = {**options, "max_shift": 0, "max_rotation": 0.0}
    probe_image, *gallery = images
    for layer, image in [(probe, probe_image), *zip(candidates, gallery, strict=True)]:
        try:
            match(image, image, angle, **quick)
        except ValueError:
            role = "the probe" if layer is probe else "candidate"
            return type(exc)(f"{role} layer {layer.name!r}: {message}")
    return exc


def match_steps(probe, candidates=(), angle: float = CORE["angle"],
                method: str = CORE["method"], density: float = CORE["density"],
                average: int | None = CORE["average"], tolerance: float = CORE["tolerance"],
                max_shift: int = CORE["max_shift"], max_rotation: float = CORE["max_rotation"],
                min_significance: float = CORE["min_significance"],
                threshold: float | None = CORE["threshold"]):
    """Steps of :func:`match_layers` (a generator, for the widget's worker)."""
    probe_array = image_array(probe)
    candidates = list(candidates)
    if not candidates:
        raise ValueError("choose one or more candidate layers to compare the probe with")
    gallery = [image_array(layer) for layer in candidates]
    for layer, image in zip(candidates, gallery, strict=True):
        if image.shape[:2] != probe_array.shape[:2]:
            raise ValueError(
                f"candidate layer {layer.name!r} is {image.shape[0]}x{image.shape[1]} px but "
                f"the probe {probe.name!r} is {probe_array.shape[0]}x{probe_array.shape[1]}: "
                "choose candidates of the probe's size")
    yield "images read"
    options = _options(method, density, average, tolerance, max_shift, max_rotation,
                       min_significance, threshold)
    try:
        ranking = identify(probe_array, gallery, angle, progress=check_cancelled, **options)
        yield "candidates ranked"
        best = ranking.best
        moire = best_moire(probe_array, gallery[best], angle, options)
    except ValueError as exc:
        raise _with_layer_names(exc, probe, candidates, [probe_array, *gallery], angle,
                                options) from None
    yield "Moiré of the best candidate"

    rows = ranking.to_records(names=[layer.name for layer in candidates])
    name = candidates[best].name
    layer = best_candidate_layer(probe, moire, angle, name)
    matches = int(ranking.is_match.sum())
    basis = rows[0]["reason"]  # the best candidate's: what its decision rested on
    if ranking.identified:
        message = f"best: {name}, a match ({basis}); {matches} of {len(candidates)} match"
        notice = ""
    else:
        message = notice = f"no candidate matches {probe.name!r}; the closest is {name} ({basis})"
    return StageOutput([layer], rows, ranking, message, notice)


def match_layers(probe, candidates, angle: float = CORE["angle"],
                 method: str = CORE["method"], density: float = CORE["density"],
                 average: int | None = CORE["average"], tolerance: float = CORE["tolerance"],
                 max_shift: int = CORE["max_shift"], max_rotation: float = CORE["max_rotation"],
                 min_significance: float = CORE["min_significance"],
                 threshold: float | None = CORE["threshold"]) -> StageOutput:
    """Rank candidate layers by their Moiré similarity to a probe layer, with yes/no.

    Parameters
    ----------
    probe : napari.layers.Image
        The image to identify (any 2-D image; RGB converted).
    candidates : list of napari.layers.Image
        Images of the probe's size.
    angle, method, density, average, tolerance, max_shift, max_rotation,
    min_significance, threshold
        Options of :func:`napari_moire.match`, with its defaults (None: the
        method decides).

    Returns
    -------
    StageOutput
        ``.result``: the ``IdentifyResult`` (``.order``, ``.scores``, ``.is_match``);
        ``.rows``: the ranking, best first, with the decision each rests on;
        ``.layers``: the Moiré image of the probe with the best candidate,
        ``"Moiré (<probe>, best candidate)"``, placed beside the probe.
    """
    return run_steps(match_steps(probe, candidates, angle, method, density, average, tolerance,
                                 max_shift, max_rotation, min_significance, threshold))
