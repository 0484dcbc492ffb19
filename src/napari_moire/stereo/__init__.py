"""Disparity and depth maps of real stereo pairs.

:func:`disparity_map` gives each pixel of the left image its disparity
d = x_left − x_right: a dense matcher (OpenCV StereoSGBM, checked left against
right) for the whole pixels, then a sub-pixel refinement, by default from
circular Moiré rings in small windows of the pair pre-warped by the coarse map
(Hadi 2002); untrustworthy pixels are NaN with the reason in a status image,
and every pixel has a calibrated confidence. :func:`depth_map` turns it into
depth with a camera. ``method="tiles"`` (:func:`tile_map`) is the older map,
one Moiré measurement per tile.

Modules: ``_matcher`` (SGBM and the left–right check), ``_refine`` (Moiré and
Lucas–Kanade refinement), ``_dense`` (the map, its blocks and dask), ``_tiles``
(the tile map), ``_synthetic`` (a textured pair with a known disparity field).

Examples
--------
>>> import numpy as np
>>> from napari_moire.stereo import disparity_map, textured_stereo_pair
>>> left, right = textured_stereo_pair((64, 128), 9.3, seed=1)
>>> result = disparity_map(left, right, max_disparity=20)
>>> bool(abs(np.nanmedian(result.disparity) - 9.3) < 0.05)
True
>>> STATUS[int(result.status[0, 0])]  # the left border: x - 20 < 0
'no room: the search range leaves the right image here (image border)'
"""

from ._dense import (
    BLOCK,
    CONFIDENCE_MODEL,
    DEFAULT_REFINE,
    HALO,
    METHODS,
    REFINEMENTS,
    STATUS,
    DepthMap,
    DisparityMap,
    confidence_features,
    count_steps,
    depth_map,
    disparity_map,
    iter_disparity_map,
)
from ._synthetic import textured_stereo_pair
from ._tiles import DOT_METHODS, MIN_TILE, SLANTED, TILE_STATUS, TileMap, stereo_dots, tile_map

__all__ = [
    "BLOCK",
    "CONFIDENCE_MODEL",
    "DEFAULT_REFINE",
    "DOT_METHODS",
    "HALO",
    "METHODS",
    "MIN_TILE",
    "REFINEMENTS",
    "SLANTED",
    "STATUS",
    "TILE_STATUS",
    "DepthMap",
    "DisparityMap",
    "TileMap",
    "confidence_features",
    "count_steps",
    "depth_map",
    "disparity_map",
    "iter_disparity_map",
    "stereo_dots",
    "textured_stereo_pair",
    "tile_map",
]
