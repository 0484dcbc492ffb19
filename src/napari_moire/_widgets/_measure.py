"""Measure disparity / depth of a stereo pair of layers (stage 4), per region if asked.

Built to be extended (e.g. by a disparity-map widget): :func:`camera_widgets`
gives the optional calibration fields, :func:`camera_from` reads them (``None``
when depth is off), the table rows are the result's own
(``DisparityResult.to_records``, with depth when a camera is given, as the CLI
prints them), and the widget's table is a generic :class:`~._table.ResultsTable`.
"""

from __future__ import annotations

import math

import numpy as np
from magicgui.widgets import FloatSpinBox, LineEdit, PushButton

from .. import depth_from_disparity, measure_disparity
from ..hough import ESTIMATORS
from ..samples import CameraParameters
from ._base import StageWidget, check_cancelled, layer_picker, pair_pickers, run_steps
from ._fields import core_defaults, core_field, density_field, estimator_fields
from ._layers import MARK, StageOutput, dot_array, label_layer, output_tuple
from ._table import ResultsTable

__all__ = ["MeasureWidget", "measure_steps", "measure_layers", "camera_widgets",
           "camera_from", "summarize", "disparity_points", "labels_array", "MEASURE"]

#: Defaults of :func:`napari_moire.measure_disparity`, which the widget starts from.
MEASURE = core_defaults(measure_disparity)


def camera_widgets() -> list:
    """Calibration fields; focal length or baseline 0 means "no depth"."""
    focal = FloatSpinBox(name="focal_px", label="focal length (px)", value=0.0, min=0.0,
                         max=1e6, step=1.0,
                         tooltip="Focal length in pixels; 0 = no depth (e.g. 994.978 for the "
                                 "Middlebury Motorcycle sample)")
    baseline = FloatSpinBox(name="baseline", label="baseline", value=0.0, min=0.0, max=1e6,
                            step=1.0, tooltip="Distance between the camera centres, in the "
                                              "unit below; the depth comes out in it; "
                                              "0 = no depth")
    doffs = FloatSpinBox(name="doffs", label="doffs (px)", value=0.0, min=-1e4, max=1e4,
                         step=0.1, tooltip="Difference of the principal points' x "
                                           "coordinates, pixels (Middlebury 'doffs'); "
                                           "Z = f·B / (d + doffs)")
    unit = LineEdit(name="unit", label="baseline unit", value="mm",
                    tooltip="Unit of the baseline (and so of the depth), e.g. mm")
    for widget in (focal, baseline, doffs):
        widget.native.setDecimals(3)
    return [focal, baseline, doffs, unit]


def camera_from(focal_px: float, baseline: float, doffs: float = 0.0,
                unit: str = "mm") -> CameraParameters | None:
    """The calibration, or None when focal length or baseline is 0 (depth off)."""
    if focal_px <= 0 or baseline <= 0:
        return None
    return CameraParameters(float(focal_px), float(baseline), float(doffs), unit or "mm")


def labels_array(labels, shape):
    """The label image of a Labels layer (None stays None; multiscale: the full-size
    level), checked against `shape`."""
    if labels is None:
        return None
    data = labels.data[0] if getattr(labels, "multiscale", False) else labels.data
    array = np.asarray(data)
    if array.shape != tuple(shape):
        raise ValueError(
            f"the Labels layer {labels.name!r} is {array.shape}, the images {tuple(shape)}: "
            "paint regions on a Labels layer of the images' shape (Layers → New Labels)"
        )
    return array


def _anchor(label_array, value, center) -> np.ndarray:
    """Where a region's label goes: the ring centre when it lies in the region, else the
    region's pixel nearest to its centroid."""
    mask = label_array == value
    q = np.round(center).astype(int)
    if (0 <= q[0] < mask.shape[0] and 0 <= q[1] < mask.shape[1]) and mask[q[0], q[1]]:
        return np.asarray(center, dtype=float)
    pixels = np.argwhere(mask)
    centroid = pixels.mean(axis=0)
    return pixels[np.argmin(((pixels - centroid) ** 2).sum(axis=1))].astype(float)


