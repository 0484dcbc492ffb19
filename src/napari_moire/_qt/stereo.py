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

from .._napari.layers import StageOutput, image_array
from .._napari.results import open_3d_view, stereo_layers
from ..stereo import REFINEMENTS, count_steps, depth_map, disparity_map, iter_disparity_map
from .base import run_steps
from .fields import core_defaults
from .measure import CameraStageWidget, camera_from

__all__ = ["StereoWidget", "disparity_map_layers", "disparity_map_steps"]


#: Defaults of :func:`napari_moire.disparity_map`, which the widget starts from.
DMAP = core_defaults(disparity_map)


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
        ``.layers``: see :func:`~napari_moire._napari.results.stereo_layers`;
        ``.result``: ``(DisparityMap, DepthMap or None, camera or None)``;
        ``.rows``: one record per status.
    """
    return run_steps(disparity_map_steps(left, right, max_disparity, min_disparity, refine,
                                         angle, min_confidence, focal_px, baseline, doffs, unit))


class StereoWidget(CameraStageWidget):
    """Dock widget: left/right, search range, refinement, camera → map, confidence, depth."""

    title = "Disparity map"
    steps = staticmethod(disparity_map_steps)
    form = "stereo"
    core = disparity_map
    choices = {"refinements": REFINEMENTS}
    table_name = "disparity_map"

    def __init__(self, napari_viewer):
        self.view_button = PushButton(
            name="open_3d_view", text="Open 3-D view", enabled=False,
            tooltip="The depth map as a surface in a viewer of its own (needs a camera)")
        self.view_3d = None
        super().__init__(napari_viewer, extra=[self.view_button])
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
