"""The pipeline on layers: convert → superimpose → find ring centres → measure, in one go,
with measure_disparity's defaults."""

from __future__ import annotations

from .. import Moire, measure_disparity
from .layers import StageOutput, dot_array, image_array, labels_array
from .measure import MEASURE
from .results import dots_layer, moire_layer, summarize
from .steps import check_cancelled, run_steps

__all__ = ["pipeline_steps", "run_pipeline"]


def _is_dot_layer(layer) -> bool:
    array = image_array(layer)
    return array.dtype == bool


def pipeline_steps(left, right, regions=None, angle: float = MEASURE["angle"],
                   density: float = MEASURE["density"]):
    """Steps of :func:`run_pipeline` (a generator, for the widget's worker)."""
    layers = []
    dots = {}
    for side, layer in (("left", left), ("right", right)):
        dots[side] = dot_array(layer, density)
        if not _is_dot_layer(layer):
            layers.append(dots_layer(layer, dots[side], {"density": float(dots[side].mean())},
                                     visible=False))
        yield f"{side} image as dots"
    label_array = labels_array(regions, dots["left"].shape)
    layers.append(moire_layer(left, right, Moire.from_dots(dots["left"], dots["right"], angle)))
    yield "superimposed"
    # measure_disparity finds the fixed point of this same superimposition (rotation
    # about the image centre) by its own exact votes: nothing is detected twice
    result = measure_disparity(dots["left"], dots["right"], angle, label_array,
                               progress=check_cancelled)
    rows, points, message, notice = summarize(left, result, None, label_array)
    layers += points
    yield "measured"
    return StageOutput(layers, rows, result, message, notice)


def run_pipeline(left, right, regions=None, angle: float = MEASURE["angle"],
                 density: float = MEASURE["density"]) -> StageOutput:
    """The whole method on a stereo pair of layers, with measure_disparity's defaults.

    Gray/RGB layers become dots (high-pass, `density`); the right one is rotated
    by `angle` about the image centre and superimposed; the disparity is measured
    (the ring centres found and confirmed) for the whole image, or for each region
    of `regions`.

    Returns
    -------
    StageOutput
        ``.layers``: dots (hidden, for gray inputs), ``"Moiré (<left>, <right>)"``
        and ``"<left> disparity"`` points at the ring centres with their labels;
        ``.rows`` and ``.result`` as for the Measure widget.
    """
    return run_steps(pipeline_steps(left, right, regions, angle, density))
