"""Pipeline: convert → superimpose → find ring centres → measure, in one go, with defaults."""

from __future__ import annotations

import numpy as np
from magicgui.widgets import FloatSpinBox

from .. import find_ring_centers, measure_disparity, superimpose
from ..geometry import image_center
from ._base import StageWidget, layer_picker, prefer_left, prefer_right, run_steps
from ._detect import ring_center_layers
from ._layers import StageOutput, dot_array, image_array, output_tuple
from ._measure import labels_array, summarize
from ._superimpose import moire_name
from ._table import ResultsTable

__all__ = ["PipelineWidget", "pipeline_steps", "run_pipeline", "PIPELINE_THRESHOLD"]

#: Detection threshold of the pipeline (lines), that of ``measure_disparity``: the
#: rings are confirmed by the dots, so a lower line count than the paper's 25 is safe.
PIPELINE_THRESHOLD = 10.0


def _is_dot_layer(layer) -> bool:
    array = image_array(layer)
    return array.dtype == bool


def pipeline_steps(left, right, regions=None, angle: float = 5.0, density: float = 0.05):
    """Steps of :func:`run_pipeline` (a generator, for the widget's worker)."""
    layers = []
    dots = {}
    for side, layer in (("left", left), ("right", right)):
        dots[side] = dot_array(layer, density)
        if not _is_dot_layer(layer):
            layers.append(output_tuple(dots[side], f"{layer.name} dots", "image", layer,
                                       info={"density": float(dots[side].mean())},
                                       colormap="gray", contrast_limits=(0, 1),
                                       visible=False))
        yield f"{side} image as dots"
    label_array = labels_array(regions, dots["left"].shape)
    center = image_center(dots["left"].shape)
    moire = superimpose(dots["left"], dots["right"], angle, center)
    name = moire_name(left, right)
    layers.append(output_tuple(moire, name, "image", left,
                               info={"angle": float(angle), "center": center.tolist(),
                                     "shift": [0.0, 0.0], "pair": [left.name, right.name]},
                               colormap="gray", contrast_limits=(0, 1)))
    yield "superimposed"
    n_regions = 1 if label_array is None else max(1, len(np.setdiff1d(label_array, [0])))
    rings = find_ring_centers(moire, n_regions, angle=angle, threshold=PIPELINE_THRESHOLD)
    layers += ring_center_layers(left, rings, text=False, show_accumulator=False, name=name)
    yield "ring centres found"
    result = measure_disparity(dots["left"], dots["right"], angle, label_array)
    rows, points, message, notice = summarize(left, result)
    layers.append(points)
    yield "measured"
    return StageOutput(layers, rows, result, message, notice)


def run_pipeline(left, right, regions=None, angle: float = 5.0,
                 density: float = 0.05) -> StageOutput:
    """The whole method on a stereo pair of layers, with the defaults.

    Gray/RGB layers become dots (high-pass, `density`); the right one is rotated
    by `angle` about the image centre and superimposed; the ring centres are
    found (one per region); the disparity is measured for the whole image and for
    each region of `regions`.

    Returns
    -------
    StageOutput
        ``.layers``: dots (hidden, for gray inputs), ``"Moiré (<left>, <right>)"``,
        its ring centres and accumulator (hidden), and ``"<left> disparity"``
        points labelled with d; ``.rows`` and ``.result`` as for the Measure widget.
    """
    return run_steps(pipeline_steps(left, right, regions, angle, density))


class PipelineWidget(StageWidget):
    """Dock widget for first-time users: pick the pair, press Run, read the table."""

    title = "Moiré pipeline"
    n_steps = 5
    steps = staticmethod(pipeline_steps)

    def __init__(self, napari_viewer):
        viewer = napari_viewer
        left = layer_picker(viewer, "left", order=prefer_left,
                            tooltip="Left image (any 2-D image layer)")
        right = layer_picker(viewer, "right", order=prefer_right,
                             tooltip="Right image: right[:, x] = left[:, x + d], same shape")
        regions = layer_picker(viewer, "regions", ("labels",), optional=True,
                              tooltip="Optional Labels layer: each region is measured "
                                      "on its own (the two-region sample has one)")
        angle = FloatSpinBox(name="angle", label="angle (deg)", value=5.0, min=-45.0,
                             max=45.0, step=0.5,
                             tooltip="Rotation of the right image, degrees, counter-clockwise "
                                     "(paper: 5)")
        density = FloatSpinBox(name="density", value=0.05, min=0.001, max=0.5, step=0.005,
                               tooltip="Dot density for gray images (0–1; 0.05 = 5 %)")
        self.table = ResultsTable("pipeline")
        super().__init__(viewer, [left, right, regions], [angle, density], extra=[self.table])

    def present(self, output: StageOutput, protect=()):
        super().present(output, protect)
        self.table.set_rows(output.rows)
