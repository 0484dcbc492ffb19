"""Measure disparity / depth: the dock widget of :mod:`.._napari.measure` (stage 4).

Built to be extended (e.g. by a disparity-map widget): :class:`CameraStageWidget`
has the optional calibration fields (its form's ``focal_px``, ``baseline``,
``doffs``, ``unit``) and reads them from a layer's metadata
(:func:`~.._napari.measure.camera_from` turns them into a camera), and the
widget's table is a generic :class:`~.table.ResultsTable`.
"""

from __future__ import annotations

import math

from magicgui.widgets import PushButton

from .. import measure_disparity
from .._napari.layers import MARK
from .._napari.measure import measure_steps
from ..hough import ESTIMATORS
from .base import StageWidget

__all__ = ["CameraStageWidget", "MeasureWidget"]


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
    compiles = ("measure_disparity",)
    estimators = ESTIMATORS
    table_name = "disparity"
