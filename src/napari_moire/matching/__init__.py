"""Image matching with circular Moiré patterns (the paper's §3), and the usual measures.

- :mod:`~napari_moire.matching.score`: :func:`match` of two images and its decision
  (ring pairs beyond a shifted-away null, as strong as a noisy copy's; or the paper's rule);
- :mod:`~napari_moire.matching.identify`: :func:`identify` a probe in a gallery,
  :func:`identify_many` probes in parallel with dask,
  against a gallery prepared once (:func:`prepare_gallery`);
- :mod:`~napari_moire.matching.noise`: the paper's noise experiment and its plot;
- :mod:`~napari_moire.matching.gallery`: image folders;
- :mod:`~napari_moire.matching.peers`: the paper's eqs. (2) and (3).
"""

from ._settings import DEFAULT_FAR, METHODS, MIN_DOTS, PAIRS_THRESHOLD
from .gallery import IMAGE_SUFFIXES, image_files, read_images
from .identify import (
    BatchIdentifyResult,
    IdentifyResult,
    PreparedGallery,
    identify,
    identify_many,
    prepare_gallery,
)
from .noise import (
    DEFAULT_SIGMAS,
    SIGMA_PER_PAPER_LEVEL,
    NoiseExperimentResult,
    add_noise,
    noise_experiment,
    plot_noise_experiment,
)
from .peers import normalized_correlation, sum_abs_diff
from .score import MatchResult, match

__all__ = [
    "MatchResult",
    "IdentifyResult",
    "BatchIdentifyResult",
    "PreparedGallery",
    "NoiseExperimentResult",
    "METHODS",
    "DEFAULT_FAR",
    "PAIRS_THRESHOLD",
    "MIN_DOTS",
    "IMAGE_SUFFIXES",
    "DEFAULT_SIGMAS",
    "SIGMA_PER_PAPER_LEVEL",
    "match",
    "identify",
    "identify_many",
    "prepare_gallery",
    "noise_experiment",
    "plot_noise_experiment",
    "image_files",
    "read_images",
    "add_noise",
    "sum_abs_diff",
    "normalized_correlation",
]
