"""One layer builder per result type: what each stage's result looks like in napari.

Each builder turns a core result into LayerDataTuples placed like the layer it
was computed from (:func:`~.layers.output_tuple`), in the order of the stages:
dots, the Moiré image, ring centres (``RingCenters``), a disparity
(``DisparityResult``), a disparity map (``DisparityMap``, ``DepthMap``) and the
best candidate of a match (``IdentifyResult``). The widgets, the functions on
layers and the explorer all draw a result through its builder, so it looks the
same wherever it is made.
"""

from __future__ import annotations

import numpy as np

from .. import depth_from_disparity
from ..samples import CameraParameters
from .layers import label_layer, layer_shape, output_tuple

__all__ = ["dots_layer", "moire_name", "moire_layer", "ring_center_layers",
           "ring_center_records", "disparity_points", "summarize", "stereo_layers",
           "open_3d_view", "best_candidate_layer"]


# -- stage 1: dots ------------------------------------------------------------------------
def dots_layer(source, dots, info=None, **meta) -> tuple:
    """The dot image made from layer `source`: ``"<source> dots"``, black and white.

    `info` (e.g. the method and the density reached) goes to the layer's
    metadata; `meta` to napari (e.g. ``visible=False``).
    """
    return output_tuple(dots, f"{source.name} dots", "image", source, info=info,
                        colormap="gray", contrast_limits=(0, 1), **meta)


# -- stage 2: the Moiré image ---------------------------------------------------------------
def moire_name(a, b) -> str:
    """Name of the Moiré layer made from layers `a` and `b`."""
    return f"Moiré ({a.name}, {b.name})"


def moire_layer(a, b, moire) -> tuple:
    """The image of `moire` (a :class:`~napari_moire.Moire` of layers `a` and `b`), named
    by :func:`moire_name`, placed like `a`.

    Its metadata records the angle, centre, shift and pair, which the Find ring
    centres widget reads (:func:`~.layers.moire_info`).
    """
    info = {"angle": float(moire.angle), "center": [float(c) for c in moire.center],
            "shift": [float(s) for s in moire.shift], "pair": [a.name, b.name]}
    return output_tuple(moire.image, moire_name(a, b), "image", a, info=info, colormap="gray",
                        contrast_limits=(0, 1))


# -- stage 3: ring centres -------------------------------------------------------------------
def _point_size(source) -> float:
    return max(3.0, min(layer_shape(source)) / 16.0)


def ring_center_layers(source, rings, *, text: bool = True, accumulator: bool = True,
                       show_accumulator: bool = True, name: str | None = None) -> list:
    """LayerDataTuples of a ``RingCenters``: Points of the centres, their labels (a Shapes
    layer of text on dark boxes beside the markers) and the accumulator image.

    All are placed like `source` (its whole transform): the points are (row, col)
    pixels of it, and the accumulator's [0, 0] is ``accumulator_origin``, its cells
    ``accumulator_scale`` pixels, so it overlays the image even beyond it.
    """
    base = name or source.name
    features = {
        "score": np.asarray(rings.scores, dtype=float),
        "support": np.asarray(rings.support, dtype=int),
        "chance": np.asarray(rings.chance, dtype=float),
        "rotation": np.asarray(rings.rotations, dtype=float),
    }
    centers = np.asarray(rings.centers, dtype=float).reshape(-1, 2)
    layers = [output_tuple(centers, f"{base} ring centres", "points", source,
                           features=features, symbol="cross", size=_point_size(source),
                           face_color="yellow", border_color="yellow", border_width=0)]
    if text:
        texts = [f"{score:.0f} lines" for score in rings.scores]
        layers.append(label_layer(source, f"{base} ring centre labels", centers, texts,
                                  "yellow"))
    if accumulator:
        acc = rings.accumulator
        layers.append(output_tuple(
            acc, f"{base} accumulator", "image", source, origin=rings.accumulator_origin,
            cell=float(rings.accumulator_scale),
            info={"origin": list(rings.accumulator_origin)}, colormap="inferno",
            blending="additive", opacity=0.6, visible=show_accumulator,
            contrast_limits=(0.0, max(float(acc.max()), 1.0))))
    return layers


def ring_center_records(rings, superimposed: dict | None = None) -> list:
    """The rows of a ``RingCenters`` (its ``to_records``); with the Superimpose record
    (:func:`~.layers.moire_info`) of an unshifted Moiré image, with the disparity each
    centre implies."""
    if superimposed and not np.any(superimposed.get("shift", (0.0, 0.0))):
        return rings.to_records(superimposed.get("angle"), superimposed.get("center"))
    return rings.to_records()


# -- stage 4: a disparity -----------------------------------------------------------------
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
    size = max(4.0, min(layer_shape(left)) / 12.0)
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
        message = notice = entries[0][2].reason  # it says what was not found, and why
    return rows, disparity_points(left, entries, camera, label_array), message, notice


# -- disparity maps ------------------------------------------------------------------------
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


# -- matching --------------------------------------------------------------------------------
def best_candidate_layer(probe, moire, angle: float, best: str) -> tuple:
    """The Moiré image of `probe` with its best candidate (named `best`),
    ``"Moiré (<probe>, best candidate)"``, placed beside the probe so both stay visible."""
    rows, cols = layer_shape(probe)
    beside = (0.0, cols + max(4.0, cols / 8.0))
    return output_tuple(moire, f"Moiré ({probe.name}, best candidate)", "image", probe,
                        origin=beside, info={"angle": float(angle), "best": best},
                        colormap="gray", contrast_limits=(0, 1))
