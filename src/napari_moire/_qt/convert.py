"""Convert to dots: the dock widget of :mod:`.._napari.convert` (stage 1), with the live
dot density."""

from __future__ import annotations

from magicgui.widgets import Label

from .. import to_dots
from .._napari.convert import convert_array, convert_steps
from .._napari.layers import image_array
from .base import StageWidget

__all__ = ["ConvertWidget"]


class ConvertWidget(StageWidget):
    """Dock widget: method, density and enhancement; the live dot density; a new layer."""

    title = "Convert to dots"
    n_steps = 1
    steps = staticmethod(convert_steps)
    form = "convert"
    core = to_dots
    compiles = ("to_dots",)

    def __init__(self, napari_viewer):
        self.density_label = Label(name="live_density", value="dot density: –")
        self.density_label.tooltip = "Dot density the current settings give on the chosen image"
        super().__init__(napari_viewer, extra=[self.density_label])
        self._preview_ticket = 0
        self.parameters.changed.connect(self._refresh)
        self.inputs.changed.connect(self._refresh)
        self._refresh()

    def _refresh(self, *_):
        """Enable the fields the method uses and recompute the live density."""
        method = self.parameters.method.value
        self.parameters.bit_plane.enabled = method == "bitslice"
        self.parameters.seed.enabled = method == "random"
        for name in ("average", "equalize"):
            self.parameters[name].enabled = method != "random"
        self._preview_density()

    def _preview_density(self):
        from napari.qt.threading import create_worker

        layer = self.inputs.image.value
        if layer is None:
            self.density_label.value = "dot density: – (no image layer)"
            return
        self._preview_ticket += 1
        ticket = self._preview_ticket
        values = self.parameters.asdict()

        def density():
            array = image_array(layer)
            return float(convert_array(array, **values).mean())

        def show(value):
            if ticket == self._preview_ticket:
                self.density_label.value = (f"dot density: {100 * value:.2f} % "
                                            f"(target {100 * values['density']:.2f} %)")

        def failed(exc):
            if ticket == self._preview_ticket:
                self.density_label.value = f"dot density: – ({exc})"

        worker = create_worker(density, _connect={"returned": show, "errored": failed},
                               _start_thread=False)
        self._preview_worker = worker
        worker.start()
