"""napari dock widgets of napari-moire (Qt, magicgui): thin clients of the core library.

``base`` is the frame every widget shares, ``fields`` its parameter fields,
``table`` its results table; then one module per stage (``convert``,
``superimpose``, ``detect``, ``measure``, ``match``, ``pipeline``, ``stereo``;
``explorer``, the Superimpose widget with a draggable rotation centre and live
ring detection). Each has a plain function on layers that scripts can call (it
returns a :class:`StageOutput`; :func:`add_outputs` puts its layers in a viewer)
and the dock widget that runs the same steps in a worker thread (``widget.run()``;
``widget.run_blocking()`` in scripts). What needs napari but no Qt (layers ⇄
arrays, the layer builders of the results) is in :mod:`napari_moire._napari`.
"""

from .._napari.layers import StageOutput, add_outputs
from .convert import ConvertWidget, convert_to_dots
from .detect import DetectWidget, find_centers
from .explorer import ExplorerWidget
from .match import MatchWidget, match_layers
from .measure import MeasureWidget, measure_layers
from .pipeline import PipelineWidget, run_pipeline
from .stereo import StereoWidget, disparity_map_layers
from .superimpose import SuperimposeWidget, superimpose_layers

__all__ = [
    "ConvertWidget",
    "DetectWidget",
    "ExplorerWidget",
    "MatchWidget",
    "MeasureWidget",
    "PipelineWidget",
    "StageOutput",
    "StereoWidget",
    "SuperimposeWidget",
    "add_outputs",
    "convert_to_dots",
    "disparity_map_layers",
    "find_centers",
    "match_layers",
    "measure_layers",
    "run_pipeline",
    "superimpose_layers",
]
