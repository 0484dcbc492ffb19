"""The Disparity map widget: map over the left image, tile points, depth, 3-D points, errors."""

from __future__ import annotations

import numpy as np
import pytest

from napari_moire import depth_from_disparity, disparity_map
from napari_moire._widgets._stereo import StereoWidget, disparity_map_layers
from napari_moire.stereo import textured_stereo_pair

DISPARITY = 14.4
CAMERA = dict(focal_px=1000.0, baseline=100.0, doffs=5.6)


@pytest.fixture
def pair_viewer(make_napari_viewer):
    """A viewer with a small synthetic pair, the left layer offset and anisotropic."""
    viewer = make_napari_viewer()
    left, right = textured_stereo_pair((96, 192), DISPARITY, seed=7)
    viewer.add_image(left, name="left", scale=(2.0, 1.5), translate=(10.0, -4.0))
    viewer.add_image(right, name="right", scale=(2.0, 1.5), translate=(10.0, -4.0))
    return viewer


def set_parameters(widget, **values):
    for name, value in values.items():
        widget.parameters[name].value = value


def test_map_tiles_depth_and_3d_points(pair_viewer, run_widget, freeze):
    viewer = pair_viewer
    intact = freeze(viewer)
    widget = StereoWidget(viewer)
    assert widget.inputs.left.value is viewer.layers["left"]
    assert widget.inputs.right.value is viewer.layers["right"]
    set_parameters(widget, tile=48, max_disparity=30, **CAMERA)
    output = run_widget(widget)

    expected = disparity_map(viewer.layers["left"].data, viewer.layers["right"].data, tile=48,
                             max_disparity=30)
    valid = expected.tile_valid
    assert valid.sum() >= 4
    assert np.all(np.abs(expected.tile_disparity[valid] - DISPARITY) < 0.2)

    image = viewer.layers["left disparity"]
    np.testing.assert_allclose(image.data, expected.disparity.astype(np.float32))
    assert np.isnan(image.data[~expected.valid]).all()
    np.testing.assert_allclose(image.scale, (2.0, 1.5))
    np.testing.assert_allclose(image.translate, (10.0, -4.0))
    assert image.colormap.name == "turbo"

    tiles = viewer.layers["left tiles"]
    np.testing.assert_allclose(tiles.data, expected.tile_centers)
    np.testing.assert_allclose(tiles.translate, (10.0, -4.0))
    features = tiles.features
    np.testing.assert_allclose(features["disparity"], expected.tile_disparity)
    np.testing.assert_allclose(features["confidence"], expected.tile_confidence)
    depth = depth_from_disparity(expected.tile_disparity, **CAMERA)
    np.testing.assert_allclose(features["depth"], depth)
    assert list(features["valid"]) == list(valid)
    assert tiles.text.values[np.flatnonzero(valid)[0]] == f"{expected.tile_disparity[valid][0]:.1f}"

    world = viewer.layers["left 3-D (mm)"]
    assert world.ndim == 3 and len(world.data) == valid.sum()
    np.testing.assert_allclose(world.data[:, 0], depth[valid])  # Z in mm
    row, col = expected.tile_centers[valid][0]
    centre = (np.array([96, 192]) - 1) / 2
    z = depth[valid][0]
    np.testing.assert_allclose(world.data[0, 1:], (np.array([row, col]) - centre) * z / 1000.0)
    # Isotropic scale: the cloud keeps its metric shape.
    assert world.scale[0] == pytest.approx(world.scale[2])

    assert len(widget.table.rows) == len(expected.tile_disparity)
    assert "depth (mm)" in widget.table.rows[0]
    assert output.message.startswith(f"{valid.sum()}/8 tiles valid")
    intact()


def test_without_camera_no_depth_and_no_3d_layer(pair_viewer, run_widget):
    widget = StereoWidget(pair_viewer)
    set_parameters(widget, tile=48, max_disparity=30)
    run_widget(widget)
    names = [layer.name for layer in pair_viewer.layers]
    assert "left disparity" in names and "left tiles" in names
    assert not any("3-D" in name for name in names)
    assert "depth" not in pair_viewer.layers["left tiles"].features
    # A second run updates the plugin's layers instead of adding new ones.
    widget.parameters.min_confidence.value = 10.0
    run_widget(widget)
    assert len(pair_viewer.layers) == len(names)


def test_mismatched_images_give_an_error_not_layers(pair_viewer, run_widget, notifications):
    pair_viewer.add_image(np.zeros((50, 50)), name="small")
    widget = StereoWidget(pair_viewer)
    widget.inputs.right.value = pair_viewer.layers["small"]
    before = len(pair_viewer.layers)
    run_widget(widget)
    assert notifications["error"] and "same shape" in notifications["error"][0]
    assert len(pair_viewer.layers) == before
    assert widget.status.value.startswith("error:")


def test_no_valid_tile_is_a_notice(make_napari_viewer, run_widget, notifications):
    viewer = make_napari_viewer()
    rng = np.random.default_rng(0)
    viewer.add_image(rng.random((64, 128)), name="left")
    viewer.add_image(rng.random((64, 128)), name="right")
    widget = StereoWidget(viewer)
    set_parameters(widget, tile=32, max_disparity=20)
    output = run_widget(widget)
    assert not output.result.tile_valid.any()
    assert output.notice.startswith("no valid tile")
    assert any("no valid tile" in message for message in notifications["info"])


def test_motorcycle_sample_with_its_camera(viewer_with, freeze):
    viewer = viewer_with("motorcycle")
    intact = freeze(viewer)
    widget = StereoWidget(viewer)
    assert widget.inputs.left.value is viewer.layers["motorcycle left"]
    assert widget.inputs.right.value is viewer.layers["motorcycle right"]
    widget.camera_button.native.click()
    assert widget.parameters.focal_px.value == pytest.approx(994.978)
    assert widget.parameters.doffs.value == pytest.approx(31.086)
    set_parameters(widget, tile=96, max_disparity=72)
    output = widget.run_blocking()
    result = output.result
    assert result.tile_valid.mean() >= 0.6
    truth = viewer.layers["ground-truth disparity"].data
    errors = []
    for k in np.flatnonzero(result.tile_valid):
        r0, c0, r1, c1 = result.tile_bounds[k]
        known = truth[r0:r1, c0:c1][np.isfinite(truth[r0:r1, c0:c1])]
        if known.size > 0.5 * (r1 - r0) * (c1 - c0):
            errors.append(abs(result.tile_disparity[k] - np.median(known)))
    assert len(errors) >= 10 and np.median(errors) < 1.0
    depth = viewer.layers["motorcycle left 3-D (mm)"].features["depth"]
    assert 1500 < np.median(depth) < 6000  # the scene is 2-5 m away
    intact()


def test_plain_function_returns_layer_data_tuples(pair_viewer):
    output = disparity_map_layers(pair_viewer.layers["left"], pair_viewer.layers["right"],
                                  tile=48, max_disparity=30, **CAMERA)
    kinds = [(meta["name"], kind) for _, meta, kind in output.layers]
    assert kinds == [("left disparity", "image"), ("left tiles", "points"),
                     ("left 3-D (mm)", "points")]
    assert all(meta["metadata"]["napari_moire"]["output"] for _, meta, _ in output.layers)
