"""``napari-moire gui``: napari with a sample loaded and the pipeline widget docked."""

from __future__ import annotations

import os
import sys

from ..samples import SAMPLES

__all__ = ["launch_gui", "check_display", "NO_DISPLAY"]

#: What `napari-moire gui` says when there is no screen to open a window on.
NO_DISPLAY = "no display: run under a desktop session or xvfb-run (xvfb-run -a napari-moire gui)"

#: Qt platforms that need no display server.
_HEADLESS_PLATFORMS = ("offscreen", "minimal", "vnc", "eglfs", "linuxfb")


def check_display(environ=None, platform: str | None = None) -> None:
    """Raise ``RuntimeError`` (:data:`NO_DISPLAY`) when a window cannot be opened.

    On Linux and the BSDs a window needs an X11 (``DISPLAY``) or Wayland
    (``WAYLAND_DISPLAY``) server, unless ``QT_QPA_PLATFORM`` names a platform
    that needs none. Checked before Qt is imported: without a display Qt aborts
    the process (exit 134) with a misleading hint about xcb libraries.
    """
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if platform.startswith(("win", "darwin", "cygwin")):
        return
    qpa = environ.get("QT_QPA_PLATFORM", "").split(":")[0]
    if qpa in _HEADLESS_PLATFORMS:
        return
    if not (environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY")):
        raise RuntimeError(NO_DISPLAY)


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
    check_display()
    import napari

    viewer = napari.Viewer(title="napari-moire")
    if sample != "none":
        viewer.open_sample("napari-moire", sample)
    viewer.window.add_plugin_dock_widget("napari-moire", "Moiré pipeline")
    if run:
        napari.run()
    return viewer
