"""Layer-data helpers shared by the widgets: arrays out of layers, layers into the viewer.

Every layer the plugin adds inherits the scale and translate of the layer it
was computed from, so points and accumulators stay registered on anisotropic
or offset images. Output layers carry ``metadata["napari_moire"]["output"] = True``;
only such layers are ever updated in place, never a user's own layer.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..disparity import as_dots

__all__ = [
    "StageOutput",
    "MARK",
    "image_array",
    "dot_array",
    "spatial",
    "shifted_spatial",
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


def image_array(layer) -> np.ndarray:
    """The pixel data of an Image layer as a numpy array (RGB kept, multiscale: full size).

    Raises
    ------
    ValueError
        When no layer is given, or it is not a 2-D image (RGB/RGBA counts as 2-D).
    """
    if layer is None:
        raise ValueError("choose an image layer first (add one with File → Open Sample)")
    data = layer.data[0] if getattr(layer, "multiscale", False) else layer.data
    array = np.asarray(data)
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
    (0/1, 0/255 files): their higher value marks the dots. Any other image is
    converted with :func:`napari_moire.to_dots` (high-pass) at `density`.
    """
    array = image_array(layer)
    if array.dtype != bool and array.ndim == 2:
        values = np.unique(array)
        if len(values) == 2:
            return array == values[1]
    return as_dots(array, layer.name, density)


def spatial(layer) -> dict:
    """``scale`` and ``translate`` of the last two (row, col) axes of `layer`."""
    return {
        "scale": tuple(float(s) for s in layer.scale[-2:]),
        "translate": tuple(float(t) for t in layer.translate[-2:]),
    }


def shifted_spatial(layer, origin) -> dict:
    """Placement of an array whose [0, 0] lies at pixel `origin` (row, col) of `layer`."""
    base = spatial(layer)
    translate = tuple(
        t + float(o) * s for t, o, s in zip(base["translate"], origin, base["scale"], strict=True)
    )
    return {"scale": base["scale"], "translate": translate}


def output_tuple(data, name: str, layer_type: str, source, origin=None, info=None, **meta):
    """A LayerDataTuple for an output layer placed like `source` (pixel `origin` at [0, 0])."""
    placement = spatial(source) if origin is None else shifted_spatial(source, origin)
    metadata = {MARK: {"output": True, "source": source.name, **(info or {})}}
    return (data, {"name": name, "metadata": metadata, **placement, **meta}, layer_type)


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
    return bool(layer.metadata.get(MARK, {}).get("output", False))


def _update(layer, data, meta) -> None:
    for key in ("scale", "translate"):
        if key in meta:
            setattr(layer, key, meta[key])
    if layer_kind(layer) == "points":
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
            _update(existing, data, meta)
            layers.append(existing)
        else:
            layers.append(getattr(viewer, f"add_{layer_type}")(data, **meta))
    return layers
