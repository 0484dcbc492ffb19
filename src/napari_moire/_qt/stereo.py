"""Per-pixel disparity map of a real stereo pair of layers, with depth and a 3-D view.

The map (:func:`napari_moire.disparity_map`) is one image layer over the left
image (turbo, NaN transparent), with its confidence and, given a camera, the
depth in the baseline's unit as further image layers placed like it. The 3-D
view opens in a viewer of its own (**Open 3-D view**), so the 2-D view keeps
its dimensions: no hidden 3-D layer adds a slider to it.

The computation runs block by block (and row of Moiré windows by row) in a
worker: each step advances the widget's progress bar, made on the GUI thread,
and Cancel stops at the next step (well under a second).
"""

from __future__ import annotations

import numpy as np
from magicgui.widgets import PushButton

from .._napari.layers import StageOutput, image_array, output_tuple
from ..stereo import REFINEMENTS, count_steps, depth_map, disparity_map, iter_disparity_map
from .base import StageWidget, pair_pickers, run_steps
from .fields import core_choice, core_defaults, core_field
from .measure import MeasureWidget, camera_from, camera_widgets
from .table import ResultsTable

__all__ = ["StereoWidget", "disparity_map_layers", "disparity_map_steps", "open_3d_view",
           "stereo_layers"]


#: Defaults of :func:`napari_moire.disparity_map`, which the widget starts from.
DMAP = core_defaults(disparity_map)


