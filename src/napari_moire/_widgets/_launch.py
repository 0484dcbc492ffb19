"""``napari-moire gui``: napari with a sample loaded and the pipeline widget docked."""

from __future__ import annotations

from ..samples import SAMPLES

__all__ = ["launch_gui"]


def launch_gui(sample: str = "two_regions", run: bool = True):
    """Open napari with sample `sample` (a key of :data:`napari_moire.samples.SAMPLES`,
    or ``"none"``) and the Moiré pipeline widget docked, then start the event loop.

    Returns
    -------
    napari.Viewer
        The viewer (after the window is closed, when `run` is True).
    """
    if sample != "none" and sample not in SAMPLES:
        raise ValueError(f"unknown sample {sample!r}; choose one of {', '.join(SAMPLES)}, none")
    import napari

    viewer = napari.Viewer(title="napari-moire")
    if sample != "none":
        viewer.open_sample("napari-moire", sample)
    viewer.window.add_plugin_dock_widget("napari-moire", "Moiré pipeline")
    if run:
        napari.run()
    return viewer
