"""Match: the dock widget of :mod:`.._napari.match` (the paper's §3), which refuses a
search the machine cannot hold or that would take minutes."""

from __future__ import annotations

import os

from .. import match
from .._napari.layers import StageOutput, image_array
from .._napari.match import match_steps, match_work
from .base import StageWidget

__all__ = ["MatchWidget"]

#: Longest search the widget starts, seconds.
MAX_SECONDS = 120.0


def _memory_limit() -> float:
    """Bytes one search may take: a quarter of the memory available now (1 GB if unknown)."""
    try:
        import psutil

        return psutil.virtual_memory().available / 4.0
    except ImportError:
        try:
            return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 4.0
        except (ValueError, OSError, AttributeError):
            return 1e9


def _is_2d(layer) -> bool:
    try:
        image_array(layer)
    except ValueError:
        return False
    return True


class MatchWidget(StageWidget):
    """Dock widget: probe, candidates → ranking table with scores and yes/no."""

    title = "Match"
    n_steps = 3
    steps = staticmethod(match_steps)
    form = "match"
    core = match
    compiles = ("match",)
    table_name = "ranking"

    def __init__(self, napari_viewer):
        super().__init__(napari_viewer)
        self.parameters.method.changed.connect(self._enable_fields)
        self.inputs.probe.changed.connect(self.select_all_candidates)
        self._enable_fields()
        self.select_all_candidates()

    def select_all_candidates(self, *_):
        """Select every 2-D image layer of the probe's shape but the probe itself."""
        probe = self.inputs.probe.value
        if probe is None or not _is_2d(probe):
            return
        shape = image_array(probe).shape
        self.inputs.candidates.value = [
            layer for layer in self.inputs.candidates.choices
            if layer is not probe and _is_2d(layer) and image_array(layer).shape == shape
        ]

    def check_work(self, arguments: dict) -> None:
        """Refuse a search this machine cannot hold in memory, or that would take minutes."""
        probe = arguments["probe"]
        if probe is None or not _is_2d(probe):
            return
        shape = image_array(probe).shape
        options = {key: arguments[key] for key in ("method", "density", "tolerance",
                                                   "max_shift", "max_rotation")}
        memory, seconds = match_work(shape, len(arguments["candidates"]), **options)
        limit = _memory_limit()
        if memory > limit or seconds > MAX_SECONDS:
            raise ValueError(
                f"max shift {options['max_shift']} px and max rotation "
                f"{options['max_rotation']:g}° on {shape[0]}x{shape[1]} images need about "
                f"{memory / 1e9:.1f} GB and {seconds:.0f} s here (limits "
                f"{limit / 1e9:.1f} GB, {MAX_SECONDS:.0f} s): lower max shift or max "
                "rotation (memory and time grow with the square of max shift)")

    def _enable_fields(self, *_):
        pairs = self.parameters.method.value == "pairs"
        for name in ("tolerance", "max_shift", "max_rotation", "min_significance"):
            self.parameters[name].enabled = pairs
        self.parameters.threshold.enabled = not pairs

    def present(self, output: StageOutput, protect=()):
        name = output.layers[0][1]["name"]
        new = name not in self.viewer.layers
        super().present(output, protect)
        if new:  # show the new layer with the probe and the candidates
            self.viewer.reset_view()
