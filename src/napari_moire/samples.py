"""Sample data: stereo pairs with known disparities, a real image, Middlebury, faces.

Two faces for each sample: a function returning plain arrays with the truth
(for scripts, the CLI demo and tests), and a ``*_layers`` function returning
napari ``LayerDataTuple``\\ s ``(data, metadata, layer_type)`` with layer names,
colormaps and contrast set (for napari's File → Open Sample). No Qt or napari
import here: the headless CLI uses this module too.

Names of the layers are part of the interface (scripts address them):

==============  ==========================================================
sample key      layers
==============  ==========================================================
random_dots     ``left``, ``right``
two_regions     ``left``, ``right``, ``regions`` (labels)
camera          ``camera``, ``camera shifted``, ``camera shifted + noise``
motorcycle      ``motorcycle left``, ``motorcycle right``,
                ``ground-truth disparity``
faces           ``face A`` … ``face E``, ``probe``
==============  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .synthetic import random_dot_stereo_pair

__all__ = [
    "CameraParameters",
    "StereoSample",
    "FaceSample",
    "MIDDLEBURY_MOTORCYCLE",
    "SAMPLES",
    "random_dot_pair",
    "two_region_pair",
    "camera_pair",
    "motorcycle_pair",
    "face_set",
    "random_dots_layers",
    "two_regions_layers",
    "camera_layers",
    "motorcycle_layers",
    "faces_layers",
]


@dataclass(frozen=True)
class CameraParameters:
    """Rectified stereo calibration: depth Z = focal_px · baseline / (d + doffs).

    Attributes
    ----------
    focal_px : float
        Focal length, pixels.
    baseline : float
        Distance between the camera centres, in `unit`.
    doffs : float
        Difference of the principal points' x coordinates, pixels.
    unit : str
        Unit of `baseline`, hence of the depth.
    """

    focal_px: float
    baseline: float
    doffs: float = 0.0
    unit: str = "mm"


#: Calibration of the quarter-size Middlebury 2014 Motorcycle pair in scikit-image.
MIDDLEBURY_MOTORCYCLE = CameraParameters(focal_px=994.978, baseline=193.001, doffs=31.086)


@dataclass(frozen=True)
class StereoSample:
    """A stereo pair with what is known about it.

    Attributes
    ----------
    left, right : ndarray
        The pair; ``right[:, x] == left[:, x + d]`` for disparity d.
    disparity : float
        The true disparity d = x_left − x_right (px) of the whole pair, or of
        region 1 when `labels` is given; NaN when only a map is known.
    labels : ndarray of int or None
        Regions (1, 2, …) with their own disparities.
    region_disparity : dict
        Label value → true disparity, px.
    ground_truth : ndarray or None
        Per-pixel disparity map (NaN where unknown).
    camera : CameraParameters or None
        Calibration for depth.
    noisy_right : ndarray or None
        `right` with added noise, when the sample has one.
    """

    left: np.ndarray
    right: np.ndarray
    disparity: float
    labels: np.ndarray | None = None
    region_disparity: dict = field(default_factory=dict)
    ground_truth: np.ndarray | None = None
    camera: CameraParameters | None = None
    noisy_right: np.ndarray | None = None


@dataclass(frozen=True)
class FaceSample:
    """A small face gallery (one photo per person) and a probe.

    Attributes
    ----------
    gallery : list of ndarray (uint8, 100 × 100)
        One photo per person, in the order of `names`.
    names : list of str
        ``"A"`` … ``"E"``.
    probe : ndarray
        The probe image.
    probe_index : int
        Index in `gallery` of the person the probe shows.
    retakes : list of ndarray
        Each gallery photo seen again, in the same order: rotated 2° and shifted
        by (1, −1) px, 10 % brighter, with noise of 4 gray levels. It is the
        same photo, not another photo of the person (the face set has one per
        person).
    """

    gallery: list
    names: list
    probe: np.ndarray
    probe_index: int
    retakes: list


def random_dot_pair(disparity: float = 3.0, size: int = 128, seed: int = 1) -> StereoSample:
    """A random-dot stereo pair of one region (the paper's Table 1 set-up).

    Examples
    --------
    >>> sample = random_dot_pair()
    >>> sample.left.shape, sample.disparity
    ((128, 128), 3.0)
    """
    left, right = random_dot_stereo_pair((size, size), disparity, seed=seed)
    return StereoSample(left, right, float(disparity), region_disparity={1: float(disparity)})


def two_region_pair(
    top_disparity: float = 4.0, size: int = 128, seed: int = 1
) -> StereoSample:
    """Two regions split at the middle row, shift on the top one only (paper's Table 2).

    Examples
    --------
    >>> sample = two_region_pair()
    >>> sample.region_disparity, int(sample.labels[63, 0]), int(sample.labels[64, 0])
    ({1: 4.0, 2: 0.0}, 1, 2)
    """
    split = size // 2
    left, right = random_dot_stereo_pair(
        (size, size), top_disparity, seed=seed, split_row=split, bottom_disparity=0.0
    )
    labels = np.full((size, size), 2, dtype=np.int32)
    labels[:split] = 1
    return StereoSample(left, right, float(top_disparity), labels=labels,
                        region_disparity={1: float(top_disparity), 2: 0.0})


def camera_pair(shift: int = 2, noise_sigma: float = 10.0, seed: int = 0) -> StereoSample:
    """scikit-image's camera at 128 rows, a copy shifted by `shift` px, and a noisy copy.

    The image is downsampled 4× (local mean) to 128 × 128; ``left`` is its first
    128 − shift columns and ``right`` the same window `shift` columns to the
    right, so ``right[:, x] == left[:, x + shift]`` (disparity +shift).
    ``noisy_right`` adds Gaussian noise of `noise_sigma` gray levels (the
    paper's "shifted copy with noise").

    Examples
    --------
    >>> sample = camera_pair()
    >>> sample.left.shape, sample.left.dtype, sample.disparity
    ((128, 126), dtype('uint8'), 2.0)
    """
    from skimage.data import camera
    from skimage.transform import downscale_local_mean

    small = downscale_local_mean(camera().astype(np.float64), 4)
    width = small.shape[1] - shift
    left = np.rint(small[:, :width]).astype(np.uint8)
    right = np.rint(small[:, shift : shift + width]).astype(np.uint8)
    noise = np.random.default_rng(seed).normal(0.0, noise_sigma, right.shape)
    noisy = np.clip(np.rint(right + noise), 0, 255).astype(np.uint8)
    return StereoSample(left, right, float(shift), region_disparity={1: float(shift)},
                        noisy_right=noisy)


def motorcycle_pair() -> StereoSample:
    """The Middlebury 2014 Motorcycle pair shipped with scikit-image (500 × 741 RGB).

    ``ground_truth`` is its disparity map with NaN where unknown, and `camera`
    its calibration (:data:`MIDDLEBURY_MOTORCYCLE`).
    """
    from skimage.data import stereo_motorcycle

    left, right, disparity = stereo_motorcycle()
    truth = np.where(np.isfinite(disparity), disparity, np.nan).astype(np.float32)
    return StereoSample(left, right, float("nan"), ground_truth=truth,
                        camera=MIDDLEBURY_MOTORCYCLE)


_FACE_NAMES = ("A", "B", "C", "D", "E")

#: Upsampling of the 25 × 25 faces of scikit-image's LFW subset to a size the
#: matcher's shift search and the dot densities are made for.
_FACE_UPSAMPLING = 4


def _lfw_faces() -> list[np.ndarray]:
    from skimage.data import lfw_subset
    from skimage.transform import resize

    faces = lfw_subset()[: len(_FACE_NAMES)]  # the first 100 of the subset are faces
    size = (faces.shape[1] * _FACE_UPSAMPLING, faces.shape[2] * _FACE_UPSAMPLING)
    return [np.clip(np.rint(resize(face, size, order=3) * 255), 0, 255).astype(np.uint8)
            for face in faces]


def _retake(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    from skimage.transform import EuclideanTransform, warp

    center = (np.asarray(image.shape[::-1], dtype=np.float64) - 1) / 2
    about_center = (EuclideanTransform(translation=-center)
                    + EuclideanTransform(rotation=np.deg2rad(2.0))
                    + EuclideanTransform(translation=center + (-1.0, 1.0)))
    moved = warp(image.astype(np.float64), about_center.inverse, order=1, mode="edge")
    retaken = 1.1 * moved + rng.normal(0.0, 4.0, image.shape)
    return np.clip(np.rint(retaken), 0, 255).astype(np.uint8)


def face_set(probe_index: int = 2, noise_sigma: float = 10.0, seed: int = 0) -> FaceSample:
    """Five faces of scikit-image's LFW subset, upsampled to 100 × 100, and a probe.

    The faces are the first five of :func:`skimage.data.lfw_subset` (Labeled
    Faces in the Wild), 25 × 25 there, upsampled 4× (bicubic). The probe is
    gallery photo `probe_index` with Gaussian noise of `noise_sigma` gray
    levels, the paper's protocol (§3: the same image, noisier and noisier).

    Examples
    --------
    >>> faces = face_set()
    >>> len(faces.gallery), faces.gallery[0].shape, faces.names[faces.probe_index]
    (5, (100, 100), 'C')
    """
    gallery = _lfw_faces()
    rng = np.random.default_rng(seed)
    base = gallery[probe_index].astype(np.float64)
    probe = np.clip(np.rint(base + rng.normal(0.0, noise_sigma, base.shape)), 0, 255)
    retakes = [_retake(face, rng) for face in gallery]
    return FaceSample(gallery, list(_FACE_NAMES), probe.astype(np.uint8), probe_index, retakes)


def _dots_pair_layers(sample: StereoSample) -> list:
    common = {"contrast_limits": (0, 1), "blending": "additive"}
    truth = {"napari_moire": {"disparity": sample.region_disparity}}
    return [
        (sample.left, {"name": "left", "colormap": "green", "metadata": truth, **common}, "image"),
        (sample.right, {"name": "right", "colormap": "magenta", "metadata": truth, **common},
         "image"),
    ]


def random_dots_layers() -> list:
    """Layers ``left`` (green) and ``right`` (magenta) of :func:`random_dot_pair`."""
    return _dots_pair_layers(random_dot_pair())


def two_regions_layers() -> list:
    """Layers ``left``, ``right`` and the Labels layer ``regions`` of :func:`two_region_pair`."""
    sample = two_region_pair()
    regions = (sample.labels, {"name": "regions", "opacity": 0.25}, "labels")
    return [*_dots_pair_layers(sample), regions]


def camera_layers() -> list:
    """Layers ``camera``, ``camera shifted`` (2 px) and ``camera shifted + noise``."""
    sample = camera_pair()
    gray = {"colormap": "gray", "contrast_limits": (0, 255)}
    meta = {"napari_moire": {"disparity": sample.region_disparity}}
    return [
        (sample.left, {"name": "camera", **gray}, "image"),
        (sample.right, {"name": "camera shifted", "visible": False, "metadata": meta, **gray},
         "image"),
        (sample.noisy_right,
         {"name": "camera shifted + noise", "visible": False, "metadata": meta, **gray}, "image"),
    ]


def motorcycle_layers() -> list:
    """Layers ``motorcycle left`` / ``right`` (RGB) and ``ground-truth disparity`` (px)."""
    sample = motorcycle_pair()
    camera = sample.camera
    meta = {"napari_moire": {"camera": {"focal_px": camera.focal_px,
                                        "baseline": camera.baseline,
                                        "doffs": camera.doffs, "unit": camera.unit}}}
    truth = sample.ground_truth
    limits = (float(np.nanmin(truth)), float(np.nanmax(truth)))
    return [
        (sample.left, {"name": "motorcycle left", "rgb": True, "metadata": meta}, "image"),
        (sample.right, {"name": "motorcycle right", "rgb": True, "visible": False,
                        "metadata": meta}, "image"),
        (truth, {"name": "ground-truth disparity", "colormap": "turbo", "visible": False,
                 "contrast_limits": limits, "metadata": meta}, "image"),
    ]


#: Gap between the faces laid out side by side, px.
_FACE_GAP = 8


#: Columns of the faces sample's grid (five candidates and the probe in two rows).
_FACE_COLUMNS = 3


def faces_layers() -> list:
    """Layers ``face A`` … ``face E`` and ``probe`` in a 3 × 2 grid, the probe last.

    Through napari's File → Open Sample the view is then reset to show them all
    (napari itself frames only the first layer it adds).
    """
    faces = face_set()
    gray = {"colormap": "gray", "contrast_limits": (0, 255)}
    rows, cols = faces.gallery[0].shape[:2]

    def cell(k):
        return ((k // _FACE_COLUMNS) * (rows + _FACE_GAP), (k % _FACE_COLUMNS) * (cols + _FACE_GAP))

    layers = [
        (image, {"name": f"face {name}", "translate": cell(k), **gray}, "image")
        for k, (name, image) in enumerate(zip(faces.names, faces.gallery, strict=True))
    ]
    probe_meta = {"napari_moire": {"probe_of": faces.names[faces.probe_index]}}
    layers.append((faces.probe, {"name": "probe", "metadata": probe_meta,
                                 "translate": cell(len(faces.gallery)), **gray}, "image"))
    return layers


#: Sample key (as in napari.yaml) → layer function.
SAMPLES = {
    "random_dots": random_dots_layers,
    "two_regions": two_regions_layers,
    "camera": camera_layers,
    "motorcycle": motorcycle_layers,
    "faces": faces_layers,
}
