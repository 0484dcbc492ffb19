"""Convert to dots: any 2-D image layer → a new dot-image layer (stage 1)."""

from __future__ import annotations

from magicgui.widgets import Label

from .. import random_dots, to_dots
from .._napari.layers import StageOutput, check_not_blank, image_array
from .._napari.results import dots_layer
from .base import StageWidget, run_steps
from .fields import core_defaults

__all__ = ["ConvertWidget", "convert_steps", "convert_to_dots"]

#: Defaults of :func:`napari_moire.to_dots`, which the widget starts from.
DOTS = core_defaults(to_dots)

def _dots(array, method, density, average, equalize, bit_plane, seed):
    if method == "random":
        return random_dots(array.shape[:2], density, seed)
    bits = None if bit_plane < 0 else bit_plane
    return to_dots(array, method, density, average=average, equalize=equalize, bits=bits)


def convert_steps(image, method: str = DOTS["method"], density: float = DOTS["density"],
                  average: int = DOTS["average"], equalize: bool = DOTS["equalize"],
                  bit_plane: int = -1, seed: int = 1):
    """Steps of :func:`convert_to_dots` (a generator, for the widget's worker)."""
    array = image_array(image)
    if method != "random":
        check_not_blank(array, image)
    dots = _dots(array, method, density, average, equalize, bit_plane, seed)
    yield "converted"
    actual = float(dots.mean())
    name = f"{image.name} dots"
    layer = dots_layer(image, dots, {"method": method, "density": actual})
    row = {"layer": name, "method": method, "target density": density, "density": actual,
           "dots": int(dots.sum())}
    return StageOutput([layer], [row], dots,
                       f"{name}: {int(dots.sum())} dots, density {100 * actual:.2f} %")


def convert_to_dots(image, method: str = DOTS["method"], density: float = DOTS["density"],
                    average: int = DOTS["average"], equalize: bool = DOTS["equalize"],
                    bit_plane: int = -1, seed: int = 1) -> StageOutput:
    """Convert an image layer to dots: a new bool layer ``"<name> dots"`` (input untouched).

    Parameters
    ----------
    image : napari.layers.Image
        Any 2-D image (any dtype; RGB is converted to gray).
    method : {"highpass", "bitslice", "random"}
        3×3 Laplacian with a density-setting threshold, bit-plane slicing, or a
        Park–Miller random-dot image of the same shape (content ignored).
    density : float
        Target fraction of dot pixels, in (0, 1).
    average : int
        Mean-filter side (px) before conversion; 0 or 1: none.
    equalize : bool
        Histogram equalisation before conversion.
    bit_plane : int
        Bit plane 0–7 for ``"bitslice"``; −1 picks the planes closest to `density`.
    seed : int
        Generator seed for ``"random"``.

    Returns
    -------
    StageOutput
        ``.layers`` (one Image LayerDataTuple), ``.result`` (the bool dots), ``.rows``.
    """
    return run_steps(convert_steps(image, method, density, average, equalize, bit_plane, seed))


class ConvertWidget(StageWidget):
    """Dock widget: method, density and enhancement; the live dot density; a new layer."""

    title = "Convert to dots"
    n_steps = 1
    steps = staticmethod(convert_steps)
    form = "convert"
    core = to_dots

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
            return float(_dots(array, **values).mean())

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
