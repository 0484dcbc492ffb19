"""The Convert to dots widget, driven as a user would."""

from __future__ import annotations

import numpy as np
import pytest

from napari_moire import random_dots, to_dots
from napari_moire._qt.convert import ConvertWidget


def test_highpass_makes_a_new_dot_layer_placed_like_its_source(viewer_with, run_widget, freeze):
    viewer = viewer_with("camera")
    camera = viewer.layers["camera"]
    camera.scale = (2.0, 0.5)
    camera.translate = (10.0, -5.0)
    intact = freeze(viewer)
    widget = ConvertWidget(viewer)
    widget.inputs.image.value = camera
    widget.parameters.density.value = 0.1
    widget.parameters.average.value = 3

    run_widget(widget)

    dots = viewer.layers["camera dots"]
    assert dots.data.dtype == bool
    np.testing.assert_array_equal(dots.data, to_dots(camera.data, density=0.1, average=3))
    assert abs(dots.data.mean() - 0.1) < 1e-3
    np.testing.assert_allclose(dots.scale, (2.0, 0.5))
    np.testing.assert_allclose(dots.translate, (10.0, -5.0))
    assert "10.00 %" in widget.status.value
    intact()


def test_rerun_updates_its_own_layer_and_never_the_input(viewer_with, run_widget, freeze):
    viewer = viewer_with("camera")
    intact = freeze(viewer)
    widget = ConvertWidget(viewer)
    widget.inputs.image.value = viewer.layers["camera"]
    run_widget(widget)
    first = viewer.layers["camera dots"]
    widget.parameters.density.value = 0.02
    run_widget(widget)
    assert viewer.layers["camera dots"] is first
    assert len(viewer.layers) == 4
    assert abs(first.data.mean() - 0.02) < 1e-3
    # converting the output again makes yet another layer
    widget.inputs.image.value = first
    run_widget(widget)
    assert "camera dots dots" in viewer.layers
    intact()


@pytest.fixture
def bit_plane_7(viewer_with):
    """The Convert widget on the camera sample, set to bit plane 7."""
    viewer = viewer_with("camera")
    widget = ConvertWidget(viewer)
    widget.inputs.image.value = viewer.layers["camera"]
    widget.parameters.method.value = "bitslice"
    widget.parameters.bit_plane.value = 7
    return viewer, widget


def test_bit_slicing_and_random_methods(bit_plane_7, run_widget):
    viewer, widget = bit_plane_7
    run_widget(widget)
    np.testing.assert_array_equal(viewer.layers["camera dots"].data,
                                  to_dots(viewer.layers["camera"].data, "bitslice", bits=7))
    widget.parameters.method.value = "random"
    widget.parameters.seed.value = 42
    assert widget.parameters.bit_plane.enabled is False
    run_widget(widget)
    np.testing.assert_array_equal(viewer.layers["camera dots"].data,
                                  random_dots((128, 126), 0.05, seed=42))


def test_live_density_follows_the_settings(bit_plane_7, qtbot):
    viewer, widget = bit_plane_7
    expected = 100 * to_dots(viewer.layers["camera"].data, "bitslice", bits=7).mean()
    qtbot.waitUntil(lambda: f"{expected:.2f} %" in widget.density_label.value, timeout=10000)


def test_rgb_layers_are_converted_to_gray(viewer_with, run_widget):
    viewer = viewer_with("motorcycle")
    widget = ConvertWidget(viewer)
    widget.inputs.image.value = viewer.layers["motorcycle left"]
    run_widget(widget)
    dots = viewer.layers["motorcycle left dots"]
    assert dots.data.shape == (500, 741) and dots.data.dtype == bool
    assert dots.rgb is False


def test_a_stack_is_refused_with_a_notification(viewer_with, run_widget, notifications):
    viewer = viewer_with()
    viewer.add_image(np.random.default_rng(0).random((3, 32, 32)), name="stack")
    widget = ConvertWidget(viewer)
    run_widget(widget)
    assert len(viewer.layers) == 1
    assert notifications["error"] and "2-D image" in notifications["error"][0]
    assert widget.status.value.startswith("error:")


def test_parameters_are_remembered(viewer_with):
    viewer = viewer_with("camera")
    widget = ConvertWidget(viewer)
    widget.parameters.density.value = 0.07
    widget.parameters.method.value = "bitslice"
    again = ConvertWidget(viewer)
    assert again.parameters.density.value == 0.07
    assert again.parameters.method.value == "bitslice"
