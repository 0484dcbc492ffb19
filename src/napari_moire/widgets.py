"""The napari side of napari-moire, for scripts and notebooks (needs napari).

Each stage has a function on layers that returns a ``StageOutput`` (LayerDataTuples
in ``.layers``, table rows in ``.rows``, the core result in ``.result``;
``add_outputs(viewer, out.layers)`` adds them), and the dock widget that runs the
same steps in a worker thread (``widget.run_blocking()`` in scripts).

The functions on layers need no Qt (they live in :mod:`napari_moire._napari`);
the dock widgets (:mod:`napari_moire._qt`) are imported, with Qt and magicgui, only
when one of them is asked for, so ``from napari_moire.widgets import run_pipeline``
works headless.
"""

from importlib import import_module

from ._napari.convert import convert_to_dots
from ._napari.detect import find_centers
from ._napari.layers import StageOutput, add_outputs
from ._napari.match import match_layers
from ._napari.measure import measure_layers
from ._napari.pipeline import run_pipeline
from ._napari.stereo import disparity_map_layers
from ._napari.superimpose import superimpose_layers

#: The dock widgets, by the module of ``_qt`` that holds each.
WIDGETS = {"ConvertWidget": "convert", "DetectWidget": "detect", "ExplorerWidget": "explorer",
           "MatchWidget": "match", "MeasureWidget": "measure", "PipelineWidget": "pipeline",
           "StereoWidget": "stereo", "SuperimposeWidget": "superimpose"}

__all__ = [
    *WIDGETS,
    "StageOutput",
    "add_outputs",
    "convert_to_dots",
    "disparity_map_layers",
    "find_centers",
    "match_layers",
    "measure_layers",
    "run_pipeline",
    "superimpose_layers",
]


def __getattr__(name: str):
    if name in WIDGETS:
        return getattr(import_module(f"._qt.{WIDGETS[name]}", __package__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(WIDGETS))
