"""Convert to dots: any 2-D image layer → a new dot-image layer (stage 1)."""

from __future__ import annotations

from magicgui.widgets import ComboBox, Label, SpinBox

from .. import random_dots, to_dots
from .._napari.layers import StageOutput, check_not_blank, image_array, output_tuple
from .base import StageWidget, layer_picker, run_steps
from .fields import core_defaults, core_field, density_field

__all__ = ["ConvertWidget", "convert_steps", "convert_to_dots", "METHODS"]

#: Defaults of :func:`napari_moire.to_dots`, which the widget starts from.
DOTS = core_defaults(to_dots)

#: Choices of the method drop-down: (label, value of ``method``).
METHODS = [
    ("high-pass (3×3 Laplacian)", "highpass"),
    ("bit slicing", "bitslice"),
    ("random dots (Park–Miller)", "random"),
]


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
    layer = output_tuple(dots, name, "image", image,
                         info={"method": method, "density": actual},
                         colormap="gray", contrast_limits=(0, 1))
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

    def __init__(self, napari_viewer):
        viewer = napari_viewer
        image = layer_picker(viewer, "image", tooltip=(
            "Any 2-D image layer (any dtype; RGB is converted to gray). It is never modified: "
            "the dots go to a new layer '<name> dots'."))
        method = ComboBox(name="method", choices=METHODS, value=DOTS["method"], tooltip=(
            "high-pass: 3×3 Laplacian, the strongest responses become dots (they follow "
            "edges); bit slicing: pixels whose chosen bit planes are set; random: a "
            "synthetic Park–Miller dot image of the same size (the content is ignored)"))
        average = core_field(to_dots, "average", label="noise filter (px, 0 = off)",
                             minimum=0, maximum=15,
                             tooltip="Side of a mean filter applied first, in pixels (0: off); "
                                     "suppresses noise that the Laplacian would turn into dots")
        equalize = core_field(to_dots, "equalize", label="equalise histogram", minimum=0,
                              maximum=1, tooltip="Histogram equalisation before the conversion")
        bit_plane = SpinBox(name="bit_plane", label="bit plane (−1 = auto)", value=-1, min=-1,
                            max=7,
                            tooltip="Bit slicing: bit plane 0 (least significant) to 7; "
                                    "auto = the lowest planes whose density is closest to "
                                    "the target")
        seed = SpinBox(name="seed", value=1, min=0, max=2**31 - 2,
                       tooltip="Random dots: seed of the Park–Miller generator (same seed, "
                               "same dots)")
        self.density_label = Label(name="live_density", value="dot density: –")
        self.density_label.tooltip = "Dot density the current settings give on the chosen image"
        super().__init__(viewer, [image], [method, density_field(to_dots), average, equalize,
                                           bit_plane, seed],
                         extra=[self.density_label])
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
