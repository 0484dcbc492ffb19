"""Superimpose on layers: two dot layers, one rotated (and shifted) onto the other
(stage 2)."""

from __future__ import annotations

import numpy as np

from .. import Moire, superimpose, to_dots
from ..geometry import image_center
from .layers import StageOutput, dot_array, layer_shape, points_in_pixels
from .results import moire_layer, moire_name
from .steps import core_defaults, run_steps

__all__ = ["superimpose_steps", "superimpose_layers", "superimpose_output", "rotation_center"]

ANGLE = core_defaults(superimpose)["angle"]
DENSITY = core_defaults(to_dots)["density"]


def rotation_center(a, center_points=None) -> np.ndarray:
    """The rotation centre in pixels of `a`: the first (selected) point, else the image centre."""
    if center_points is None:
        return image_center(layer_shape(a))
    pixels = points_in_pixels(center_points, a)
    if len(pixels) == 0:
        raise ValueError(
            f"the Points layer {center_points.name!r} has no points: add one where the "
            "rotation centre should be, or set the centre to 'none' (image centre)"
        )
    return pixels[0]


def superimpose_output(a, b, moire) -> StageOutput:
    """The output of superimposing layers `a` and `b` into `moire` (a ``Moire``)."""
    name = moire_name(a, b)
    angle, center, shift = moire.angle, moire.center, moire.shift
    row = {"layer": name, "angle (deg)": float(angle), "centre row": float(center[0]),
           "centre col": float(center[1]), "shift row": float(shift[0]),
           "shift col": float(shift[1]), "dots": int(moire.image.sum())}
    message = (f"{name}: {b.name} rotated {angle:+.2f}° about (row {center[0]:.1f}, "
               f"col {center[1]:.1f})")
    return StageOutput([moire_layer(a, b, moire)], [row], moire, message)


def superimpose_steps(a, b, angle: float = ANGLE, center_points=None, shift_row: float = 0.0,
                      shift_col: float = 0.0, density: float = DENSITY):
    """Steps of :func:`superimpose_layers` (a generator, for the widget's worker)."""
    dots_a = dot_array(a, density)
    dots_b = dot_array(b, density)
    yield "dots ready"
    center = rotation_center(a, center_points)
    moire = Moire.from_dots(dots_a, dots_b, angle, center, (shift_row, shift_col))
    yield "superimposed"
    return superimpose_output(a, b, moire)


def superimpose_layers(a, b, angle: float = ANGLE, center_points=None, shift_row: float = 0.0,
                       shift_col: float = 0.0, density: float = DENSITY) -> StageOutput:
    """Overlay layer `a` with layer `b` rotated by `angle` about a centre, then shifted.

    Parameters
    ----------
    a, b : napari.layers.Image
        Dot layers (bool, or two-valued); any other image is converted with the
        high-pass method at `density`. Same shape.
    angle : float
        Rotation of `b`, degrees, counter-clockwise positive on screen.
    center_points : napari.layers.Points, optional
        The rotation centre is its first selected point (else its first point),
        mapped into `a`'s pixels through world coordinates; default the image centre.
    shift_row, shift_col : float
        Translation of `b` after the rotation, px.
    density : float
        Dot density for gray inputs.

    Returns
    -------
    StageOutput
        One Image LayerDataTuple ``"Moiré (<a>, <b>)"`` whose metadata records the
        angle and centre (the Find ring centres widget reads them); its ``result`` is
        the :class:`~napari_moire.Moire`.
    """
    return run_steps(superimpose_steps(a, b, angle, center_points, shift_row, shift_col,
                                       density))
