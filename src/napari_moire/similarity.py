"""Deprecated home of the matching functions: import them from :mod:`napari_moire.matching`
(or from :mod:`napari_moire`); this module re-exports them for old code."""

from .matching import *  # noqa: F403
from .matching import __all__  # noqa: F401
