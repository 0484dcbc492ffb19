"""Find ring centres on layers: the two-stage Hough on a Moiré layer → Points + accumulator
(stage 3)."""

from __future__ import annotations

from .. import find_ring_centers, to_dots
from ..hough import PEAK_ESTIMATORS, default_threshold
from .layers import StageOutput, dot_array, moire_info
from .results import ring_center_layers, ring_center_records
from .steps import core_defaults, run_steps

__all__ = ["find_centers_steps", "find_centers", "DETECT"]

#: Defaults of :func:`napari_moire.find_ring_centers`, which the widget starts from.
DETECT = core_defaults(find_ring_centers)
DENSITY = core_defaults(to_dots)["density"]


def find_centers_steps(moire, window: int = DETECT["window"],
                       angle_step: float = DETECT["angle_step"],
                       smoothing: int = DETECT["smoothing"],
                       threshold: float | None = DETECT["threshold"],
                       max_centers: int = DETECT["max_centers"], angle: float | None = None,
                       density: float = DENSITY, estimator: str = DETECT["estimator"]):
    """Steps of :func:`find_centers` (a generator, for the widget's worker)."""
    dots = dot_array(moire, density)
    superimposed, problem = moire_info(moire)
    angle = None if angle == 0 else angle
    if angle is None and superimposed is not None:
        angle = superimposed["angle"]
    yield "dots ready"
    rings = find_ring_centers(dots, max_centers, window=window, angle_step=angle_step,
                              smoothing=smoothing, threshold=threshold, angle=angle,
                              estimator=estimator)
    yield "ring centres found"
    rows = ring_center_records(rings, superimposed)
    if rings.found:
        best = rings.centers[0]
        used = default_threshold(estimator) if threshold is None else threshold
        message = (f"{len(rings)} ring centre(s) ({estimator}); strongest at row "
                   f"{best[0]:.2f}, col {best[1]:.2f}: {rings.scores[0]:.0f} lines ≥ "
                   f"threshold {used:g}")
        if estimator not in PEAK_ESTIMATORS:
            message += (f", {int(rings.support[0])} dots paired vs {rings.chance[0]:.0f} "
                        "by chance")
        notice = problem
    else:
        message = notice = rings.reason
    return StageOutput(ring_center_layers(moire, rings), rows, rings, message, notice)


def find_centers(moire, window: int = DETECT["window"], angle_step: float = DETECT["angle_step"],
                 smoothing: int = DETECT["smoothing"],
                 threshold: float | None = DETECT["threshold"],
                 max_centers: int = DETECT["max_centers"], angle: float | None = None,
                 density: float = DENSITY, estimator: str = DETECT["estimator"]) -> StageOutput:
    """Find ring centres in a Moiré layer: Points ``"<name> ring centres"`` + accumulator.

    Parameters
    ----------
    moire : napari.layers.Image
        A superimposed dot image (e.g. from the Superimpose widget); gray images
        are converted at `density` first.
    window, angle_step, smoothing, threshold, max_centers
        The two-stage Hough parameters of :func:`napari_moire.find_ring_centers`
        (px, degrees, px, lines, count), with its defaults (`threshold` None: the
        estimator's).
    angle : float, optional
        The rotation that made the image, degrees; None or 0 = the angle the layer's
        Superimpose record gives, else unknown (fitted).
    density : float, optional
        Dot density for a gray layer.
    estimator : str, optional
        The centre estimator of :func:`napari_moire.find_ring_centers`.

    Returns
    -------
    StageOutput
        ``.layers``: Points (features score, support, chance, rotation), their
        labels and the accumulator Image; ``.result``: the ``RingCenters``; ``.rows``.
    """
    return run_steps(find_centers_steps(moire, window, angle_step, smoothing, threshold,
                                        max_centers, angle, density, estimator))
