"""The pipeline widget end to end, cancel and errors, the screenshot, `napari-moire gui`."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from napari_moire._napari.launch import launch_gui
from napari_moire._qt.pipeline import PipelineWidget

SCREENSHOT = Path(__file__).resolve().parents[2] / "docs" / "images" / "pipeline_two_regions.png"


def test_two_regions_from_sample_to_disparities(viewer_with, run_widget, freeze):
    viewer = viewer_with("two_regions")
    intact = freeze(viewer)
    widget = PipelineWidget(viewer)
    assert widget.inputs.left.value is viewer.layers["left"]
    assert widget.inputs.right.value is viewer.layers["right"]
    assert widget.inputs.regions.value is viewer.layers["regions"]
    run_widget(widget)

    rows = {row["region"]: row for row in widget.table.rows}
    assert rows[1]["disparity"] == pytest.approx(4.0, abs=0.1)
    assert rows[2]["disparity"] == pytest.approx(0.0, abs=0.1)
    kinds = {layer.name: type(layer).__name__ for layer in viewer.layers}
    assert kinds["Moiré (left, right)"] == "Image"
    assert kinds["left disparity"] == "Points"
    assert kinds["left disparity labels"] == "Shapes"
    assert not any("ring centres" in name for name in kinds)  # one detection: measure's
    result = widget.output.result
    np.testing.assert_allclose(viewer.layers["left disparity"].data,
                               [result.regions[1].center, result.regions[2].center])
    assert set(rows) == {1, 2}  # a two-region scene has no single d
    assert "left dots" not in viewer.layers  # dot layers are used as they are
    intact()


def test_gray_pair_gets_dot_layers(viewer_with, run_widget):
    viewer = viewer_with("camera")
    widget = PipelineWidget(viewer)
    assert widget.inputs.right.value is viewer.layers["camera shifted"]
    run_widget(widget)
    assert viewer.layers["camera dots"].data.dtype == bool
    assert viewer.layers["camera dots"].visible is False
    assert widget.table.rows[0]["disparity"] == pytest.approx(2.0, abs=0.15)


def test_cancel_adds_nothing(viewer_with, qtbot):
    viewer = viewer_with("motorcycle")
    names = [layer.name for layer in viewer.layers]
    widget = PipelineWidget(viewer)
    widget.run_button.native.click()
    assert widget.cancel_button.enabled
    widget.cancel_button.native.click()
    qtbot.waitUntil(lambda: widget.worker is None, timeout=60000)
    assert [layer.name for layer in viewer.layers] == names
    assert widget.status.value.startswith("cancelled")
    assert widget.run_button.enabled and not widget.cancel_button.enabled


def test_mismatched_pair_is_an_error_message(viewer_with, run_widget, notifications):
    viewer = viewer_with("faces")
    viewer.open_sample("napari-moire", "random_dots")
    widget = PipelineWidget(viewer)
    widget.inputs.left.value = viewer.layers["left"]
    widget.inputs.right.value = viewer.layers["probe"]
    run_widget(widget)
    assert "same shape" in notifications["error"][0]
    assert widget.status.value.startswith("error:")


def _camera(viewer):
    scene = getattr(viewer, "scene", None)  # napari >= 0.9; before, viewer.camera
    return scene.camera if scene is not None else viewer.camera


def _canvas_pixel(viewer, world, shape):
    """Where a 2-D world point (row, col) is drawn in a canvas screenshot of `shape`."""
    center = np.asarray(_camera(viewer).center[-2:])
    zoom = _camera(viewer).zoom
    return (np.asarray(world) - center) * zoom + np.asarray(shape[:2]) / 2


def test_screenshot_shows_the_detected_centres(viewer_with, run_widget, qtbot):
    viewer = viewer_with("two_regions", show=True)
    viewer.window._qt_window.resize(1400, 800)
    widget = PipelineWidget(viewer)
    viewer.window.add_dock_widget(widget, name="Moiré pipeline")
    run_widget(widget)
    viewer.reset_view()
    qtbot.wait(200)

    SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
    full = viewer.screenshot(path=str(SCREENSHOT), canvas_only=False)
    assert SCREENSHOT.stat().st_size > 10_000 and full.shape[1] >= 1000

    points = viewer.layers["left disparity"]
    assert len(points.data) == 2
    canvas = viewer.screenshot(canvas_only=True)
    cyan = (canvas[..., 0] < 80) & (canvas[..., 1] > 180) & (canvas[..., 2] > 180)
    rows, cols = np.nonzero(cyan)
    for point in points.data:
        r, c = _canvas_pixel(viewer, points.data_to_world(point), canvas.shape)
        near = np.hypot(rows - r, cols - c) < 0.6 * points.size[0] * _camera(viewer).zoom
        assert near.sum() > 20, f"no centre marker drawn at canvas ({r:.0f}, {c:.0f})"
    points.visible = False
    viewer.layers["left disparity labels"].visible = False
    qtbot.wait(100)
    hidden = viewer.screenshot(canvas_only=True)
    assert ((hidden[..., 0] < 80) & (hidden[..., 1] > 180) & (hidden[..., 2] > 180)).sum() \
        < 0.1 * cyan.sum()


@pytest.fixture
def gui_viewers(monkeypatch, make_napari_viewer):
    """`napari.Viewer` made by napari's own fixture (which cleans up after the test),
    and `napari.run` a no-op, so launch_gui runs as it would, headless."""
    import napari

    monkeypatch.setattr(napari, "Viewer", lambda **kwargs: make_napari_viewer(**kwargs))
    monkeypatch.setattr(napari, "run", lambda *args, **kwargs: None)
    return napari


def test_napari_moire_gui_docks_the_pipeline(gui_viewers, qtbot):
    viewer = launch_gui("two_regions")
    assert [layer.name for layer in viewer.layers] == ["left", "right", "regions"]
    docks = dict(viewer.window.dock_widgets)
    (widget,) = [w for name, w in docks.items() if "pipeline" in name.lower()]
    # napari hands plugins a proxy of the viewer: the widget must work through it
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        widget.run_blocking()
    rows = {row["region"]: row for row in widget.table.rows}
    assert rows[1]["disparity"] == pytest.approx(4.0, abs=0.1)


def test_unknown_gui_sample_is_refused():
    with pytest.raises(ValueError, match="unknown sample"):
        launch_gui("nope", run=False)


def test_cli_gui_subcommand(gui_viewers, monkeypatch):
    from napari_moire import cli

    opened = []
    monkeypatch.setattr(gui_viewers, "run", lambda *args, **kwargs: opened.extend(
        gui_viewers.current_viewer().layers))
    assert cli.main(["gui", "--sample", "random_dots"]) == 0
    assert [layer.name for layer in opened] == ["left", "right"]
