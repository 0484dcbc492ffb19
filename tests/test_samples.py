"""Sample data: the truths the samples claim, their layers, and that each one opens in napari."""

from __future__ import annotations

import doctest
import tomllib
from pathlib import Path

import numpy as np
import pytest
from skimage import transform

from napari_moire import samples

ROOT = Path(__file__).resolve().parents[1]


def test_docstring_examples():
    result = doctest.testmod(samples, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


def test_random_dot_pair_is_shifted_by_its_disparity():
    sample = samples.random_dot_pair(disparity=3.0)
    assert sample.left.dtype == bool and sample.left.shape == (128, 128)
    np.testing.assert_array_equal(sample.right[:, :-3], sample.left[:, 3:])


def test_two_region_pair_shifts_only_the_top():
    sample = samples.two_region_pair(top_disparity=4.0)
    top, bottom = slice(0, 64), slice(64, 128)
    np.testing.assert_array_equal(sample.right[top, :-4], sample.left[top, 4:])
    np.testing.assert_array_equal(sample.right[bottom], sample.left[bottom])
    assert set(np.unique(sample.labels[top])) == {1}
    assert set(np.unique(sample.labels[bottom])) == {2}
    assert sample.region_disparity == {1: 4.0, 2: 0.0}


def test_camera_pair_is_a_two_pixel_shift_plus_noise():
    sample = samples.camera_pair()
    assert sample.left.dtype == np.uint8 and sample.left.shape == (128, 126)
    np.testing.assert_array_equal(sample.right[:, :-2], sample.left[:, 2:])
    noise = sample.noisy_right.astype(float) - sample.right
    assert 7 < noise.std() < 11


def test_motorcycle_pair_has_ground_truth_and_camera():
    sample = samples.motorcycle_pair()
    assert sample.left.shape == (500, 741, 3) and sample.right.shape == (500, 741, 3)
    assert sample.ground_truth.shape == (500, 741)
    assert np.isnan(sample.ground_truth).any() and not np.isinf(sample.ground_truth).any()
    assert sample.camera == samples.MIDDLEBURY_MOTORCYCLE
    assert sample.camera.focal_px == 994.978 and sample.camera.doffs == 31.086


def test_face_set_is_five_upsampled_lfw_faces_and_a_noisy_probe():
    from skimage.data import lfw_subset

    faces = samples.face_set()
    assert faces.names == ["A", "B", "C", "D", "E"]
    assert all(img.shape == (100, 100) and img.dtype == np.uint8 for img in faces.gallery)
    small = transform.resize(faces.gallery[1].astype(float) / 255, (25, 25), anti_aliasing=True)
    assert np.abs(small - lfw_subset()[1]).mean() < 0.02  # the LFW face, 4x larger
    truth = faces.gallery[faces.probe_index].astype(float)
    assert 9 < (faces.probe - truth).std() < 11
    others = [k for k in range(5) if k != faces.probe_index]
    assert all(np.abs(faces.gallery[k].astype(float) - truth).mean() > 10 for k in others)
    for face, retake in zip(faces.gallery, faces.retakes, strict=True):
        assert retake.shape == face.shape and 1.05 < retake.mean() / face.mean() < 1.15
        assert not np.array_equal(retake, face)


def test_no_images_are_bundled():
    """The samples are made at run time; no face database is redistributed."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert config["packages"] == [p for p in config["packages"] if "sample_data" not in p]
    assert config["package-data"] == {"napari_moire": ["napari.yaml"],
                                      "napari_moire._qt": ["forms.toml"]}
    assert [p.name for p in (ROOT / "sample_data").iterdir()] == ["README.md"]


@pytest.mark.parametrize("key", list(samples.SAMPLES))
def test_layer_tuples_are_named_with_contrast(key):
    layers = samples.SAMPLES[key]()
    names = [meta["name"] for _, meta, _ in layers]
    assert len(set(names)) == len(names)
    for data, meta, kind in layers:
        assert kind in ("image", "labels")
        if kind == "image" and not meta.get("rgb"):
            assert "colormap" in meta and "contrast_limits" in meta
            low, high = meta["contrast_limits"]
            assert low < high and np.nanmin(data) <= high


EXPECTED_LAYERS = {
    "random_dots": ["left", "right"],
    "two_regions": ["left", "right", "regions"],
    "camera": ["camera", "camera shifted", "camera shifted + noise"],
    "motorcycle": ["motorcycle left", "motorcycle right", "ground-truth disparity"],
    "faces": ["face A", "face B", "face C", "face D", "face E", "probe"],
}


@pytest.mark.parametrize("key", list(EXPECTED_LAYERS))
def test_each_sample_opens_in_napari(make_napari_viewer, key):
    viewer = make_napari_viewer()
    viewer.open_sample("napari-moire", key)
    assert [layer.name for layer in viewer.layers] == EXPECTED_LAYERS[key]
    kinds = {type(layer).__name__ for layer in viewer.layers}
    assert kinds <= {"Image", "Labels"}
    if key == "motorcycle":
        assert viewer.layers["motorcycle left"].rgb
        assert viewer.layers["ground-truth disparity"].colormap.name == "turbo"
    if key == "faces":  # laid out in a 3 × 2 grid, none stacked, the view showing all
        origins = [tuple(layer.translate) for layer in viewer.layers]
        assert len(set(origins)) == len(origins)
        assert len({r for r, _ in origins}) == 2 and len({c for _, c in origins}) == 3
        extent = viewer.layers.extent.world[:, -2:]
        np.testing.assert_allclose(viewer.camera.center[-2:], extent.mean(axis=0), atol=1.0)
