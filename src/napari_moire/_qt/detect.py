"""Find ring centres: the dock widget of :mod:`.._napari.detect` (stage 3)."""

from __future__ import annotations

from .. import find_ring_centers
from .._napari.detect import find_centers_steps
from ..hough import IMAGE_ESTIMATORS
from .base import StageWidget

__all__ = ["DetectWidget"]


class DetectWidget(StageWidget):
    """Dock widget: Hough parameters → Points of the centres, accumulator, table."""

    title = "Find ring centres"
    n_steps = 2
    steps = staticmethod(find_centers_steps)
    form = "detect"
    core = find_ring_centers
    compiles = ("to_dots", "find_ring_centers")
    estimators = IMAGE_ESTIMATORS
    table_name = "ring_centres"