def _limits(values) -> tuple[float, float]:
    """Contrast limits: the 1st to 99th percentile of the finite `values` (a unit range if none)."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        return 0.0, 1.0
    low, high = (float(v) for v in np.percentile(finite, [1, 99]))
    return (low, high) if high > low else (low - 0.5, high + 0.5)


def stereo_layers(left, result, depth=None, camera=None) -> list:
    """LayerDataTuples of a ``DisparityMap`` measured on the `left` layer.

    - ``"<left> disparity"``: the map (px), placed like `left` (its scale and
      translate), turbo; NaN (invalid) pixels are transparent.
    - ``"<left> confidence"``: the probability of an error under 1 px (hidden).
    - ``"<left> depth (<unit>)"``, with a camera: the depth (hidden).
    """
    info = {"method": result.method, "refine": result.refine,
            "min_disparity": result.min_disparity, "max_disparity": result.max_disparity}
    disparity = np.asarray(result.disparity, dtype=np.float32)
    layers = [output_tuple(disparity, f"{left.name} disparity", "image", left, info=info,
                           colormap="turbo", contrast_limits=_limits(disparity), opacity=0.8,
                           blending="translucent")]
    layers.append(output_tuple(np.asarray(result.confidence, dtype=np.float32),
                               f"{left.name} confidence", "image", left, info=info,
                               colormap="viridis", contrast_limits=(0.0, 1.0), visible=False,
                               blending="translucent"))
    if depth is not None:
        values = np.asarray(depth.depth, dtype=np.float32)
        layers.append(output_tuple(values, f"{left.name} depth ({camera.unit})", "image", left,
                                   info={**info, "unit": camera.unit}, colormap="turbo",
                                   contrast_limits=_limits(values), visible=False,
                                   blending="translucent"))
    return layers


def disparity_map_steps(left, right, max_disparity: int = DMAP["max_disparity"],
                        min_disparity: int = DMAP["min_disparity"],
                        refine: str = DMAP["refine"], angle: float = DMAP["angle"],
                        min_confidence: float = DMAP["min_confidence"], focal_px: float = 0.0,
                        baseline: float = 0.0, doffs: float = 0.0, unit: str = "mm"):
    """Steps of :func:`disparity_map_layers` (a generator, for the widget's worker).

    Yields one message per step of :func:`napari_moire.stereo.iter_disparity_map`
    (a block's matcher, a row of Moiré windows) after "images read".
    """
    camera = camera_from(focal_px, baseline, doffs, unit)
    left_image, right_image = image_array(left), image_array(right)
    yield "images read"
    steps = iter_disparity_map(left_image, right_image, max_disparity, min_disparity=min_disparity,
                      refine=refine, angle=angle, min_confidence=min_confidence)
    while True:
        try:
            done, total = next(steps)
        except StopIteration as stop:
            result = stop.value
            break
        yield f"disparity map: step {done}/{total}"
    depth = depth_map(result, camera.focal_px, camera.baseline, camera.doffs) if camera else None
    layers = stereo_layers(left, result, depth, camera)
    valid = np.asarray(result.valid)
    notice = ""
    if valid.any():
        message = (f"{valid.mean():.0%} of the pixels valid, median disparity "
                   f"{np.median(result.disparity[valid]):.2f} px")
        if depth is not None:
            message += (f", median depth {np.nanmedian(depth.depth[valid]):.0f} {camera.unit}; "
                        "Open 3-D view for the surface")
    else:
        reasons = result.reasons()
        message = notice = f"no valid pixel: mostly {max(reasons, key=reasons.get)}"
    return StageOutput(layers, result.to_records(), (result, depth, camera), message, notice)


def disparity_map_layers(left, right, max_disparity: int = DMAP["max_disparity"],
                         min_disparity: int = DMAP["min_disparity"],
                         refine: str = DMAP["refine"], angle: float = DMAP["angle"],
                         min_confidence: float = DMAP["min_confidence"], focal_px: float = 0.0,
                         baseline: float = 0.0, doffs: float = 0.0,
                         unit: str = "mm") -> StageOutput:
    """Per-pixel disparity map (and depth) of a stereo pair of layers, as napari layers.

    Parameters
    ----------
    left, right : napari.layers.Image
        A rectified pair (gray or RGB, same shape); never modified.
    max_disparity, min_disparity, refine, angle, min_confidence
        As for :func:`napari_moire.disparity_map`.
    focal_px, baseline, doffs, unit
        Camera for depth Z = f·B / (d + doffs); focal length or baseline 0: no depth.

    Returns
    -------
    StageOutput
        ``.layers``: see :func:`stereo_layers`; ``.result``: ``(DisparityMap,
        DepthMap or None, camera or None)``; ``.rows``: one record per status.
    """
    return run_steps(disparity_map_steps(left, right, max_disparity, min_disparity, refine,
                                         angle, min_confidence, focal_px, baseline, doffs, unit))


def open_3d_view(depth, camera, name: str = "depth", step: int = 4, show: bool = True):
    """A new napari viewer, in 3-D, with the depth map as a surface (Z, Y, X in the unit).

    The surface joins neighbouring pixels of a `step`-px grid, open at depth
    edges (:meth:`~napari_moire.stereo.DepthMap.surface`), coloured by depth.
    Returns the viewer.
    """
    import napari

    vertices, faces, values = depth.surface(step)
    viewer = napari.Viewer(title=f"napari-moire: {name} in 3-D ({camera.unit})", ndisplay=3,
                           show=show)
    if len(faces):
        viewer.add_surface((vertices, faces, values), name=f"{name} ({camera.unit})",
                           colormap="turbo")
        viewer.dims.axis_labels = (f"Z ({camera.unit})", f"Y ({camera.unit})",
                                   f"X ({camera.unit})")
    return viewer


class StereoWidget(StageWidget):
    """Dock widget: left/right, search range, refinement, camera → map, confidence, depth."""

    title = "Disparity map"
    # The Measure widget's button, on the same field names: fill the camera from the
    # left layer's metadata (the Motorcycle sample has it).
    camera_from_layer = MeasureWidget.camera_from_layer
    steps = staticmethod(disparity_map_steps)

    def __init__(self, napari_viewer):
        viewer = napari_viewer
        left, right = pair_pickers(viewer, "Left image of a rectified pair (gray or RGB)")
        f = disparity_map
        max_disparity = core_field(f, "max_disparity", label="max disparity (px)",
                                   minimum=-10000, maximum=10000,
                                   tooltip="Largest disparity searched; it must exceed the "
                                           "scene's by a pixel or more")
        min_disparity = core_field(f, "min_disparity", label="min disparity (px)",
                                   minimum=-10000, maximum=10000,
                                   tooltip="Smallest disparity searched")
        refine = core_choice(f, "refine", REFINEMENTS, label="sub-pixel refinement",
                             tooltip="moire: circular Moiré rings in 24 px windows; lk: "
                                     "Lucas-Kanade; none: SGBM's own parabola")
        angle = core_field(f, "angle", label="angle (deg)", minimum=-45.0, maximum=45.0,
                           step=0.5, tooltip="Rotation of the Moiré step, degrees, "
                                             "counter-clockwise (paper: 5)")
        min_confidence = core_field(
            f, "min_confidence", label="min confidence", minimum=0.0, maximum=0.99, step=0.05,
            tooltip="Also leave out pixels whose probability of an error under 1 px is below "
                    "this (0 keeps every checked pixel)")
        self.camera_button = PushButton(
            name="camera_from_layer", text="Camera from layer metadata",
            tooltip="Fill the camera fields from the left layer's metadata, when it has a "
                    "calibration (the Motorcycle sample does)")
        self.view_button = PushButton(
            name="open_3d_view", text="Open 3-D view", enabled=False,
            tooltip="The depth map as a surface in a viewer of its own (needs a camera)")
        self.table = ResultsTable("disparity_map")
        self.view_3d = None
        super().__init__(viewer, [left, right],
                         [max_disparity, min_disparity, refine, angle, min_confidence,
                          *camera_widgets()],
                         extra=[self.camera_button, self.view_button, self.table])
        self.camera_button.changed.connect(self.camera_from_layer)
        self.view_button.changed.connect(self.open_3d_view)

    def step_count(self, arguments: dict) -> int:
        left, right = arguments.get("left"), arguments.get("right")
        try:
            shape = image_array(left).shape
            if left is None or right is None or shape != image_array(right).shape:
                return 1
            return 1 + count_steps(shape, arguments["max_disparity"],
                                   min_disparity=arguments["min_disparity"],
                                   refine=arguments["refine"])
        except (ValueError, TypeError, AttributeError):
            return 1  # the worker reports the error

    def present(self, output: StageOutput, protect=()):
        super().present(output, protect)
        self.view_button.enabled = output.result[1] is not None

    def open_3d_view(self, *_, show: bool = True):
        """Open (or refresh) the 3-D view of the last depth map; returns its viewer."""
        if self.output is None or self.output.result[1] is None:
            self._notify_warning("no depth yet: set the camera and run the map first")
            return None
        result, depth, camera = self.output.result
        if self.view_3d is not None:
            try:
                self.view_3d.close()
            except RuntimeError:  # already closed by the user
                pass
        name = self.inputs.left.value.name if self.inputs.left.value is not None else "depth"
        self.view_3d = open_3d_view(depth, camera, name, show=show)
        return self.view_3d
