"""Convert to dots on layers: any 2-D image layer → a new dot-image layer (stage 1)."""

from __future__ import annotations

from .. import random_dots, to_dots
from .layers import StageOutput, check_not_blank, image_array
from .results import dots_layer
from .steps import core_defaults, run_steps

__all__ = ["convert_array", "convert_steps", "convert_to_dots", "DOTS"]

#: Defaults of :func:`napari_moire.to_dots`, which the widget starts from.
DOTS = core_defaults(to_dots)


def convert_array(array, method, density, average, equalize, bit_plane, seed):
    """The dots of a 2-D `array` with the widget's parameters (see :func:`convert_to_dots`)."""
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
    dots = convert_array(array, method, density, average, equalize, bit_plane, seed)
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
