"""Per-pixel disparity map of a real stereo pair of layers, with depth, as napari layers.

The map (:func:`napari_moire.disparity_map`) is one image layer over the left
image (turbo, NaN transparent), with its confidence and, given a camera, the
depth in the baseline's unit as further image layers placed like it. The steps
yield per block (its matcher, its Moiré dots), so a widget's worker can show
progress and stop at the next step.
"""

from __future__ import annotations

import numpy as np

from ..stereo import depth_map, disparity_map, iter_disparity_map
from .layers import StageOutput, image_array
from .measure import camera_from
from .results import stereo_layers
from .steps import core_defaults, run_steps

__all__ = ["disparity_map_layers", "disparity_map_steps", "DMAP"]

#: Defaults of :func:`napari_moire.disparity_map`, which the widget starts from.
DMAP = core_defaults(disparity_map)


def disparity_map_steps(left, right, max_disparity: int = DMAP["max_disparity"],
                        min_disparity: int = DMAP["min_disparity"],
                        refine: str = DMAP["refine"], angle: float = DMAP["angle"],
                        min_confidence: float = DMAP["min_confidence"], focal_px: float = 0.0,
                        baseline: float = 0.0, doffs: float = 0.0, unit: str = "mm"):
    """Steps of :func:`disparity_map_layers` (a generator, for the widget's worker).

    Yields one message per step of :func:`napari_moire.stereo.iter_disparity_map`
    (a block's matcher, its Moiré dots) after "images read".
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
