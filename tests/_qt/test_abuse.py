"""Issue 6, the GUI under abuse: no layers, the input deleted mid-run, Cancel, double Run.

Whatever the user does, napari keeps working, errors arrive as notifications (never
as tracebacks: pytest-qt fails a test on any exception raised in a Qt callback), and
a cancelled run adds nothing.
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from scipy import ndimage

WIDGETS = [
    ("convert", "ConvertWidget"),
    ("superimpose", "SuperimposeWidget"),
    ("detect", "DetectWidget"),
    ("measure", "MeasureWidget"),
    ("pipeline", "PipelineWidget"),
    ("stereo", "StereoWidget"),
    ("match", "MatchWidget"),
]


def widget_class(module: str, name: str):
    return getattr(importlib.import_module(f"napari_moire._qt.{module}"), name)


def textured(shape, seed):
    """A smooth random gray image: big enough that converting it takes a while."""
    return ndimage.gaussian_filter(np.random.default_rng(seed).random(shape), 1.5)


def add_pair(viewer, size=512):
    """Gray left/right layers (d = 3 px): every widget can take them as input."""
    scene = textured((size, size + 3), 1)
    left = viewer.add_image(scene[:, :size], name="left")
    right = viewer.add_image(scene[:, 3 : size + 3], name="right")
    return left, right


def widget_on_pair(viewer, module, name):
    cls = widget_class(module, name)
    left, right = add_pair(viewer)
    widget = cls(viewer)
    for picker in widget.inputs:  # every image picker on the gray pair
        if picker.value is not None and picker.value not in (left, right):
            picker.value = left
    return widget, [left, right]


def unexpected(notifications) -> list:
    return [m for m in notifications["error"] if "unexpected" in m]


@pytest.mark.parametrize("module, name", WIDGETS)
def test_no_layers_run_is_a_message_and_later_layers_appear(
        module, name, make_napari_viewer, qtbot, notifications):
    viewer = make_napari_viewer()
    widget = widget_class(module, name)(viewer)
    widget.run_button.native.click()
    qtbot.waitUntil(lambda: widget.worker is None, timeout=10000)
    assert len(viewer.layers) == 0
    assert notifications["error"], "Run with no layers must say why nothing happens"
    assert "layer" in notifications["error"][0]
    assert not unexpected(notifications), notifications["error"]
    assert widget.status.value.startswith("error:")
    assert widget.run_button.enabled
    # The pickers follow the layer list: an image added now is offered at once.
    layer = viewer.add_image(textured((64, 64), 2), name="late")
    assert any(picker.value is layer for picker in widget.inputs)


@pytest.mark.parametrize("module, name", WIDGETS)
def test_input_layer_deleted_while_running(module, name, make_napari_viewer, qtbot,
                                           notifications):
    viewer = make_napari_viewer()
    widget, inputs = widget_on_pair(viewer, module, name)
    widget.run_button.native.click()
    for layer in inputs:  # before the worker's result reaches the GUI thread
        viewer.layers.remove(layer)
    qtbot.waitUntil(lambda: widget.worker is None, timeout=120000)
    assert not unexpected(notifications), notifications["error"]
    assert widget.run_button.enabled and not widget.cancel_button.enabled
    assert all(picker.value not in inputs for picker in widget.inputs)
    # napari keeps working: layers can be added, and the widget runs again.
    add_pair(viewer, size=128)
    widget.run_button.native.click()
    qtbot.waitUntil(lambda: widget.worker is None, timeout=120000)
    assert not unexpected(notifications), notifications["error"]


@pytest.mark.parametrize("module, name", WIDGETS)
def test_cancel_half_way_adds_nothing(module, name, make_napari_viewer, qtbot, notifications):
    viewer = make_napari_viewer()
    widget, _ = widget_on_pair(viewer, module, name)
    names = [layer.name for layer in viewer.layers]
    widget.run_button.native.click()
    widget.cancel_button.native.click()
    qtbot.waitUntil(lambda: widget.worker is None, timeout=120000)
    assert [layer.name for layer in viewer.layers] == names
    assert widget.status.value.startswith("cancelled"), widget.status.value
    assert not notifications["error"]
    assert widget.run_button.enabled and not widget.cancel_button.enabled


@pytest.mark.parametrize("module, name", WIDGETS[:2])
def test_a_second_run_while_running_is_refused(module, name, make_napari_viewer, qtbot,
                                               notifications):
    viewer = make_napari_viewer()
    widget, _ = widget_on_pair(viewer, module, name)
    first = widget.run()
    assert widget.run() is None  # the button is disabled; a script calling run() is told
    assert any("already running" in m for m in notifications["warning"])
    qtbot.waitUntil(lambda: widget.worker is None, timeout=120000)
    assert first is not None and not notifications["error"]


def test_a_user_layer_named_like_an_output_is_never_overwritten(make_napari_viewer, qtbot):
    from napari_moire._qt.convert import ConvertWidget

    viewer = make_napari_viewer()
    image = viewer.add_image(textured((96, 96), 3), name="scan")
    mine = viewer.add_image(np.ones((5, 5)), name="scan dots")  # the user's own layer
    widget = ConvertWidget(viewer)
    widget.inputs.image.value = image
    widget.run_button.native.click()
    qtbot.waitUntil(lambda: widget.worker is None, timeout=30000)
    np.testing.assert_array_equal(mine.data, np.ones((5, 5)))
    made = [layer for layer in viewer.layers if layer.name.startswith("scan dots ")]
    assert len(made) == 1 and made[0].data.dtype == bool and made[0].data.shape == (96, 96)


def test_closing_the_viewer_while_running(make_napari_viewer, qtbot):
    from napari_moire._qt.pipeline import PipelineWidget

    viewer = make_napari_viewer()
    add_pair(viewer)
    widget = PipelineWidget(viewer)
    viewer.window.add_dock_widget(widget)
    widget.run_button.native.click()
    viewer.close()
    qtbot.waitUntil(lambda: widget.worker is None, timeout=120000)
