"""Superimpose: two dot layers, one rotated (and shifted) onto the other (stage 2).

The angle slider re-renders the output layer live: the inputs' dots are cached
(and recomputed when a layer's data is replaced or edited in place) and
:func:`napari_moire.superimpose` (forward point mapping) is fast enough to run on
every slider step (see benchmarks/bench_widgets.py).
"""

from __future__ import annotations

import time

import numpy as np

from .. import Moire, superimpose, to_dots
from .._napari.layers import StageOutput, dot_array, is_output, layer_shape, points_in_pixels
from .._napari.results import moire_layer, moire_name
from ..geometry import image_center
from .base import StageWidget, run_steps
from .fields import core_defaults

__all__ = ["SuperimposeWidget", "superimpose_steps", "superimpose_layers"]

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


def _output(a, b, moire) -> StageOutput:
    name = moire_name(a, b)
    angle, center, shift = moire.angle, moire.center, moire.shift
    row = {"layer": name, "angle (deg)": float(angle), "centre row": float(center[0]),
           "centre col": float(center[1]), "shift row": float(shift[0]),
           "shift col": float(shift[1]), "dots": int(moire.image.sum())}
    message = (f"{name}: {b.name} rotated {angle:+.2f}° about (row {center[0]:.1f}, "
               f"col {center[1]:.1f})")
    return StageOutput([moire_layer(a, b, moire)], [row], moire.image, message)


def superimpose_steps(a, b, angle: float = ANGLE, center_points=None, shift_row: float = 0.0,
                      shift_col: float = 0.0, density: float = DENSITY):
    """Steps of :func:`superimpose_layers` (a generator, for the widget's worker)."""
    dots_a = dot_array(a, density)
    dots_b = dot_array(b, density)
    yield "dots ready"
    center = rotation_center(a, center_points)
    moire = Moire.from_dots(dots_a, dots_b, angle, center, (shift_row, shift_col))
    yield "superimposed"
    return _output(a, b, moire)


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
        angle and centre (the Find ring centres widget reads them).
    """
    return run_steps(superimpose_steps(a, b, angle, center_points, shift_row, shift_col,
                                       density))


class SuperimposeWidget(StageWidget):
    """Dock widget: two layers, angle slider with live re-rendering, centre, shift."""

    title = "Superimpose"
    n_steps = 2
    steps = staticmethod(superimpose_steps)
    form = "superimpose"
    core = superimpose

    def __init__(self, napari_viewer):
        super().__init__(napari_viewer)
        self.live = self.parameters.live
        self._dots_cache: dict = {}
        self._watched: dict = {}
        self.last_render_ms = float("nan")
        self.last_timing: dict = {}
        for name in ("angle", "shift_row", "shift_col"):
            self.parameters[name].changed.connect(self.render_live)

    def arguments(self) -> dict:
        arguments = super().arguments()
        arguments.pop("live")
        return arguments

    def _cached_dots(self, layer, density):
        """The dots of `layer`, computed again only when its data or `density` changed.

        The cache keeps a copy of the data it was made from: comparing it costs far
        less than converting, and catches edits made in place (``layer.data[...] =``).
        """
        key = id(layer)
        data = layer.data
        cached = self._dots_cache.get(key)
        if (cached is None or cached[1] != density or cached[0].shape != np.shape(data)
                or not np.array_equal(cached[0], data)):
            cached = (np.array(data, copy=True), density, dot_array(layer, density))
            self._dots_cache[key] = cached
        if key not in self._watched:  # a replaced or painted layer re-renders at once
            self._watched[key] = layer
            layer.events.data.connect(self._on_input_data)
        return cached[2]

    def _on_input_data(self, event=None):
        layer = getattr(event, "source", None)
        self._dots_cache.pop(id(layer), None)
        self.render_live()

    def _on_destroyed(self, *_):
        for layer in self._watched.values():
            layer.events.data.disconnect(self._on_input_data)
        self._watched.clear()
        super()._on_destroyed()

    def _live_target(self):
        """The Moiré layer of the last run, if it is still there and made from these inputs."""
        if self.output is None or not self.live.value:
            return None
        a, b = self.inputs.a.value, self.inputs.b.value
        if a is None or b is None:
            return None
        name = moire_name(a, b)
        if name not in self.viewer.layers or not is_output(self.viewer.layers[name]):
            return None
        return self.viewer.layers[name]

    def render_live(self, *_):
        """Recompute the Moiré image for the current angle/shift and update it in place.

        ``last_timing`` holds the milliseconds of the step: ``"core"`` (the
        superimposition), ``"layer update"`` (napari taking the new data) and
        ``"plugin"`` (everything else this widget does); ``last_render_ms`` their sum.
        """
        start = time.perf_counter()
        layer = self._live_target()
        if layer is None or self.worker is not None:
            return None
        values = self.arguments()
        try:
            a, b = values["a"], values["b"]
            dots_a = self._cached_dots(a, values["density"])
            dots_b = self._cached_dots(b, values["density"])
            center = rotation_center(a, values["center_points"])
            shift = (values["shift_row"], values["shift_col"])
            core = time.perf_counter()
            moire = Moire.from_dots(dots_a, dots_b, values["angle"], center, shift)
            core = time.perf_counter() - core
        except (ValueError, TypeError) as exc:
            self.status.value = f"not re-rendered: {exc}"
            return None
        output = _output(a, b, moire)
        data, meta, _kind = output.layers[0]
        update = time.perf_counter()
        layer.data = data
        update = time.perf_counter() - update
        layer.metadata = meta["metadata"]
        self.output = output
        total = time.perf_counter() - start
        self.last_timing = {"core": 1000 * core, "layer update": 1000 * update,
                            "plugin": 1000 * (total - core - update)}
        self.last_render_ms = 1000 * total
        self.status.value = f"{output.message} · re-rendered in {self.last_render_ms:.0f} ms"
        return layer
