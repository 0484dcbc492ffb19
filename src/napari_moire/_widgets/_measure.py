"""Measure disparity / depth of a stereo pair of layers (stage 4), per region if asked.

Built to be extended (e.g. by a disparity-map widget): :func:`camera_widgets`
gives the optional calibration fields, :func:`camera_from` reads them (``None``
when depth is off), :func:`result_row` turns any ``DisparityResult`` into a
table record (with depth when a camera is given), and the widget's table is a
generic :class:`~._table.ResultsTable`.
"""

from __future__ import annotations

import numpy as np
from magicgui.widgets import FloatSpinBox, LineEdit, PushButton, SpinBox

from .. import depth_from_disparity, measure_disparity
from ..samples import CameraParameters
from ._base import StageWidget, layer_picker, prefer_left, prefer_right, run_steps
from ._layers import MARK, StageOutput, dot_array, output_tuple
from ._table import ResultsTable

__all__ = ["MeasureWidget", "measure_steps", "measure_layers", "camera_widgets",
           "camera_from", "result_row", "summarize", "disparity_points", "labels_array"]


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


def result_row(region, result, camera: CameraParameters | None = None) -> dict:
    """A table record of one ``DisparityResult``."""
    row = {
        "region": region,
        "found": bool(result.found),
        "disparity (px)": float(result.disparity),
        "vertical (px)": float(result.vector[0]),
        "centre row": float(result.center[0]),
        "centre col": float(result.center[1]),
        "score (lines)": float(result.score),
        "support (dots)": int(result.support),
        "chance (dots)": float(result.chance),
    }
    if camera is not None:
        row[f"depth ({camera.unit})"] = float(
            depth_from_disparity(result.disparity, camera.focal_px, camera.baseline,
                                 camera.doffs))
    row["reason"] = result.reason
    return row


def labels_array(labels, shape):
    """The label image of a Labels layer (None stays None), checked against `shape`."""
    if labels is None:
        return None
    array = np.asarray(labels.data)
    if array.shape != tuple(shape):
        raise ValueError(
            f"the Labels layer {labels.name!r} is {array.shape}, the images {tuple(shape)}: "
            "paint regions on a Labels layer of the images' shape (Layers → New Labels)"
        )
    return array


def disparity_points(left, entries, camera=None) -> tuple:
    """Points LayerDataTuple at the ring centres of the found results, labelled with d (Z)."""
    found = [(region, r) for region, r in entries if r.found]
    texts = []
    for region, r in found:
        text = f"{region}: d = {round(r.disparity, 2) + 0.0:+.2f} px"  # + 0.0: no "-0.00"
        if camera is not None:
            depth = depth_from_disparity(r.disparity, camera.focal_px, camera.baseline,
                                         camera.doffs)
            text += f", Z = {depth:.0f} {camera.unit}"
        texts.append(text)
    centres = np.array([r.center for _, r in found], dtype=float).reshape(-1, 2)
    features = {"region": [str(region) for region, _ in found],
                "disparity": np.array([r.disparity for _, r in found], dtype=float),
                "label": texts}
    data = left.data[0] if getattr(left, "multiscale", False) else left.data
    size = max(4.0, min(data.shape[:2]) / 12.0)
    return output_tuple(
        centres, f"{left.name} disparity", "points", left, features=features,
        symbol="ring", size=size, face_color="cyan", border_width=0,
        text={"string": "{label}", "color": "cyan", "size": 12, "anchor": "lower_left",
              "translation": (-size / 2, 0.8 * size)})


def summarize(left, result, camera: CameraParameters | None = None):
    """Rows, points, status message and notice of a ``DisparityResult`` measured on `left`.

    The rows hold the whole image and every region; the points (and the
    message) the regions when there are any, else the whole image.
    """
    entries = [("whole image", result)]
    if result.regions is not None:
        entries += [(f"region {value}", r) for value, r in result.regions.items()]
    rows = [result_row(region, r, camera) for region, r in entries]
    shown = entries[1:] if result.regions else entries
    found = [(region, r) for region, r in shown if r.found]
    if found:
        message = "; ".join(f"{region}: d = {round(r.disparity, 3) + 0.0:+.3f} px"
                            for region, r in found)
        notice = ""
    else:
        message = notice = f"no rings found: {shown[0][1].reason}"
    return rows, disparity_points(left, shown, camera), message, notice


