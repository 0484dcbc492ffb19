"""napari dock widgets of napari-moire (Qt, magicgui): thin clients of :mod:`.._napari`.

``base`` is the frame every widget shares, ``fields`` its parameter fields,
``table`` its results table; then one module per stage (``convert``,
``superimpose``, ``detect``, ``measure``, ``match``, ``pipeline``, ``stereo``;
``explorer``, the Superimpose widget with a draggable rotation centre and live
ring detection), each holding only its dock widget. A widget runs the steps of
its stage in :mod:`napari_moire._napari` (the same module name there, with the
plain function on layers that scripts call; it returns a :class:`StageOutput`,
:func:`add_outputs` puts its layers in a viewer) in a worker thread
(``widget.run()``; ``widget.run_blocking()`` in scripts). The stage functions are
re-exported here for old code.
"""

from .convert import ConvertWidget
from .detect import DetectWidget
from .explorer import ExplorerWidget
from .match import MatchWidget
from .measure import MeasureWidget
from .pipeline import PipelineWidget
from .stereo import StereoWidget
from .superimpose import SuperimposeWidget

__all__ = [
    "ConvertWidget",
    "DetectWidget",
    "ExplorerWidget",
    "MatchWidget",
    "MeasureWidget",
    "PipelineWidget",
    "StereoWidget",
    "SuperimposeWidget",
]
