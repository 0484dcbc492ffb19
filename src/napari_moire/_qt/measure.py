"""Measure disparity / depth of a stereo pair of layers (stage 4), per region if asked.

Built to be extended (e.g. by a disparity-map widget): :class:`CameraStageWidget`
has the optional calibration fields (its form's ``focal_px``, ``baseline``,
``doffs``, ``unit``) and reads them from a layer's metadata, :func:`camera_from`
turns them into a camera (``None`` when depth is off), the table rows are the
result's own (``DisparityResult.to_records``, with depth when a camera is given, as
the CLI prints them), and the widget's table is a generic
:class:`~.table.ResultsTable`.
"""

from __future__ import annotations

import math

from magicgui.widgets import PushButton

from .. import measure_disparity
from .._napari.layers import MARK, StageOutput, dot_array, labels_array
from .._napari.results import summarize
from ..hough import ESTIMATORS
from ..samples import CameraParameters
from .base import StageWidget, check_cancelled, run_steps
from .fields import core_defaults

__all__ = ["CameraStageWidget", "MeasureWidget", "measure_steps", "measure_layers",
           "camera_from", "MEASURE"]

#: Defaults of :func:`napari_moire.measure_disparity`, which the widget starts from.
MEASURE = core_defaults(measure_disparity)


def camera_from(focal_px: float, baseline: float, doffs: float = 0.0,
                unit: str = "mm") -> CameraParameters | None:
    """The calibration, or None when focal length or baseline is 0 (depth off)."""
    if focal_px <= 0 or baseline <= 0:
        return None
    return CameraParameters(float(focal_px), float(baseline), float(doffs), unit or "mm")


def measure_steps(left, right, angle: float = MEASURE["angle"], regions=None,
                  density: float = MEASURE["density"],
                  max_disparity: int | None = MEASURE["max_disparity"], focal_px: float = 0.0,
                  baseline: float = 0.0, doffs: float = 0.0, unit: str = "mm",
                  estimator: str = MEASURE["estimator"],
                  threshold: float | None = MEASURE["threshold"]):
    """Steps of :func:`measure_layers` (a generator, for the widget's worker)."""
    camera = camera_from(focal_px, baseline, doffs, unit)
    left_dots = dot_array(left, density)
    yield "left image as dots"
    right_dots = dot_array(right, density)
    label_array = labels_array(regions, left_dots.shape)
    yield "right image as dots"
    result = measure_disparity(left_dots, right_dots, angle, label_array,
                               max_disparity=max_disparity, estimator=estimator,
                               threshold=threshold, progress=check_cancelled)
    yield "measured"
    rows, layers, message, notice = summarize(left, result, camera, label_array)
    return StageOutput(layers, rows, result, message, notice)


def measure_layers(left, right, angle: float = MEASURE["angle"], regions=None,
                   density: float = MEASURE["density"],
                   max_disparity: int | None = MEASURE["max_disparity"], focal_px: float = 0.0,
                   baseline: float = 0.0, doffs: float = 0.0, unit: str = "mm",
                   estimator: str = MEASURE["estimator"],
                   threshold: float | None = MEASURE["threshold"]) -> StageOutput:
    """Disparity (and depth) of a stereo pair of layers, for the whole image or per region.

    Parameters
    ----------
    left, right : napari.layers.Image
        The pair (dot layers, or any gray/RGB image, converted at `density`).
    angle : float
        Rotation of the right image, degrees, counter-clockwise positive.
    regions : napari.layers.Labels, optional
        Regions (0 = background) measured one by one.
    density, max_disparity
        Parameters of :func:`napari_moire.measure_disparity`, with its defaults
        (`max_disparity` None: the range the image can show).
    focal_px, baseline, doffs, unit
        Camera for depth Z = f·B / (d + doffs); focal length or baseline 0: no depth.
    estimator, threshold
        The centre estimator of :func:`napari_moire.measure_disparity` and, for the
        Hough-based ones, the threshold (None: the estimator's default).

    Returns
    -------
    StageOutput
        ``.result``: the ``DisparityResult``; ``.rows``: one record per region, or
        one for the whole image without regions; ``.layers``: Points
        ``"<left> disparity"`` at the ring centres and their labels
        ``"<left> disparity labels"`` (with leader lines to centres outside their
        region).
    """
    return run_steps(measure_steps(left, right, angle, regions, density, max_disparity,
                                   focal_px, baseline, doffs, unit, estimator, threshold))


class CameraStageWidget(StageWidget):
    """A widget with camera fields (``focal_px``, ``baseline``, ``doffs``, ``unit``) and a
    **Camera from layer metadata** button above Run."""

    def __init__(self, napari_viewer, extra=()):
        self.camera_button = PushButton(
            name="camera_from_layer", text="Camera from layer metadata",
            tooltip="Fill the camera fields from the left layer's metadata, when it has a "
                    "calibration (the Motorcycle sample does)")
        super().__init__(napari_viewer, extra=extra, actions=[self.camera_button])
        self.camera_button.changed.connect(self.camera_from_layer)

    def camera_from_layer(self, *_):
        """Fill the camera fields from the left layer's metadata (a notification if unusable)."""
        layer = self.inputs.left.value
        info = layer.metadata.get(MARK) if layer is not None else None
        camera = info.get("camera") if isinstance(info, dict) else None
        if not camera:
            self._notify_warning("the left layer has no camera calibration in its metadata")
            return
        if not isinstance(camera, dict):
            self._notify_warning(f"the camera in the metadata of {layer.name!r} is a "
                                 f"{type(camera).__name__}, not a mapping: fields unchanged")
            return
        values, bad = {}, []
        for key in ("focal_px", "baseline", "doffs"):
            if key not in camera:
                continue
            widget = self.parameters[key]
            try:
                value = float(camera[key])
            except (TypeError, ValueError):
                bad.append(f"{key} = {camera[key]!r}")
                continue
            if not (math.isfinite(value) and widget.min <= value <= widget.max):
                bad.append(f"{key} = {camera[key]!r}")
                continue
            values[key] = value
        if "unit" in camera:
            values["unit"] = str(camera["unit"])
        if bad:
            self._notify_warning(f"the camera in the metadata of {layer.name!r} has unusable "
                                 f"values ({', '.join(bad)}): fields unchanged")
            return
        for key, value in values.items():
            self.parameters[key].value = value
        self.status.value = "camera calibration read from the left layer"


class MeasureWidget(CameraStageWidget):
    """Dock widget: left/right, angle, optional regions and camera → table, points, CSV."""

    title = "Measure disparity / depth"
    n_steps = 3
    steps = staticmethod(measure_steps)
    form = "measure"
    core = measure_disparity
    estimators = ESTIMATORS
    table_name = "disparity"
