"""Layer-data helpers shared by the widgets: arrays out of layers, layers into the viewer.

Every layer the plugin adds inherits the whole transform (affine, rotate, shear,
scale, translate) of the layer it was computed from, so points and accumulators
stay registered on anisotropic, offset, rotated or sheared images. Output layers
carry ``metadata["napari_moire"]["output"] = True``; only such layers are ever updated in place,
never a user's own layer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validate import check_angle
from ..disparity import as_dots
from ..dots import two_valued_dots

__all__ = [
    "StageOutput",
    "MARK",
    "full_data",
    "layer_shape",
    "image_array",
    "dot_array",
    "labels_array",
    "spatial",
    "placement",
    "shifted_spatial",
    "moire_info",
    "label_layer",
    "is_moire",
    "output_tuple",
    "points_in_pixels",
    "add_outputs",
    "is_output",
    "layer_kind",
]

#: Key of the plugin's entry in layer metadata.
MARK = "napari_moire"


@dataclass(frozen=True)
class StageOutput:
    """What a widget function produced.

    Attributes
    ----------
    layers : list of LayerDataTuple
        ``(data, metadata, layer_type)`` for napari; :func:`add_outputs` adds them.
    rows : list of dict
        One record per result, for the widget's table and CSV export.
    result : object
        The core library's result (``RingCenters``, ``DisparityResult``, …).
    message : str
        One line for the widget's status label.
    notice : str
        A normal but noteworthy outcome (e.g. "no rings found"), shown as a napari
        notification too.
    """

    layers: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    result: Any = None
    message: str = ""
    notice: str = ""


def full_data(layer):
    """The data of `layer`; of a multiscale layer, its full-size level."""
    return layer.data[0] if getattr(layer, "multiscale", False) else layer.data


def layer_shape(layer) -> tuple:
    """``(rows, cols)`` of `layer`'s data (full size)."""
    return tuple(np.shape(full_data(layer))[:2])


def image_array(layer) -> np.ndarray:
    """The pixel data of an Image layer as a numpy array (RGB kept, multiscale: full size).

    Raises
    ------
    ValueError
        When no layer is given, or it is not a 2-D image (RGB/RGBA counts as 2-D).
    """
    if layer is None:
        raise ValueError("choose an image layer first (add one with File → Open Sample)")
    array = np.asarray(full_data(layer))
    planes = array.ndim - (1 if getattr(layer, "rgb", False) else 0)
    if planes != 2:
        raise ValueError(
            f"layer {layer.name!r} has {planes} dimensions of shape {array.shape}; "
            "the Moiré widgets need a 2-D image (RGB is fine): pick a 2-D layer or "
            "extract one slice (e.g. Layers → Data → Split stack)"
        )
    return array


def dot_array(layer, density: float = 0.05) -> np.ndarray:
    """A dot image from any 2-D image layer.

    Bool layers are dot images already, and so are layers with exactly two values
    (0/1, 0/255 files): their rarer value marks the dots
    (:func:`~napari_moire.dots.two_valued_dots`, the CLI's rule too). Any other image
    is converted with :func:`napari_moire.to_dots` (high-pass) at `density`; a blank
    one is refused in the user's terms.
    """
    array = image_array(layer)
    dots = two_valued_dots(array)
    if dots is not None:
        return dots
    check_not_blank(array, layer)
    return as_dots(array, layer.name, density)


def labels_array(labels, shape):
    """The label image of a Labels layer (None stays None; multiscale: the full-size
    level), checked against `shape`."""
    if labels is None:
        return None
    array = np.asarray(full_data(labels))
    if array.shape != tuple(shape):
        raise ValueError(
            f"the Labels layer {labels.name!r} is {array.shape}, the images {tuple(shape)}: "
            "paint regions on a Labels layer of the images' shape (Layers → New Labels)"
        )
    return array


def check_not_blank(array: np.ndarray, layer) -> None:
    """Refuse a blank (constant) gray layer in the user's terms, naming the layer."""
    if array.dtype != bool and array.size and np.all(array == array.flat[0]):
        raise ValueError(
            f"layer {layer.name!r} is blank (every pixel is {array.flat[0]:g}): there is "
            "nothing to turn into dots; choose an image with structure (Convert to dots "
            "with the method 'random' makes a synthetic dot pattern)")


def spatial(layer) -> dict:
    """``scale`` and ``translate`` of the last two (row, col) axes of `layer`."""
    return {
        "scale": tuple(float(s) for s in layer.scale[-2:]),
        "translate": tuple(float(t) for t in layer.translate[-2:]),
    }


#: The transform keys of a layer, all carried onto the layers computed from it.
TRANSFORM = ("scale", "translate", "rotate", "shear", "affine")


