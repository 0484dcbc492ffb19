"""Disparity map of a real stereo pair of layers, with depth and a 3-D view (issue 4).

The map (:func:`napari_moire.disparity_map`) is shown as an image layer over the
left image, the tile centres as Points with disparity / depth / confidence as
features, and, with a camera calibration, the tile centres in world units as a
3-D Points layer that turns with the canvas (View → 3D, or the viewer's
``dims.ndisplay = 3``).
"""

from __future__ import annotations

import numpy as np
from magicgui.widgets import FloatSpinBox, PushButton, SpinBox

from ..stereo import depth_map, disparity_map
from ._base import StageWidget, layer_picker, prefer_left, prefer_right, run_steps
from ._layers import MARK, StageOutput, image_array, output_tuple, spatial
from ._measure import MeasureWidget, camera_from, camera_widgets
from ._table import ResultsTable

__all__ = ["StereoWidget", "disparity_map_steps", "disparity_map_layers", "stereo_layers",
           "tile_rows"]


def _limits(values) -> tuple[float, float]:
    """Contrast limits spanning the finite `values` (a unit range when there are none)."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return 0.0, 1.0
    low, high = float(finite.min()), float(finite.max())
    return (low, high) if high > low else (low - 0.5, high + 0.5)


def tile_rows(result, depth=None, camera=None) -> list:
    """One table record per tile: centre, disparity, gradient, confidence, depth, reason."""
    rows = []
    for k, (row, col) in enumerate(result.tile_centers):
        record = {
            "tile": k + 1, "row": float(row), "col": float(col),
            "valid": bool(result.tile_valid[k]),
            "disparity (px)": float(result.tile_disparity[k]),
            "vertical (px)": float(result.tile_vertical[k]),
            "gradient per row": float(result.tile_gradient[k, 0]),
            "gradient per col": float(result.tile_gradient[k, 1]),
            "confidence": float(result.tile_confidence[k]),
        }
        if depth is not None:
            record[f"depth ({camera.unit})"] = float(depth.tile_depth[k])
        record["reason"] = result.tile_reasons[k]
        rows.append(record)
    return rows


def _tile_labels(result) -> list:
    """The disparity of each valid tile, short enough to fit in it (more in the features)."""
    labels = []
    for k, d in enumerate(result.tile_disparity):
        if not result.tile_valid[k]:
            labels.append("")
            continue
        labels.append(f"{d:.1f}")
    return labels


def stereo_layers(left, result, depth=None, camera=None) -> list:
    """LayerDataTuples of a ``DisparityMap`` measured on the `left` layer.

    - ``"<left> disparity"``: the map (px) over the left image, placed like it
      (its scale and translate), colormap turbo; invalid tiles are NaN, which
      napari leaves transparent.
    - ``"<left> tiles"``: Points at the tile centres (pixels of `left`), with
      features ``disparity``, ``confidence``, ``valid``, ``reason``, the gradient
      (and ``depth``), labelled with the disparity of valid tiles.
    - ``"<left> 3-D (<unit>)"``, with a camera: the valid tile centres at
      (Z, Y, X) in the baseline's unit, coloured by depth, for the 3-D view
      (see :func:`_world_points` for its placement). It is added hidden: show it
      and switch to 3-D to turn it.
    """
    disparity = np.asarray(result.disparity, dtype=np.float32)
    layers = [output_tuple(
        disparity, f"{left.name} disparity", "image", left,
        info={"tile": result.tile, "angle": result.angle}, colormap="turbo",
        contrast_limits=_limits(result.tile_disparity), opacity=0.7, blending="translucent")]

    features = {
        "disparity": np.asarray(result.tile_disparity, dtype=float),
        "confidence": np.asarray(result.tile_confidence, dtype=float),
        "gradient_row": np.asarray(result.tile_gradient[:, 0], dtype=float),
        "gradient_col": np.asarray(result.tile_gradient[:, 1], dtype=float),
        "valid": np.asarray(result.tile_valid, dtype=bool),
        "reason": result.tile_reasons,
        "label": _tile_labels(result),
    }
    if depth is not None:
        features["depth"] = np.asarray(depth.tile_depth, dtype=float)
    size = max(3.0, result.tile / 6.0)
    colors = np.where(result.tile_valid[:, None], [[0.0, 1.0, 1.0, 1.0]], [[0.6, 0.6, 0.6, 0.6]])
    layers.append(output_tuple(
        np.asarray(result.tile_centers, dtype=float), f"{left.name} tiles", "points", left,
        features=features, size=size, symbol="disc", face_color=colors, border_width=0,
        text={"string": "{label}", "color": "white", "size": 8, "anchor": "upper_left"}))

    if depth is not None:
        layers.append(_world_points(left, result, depth, camera))
    return layers


def _world_points(left, result, depth, camera) -> tuple:
    """The valid tile centres at (Z, Y, X) in the baseline's unit, as a 3-D Points tuple.

    The layer's scale is isotropic (the cloud keeps its metric shape) and chosen
    so that a point at the median depth lies over its tile: one unit is f / Z_med
    pixels of the left layer, about the image's own size, where a scale of one
    unit per world unit would dwarf the image in the 2-D view.
    """
    keep = np.asarray(result.tile_valid) & np.isfinite(depth.tile_points).all(axis=1)
    points = np.asarray(depth.tile_points, dtype=float)[keep]
    z = points[:, 0]
    median = float(np.median(z)) if len(z) else camera.focal_px
    per_unit = camera.focal_px / median
    placement = spatial(left)
    (sy, sx), (ty, tx) = placement["scale"], placement["translate"]
    cy, cx = (np.asarray(result.disparity.shape, dtype=float) - 1.0) / 2.0
    # A tile's side at its depth, in world units: neighbouring points just touch.
    size = float(np.median(result.tile * z / camera.focal_px)) / 2 if len(z) else 1.0
    return (points, {
        "name": f"{left.name} 3-D ({camera.unit})",
        "metadata": {MARK: {"output": True, "source": left.name, "unit": camera.unit,
                            "axes": ["Z", "Y", "X"], "pixels_per_unit": per_unit}},
        "scale": (per_unit * sx, per_unit * sy, per_unit * sx),
        "translate": (0.0, ty + cy * sy, tx + cx * sx),
        "features": {"depth": z, "disparity": result.tile_disparity[keep],
                     "confidence": result.tile_confidence[keep]},
        "face_color": "depth", "face_colormap": "turbo", "size": size,
        "border_width": 0, "visible": False,
    }, "points")


def disparity_map_steps(left, right, tile: int = 48, max_disparity: int = 64,
                        min_disparity: int = 0, angle: float = 5.0,
                        min_confidence: float = 3.0, focal_px: float = 0.0,
                        baseline: float = 0.0, doffs: float = 0.0, unit: str = "mm"):
    """Steps of :func:`disparity_map_layers` (a generator, for the widget's worker).

    The map itself reports its tiles to a ``napari.utils.progress`` bar (napari's
    activity dock).
    """
    from napari.utils import progress

    camera = camera_from(focal_px, baseline, doffs, unit)
    left_image, right_image = image_array(left), image_array(right)
    yield "images read"
    with progress(desc="disparity map: tiles") as bar:

        def advance(done, total):
            bar.total = total
            bar.update(done - bar.n)

        result = disparity_map(left_image, right_image, tile=tile, max_disparity=max_disparity,
                               min_disparity=min_disparity, angle=angle,
                               min_confidence=min_confidence, progress=advance)
    valid = int(result.tile_valid.sum())
    yield f"{valid}/{len(result.tile_valid)} tiles valid"
    depth = depth_map(result, camera.focal_px, camera.baseline, camera.doffs) if camera else None
    layers = stereo_layers(left, result, depth, camera)
    message = f"{valid}/{len(result.tile_valid)} tiles valid"
    notice = ""
    if valid:
        measured = result.tile_valid
        message += f", median disparity {np.median(result.tile_disparity[measured]):.2f} px"
        if depth is not None:
            message += (f", median depth {np.median(depth.tile_depth[measured]):.0f} "
                        f"{camera.unit}; for the 3-D points, show their layer and "
                        "toggle 2D/3D")
    else:
        reasons = sorted(set(result.tile_reasons), key=result.tile_reasons.count, reverse=True)
        message = notice = f"no valid tile: mostly {reasons[0]}"
    return StageOutput(layers, tile_rows(result, depth, camera), result, message, notice)


def disparity_map_layers(left, right, tile: int = 48, max_disparity: int = 64,
                         min_disparity: int = 0, angle: float = 5.0,
                         min_confidence: float = 3.0, focal_px: float = 0.0,
                         baseline: float = 0.0, doffs: float = 0.0,
                         unit: str = "mm") -> StageOutput:
    """Disparity map (and depth) of a stereo pair of layers, as napari layers.

    Parameters
    ----------
    left, right : napari.layers.Image
        A rectified pair (gray or RGB, same shape); never modified.
    tile, max_disparity, min_disparity, angle, min_confidence
        As for :func:`napari_moire.disparity_map` (px, px, px, degrees, k).
    focal_px, baseline, doffs, unit
        Camera for depth Z = f·B / (d + doffs); focal length or baseline 0: no depth
        and no 3-D layer.

    Returns
    -------
    StageOutput
        ``.layers``: see :func:`stereo_layers`; ``.result``: the ``DisparityMap``;
        ``.rows``: one record per tile.
    """
    return run_steps(disparity_map_steps(left, right, tile, max_disparity, min_disparity, angle,
                                         min_confidence, focal_px, baseline, doffs, unit))


class StereoWidget(StageWidget):
    """Dock widget: left/right, tiles, search range, camera → map, tile points, 3-D points."""

    title = "Disparity map"
    n_steps = 2
    steps = staticmethod(disparity_map_steps)
    # The Measure widget's button, on the same field names: fill the camera from the
    # left layer's metadata (the Motorcycle sample has it).
    camera_from_layer = MeasureWidget.camera_from_layer

    def __init__(self, napari_viewer):
        viewer = napari_viewer
        left = layer_picker(viewer, "left", order=prefer_left,
                            tooltip="Left image of a rectified pair (gray or RGB)")
        right = layer_picker(viewer, "right", order=prefer_right,
                             tooltip="Right image: right[:, x] = left[:, x + d] for disparity d")
        tile = SpinBox(name="tile", label="tile (px)", value=48, min=8, max=1024,
                       tooltip="Side of the square tiles; one disparity per tile")
        max_disparity = SpinBox(name="max_disparity", label="max disparity (px)", value=64,
                                min=-10000, max=10000,
                                tooltip="Largest disparity searched; it must exceed the "
                                        "scene's by a pixel or more")
        min_disparity = SpinBox(name="min_disparity", label="min disparity (px)", value=0,
                                min=-10000, max=10000, tooltip="Smallest disparity searched")
        angle = FloatSpinBox(name="angle", label="angle (deg)", value=5.0, min=-45.0, max=45.0,
                             step=0.5, tooltip="Rotation of the Moiré step, degrees, "
                                               "counter-clockwise (paper: 5)")
        min_confidence = FloatSpinBox(
            name="min_confidence", label="min confidence", value=3.0, min=0.0, max=1000.0,
            step=0.5, tooltip="A tile is valid when its rings pair more than chance + k·√chance "
                              "dots; k = 3 keeps false tiles on unrelated images below 1 %")
        self.camera_button = PushButton(
            name="camera_from_layer", text="Camera from layer metadata",
            tooltip="Fill the camera fields from the left layer's metadata, when it has a "
                    "calibration (the Motorcycle sample does)")
        self.table = ResultsTable("disparity_map")
        super().__init__(viewer, [left, right],
                         [tile, max_disparity, min_disparity, angle, min_confidence,
                          *camera_widgets()],
                         extra=[self.camera_button, self.table])
        self.camera_button.changed.connect(self.camera_from_layer)

    def present(self, output: StageOutput, protect=()):
        super().present(output, protect)
        self.table.set_rows(output.rows)
