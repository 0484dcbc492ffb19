"""Measure disparity / depth of a stereo pair of layers (stage 4), per region if asked.

:func:`camera_from` turns the optional calibration fields (``focal_px``,
``baseline``, ``doffs``, ``unit``) into a camera (``None`` when depth is off); the
table rows are the result's own (``DisparityResult.to_records``, with depth when a
camera is given, as the CLI prints them).
"""

from __future__ import annotations

from .. import measure_disparity
from ..samples import CameraParameters
from .layers import StageOutput, dot_array, labels_array
from .results import summarize
from .steps import check_cancelled, core_defaults, run_steps

__all__ = ["measure_steps", "measure_layers", "camera_from", "MEASURE"]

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
