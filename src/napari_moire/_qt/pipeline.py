"""Moiré pipeline: the dock widget of :mod:`.._napari.pipeline` (convert → superimpose →
find ring centres → measure, in one go, with defaults)."""

from __future__ import annotations

from .. import measure_disparity
from .._napari.pipeline import pipeline_steps
from .base import StageWidget

__all__ = ["PipelineWidget"]


class PipelineWidget(StageWidget):
    """Dock widget for first-time users: pick the pair, press Run, read the table."""

    title = "Moiré pipeline"
    n_steps = 4
    steps = staticmethod(pipeline_steps)
    form = "pipeline"
    core = measure_disparity
    compiles = ("to_dots", "superimpose", "measure_disparity")
    table_name = "pipeline"
