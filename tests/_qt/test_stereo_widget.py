"""The Disparity map widget: per-pixel map over the left image, confidence, depth, 3-D view."""

from __future__ import annotations

import numpy as np
import pytest

from napari_moire import depth_from_disparity, disparity_map
from napari_moire._compiled import warm_up
from napari_moire._napari.stereo import disparity_map_layers
from napari_moire._qt.stereo import StereoWidget
from napari_moire.stereo import STATUS, count_steps, textured_stereo_pair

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


def test_map_confidence_depth_and_a_separate_3d_view(pair_viewer, run_widget, freeze):
    viewer = pair_viewer
    intact = freeze(viewer)
    widget = StereoWidget(viewer)
    assert widget.inputs.left.value is viewer.layers["left"]
    assert widget.inputs.right.value is viewer.layers["right"]
    assert not widget.view_button.enabled
    set_parameters(widget, max_disparity=31, **CAMERA)
    output = run_widget(widget)

    expected = disparity_map(viewer.layers["left"].data, viewer.layers["right"].data, 31)
    image = viewer.layers["left disparity"]
    np.testing.assert_array_equal(image.data, expected.disparity)
    assert np.isnan(image.data[~expected.valid]).all()
    np.testing.assert_allclose(image.scale, (2.0, 1.5))
    np.testing.assert_allclose(image.translate, (10.0, -4.0))
    assert image.colormap.name == "turbo"
    np.testing.assert_array_equal(viewer.layers["left confidence"].data, expected.confidence)
    depth = viewer.layers["left depth (mm)"]
    np.testing.assert_allclose(depth.data, depth_from_disparity(expected.disparity, **CAMERA),
                               rtol=1e-6)
    np.testing.assert_allclose(depth.translate, (10.0, -4.0))
    # The 2-D view keeps its two dimensions: no 3-D layer is added to it.
    assert viewer.dims.ndim == 2
    assert all(layer.ndim == 2 for layer in viewer.layers)

    reasons = {row["status"]: row["pixels"] for row in widget.table.rows}
    assert reasons == expected.reasons()
    assert output.message.startswith(f"{expected.valid.mean():.0%} of the pixels valid")

    assert widget.view_button.enabled
    view = widget.open_3d_view(show=False)
    try:
        surface = view.layers[0]
        assert view.dims.ndisplay == 3 and surface.ndim == 3
        vertices = surface.data[0]
        assert 4000 < np.median(vertices[:, 0]) < 6000  # Z in mm: 1000·100 / (14.4 + 5.6)
    finally:
        view.close()
    assert viewer.dims.ndim == 2
    intact()


def test_progress_is_one_step_per_block_and_window_row(pair_viewer, qtbot):
    widget = StereoWidget(pair_viewer)
    set_parameters(widget, max_disparity=31)
    arguments = widget.arguments()
    assert widget.step_count(arguments) == 1 + count_steps((96, 192), 31)
    messages = []
    worker = widget.run()
    worker.yielded.connect(messages.append)
    qtbot.waitUntil(lambda: widget.worker is None, timeout=30000)
    total = count_steps((96, 192), 31)
    assert messages[-1] == f"disparity map: step {total}/{total}"
    assert widget.progress.value == widget.progress.max == 1 + total


def test_cancel_stops_the_worker_within_a_second(make_napari_viewer, qtbot):
    """A 1500² map takes tens of seconds; after Cancel the worker thread itself ends
    within a second (the core stops between its steps), not only the widget."""
    import time

    viewer = make_napari_viewer()
    left, right = textured_stereo_pair((1500, 1500), DISPARITY, seed=1)
    # Warm: the compiled loops compiled (once per install; test_first_run.py: cold).
    warm_up("disparity_map")
    viewer.add_image(left, name="left")
    viewer.add_image(right, name="right")
    widget = StereoWidget(viewer)  # the default search range
    steps, finished = [], []
    worker = widget.run()
    worker.yielded.connect(steps.append)
    worker.finished.connect(lambda: finished.append(time.perf_counter()))
    total = widget.progress.max
    qtbot.waitUntil(lambda: len(steps) >= 3, timeout=60000)
    assert len(steps) < total - 3  # still seconds of work ahead
    start = time.perf_counter()
    widget.cancel_button.native.click()
    qtbot.waitUntil(lambda: bool(finished), timeout=30000)
    assert finished[0] - start < 1.0, f"the worker ran on {finished[0] - start:.2f} s"
    assert len(steps) < total
    qtbot.wait(100)
    assert "left disparity" not in viewer.layers
    assert widget.status.value.startswith("cancelled")


