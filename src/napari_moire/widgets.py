"""The napari side of napari-moire, for scripts and notebooks (needs napari).

Each stage has a function on layers that returns a ``StageOutput`` (LayerDataTuples
in ``.layers``, table rows in ``.rows``, the core result in ``.result``;
``add_outputs(viewer, out.layers)`` adds them), and the dock widget that runs the
same steps in a worker thread (``widget.run_blocking()`` in scripts).
"""

from ._qt import *  # noqa: F403
from ._qt import __all__  # noqa: F401
