"""Disparity map: the dock widget of :mod:`.._napari.stereo`, with a 3-D view.

The 3-D view opens in a viewer of its own (**Open 3-D view**), so the 2-D view
keeps its dimensions: no hidden 3-D layer adds a slider to it. The computation
runs block by block (a block's matcher, its Moiré dots) in a worker: each step
advances the widget's progress bar, made on the GUI thread, and Cancel stops at
the next step (well under a second).
"""

from __future__ import annotations

from magicgui.widgets import PushButton

from .._napari.layers import StageOutput, image_array
from .._napari.results import open_3d_view
from .._napari.stereo import disparity_map_steps
from ..stereo import REFINEMENTS, count_steps, disparity_map
from .measure import CameraStageWidget

__all__ = ["StereoWidget"]


class StereoWidget(CameraStageWidget):
    """Dock widget: left/right, search range, refinement, camera → map, confidence, depth."""

    title = "Disparity map"
    steps = staticmethod(disparity_map_steps)
    form = "stereo"
    core = disparity_map
    compiles = ("disparity_map",)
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
