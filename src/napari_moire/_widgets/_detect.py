"""Find ring centres: the two-stage Hough on a Moiré layer → Points + accumulator (stage 3)."""

from __future__ import annotations

import numpy as np
from magicgui.widgets import FloatSpinBox, SpinBox

from .. import find_ring_centers
from ..geometry import disparity_from_fixed_point
from ._base import StageWidget, layer_picker, run_steps
from ._layers import MARK, StageOutput, dot_array, output_tuple
from ._table import ResultsTable

__all__ = ["DetectWidget", "find_centers_steps", "find_centers", "ring_center_layers",
           "ring_center_rows"]


def _point_size(source) -> float:
    data = source.data[0] if getattr(source, "multiscale", False) else source.data
    return max(3.0, min(data.shape[:2]) / 16.0)


def ring_center_layers(source, rings, *, text: bool = True, accumulator: bool = True,
                       show_accumulator: bool = True, name: str | None = None) -> list:
    """LayerDataTuples of a ``RingCenters``: Points of the centres and the accumulator image.

    Both are placed like `source`: the points are (row, col) pixels of it, and the
    accumulator's translate is ``accumulator_origin`` times the source scale plus
    the source translate, so it overlays the image even where it extends beyond it.
    """
    base = name or source.name
    features = {
        "score": np.asarray(rings.scores, dtype=float),
        "support": np.asarray(rings.support, dtype=int),
        "chance": np.asarray(rings.chance, dtype=float),
        "rotation": np.asarray(rings.rotations, dtype=float),
    }
    points_meta = {
        "features": features, "symbol": "cross", "size": _point_size(source),
        "face_color": "yellow", "border_color": "yellow", "border_width": 0,
    }
    if text:
        points_meta["text"] = {"string": "{score:.0f} lines", "color": "yellow", "size": 10,
                               "anchor": "upper_left"}
    layers = [output_tuple(np.asarray(rings.centers, dtype=float).reshape(-1, 2),
                           f"{base} ring centres", "points", source, **points_meta)]
    if accumulator:
        acc = rings.accumulator
        layers.append(output_tuple(
            acc, f"{base} accumulator", "image", source, origin=rings.accumulator_origin,
            info={"origin": list(rings.accumulator_origin)}, colormap="inferno",
            blending="additive", opacity=0.6, visible=show_accumulator,
            contrast_limits=(0.0, max(float(acc.max()), 1.0))))
    return layers


def ring_center_rows(rings, superimposed: dict | None = None) -> list:
    """One record per centre; with the Superimpose metadata, the disparity each implies."""
    rows = []
    angle = center = None
    if superimposed and not any(superimposed.get("shift", [0.0, 0.0])):
        angle, center = superimposed.get("angle"), superimposed.get("center")
    for k, (q, score) in enumerate(zip(rings.centers, rings.scores, strict=True)):
        row = {"centre": k + 1, "row": float(q[0]), "col": float(q[1]),
               "score (lines)": float(score), "support (dots)": int(rings.support[k]),
               "chance (dots)": float(rings.chance[k]),
               "rotation (deg)": float(rings.rotations[k])}
        if angle is not None and center is not None:
            vector = disparity_from_fixed_point(q, angle, center)
            row["disparity (px)"] = float(vector[1])
            row["vertical (px)"] = float(vector[0])
        rows.append(row)
    return rows


def find_centers_steps(moire, window: int = 16, angle_step: float = 5.0, smoothing: int = 20,
                       threshold: float = 25.0, max_centers: int = 1, angle: float = 0.0,
                       density: float = 0.05):
    """Steps of :func:`find_centers` (a generator, for the widget's worker)."""
    dots = dot_array(moire, density)
    yield "dots ready"
    rings = find_ring_centers(dots, max_centers, window=window, angle_step=angle_step,
                              smoothing=smoothing, threshold=threshold,
                              angle=None if angle == 0 else angle)
    yield "ring centres found"
    superimposed = moire.metadata.get(MARK) or None
    rows = ring_center_rows(rings, superimposed)
    if rings.found:
        best = rings.centers[0]
        message = (f"{len(rings)} ring centre(s); strongest at row {best[0]:.2f}, "
                   f"col {best[1]:.2f} ({rings.scores[0]:.0f} lines)")
        notice = ""
    else:
        message = notice = rings.reason
    return StageOutput(ring_center_layers(moire, rings), rows, rings, message, notice)