def measure_steps(left, right, angle: float = 5.0, regions=None, density: float = 0.05,
                  threshold: float = 10.0, window: int = 16, smoothing: int = 20,
                  focal_px: float = 0.0, baseline: float = 0.0, doffs: float = 0.0,
                  unit: str = "mm"):
    """Steps of :func:`measure_layers` (a generator, for the widget's worker)."""
    camera = camera_from(focal_px, baseline, doffs, unit)
    left_dots = dot_array(left, density)
    right_dots = dot_array(right, density)
    label_array = labels_array(regions, left_dots.shape)
    yield "dots ready"
    result = measure_disparity(left_dots, right_dots, angle, label_array)
    yield "measured"
    rows, points, message, notice = summarize(left, result, camera)
    return StageOutput([points], rows, result, message, notice)


def measure_layers(left, right, angle: float = 5.0, regions=None, density: float = 0.05,
                   threshold: float = 10.0, window: int = 16, smoothing: int = 20,
                   focal_px: float = 0.0, baseline: float = 0.0, doffs: float = 0.0,
                   unit: str = "mm") -> StageOutput:
    """Disparity (and depth) of a stereo pair of layers, for the whole image and per region.

    Parameters
    ----------
    left, right : napari.layers.Image
        The pair (dot layers, or any gray/RGB image, converted at `density`).
    angle : float
        Rotation of the right image, degrees, counter-clockwise positive.
    regions : napari.layers.Labels, optional
        Regions (0 = background) measured one by one.
    threshold, window, smoothing
        Detection parameters of :func:`napari_moire.measure_disparity`.
    focal_px, baseline, doffs, unit
        Camera for depth Z = f·B / (d + doffs); focal length or baseline 0: no depth.

    Returns
    -------
    StageOutput
        ``.result``: the ``DisparityResult``; ``.rows``: one record for the whole
        image and one per region; ``.layers``: Points ``"<left> disparity"`` at
        the ring centres, labelled with the disparity (and depth).
    """
    return run_steps(measure_steps(left, right, angle, regions, density, threshold, window,
                                   smoothing, focal_px, baseline, doffs, unit))


class MeasureWidget(StageWidget):
    """Dock widget: left/right, angle, optional regions and camera → table, points, CSV."""

    title = "Measure disparity / depth"
    n_steps = 2
    steps = staticmethod(measure_steps)

    def __init__(self, napari_viewer):
        viewer = napari_viewer
        left = layer_picker(viewer, "left", order=prefer_left,
                            tooltip="Left image of the pair (any 2-D image; dot layers are "
                                    "used as they are)")
        right = layer_picker(viewer, "right", order=prefer_right,
                             tooltip="Right image: right[:, x] = left[:, x + d] for "
                                     "disparity d")
        regions = layer_picker(viewer, "regions", ("labels",), optional=True,
                              tooltip=(
                                  "Optional Labels layer: each region (label > 0) is "
                                  "measured on its own"))
        angle = FloatSpinBox(name="angle", label="angle (deg)", value=5.0, min=-45.0,
                             max=45.0, step=0.5,
                             tooltip="Rotation of the right image, degrees, counter-clockwise"
                                     " (paper: 5). The ring centre lies |d| / (2 sin(θ/2)) "
                                     "from the rotation centre: larger angles reach larger "
                                     "disparities.")
        density = FloatSpinBox(name="density", value=0.05, min=0.001, max=0.5, step=0.005,
                               tooltip="Dot density for gray images (0–1)")
        threshold = FloatSpinBox(name="threshold", label="threshold (lines)", value=10.0,
                                 min=0.0, max=10000.0, step=1.0,
                                 tooltip="Least number of local lines crossing at a candidate "
                                         "centre; the rings are then confirmed by the dots")
        window = SpinBox(name="window", label="window (px)", value=16, min=4, max=256,
                         tooltip="Local line-Hough window side, pixels")
        smoothing = SpinBox(name="smoothing", label="smoothing (px)", value=20, min=1,
                            max=128, tooltip="Accumulator smoothing box side, pixels")
        self.camera_button = PushButton(
            name="camera_from_layer", text="Camera from layer metadata",
            tooltip="Fill the camera fields from the left layer's metadata, when it has a "
                    "calibration (the Motorcycle sample does)")
        self.table = ResultsTable("disparity")
        super().__init__(viewer, [left, right, regions],
                         [angle, density, threshold, window, smoothing, *camera_widgets()],
                         extra=[self.camera_button, self.table])
        self.camera_button.changed.connect(self.camera_from_layer)

    def camera_from_layer(self, *_):
        layer = self.inputs.left.value
        camera = (layer.metadata.get(MARK, {}).get("camera") if layer is not None else None)
        if not camera:
            self._notify_warning("the left layer has no camera calibration in its metadata")
            return
        for key in ("focal_px", "baseline", "doffs", "unit"):
            if key in camera:
                self.parameters[key].value = camera[key]
        self.status.value = "camera calibration read from the left layer"

    def present(self, output: StageOutput, protect=()):
        super().present(output, protect)
        self.table.set_rows(output.rows)
