"""Find ring centres: the two-stage Hough on a Moiré layer → Points + accumulator (stage 3)."""

from __future__ import annotations

import numpy as np

from .. import find_ring_centers, to_dots
from .._napari.layers import StageOutput, dot_array, label_layer, moire_info, output_tuple
from ..hough import IMAGE_ESTIMATORS, PEAK_ESTIMATORS, default_threshold
from .base import StageWidget, layer_picker, prefer_moire, run_steps
from .fields import core_defaults, core_field, density_field, estimator_fields
from .table import ResultsTable

__all__ = ["DetectWidget", "find_centers_steps", "find_centers", "ring_center_layers",
           "ring_center_records", "DETECT"]

#: Defaults of :func:`napari_moire.find_ring_centers`, which the widget starts from.
DETECT = core_defaults(find_ring_centers)
DENSITY = core_defaults(to_dots)["density"]


def _point_size(source) -> float:
    data = source.data[0] if getattr(source, "multiscale", False) else source.data
    return max(3.0, min(data.shape[:2]) / 16.0)


def ring_center_layers(source, rings, *, text: bool = True, accumulator: bool = True,
                       show_accumulator: bool = True, name: str | None = None) -> list:
    """LayerDataTuples of a ``RingCenters``: Points of the centres, their labels (a Shapes
    layer of text on dark boxes beside the markers) and the accumulator image.

    All are placed like `source` (its whole transform): the points are (row, col)
    pixels of it, and the accumulator's [0, 0] is ``accumulator_origin``, its cells
    ``accumulator_scale`` pixels, so it overlays the image even beyond it.
    """
    base = name or source.name
    features = {
        "score": np.asarray(rings.scores, dtype=float),
        "support": np.asarray(rings.support, dtype=int),
        "chance": np.asarray(rings.chance, dtype=float),
        "rotation": np.asarray(rings.rotations, dtype=float),
    }
    centers = np.asarray(rings.centers, dtype=float).reshape(-1, 2)
    layers = [output_tuple(centers, f"{base} ring centres", "points", source,
                           features=features, symbol="cross", size=_point_size(source),
                           face_color="yellow", border_color="yellow", border_width=0)]
    if text:
        texts = [f"{score:.0f} lines" for score in rings.scores]
        layers.append(label_layer(source, f"{base} ring centre labels", centers, texts,
                                  "yellow"))
    if accumulator:
        acc = rings.accumulator
        layers.append(output_tuple(
            acc, f"{base} accumulator", "image", source, origin=rings.accumulator_origin,
            cell=float(rings.accumulator_scale),
            info={"origin": list(rings.accumulator_origin)}, colormap="inferno",
            blending="additive", opacity=0.6, visible=show_accumulator,
            contrast_limits=(0.0, max(float(acc.max()), 1.0))))
    return layers


def ring_center_records(rings, superimposed: dict | None = None) -> list:
    """The rows of a ``RingCenters`` (its ``to_records``); with the Superimpose record
    (:func:`~._layers.moire_info`) of an unshifted Moiré image, with the disparity each
    centre implies."""
    if superimposed and not np.any(superimposed.get("shift", (0.0, 0.0))):
        return rings.to_records(superimposed.get("angle"), superimposed.get("center"))
    return rings.to_records()


def find_centers_steps(moire, window: int = DETECT["window"],
                       angle_step: float = DETECT["angle_step"],
                       smoothing: int = DETECT["smoothing"],
                       threshold: float | None = DETECT["threshold"],
                       max_centers: int = DETECT["max_centers"], angle: float | None = None,
                       density: float = DENSITY, estimator: str = DETECT["estimator"]):
    """Steps of :func:`find_centers` (a generator, for the widget's worker)."""
    dots = dot_array(moire, density)
    superimposed, problem = moire_info(moire)
    yield "dots ready"
    rings = find_ring_centers(dots, max_centers, window=window, angle_step=angle_step,
                              smoothing=smoothing, threshold=threshold,
                              angle=None if angle == 0 else angle, estimator=estimator)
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
        The rotation that made the image, degrees; None or 0 = unknown (fitted).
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


class DetectWidget(StageWidget):
    """Dock widget: Hough parameters → Points of the centres, accumulator, table."""

    title = "Find ring centres"
    n_steps = 2
    steps = staticmethod(find_centers_steps)

    def __init__(self, napari_viewer):
        viewer = napari_viewer
        moire = layer_picker(viewer, "moire", label="Moiré layer", order=prefer_moire, tooltip=(
            "A superimposed dot image, e.g. from the Superimpose widget (its angle and "
            "centre are then used to report the disparity each centre implies)"))
        f = find_ring_centers
        window = core_field(f, "window", label="window (px)", minimum=4, maximum=256,
                            tooltip="Side of the local line-Hough windows, pixels (paper: 16)")
        angle_step = core_field(f, "angle_step", label="angle step (deg)", minimum=0.5,
                                maximum=45.0, step=0.5,
                                tooltip="Angular resolution of the local line Hough, "
                                        "degrees (paper: 5)")
        smoothing = core_field(f, "smoothing", label="smoothing (px)", minimum=1, maximum=128,
                               tooltip="Side of the box that smooths the accumulator, "
                                       "pixels (paper: 20)")
        estimator, threshold = estimator_fields(f, IMAGE_ESTIMATORS)
        max_centers = core_field(f, "max_centers", label="max centres", minimum=1, maximum=20,
                                 tooltip="Most ring systems to report (several regions with "
                                         "different disparities give several)")
        angle = core_field(f, "angle", label="known angle (deg)", minimum=-89.0, maximum=89.0,
                           step=0.5, none_value=0.0,
                           tooltip="The rotation that made the Moiré image, degrees, "
                                   "counter-clockwise; 0 = unknown (fitted from the dots). "
                                   "Knowing it makes the centre more accurate.")
        self.table = ResultsTable("ring_centres")
        super().__init__(viewer, [moire],
                         [estimator, window, angle_step, smoothing, threshold, max_centers,
                          angle, density_field(to_dots)], extra=[self.table])