def find_centers(moire, window: int = 16, angle_step: float = 5.0, smoothing: int = 20,
                 threshold: float = 25.0, max_centers: int = 1, angle: float = 0.0,
                 density: float = 0.05) -> StageOutput:
    """Find ring centres in a Moiré layer: Points ``"<name> ring centres"`` + accumulator.

    Parameters
    ----------
    moire : napari.layers.Image
        A superimposed dot image (e.g. from the Superimpose widget); gray images
        are converted at `density` first.
    window, angle_step, smoothing, threshold, max_centers
        The two-stage Hough parameters of :func:`napari_moire.find_ring_centers`
        (px, degrees, px, lines, count).
    angle : float
        The rotation that made the image, degrees; 0 = unknown (fitted from the dots).

    Returns
    -------
    StageOutput
        ``.layers``: Points (features score, support, chance, rotation; text labels)
        and the accumulator Image; ``.result``: the ``RingCenters``; ``.rows``.
    """
    return run_steps(find_centers_steps(moire, window, angle_step, smoothing, threshold,
                                        max_centers, angle, density))


class DetectWidget(StageWidget):
    """Dock widget: Hough parameters → Points of the centres, accumulator, table."""

    title = "Find ring centres"
    n_steps = 2
    steps = staticmethod(find_centers_steps)

    def __init__(self, napari_viewer):
        viewer = napari_viewer
        moire = layer_picker(viewer, "moire", label="Moiré layer", tooltip=(
            "A superimposed dot image, e.g. from the Superimpose widget (its angle and "
            "centre are then used to report the disparity each centre implies)"))
        window = SpinBox(name="window", label="window (px)", value=16, min=4, max=256,
                         tooltip="Side of the local line-Hough windows, pixels (paper: 16)")
        angle_step = FloatSpinBox(name="angle_step", label="angle step (deg)", value=5.0,
                                  min=0.5, max=45.0, step=0.5,
                                  tooltip="Angular resolution of the local line Hough, "
                                          "degrees (paper: 5)")
        smoothing = SpinBox(name="smoothing", label="smoothing (px)", value=20, min=1,
                            max=128, tooltip="Side of the box that smooths the accumulator, "
                                             "pixels (paper: 20)")
        threshold = FloatSpinBox(name="threshold", label="threshold (lines)", value=25.0,
                                 min=0.0, max=10000.0, step=1.0,
                                 tooltip="Least number of local lines crossing at a centre "
                                         "(paper: 25)")
        max_centers = SpinBox(name="max_centers", label="max centres", value=1, min=1, max=20,
                              tooltip="Most ring systems to report (several regions with "
                                      "different disparities give several)")
        angle = FloatSpinBox(name="angle", label="known angle (deg)", value=0.0, min=-89.0,
                             max=89.0, step=0.5,
                             tooltip="The rotation that made the Moiré image, degrees, "
                                     "counter-clockwise; 0 = unknown (fitted from the dots). "
                                     "Knowing it makes the centre more accurate.")
        density = FloatSpinBox(name="density", value=0.05, min=0.001, max=0.5, step=0.005,
                               tooltip="Dot density used when the layer is a gray image (0–1)")
        self.table = ResultsTable("ring_centres")
        super().__init__(viewer, [moire],
                         [window, angle_step, smoothing, threshold, max_centers, angle,
                          density], extra=[self.table])

    def present(self, output: StageOutput, protect=()):
        super().present(output, protect)
        self.table.set_rows(output.rows)
