"""napari-moire: disparity, depth and image matching from circular Moiré patterns.

The core library (no Qt) follows the method of S. Hadi, "Circular Moiré Patterns
in 3D Computer Vision Applications" (KOMMIT 2002). Coordinates are ``(row, col)``
pixels of the input image; angles are degrees, counter-clockwise positive on
screen; disparity is d = x_left − x_right.
"""

from importlib.metadata import PackageNotFoundError, version

from .disparity import DisparityResult, depth_from_disparity, measure_disparity
from .dots import enhance, random_dots, to_dots
from .geometry import disparity_from_fixed_point, fixed_point_from_disparity
from .hough import RingCenters, find_ring_centers
from .matching import (
    BatchIdentifyResult,
    IdentifyResult,
    MatchResult,
    NoiseExperimentResult,
    identify,
    identify_many,
    match,
    noise_experiment,
    normalized_correlation,
    plot_noise_experiment,
    sum_abs_diff,
)
from .stereo import DepthMap, DisparityMap, depth_map, disparity_map, textured_stereo_pair
from .superimpose import Moire, rotate_dots, superimpose

try:
    __version__ = version("napari-moire")
except PackageNotFoundError:  # running from a source tree
    __version__ = "0.0.0+unknown"

__all__ = [
    "DisparityResult",
    "Moire",
    "RingCenters",
    "depth_from_disparity",
    "disparity_from_fixed_point",
    "enhance",
    "find_ring_centers",
    "fixed_point_from_disparity",
    "measure_disparity",
    "random_dots",
    "rotate_dots",
    "superimpose",
    "to_dots",
    "DepthMap",
    "DisparityMap",
    "depth_map",
    "disparity_map",
    "textured_stereo_pair",
    "BatchIdentifyResult",
    "IdentifyResult",
    "MatchResult",
    "NoiseExperimentResult",
    "identify",
    "identify_many",
    "match",
    "noise_experiment",
    "normalized_correlation",
    "plot_noise_experiment",
    "sum_abs_diff",
]
