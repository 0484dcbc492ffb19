"""Superimpose: the dock widget of :mod:`.._napari.superimpose` (stage 2), live.

The angle slider re-renders the output layer live: the inputs' dots are cached
(and recomputed when a layer's data is replaced or edited in place) and
:func:`napari_moire.superimpose` (forward point mapping) is fast enough to run on
every slider step (see benchmarks/bench_widgets.py).
"""

from __future__ import annotations

import time

import numpy as np

from .. import Moire, superimpose
from .._napari.layers import dot_array, is_output
from .._napari.results import moire_name
from .._napari.superimpose import rotation_center, superimpose_output, superimpose_steps
from .base import StageWidget

__all__ = ["SuperimposeWidget"]


class SuperimposeWidget(StageWidget):
    """Dock widget: two layers, angle slider with live re-rendering, centre, shift."""

    title = "Superimpose"
    n_steps = 2
    steps = staticmethod(superimpose_steps)
    form = "superimpose"
    core = superimpose
    compiles = ("superimpose",)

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
        output = superimpose_output(a, b, moire)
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