def disparity_points(left, entries, camera=None, label_array=None) -> list:
    """Layers of the found results measured on `left`: Points at the ring centres and their
    labels (d, and Z with a camera) on dark boxes.

    With `label_array`, a region's label sits in the region, with a leader line to
    its ring centre when the centre lies outside it (the fixed point of a region
    need not be inside the region).
    """
    found = [(region, value, r) for region, value, r in entries if r.found]
    texts = []
    for region, _value, r in found:
        text = f"{region}: d = {round(r.disparity, 2) + 0.0:+.2f} px"  # + 0.0: no "-0.00"
        if camera is not None:
            depth = depth_from_disparity(r.disparity, camera.focal_px, camera.baseline,
                                         camera.doffs)
            text += f", Z = {depth:.0f} {camera.unit}"
        texts.append(text)
    centres = np.array([r.center for *_, r in found], dtype=float).reshape(-1, 2)
    anchors, leaders = centres.copy(), []
    if label_array is not None:
        for k, (_region, value, r) in enumerate(found):
            anchors[k] = _anchor(label_array, value, r.center)
            if not np.allclose(anchors[k], r.center):
                leaders.append((anchors[k], r.center))
    features = {"region": [str(region) for region, *_ in found],
                "disparity": np.array([r.disparity for *_, r in found], dtype=float),
                "label": texts}
    data = left.data[0] if getattr(left, "multiscale", False) else left.data
    size = max(4.0, min(data.shape[:2]) / 12.0)
    points = output_tuple(centres, f"{left.name} disparity", "points", left,
                          features=features, symbol="ring", size=size, face_color="cyan",
                          border_width=0)
    return [points, label_layer(left, f"{left.name} disparity labels", anchors, texts, "cyan",
                                leaders)]


def summarize(left, result, camera: CameraParameters | None = None, label_array=None):
    """Rows, layers, status message and notice of a ``DisparityResult`` measured on `left`.

    With regions, the rows, points and message are the regions' (a scene of several
    regions has no single disparity: no "whole image" row); else the whole image's.
    """
    if result.regions:
        entries = [(f"region {value}", value, r) for value, r in result.regions.items()]
    else:
        entries, label_array = [("whole image", None, result)], None
    rows = result.to_records(camera)
    found = [(region, r) for region, _, r in entries if r.found]
    if found:
        message = "; ".join(f"{region}: d = {round(r.disparity, 3) + 0.0:+.3f} px"
                            for region, r in found)
        notice = ""
    else:
        message = notice = f"no rings found: {entries[0][2].reason}"
    return rows, disparity_points(left, entries, camera, label_array), message, notice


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


class MeasureWidget(StageWidget):
    """Dock widget: left/right, angle, optional regions and camera → table, points, CSV."""

    title = "Measure disparity / depth"
    n_steps = 3
    steps = staticmethod(measure_steps)

    def __init__(self, napari_viewer):
        viewer = napari_viewer
        left, right = pair_pickers(viewer, "Left image of the pair (any 2-D image; dot "
                                           "layers are used as they are)")
        regions = layer_picker(viewer, "regions", ("labels",), optional=True,
                               tooltip="Optional Labels layer: each region (label > 0) is "
                                       "measured on its own")
        f = measure_disparity
        angle = core_field(f, "angle", label="angle (deg)", minimum=-45.0, maximum=45.0,
                           step=0.5,
                           tooltip="Rotation of the right image, degrees, counter-clockwise"
                                   " (paper: 5). The ring centre lies |d| / (2 sin(θ/2)) "
                                   "from the rotation centre: larger angles reach larger "
                                   "disparities.")
        max_disparity = core_field(f, "max_disparity", label="max disparity (px, 0 = auto)",
                                   minimum=0, maximum=512,
                                   tooltip="Largest |d| searched, pixels; 0 = the range whose "
                                           "ring centre the image can show (at most 64 px). "
                                           "An answer on the edge of the range is no answer.")
        estimator, threshold = estimator_fields(f, ESTIMATORS)
        self.camera_button = PushButton(
            name="camera_from_layer", text="Camera from layer metadata",
            tooltip="Fill the camera fields from the left layer's metadata, when it has a "
                    "calibration (the Motorcycle sample does)")
        self.table = ResultsTable("disparity")
        super().__init__(viewer, [left, right, regions],
                         [angle, estimator, threshold, density_field(f), max_disparity,
                          *camera_widgets()],
                         extra=[self.table], actions=[self.camera_button])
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