def placement(layer, origin=None, cell: float = 1.0) -> dict:
    """The transform of `layer` for an output whose [0, 0] lies at pixel `origin` (row, col)
    of it (default: at its [0, 0]) and whose pixels are `cell` pixels of it.

    A 2-D layer passes on its whole transform (affine, rotate, shear, scale,
    translate); of a layer with more axes, the last two axes' scale and translate.
    """
    from napari.utils.transforms import Affine

    place = spatial(layer)
    linear = np.diag(place["scale"])
    if layer.ndim == 2:
        place.update(rotate=np.asarray(layer.rotate, dtype=float),
                     shear=np.asarray(layer.shear, dtype=float),
                     affine=np.asarray(layer.affine.affine_matrix, dtype=float))
        linear = Affine(scale=place["scale"], rotate=place["rotate"],
                        shear=place["shear"]).linear_matrix
    if origin is not None:
        shift = linear @ np.asarray(origin, dtype=float)
        place["translate"] = tuple(float(t) for t in np.add(place["translate"], shift))
    if cell != 1.0:
        place["scale"] = tuple(float(s) * cell for s in place["scale"])
    return place


def shifted_spatial(layer, origin) -> dict:
    """Placement of an array whose [0, 0] lies at pixel `origin` (row, col) of `layer`."""
    return placement(layer, origin)


def output_tuple(data, name: str, layer_type: str, source, origin=None, info=None,
                 cell: float = 1.0, **meta):
    """A LayerDataTuple for an output layer placed like `source` (pixel `origin` at [0, 0],
    pixels of `cell` source pixels)."""
    metadata = {MARK: {"output": True, "source": source.name, **(info or {})}}
    return (data, {"name": name, "metadata": metadata, **placement(source, origin, cell),
                   **meta}, layer_type)


def label_layer(source, name: str, anchors, texts, color: str, leaders=()) -> tuple:
    """A Shapes LayerDataTuple of readable labels: each text on a dark box beside its anchor.

    Parameters
    ----------
    anchors : array (N, 2)
        ``(row, col)`` pixels of `source` the labels belong to; a box starts just
        right of its anchor (left of it near the right border), so the marker stays
        visible.
    texts : list of str
    leaders : list of (start, end)
        Lines drawn from a label's anchor to what it refers to (e.g. a ring centre
        outside the region the label is on).
    """
    shape = np.asarray(layer_shape(source), dtype=float)
    height = max(4.0, float(shape.min()) / 18.0)  # box height, source pixels
    scale = float(np.mean(np.abs(source.scale[-2:])))
    shapes, kinds, labels = [], [], []
    for (row, col), text in zip(np.asarray(anchors, dtype=float).reshape(-1, 2), texts,
                                strict=True):
        width = 0.47 * height * len(text) + 0.6 * height
        gap = 0.7 * height
        left = col + gap if col + gap + width <= shape[1] or col - gap - width < 0 else \
            col - gap - width
        shapes.append(np.array([[row - height / 2, left], [row + height / 2, left + width]]))
        kinds.append("rectangle")
        labels.append(text)
    for start, end in leaders:
        shapes.append(np.array([start, end], dtype=float))
        kinds.append("line")
        labels.append("")
    boxes = len(texts)
    face = [[0.0, 0.0, 0.0, 0.8]] * boxes + [[0.0, 0.0, 0.0, 0.0]] * len(leaders)
    return output_tuple(
        shapes, name, "shapes", source, shape_type=kinds, features={"label": labels},
        face_color=face if shapes else "black", edge_color=color,
        edge_width=max(0.5, height / 12.0), opacity=1.0,
        text={"string": "{label}", "color": color, "size": 0.52 * height * scale,
              "scaling": True, "anchor": "center"})


def moire_info(layer) -> tuple[dict | None, str]:
    """The Superimpose record of a Moiré layer (angle, centre, shift) and a problem, if any.

    Returns ``(info, "")`` for a layer made by Superimpose or the pipeline,
    ``(None, "")`` for a layer without one, and ``(None, why)`` when the layer's
    ``napari_moire`` metadata is not usable (then the disparities are not reported).
    """
    info = layer.metadata.get(MARK) if layer is not None else None
    if info is None:
        return None, ""
    if not isinstance(info, dict):
        return None, (f"the {MARK!r} metadata of layer {layer.name!r} is a "
                      f"{type(info).__name__}, not a mapping: ignored (the disparity each "
                      "centre implies is not reported)")
    if "angle" not in info:
        return None, ""
    try:
        angle = float(info["angle"])
        center = np.asarray(info["center"], dtype=float).reshape(2)
        shift = np.asarray(info.get("shift", (0.0, 0.0)), dtype=float).reshape(2)
    except (KeyError, TypeError, ValueError):
        return None, (f"the angle/centre/shift in the metadata of layer {layer.name!r} are "
                      "not numbers: ignored (the disparity each centre implies is not "
                      "reported)")
    try:
        check_angle(angle)
    except ValueError as error:
        return None, (f"the metadata of layer {layer.name!r}: {error}: ignored (the angle is "
                      "fitted, and the disparity each centre implies is not reported)")
    return {"angle": angle, "center": center, "shift": shift}, ""


