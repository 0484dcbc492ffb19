"""Samples whose view needs framing once napari has added their layers.

napari frames the first layer a sample adds; a sample laid out as a grid is then
shown zoomed on one cell. These wrappers of :mod:`napari_moire.samples` reset
the view of the viewer they open in after their last layer arrives.
"""

from __future__ import annotations

from ..samples import faces_layers

__all__ = ["faces_sample"]


def _frame_after(count: int) -> None:
    """Reset the current viewer's view once `count` more layers have been inserted."""
    import napari

    viewer = napari.current_viewer()
    if viewer is None:
        return
    seen = []

    def inserted(_event=None):
        seen.append(1)
        if len(seen) == count:
            viewer.layers.events.inserted.disconnect(inserted)
            viewer.reset_view()

    viewer.layers.events.inserted.connect(inserted)


def faces_sample() -> list:
    """The faces sample (:func:`napari_moire.samples.faces_layers`), framed as a whole."""
    layers = faces_layers()
    _frame_after(len(layers))
    return layers
