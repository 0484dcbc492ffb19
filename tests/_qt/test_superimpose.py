"""The Superimpose widget: output, centre from a Points layer, live re-rendering."""

from __future__ import annotations

import numpy as np

from napari_moire import superimpose
from napari_moire._qt.superimpose import SuperimposeWidget

NAME = "Moiré (left, right)"


def _widget(viewer):
    widget = SuperimposeWidget(viewer)
    assert widget.inputs.a.value is viewer.layers["left"]
    assert widget.inputs.b.value is viewer.layers["right"]
    return widget


def test_output_is_the_core_superimposition(viewer_with, run_widget, freeze):
    viewer = viewer_with("random_dots")
    intact = freeze(viewer)
    widget = _widget(viewer)
    widget.parameters.angle.value = 4.0
    widget.parameters.shift_col.value = 1.5
    run_widget(widget)
    left, right = viewer.layers["left"].data, viewer.layers["right"].data
    moire = viewer.layers[NAME]
    np.testing.assert_array_equal(moire.data, superimpose(left, right, 4.0, shift=(0, 1.5)))
    info = moire.metadata["napari_moire"]
    assert info["angle"] == 4.0 and info["center"] == [63.5, 63.5]
    intact()


def test_centre_from_a_points_layer_goes_through_world_coordinates(viewer_with, run_widget):
    viewer = viewer_with("random_dots")
    for name in ("left", "right"):
        viewer.layers[name].scale = (2.0, 2.0)
        viewer.layers[name].translate = (10.0, 0.0)
    # world (90, 140) is pixel (40, 70) of the images
    viewer.add_points([[45.0, 70.0]], scale=(2.0, 2.0), name="centre")
    widget = _widget(viewer)
    widget.inputs.center_points.value = viewer.layers["centre"]
    run_widget(widget)
    moire = viewer.layers[NAME]
    assert moire.metadata["napari_moire"]["center"] == [40.0, 70.0]
    expected = superimpose(viewer.layers["left"].data, viewer.layers["right"].data, 5.0,
                           center=(40.0, 70.0))
    np.testing.assert_array_equal(moire.data, expected)
    np.testing.assert_allclose(moire.scale, (2.0, 2.0))
    np.testing.assert_allclose(moire.translate, (10.0, 0.0))


def test_empty_points_layer_is_an_error_not_a_crash(viewer_with, run_widget, notifications):
    viewer = viewer_with("random_dots")
    viewer.add_points(name="centre")
    widget = _widget(viewer)
    widget.inputs.center_points.value = viewer.layers["centre"]
    run_widget(widget)
    assert NAME not in viewer.layers
    assert "has no points" in notifications["error"][0]


def test_angle_slider_rerenders_the_same_layer_live(viewer_with, run_widget):
    viewer = viewer_with("random_dots")
    widget = _widget(viewer)
    run_widget(widget)
    layer = viewer.layers[NAME]
    left, right = viewer.layers["left"].data, viewer.layers["right"].data
    for angle in (4.0, 3.2, -2.5):
        widget.parameters.angle.value = angle  # what dragging the slider does
        assert widget.worker is None  # no thread: rendered synchronously
        assert viewer.layers[NAME] is layer
        np.testing.assert_array_equal(layer.data, superimpose(left, right, angle))
        assert layer.metadata["napari_moire"]["angle"] == angle
        assert widget.last_render_ms < 100
    count = len(viewer.layers)
    widget.live.value = False
    widget.parameters.angle.value = 6.0
    np.testing.assert_array_equal(layer.data, superimpose(left, right, -2.5))
    assert len(viewer.layers) == count


def test_angle_zero_while_live_says_why(viewer_with, run_widget):
    viewer = viewer_with("random_dots")
    widget = _widget(viewer)
    run_widget(widget)
    before = viewer.layers[NAME].data.copy()
    widget.parameters.angle.value = 0.0
    assert widget.status.value.startswith("not re-rendered")
    np.testing.assert_array_equal(viewer.layers[NAME].data, before)


def test_gray_inputs_are_converted(viewer_with, run_widget):
    viewer = viewer_with("camera")
    widget = SuperimposeWidget(viewer)
    widget.inputs.a.value = viewer.layers["camera"]
    widget.inputs.b.value = viewer.layers["camera shifted"]
    run_widget(widget)
    moire = viewer.layers["Moiré (camera, camera shifted)"]
    assert moire.data.dtype == bool and moire.data.shape == (128, 126)


def test_the_plugins_share_of_a_slider_step_is_under_10_ms_at_512(make_napari_viewer):
    """Of a slider step, what the plugin itself runs besides the core call and napari's
    ``layer.data =`` (its handlers, the dot-cache check, the output record) stays under
    10 ms on a 512² pair (benchmarks/bench_widgets.py measures ≈ 3 ms here)."""
    import time

    from napari_moire.synthetic import random_dot_stereo_pair

    viewer = make_napari_viewer()
    left, right = random_dot_stereo_pair((512, 512), 3.0, seed=1)
    viewer.add_image(left, name="left")
    viewer.add_image(right, name="right")
    widget = _widget(viewer)
    widget.run_blocking()
    shares = []
    for angle in np.linspace(2.0, 8.0, 25):
        start = time.perf_counter()
        widget.parameters.angle.value = round(float(angle), 1)
        step = 1000 * (time.perf_counter() - start)
        timing = widget.last_timing
        shares.append(step - timing["core"] - timing["layer update"])
    assert np.median(shares) < 10.0, shares