def is_moire(layer) -> bool:
    """True for a superimposed image made by this plugin, or a user's layer named "Moiré…"."""
    info = layer.metadata.get(MARK)
    if isinstance(info, dict) and info.get("output"):
        return "angle" in info and "center" in info
    return (isinstance(info, dict) and "angle" in info and "center" in info) or \
        layer.name.startswith("Moiré")


def points_in_pixels(points_layer, image_layer) -> np.ndarray:
    """The points of `points_layer` as (row, col) pixels of `image_layer` (selected first).

    Coordinates go through world space, so layers with different scale or
    translate line up as they do on the canvas.
    """
    data = np.asarray(points_layer.data, dtype=np.float64)
    if len(data) == 0:
        return np.zeros((0, 2))
    selected = sorted(getattr(points_layer, "selected_data", ()) or ())
    order = selected + [k for k in range(len(data)) if k not in set(selected)]
    pixels = []
    for point in data[order]:
        world = points_layer.data_to_world(point)
        pixels.append(np.asarray(image_layer.world_to_data(world), dtype=np.float64)[-2:])
    return np.array(pixels)


def layer_kind(layer) -> str:
    """``"image"``, ``"labels"``, ``"points"``, … of a napari layer (also through napari's
    plugin proxies, which hide private attributes); ``""`` for anything else."""
    from napari import layers

    for kind in ("image", "labels", "points", "shapes", "surface", "tracks", "vectors"):
        if isinstance(layer, getattr(layers, kind.capitalize())):
            return kind
    return ""


def is_output(layer) -> bool:
    """True for layers this plugin made (the only ones it ever updates in place)."""
    info = layer.metadata.get(MARK)
    return isinstance(info, dict) and bool(info.get("output", False))


def _same_look(shapes_layer, meta) -> bool:
    """Whether a Shapes output can take `meta`'s shapes in place: as many, of the same
    kinds, drawn alike (edge width, colours, text size), so only their places and
    features change."""
    kinds = list(meta.get("shape_type", []))
    if shapes_layer.nshapes != len(kinds) or list(shapes_layer.shape_type) != kinds:
        return False
    if not kinds:
        return True
    from napari.utils.colormaps.standardize_color import transform_color

    text = meta.get("text", {})
    face = np.asarray(meta.get("face_color", []), dtype=float).reshape(-1, 4)
    return (np.allclose(shapes_layer.edge_width, meta.get("edge_width", 1.0))
            and np.isclose(shapes_layer.text.size, text.get("size", shapes_layer.text.size))
            and face.shape == shapes_layer.face_color.shape
            and np.allclose(shapes_layer.face_color, face)
            and np.allclose(shapes_layer.edge_color,
                            transform_color(meta.get("edge_color", "black"))))


def _update(layer, data, meta) -> None:
    for key in TRANSFORM:
        if key in meta:
            setattr(layer, key, meta[key])
    if layer_kind(layer) in ("points", "shapes"):
        layer.data = data
        if "features" in meta:
            layer.features = meta["features"]
        if "text" in meta:
            layer.text = meta["text"]
    else:
        layer.data = data
        if "contrast_limits" in meta:
            layer.contrast_limits = meta["contrast_limits"]
    layer.metadata = meta.get("metadata", layer.metadata)


def add_outputs(viewer, layer_tuples, protect=()) -> list:
    """Add LayerDataTuples to `viewer`, updating the plugin's earlier output of the same name.

    A layer is updated in place only when it was made by this plugin, has the
    same type, and is not one of the `protect`\\ ed input layers; otherwise a new
    layer is added (napari makes its name unique).

    Returns
    -------
    list of napari layers, in the order of `layer_tuples`.
    """
    protected = {id(layer) for layer in protect if layer is not None}
    layers = []
    for data, meta, layer_type in layer_tuples:
        name = meta.get("name")
        existing = viewer.layers[name] if name in viewer.layers else None
        if (
            existing is not None
            and is_output(existing)
            and layer_kind(existing) == layer_type
            and id(existing) not in protected
        ):
            if layer_type == "shapes" and not _same_look(existing, meta):
                # its shapes and their types change together: a new layer (napari's
                # removal of a layer costs a garbage collection, a few hundred ms)
                index = viewer.layers.index(existing)
                viewer.layers.remove(existing)
                layer = viewer.add_shapes(data, **meta)
                viewer.layers.move(viewer.layers.index(layer), index)
                layers.append(layer)
                continue
            _update(existing, data, meta)
            layers.append(existing)
        else:
            layers.append(getattr(viewer, f"add_{layer_type}")(data, **meta))
    return layers
