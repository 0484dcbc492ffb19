"""Moiré explorer: drag the rotation centre and the angle, watch the rings and their centre.

The paper's idea made tangible: rotating the right image about a point c and
superimposing it on the left gives circular rings around the fixed point
q* = c + (I − A⁻¹)⁻¹ δ (METHOD.md §3). Drag the ``rotation centre`` point or the
angle slider: the rings move, the detected ring centre follows them, and the
disparity it implies stays the same — the disparity is a property of the pair, the
centre only of where it is looked at from.
"""

from __future__ import annotations

from magicgui.widgets import CheckBox

from .. import find_ring_centers
from .._napari.layers import add_outputs, image_array, label_layer, layer_shape, moire_info
from .._napari.results import ring_center_layers, ring_center_records
from .._napari.superimpose import rotation_center
from .superimpose import SuperimposeWidget

__all__ = ["ExplorerWidget"]

#: Name of the Points layer the explorer creates for the rotation centre.
CENTRE_LAYER = "rotation centre"


class ExplorerWidget(SuperimposeWidget):
    """The Superimpose widget with a draggable rotation centre and live ring detection."""

    title = "Moiré explorer"

    def __init__(self, napari_viewer):
        super().__init__(napari_viewer)
        self.detect = CheckBox(name="detect", label="find the ring centre live", value=True,
                               tooltip="After every change, find the rings' centre (the "
                                       "rotation is known) and show the disparity it implies")
        self.append(self.detect)
        self._centre_layer = None
        self.inputs.center_points.changed.connect(self._watch_centre)

    def run(self, *_):
        """Run; without a centre layer, first add a draggable ``rotation centre`` point."""
        self._ensure_centre()
        return super().run()

    def run_blocking(self):
        """As :meth:`run`, in the calling thread (scripts)."""
        self._ensure_centre()
        return super().run_blocking()

    def _ensure_centre(self):
        if self.inputs.center_points.value is None and self.inputs.a.value is not None:
            try:
                self.add_centre_layer()
            except ValueError:  # not a 2-D image: the run says so
                pass

    def add_centre_layer(self):
        """A Points layer with one point at the fixed layer's centre, chosen as the centre."""
        a = self.inputs.a.value
        image_array(a)  # a 2-D image, or a clear error
        world = a.data_to_world(rotation_center(a))
        size = max(4.0, min(layer_shape(a)) / 25.0) * float(min(abs(a.scale[-2:])))
        points = self.viewer.add_points([world[-2:]], name=CENTRE_LAYER, size=size,
                                        face_color="magenta", border_color="white",
                                        symbol="disc")
        points.mode = "select"  # ready to be dragged
        self.inputs.center_points.value = points
        return points

    def _watch_centre(self, *_):
        layer = self.inputs.center_points.value
        if layer is self._centre_layer:
            return
        if self._centre_layer is not None:
            self._centre_layer.events.data.disconnect(self.render_live)
        self._centre_layer = layer
        if layer is not None:
            layer.events.data.connect(self.render_live)

    def _on_destroyed(self, *_):
        if self._centre_layer is not None:
            self._centre_layer.events.data.disconnect(self.render_live)
        super()._on_destroyed()

    def present(self, output, protect=()):
        super().present(output, protect)
        centre = self.inputs.center_points.value
        if centre is not None and centre in self.viewer.layers:  # above the Moiré: draggable
            self.viewer.layers.move(self.viewer.layers.index(centre), len(self.viewer.layers))
        if self.detect.value:
            self._detect(self.viewer.layers[output.layers[0][1]["name"]])

    def render_live(self, *_):
        layer = super().render_live()
        if layer is not None and self.detect.value:
            self._detect(layer)
        return layer

    def _detect(self, moire):
        """Find the ring centre of the live Moiré layer and show it with its disparity."""
        if moire is None:
            return
        info, _problem = moire_info(moire)
        try:
            rings = find_ring_centers(moire.data, 1, angle=info["angle"])
        except ValueError as exc:
            self.status.value = f"rings not searched: {exc}"
            return
        layers = ring_center_layers(moire, rings, text=False, accumulator=False)
        rows = ring_center_records(rings, info)
        texts = [f"d = {row['disparity']:+.2f} px" if "disparity" in row
                 else f"{row['score']:.0f} lines" for row in rows]
        layers.append(label_layer(moire, f"{moire.name} ring centre labels", rings.centers,
                                  texts, "yellow"))
        add_outputs(self.viewer, layers, protect=self.input_layers())
        if rings.found and texts:
            self.status.value += f" · ring centre at row {rings.centers[0][0]:.1f}, col " \
                                 f"{rings.centers[0][1]:.1f}: {texts[0]}"
        else:
            self.status.value += f" · {rings.reason}"