def test_without_camera_no_depth_layer_and_a_second_run_updates(pair_viewer, run_widget):
    widget = StereoWidget(pair_viewer)
    set_parameters(widget, max_disparity=31)
    run_widget(widget)
    names = [layer.name for layer in pair_viewer.layers]
    assert "left disparity" in names and "left confidence" in names
    assert not any("depth" in name for name in names)
    assert not widget.view_button.enabled
    widget.parameters.refine.value = "lk"
    run_widget(widget)
    assert len(pair_viewer.layers) == len(names)
    assert pair_viewer.layers["left disparity"].metadata["napari_moire"]["refine"] == "lk"


def test_mismatched_images_give_an_error_not_layers(pair_viewer, run_widget, notifications):
    pair_viewer.add_image(np.zeros((50, 50)), name="small")
    widget = StereoWidget(pair_viewer)
    widget.inputs.right.value = pair_viewer.layers["small"]
    before = len(pair_viewer.layers)
    run_widget(widget)
    assert notifications["error"] and "same shape" in notifications["error"][0]
    assert len(pair_viewer.layers) == before
    assert widget.status.value.startswith("error:")


def test_no_valid_pixel_is_a_notice(make_napari_viewer, run_widget, notifications):
    viewer = make_napari_viewer()
    image = textured_stereo_pair((64, 128), 0.0, seed=0)[0]
    viewer.add_image(image, name="left")
    viewer.add_image(image.copy(), name="right")
    widget = StereoWidget(viewer)
    set_parameters(widget, max_disparity=20)  # the truth, 0, is at the end of the range
    output = run_widget(widget)
    assert not output.result[0].valid.any()
    assert output.notice == f"no valid pixel: mostly {STATUS[5]}"
    assert any("no valid pixel" in message for message in notifications["info"])


def test_motorcycle_sample_with_its_camera(viewer_with, freeze):
    viewer = viewer_with("motorcycle")
    intact = freeze(viewer)
    widget = StereoWidget(viewer)
    assert widget.inputs.left.value is viewer.layers["motorcycle left"]
    widget.camera_button.native.click()
    assert widget.parameters.focal_px.value == pytest.approx(994.978)
    assert widget.parameters.doffs.value == pytest.approx(31.086)
    set_parameters(widget, max_disparity=63, refine="lk")
    output = widget.run_blocking()
    result, depth, _ = output.result
    truth = viewer.layers["ground-truth disparity"].data
    both = result.valid & np.isfinite(truth)
    assert both.sum() > 0.8 * np.isfinite(truth).sum()
    assert np.median(np.abs(result.disparity - truth)[both]) < 0.25  # SGBM alone: 0.22
    assert 1500 < np.nanmedian(viewer.layers["motorcycle left depth (mm)"].data) < 6000
    assert viewer.dims.ndim == 2
    intact()


def test_plain_function_returns_layer_data_tuples(pair_viewer):
    output = disparity_map_layers(pair_viewer.layers["left"], pair_viewer.layers["right"],
                                  max_disparity=31, **CAMERA)
    kinds = [(meta["name"], kind) for _, meta, kind in output.layers]
    assert kinds == [("left disparity", "image"), ("left confidence", "image"),
                     ("left depth (mm)", "image")]
    assert all(meta["metadata"]["napari_moire"]["output"] for _, meta, _ in output.layers)
