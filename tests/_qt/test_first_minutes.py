"""The first five minutes of a point-and-click user, trap by trap, as the user meets them.

Pickers that start on the layer meant, Cancel that cancels at once, defaults that come
back, one set of defaults with the library, views that show the result, readable
tables and labels, results that do not mislead, and the widget promises a tester broke
(3-D layers, layer transforms, bad metadata and settings, unaffordable searches).
"""

from __future__ import annotations

import importlib
import inspect
import json
import time

import numpy as np
import pytest

from napari_moire import (
    disparity_map,
    find_ring_centers,
    match,
    measure_disparity,
    random_dots,
    superimpose,
)
from napari_moire._napari.match import match_work
from napari_moire._qt.detect import DetectWidget
from napari_moire._qt.match import MatchWidget
from napari_moire._qt.measure import MeasureWidget
from napari_moire._qt.pipeline import PipelineWidget
from napari_moire._qt.superimpose import SuperimposeWidget

MINE = [
    ("convert", "ConvertWidget"),
    ("superimpose", "SuperimposeWidget"),
    ("detect", "DetectWidget"),
    ("measure", "MeasureWidget"),
    ("pipeline", "PipelineWidget"),
    ("match", "MatchWidget"),
    ("explorer", "ExplorerWidget"),
]
ALL = [*MINE, ("stereo", "StereoWidget")]


def widget_class(module, name):
    return getattr(importlib.import_module(f"napari_moire._qt.{module}"), name)


# -- 1. pickers start on the layer a user means ----------------------------------------------
def test_detector_starts_on_the_moire_layer_not_on_left(viewer_with, run_widget,
                                                        notifications):
    viewer = viewer_with("random_dots")
    run_widget(SuperimposeWidget(viewer))
    moire = viewer.layers["Moiré (left, right)"]
    viewer.layers.selection.active = moire
    widget = DetectWidget(viewer)
    assert widget.inputs.moire.value is moire
    run_widget(widget)
    assert widget.output.result.found, widget.status.value
    assert widget.table.rows[0]["disparity"] == pytest.approx(3.0, abs=0.15)


def test_detector_follows_the_newest_moire_until_the_user_picks(viewer_with, run_widget):
    viewer = viewer_with("random_dots")
    widget = DetectWidget(viewer)  # opened before there is any Moiré layer
    run_widget(SuperimposeWidget(viewer))
    first = viewer.layers["Moiré (left, right)"]
    assert widget.inputs.moire.value is first
    viewer.add_image(superimpose(random_dots((64, 64), seed=3), random_dots((64, 64), seed=3),
                                 4.0), name="Moiré (other)",
                     metadata={"napari_moire": {"angle": 4.0, "center": [31.5, 31.5]}})
    assert widget.inputs.moire.value is viewer.layers["Moiré (other)"]
    widget.inputs.moire.value = first  # the user's choice sticks
    viewer.add_image(np.zeros((8, 8)), name="later")
    assert widget.inputs.moire.value is first


def test_measure_takes_the_pair_and_a_selected_pair(viewer_with):
    viewer = viewer_with("camera")
    widget = MeasureWidget(viewer)
    assert widget.inputs.left.value is viewer.layers["camera"]
    assert widget.inputs.right.value is viewer.layers["camera shifted"]
    viewer.layers.selection = {viewer.layers["camera"], viewer.layers["camera shifted + noise"]}
    fresh = MeasureWidget(viewer)
    assert fresh.inputs.left.value is viewer.layers["camera"]
    assert fresh.inputs.right.value is viewer.layers["camera shifted + noise"]
    viewer.open_sample("napari-moire", "random_dots")  # names say which is which
    newest = MeasureWidget(viewer)
    assert newest.inputs.left.value is viewer.layers["left"]
    assert newest.inputs.right.value is viewer.layers["right"]


def test_a_run_keeps_its_inputs_chosen(viewer_with, run_widget):
    viewer = viewer_with("camera")
    from napari_moire._qt.convert import ConvertWidget

    widget = ConvertWidget(viewer)
    source = widget.inputs.image.value
    run_widget(widget)  # adds (and napari selects) "… dots"
    assert widget.inputs.image.value is source
    detect = DetectWidget(viewer)
    run_widget(SuperimposeWidget(viewer))
    moire = detect.inputs.moire.value
    assert moire is viewer.layers["Moiré (camera, camera shifted)"]
    run_widget(detect)  # adds "… accumulator", an image named "Moiré …" too
    assert detect.inputs.moire.value is moire


# -- 2. Cancel takes effect within a second ------------------------------------------------
def _big_pair(viewer, size=2048):
    from scipy import ndimage

    scene = ndimage.gaussian_filter(np.random.default_rng(1).random((size, size + 3)), 1.5)
    viewer.add_image(scene[:, :size], name="left")
    viewer.add_image(scene[:, 3:], name="right")


@pytest.mark.parametrize("module, name", ALL)
def test_cancel_frees_the_widget_within_a_second(module, name, make_napari_viewer, qtbot,
                                                 notifications):
    viewer = make_napari_viewer()
    _big_pair(viewer)
    widget = widget_class(module, name)(viewer)
    worker = widget.run()
    assert worker is not None
    names = [layer.name for layer in viewer.layers]  # (the explorer's centre is an input)
    done = []
    worker.finished.connect(lambda: done.append(1))
    qtbot.wait(50)  # into the work (seconds of it at 2048²)
    start = time.perf_counter()
    widget.cancel_button.native.click()
    qtbot.waitUntil(lambda: widget.run_button.enabled, timeout=1000)
    assert time.perf_counter() - start < 1.0
    assert widget.status.value.startswith("cancelled")
    qtbot.waitUntil(lambda: bool(done), timeout=120000)  # the thread ends at its next step
    qtbot.wait(100)
    assert [layer.name for layer in viewer.layers] == names
    assert not notifications["error"]


def test_match_checks_for_cancel_at_least_every_second_at_2048(make_napari_viewer,
                                                               monkeypatch):
    """Cancel stops Match's worker at its next check (a step boundary, or a core progress
    ping): at 2048², a one-image comparison, no stretch between two checks lasts much
    over half a second (it was 3.4 s: the probe's rotations stacked at the end, and 2 s
    for the best candidate's Moiré)."""
    from napari_moire._napari import match as match_module

    # The compiled loops compile on their first call, once per install (seconds on a
    # fresh one, during which no check can come): the same steps once before the timing.
    first = make_napari_viewer()
    _big_pair(first)
    warm = MatchWidget(first)
    for _message in warm.steps(**warm.arguments()):
        pass
    viewer = make_napari_viewer()
    _big_pair(viewer)
    widget = MatchWidget(viewer)
    assert len(widget.inputs.candidates.value) == 1
    stamps = [time.perf_counter()]
    monkeypatch.setattr(match_module, "check_cancelled",
                        lambda *_: stamps.append(time.perf_counter()))
    for _message in widget.steps(**widget.arguments()):  # the worker checks at each yield
        stamps.append(time.perf_counter())
    stamps.append(time.perf_counter())
    gaps = np.diff(stamps)
    assert len(gaps) > 50  # pings from every stage: dots, maps, rotations, the search
    assert gaps.max() < 1.0, np.round(np.sort(gaps)[-5:], 2)


# -- 3. remembered parameters, and the way back -------------------------------------------
def test_reset_to_defaults_and_the_changed_marker(viewer_with, notifications):
    viewer = viewer_with("random_dots")
    widget = MeasureWidget(viewer)
    assert not widget.reset_button.enabled and widget.changed_parameters() == []
    widget.parameters.angle.value = 2.0
    assert widget.changed_parameters() == ["angle"]
    assert widget.parameters.angle.label.endswith("•") and widget.reset_button.enabled
    again = MeasureWidget(viewer)  # the next session remembers 2°, and shows it
    assert again.parameters.angle.value == 2.0 and again.parameters.angle.label.endswith("•")
    again.reset_button.native.click()
    assert again.parameters.angle.value == inspect.signature(measure_disparity).parameters[
        "angle"].default
    assert not again.parameters.angle.label.endswith("•")
    assert MeasureWidget(viewer).parameters.angle.value == again.parameters.angle.value


@pytest.mark.parametrize("text", ["5", "null", "[1, 2]", "{not json",
                                  '{"angle": "wide", "density": null, "tile": [3]}'])
@pytest.mark.parametrize("module, name", ALL)
def test_bad_remembered_settings_are_ignored_with_a_warning(module, name, text, tmp_path,
                                                            monkeypatch, make_napari_viewer,
                                                            notifications):
    folder = tmp_path / "bad"
    folder.mkdir()
    monkeypatch.setenv("NAPARI_MOIRE_SETTINGS", str(folder))
    (folder / f"{name}.json").write_text(text)
    widget = widget_class(module, name)(make_napari_viewer())
    assert widget.changed_parameters() == []
    assert notifications["warning"] and "ignored" in notifications["warning"][0]


# -- 4. one set of defaults: the core's signatures ----------------------------------------
CORE_OF = {"DetectWidget": find_ring_centers, "MeasureWidget": measure_disparity,
           "PipelineWidget": measure_disparity, "MatchWidget": match,
           "StereoWidget": disparity_map}


@pytest.mark.parametrize("name", list(CORE_OF))
def test_widget_defaults_are_the_core_defaults(name, make_napari_viewer):
    module = {"DetectWidget": "detect", "MeasureWidget": "measure",
              "PipelineWidget": "pipeline", "MatchWidget": "match",
              "StereoWidget": "stereo"}[name]
    widget = widget_class(module, name)(make_napari_viewer())
    core = inspect.signature(CORE_OF[name]).parameters
    arguments = widget.arguments()
    shared = [key for key in arguments if key in core and key not in widget.inputs.asdict()
              and (key != "angle" or core["angle"].default is not None)]
    assert shared
    for key in shared:
        assert arguments[key] == core[key].default, key


def test_pipeline_is_measure_disparity_with_its_defaults(viewer_with):
    from napari_moire._napari.pipeline import run_pipeline

    viewer = viewer_with("random_dots")
    left, right = viewer.layers["left"], viewer.layers["right"]
    result = run_pipeline(left, right).result
    expected = measure_disparity(left.data, right.data)
    assert result.disparity == expected.disparity and result.score == expected.score


@pytest.mark.parametrize("name", ["DetectWidget", "MeasureWidget"])
def test_one_threshold_story_per_estimator(name, make_napari_viewer):
    from napari_moire.hough import ESTIMATORS, IMAGE_ESTIMATORS, THRESHOLDS

    module = {"DetectWidget": "detect", "MeasureWidget": "measure"}[name]
    widget = widget_class(module, name)(make_napari_viewer())
    estimator, threshold = widget.parameters.estimator, widget.parameters.threshold
    core = inspect.signature(CORE_OF[name]).parameters
    assert estimator.value == core["estimator"].default
    assert list(estimator.choices) == list(IMAGE_ESTIMATORS if name == "DetectWidget"
                                           else ESTIMATORS)
    for choice in estimator.choices:
        estimator.value = choice
        arguments = widget.arguments()
        assert arguments["estimator"] == choice and arguments["threshold"] is None
        if choice in THRESHOLDS:  # the core's own default, shown, never restated
            assert threshold.enabled
            assert threshold.native.text() == f"auto ({THRESHOLDS[choice]:g} lines)"
        else:
            assert not threshold.enabled and threshold.native.text() == "not used"
    estimator.value = "paper"
    assert widget.changed_parameters() == ["estimator"]
    threshold.value = 12.0  # a threshold the user set is passed, while it applies
    assert widget.arguments()["threshold"] == 12.0
    if "pairs" in estimator.choices:
        estimator.value = "pairs"
        assert widget.arguments()["threshold"] is None


def test_the_estimator_of_the_measure_widget_runs(viewer_with, run_widget):
    from napari_moire._qt.measure import MeasureWidget

    viewer = viewer_with("random_dots")
    left, right = viewer.layers["left"].data, viewer.layers["right"].data
    widget = MeasureWidget(viewer)
    for estimator, threshold in (("moire", None), ("paper", 0.0)):
        widget.parameters.estimator.value = estimator
        widget.parameters.threshold.value = -1.0 if threshold is None else threshold
        output = run_widget(widget)
        expected = measure_disparity(left, right, estimator=estimator, threshold=threshold)
        assert output.result.estimator == estimator and output.result.found
        assert output.result.disparity == expected.disparity
        assert output.result.score == expected.score


def test_a_changed_core_default_reaches_the_field():
    from napari_moire._qt.fields import core_field, core_value

    def estimator(image, *, threshold: float = 7.5, average=None):
        return image

    field = core_field(estimator, "threshold", label="t", tooltip="", minimum=0.0,
                       maximum=5.0)
    assert field.value == 7.5 and field.max >= 7.5
    auto = core_field(estimator, "average", label="a", tooltip="", minimum=-1, maximum=9,
                      auto_text="auto")
    assert core_value(auto) is None
    auto.value = 3
    assert core_value(auto) == 3


# -- 5. views ---------------------------------------------------------------------------
def _canvas_box(viewer, layer, shape):
    """The canvas pixel box (r0, c0, r1, c1) a 2-D layer covers."""
    camera = viewer.camera
    rows, cols = np.shape(layer.data)[:2]
    corners = np.array([layer.data_to_world(c) for c in
                        ((-0.5, -0.5), (rows - 0.5, cols - 0.5))])[:, -2:]
    canvas = (corners - np.asarray(camera.center[-2:])) * camera.zoom + np.array(shape) / 2
    return canvas.min(axis=0).tolist() + canvas.max(axis=0).tolist()


def test_faces_sample_is_a_grid_shown_whole(make_napari_viewer, qtbot):
    viewer = make_napari_viewer(show=True)
    viewer.open_sample("napari-moire", "faces")
    qtbot.wait(50)
    origins = {tuple(layer.translate) for layer in viewer.layers}
    assert len(origins) == 6 and len({r for r, _ in origins}) == 2  # 3 × 2, none stacked
    image = viewer.screenshot(canvas_only=True)[..., :3].mean(axis=-1)
    shape = image.shape
    for layer in viewer.layers:
        r0, c0, r1, c1 = _canvas_box(viewer, layer, shape)
        assert r0 >= -1 and c0 >= -1 and r1 <= shape[0] + 1 and c1 <= shape[1] + 1, layer.name
    # and the picture shows six faces: bright pixels in every cell
    for layer in viewer.layers:
        r0, c0, r1, c1 = (int(round(v)) for v in _canvas_box(viewer, layer, image.shape))
        assert image[max(r0, 0):r1, max(c0, 0):c1].mean() > 40, layer.name


def test_match_result_is_beside_the_probe_and_in_view(viewer_with, run_widget, qtbot):
    viewer = viewer_with("faces", show=True)
    widget = MatchWidget(viewer)
    run_widget(widget)
    qtbot.wait(50)
    probe = viewer.layers["probe"]
    moire = viewer.layers["Moiré (probe, best candidate)"]
    shape = viewer.screenshot(canvas_only=True).shape[:2]
    a, b = _canvas_box(viewer, probe, shape), _canvas_box(viewer, moire, shape)
    assert b[1] >= a[3]  # starts right of the probe: no overlap
    assert b[3] <= shape[1] + 1 and b[2] <= shape[0] + 1  # on screen


# -- 6. readability ------------------------------------------------------------------------
def test_key_columns_are_visible_without_scrolling(viewer_with, run_widget):
    viewer = viewer_with("two_regions", show=True)
    widget = MeasureWidget(viewer)
    widget.parameters.focal_px.value = 1000.0
    widget.parameters.baseline.value = 100.0
    viewer.window.add_dock_widget(widget, name="Measure disparity / depth")
    run_widget(widget)
    table = widget.table.table.native
    columns = [table.horizontalHeaderItem(k).text() for k in range(table.columnCount())]
    assert columns[:3] == ["region", "disparity", "depth"]
    right_edge = sum(table.columnWidth(k) for k in range(3))
    assert right_edge <= table.viewport().width()


@pytest.mark.parametrize("sample, name, key", [
    ("two_regions", "PipelineWidget", ["region", "disparity"]),
    ("faces", "MatchWidget", ["rank", "gallery", "is_match"]),
    ("random_dots", "DetectWidget", ["rank", "center_row", "center_col", "disparity"]),
])
def test_every_tables_key_columns_are_visible(sample, name, key, viewer_with, run_widget):
    viewer = viewer_with(sample, show=True)
    if name == "DetectWidget":
        run_widget(SuperimposeWidget(viewer))
    widget = widget_class(name.removesuffix("Widget").lower(), name)(viewer)
    viewer.window.add_dock_widget(widget, name=widget.title)
    run_widget(widget)
    table = widget.table.table.native
    columns = [table.horizontalHeaderItem(k).text() for k in range(table.columnCount())]
    assert columns[:len(key)] == key
    assert sum(table.columnWidth(k) for k in range(len(key))) <= table.viewport().width()


@pytest.mark.parametrize("module, name", ALL)
def test_dock_titles_are_not_truncated(module, name, make_napari_viewer):
    from qtpy.QtWidgets import QDockWidget

    viewer = make_napari_viewer(show=True)
    display = {"MeasureWidget": "Measure disparity / depth", "PipelineWidget": "Moiré pipeline",
               "DetectWidget": "Find ring centres", "ConvertWidget": "Convert to dots",
               "SuperimposeWidget": "Superimpose", "MatchWidget": "Match",
               "ExplorerWidget": "Moiré explorer", "StereoWidget": "Disparity map"}[name]
    dock, _widget = viewer.window.add_plugin_dock_widget("napari-moire", display)
    assert isinstance(dock, QDockWidget)
    title = dock.windowTitle()
    assert display in title
    assert dock.fontMetrics().horizontalAdvance(title) + 80 < dock.width()


def test_angle_slider_is_wide_and_camera_button_above_run(make_napari_viewer):
    from napari_moire._qt.stereo import StereoWidget

    viewer = make_napari_viewer()
    assert SuperimposeWidget(viewer).parameters.angle.native.minimumWidth() >= 250
    for widget in (MeasureWidget(viewer), StereoWidget(viewer)):
        order = [w.name for w in widget]
        assert order.index("camera_from_layer") < order.index("buttons"), type(widget)


def test_match_noise_filter_says_what_its_default_means(make_napari_viewer):
    widget = MatchWidget(make_napari_viewer())
    field = widget.parameters.average
    assert "−1" not in field.label and "-1" not in field.label
    assert field.value is None and field.choices[0] is None
    assert field.native.currentText() == "method's default"
    assert widget.arguments()["average"] is None
    threshold = widget.parameters.threshold
    assert threshold.native.text().startswith("auto") and widget.arguments()["threshold"] is None


def test_labels_are_readable_beside_their_markers(viewer_with, run_widget, qtbot):
    viewer = viewer_with("random_dots", show=True)
    widget = PipelineWidget(viewer)
    run_widget(widget)
    viewer.reset_view()
    qtbot.wait(100)
    labels = viewer.layers["left disparity labels"]
    points = viewer.layers["left disparity"]
    image = viewer.screenshot(canvas_only=True)[..., :3].astype(int)
    box = labels.data[0]
    r0, c0 = (np.asarray(labels.data_to_world(box.min(axis=0))) - viewer.camera.center[-2:]) \
        * viewer.camera.zoom + np.array(image.shape[:2]) / 2
    r1, c1 = (np.asarray(labels.data_to_world(box.max(axis=0))) - viewer.camera.center[-2:]) \
        * viewer.camera.zoom + np.array(image.shape[:2]) / 2
    inside = image[int(r0) + 2:int(r1) - 2, int(c0) + 2:int(c1) - 2]
    white = (inside > 200).all(axis=-1).mean()  # the white dots under the box
    cyan = ((inside[..., 0] < 100) & (inside[..., 1] > 150) & (inside[..., 2] > 150)).mean()
    assert white < 0.02 and cyan > 0.03, (white, cyan)
    # the box starts beside the ring marker, not over it
    assert box[:, 1].min() > points.data[0, 1] + points.size[0] / 2 - 1


# -- 7. results that do not mislead -------------------------------------------------------
def test_region_label_sits_in_its_region_with_a_leader_to_its_centre(viewer_with, run_widget):
    viewer = viewer_with("two_regions")
    widget = MeasureWidget(viewer)
    run_widget(widget)
    regions = viewer.layers["regions"].data
    result = widget.output.result
    labels = viewer.layers["left disparity labels"]
    kinds = list(labels.shape_type)
    boxes = [shape for shape, kind in zip(labels.data, kinds, strict=True)
             if kind == "rectangle"]
    lines = [shape for shape, kind in zip(labels.data, kinds, strict=True) if kind == "line"]
    for k, value in enumerate((1, 2)):
        row, col = np.round(boxes[k].mean(axis=0)).astype(int)
        assert labels.features["label"][k].startswith(f"region {value}: ")
        row = min(max(row, 0), regions.shape[0] - 1)
        assert regions[row, min(col, regions.shape[1] - 1)] == value, (value, boxes[k])
    centre = result.regions[1].center
    outside = regions[tuple(np.clip(np.round(centre).astype(int), 0, 127))] != 1
    assert outside  # the fixed point of the top region lies in the bottom one
    assert any(np.allclose(line[1], centre) for line in lines)
    assert all(row["region"] != "whole image" for row in widget.table.rows)
    assert all(row["reason"].startswith("rings: ") for row in widget.table.rows)


def test_match_error_names_the_layer(viewer_with, run_widget, notifications):
    viewer = viewer_with("faces")
    viewer.add_image(np.zeros((100, 100)), name="blank face")
    widget = MatchWidget(viewer)
    widget.inputs.candidates.value = [viewer.layers["face A"], viewer.layers["blank face"]]
    run_widget(widget)
    assert notifications["error"]
    assert "gallery image" not in notifications["error"][0]
    assert "'blank face'" in notifications["error"][0]


def test_match_decision_says_what_it_rested_on(viewer_with, run_widget):
    viewer = viewer_with("faces")
    widget = MatchWidget(viewer)
    run_widget(widget)
    best = widget.table.rows[0]
    assert f"share {best['share']:.2f} ≥ {best['threshold']:.2f} needed" in best["reason"]
    assert "σ above chance" in best["reason"]


# -- 8. messages in the user's terms -------------------------------------------------------
@pytest.mark.parametrize("shape", [(1, 1), (3, 3)])
@pytest.mark.parametrize("module, name", ALL)
def test_a_tiny_or_blank_layer_gets_a_message_in_the_users_terms(module, name, shape,
                                                                  make_napari_viewer,
                                                                  run_widget, notifications):
    viewer = make_napari_viewer()
    image = np.full(shape, 0.5) if shape == (1, 1) else np.random.default_rng(0).random(shape)
    viewer.add_image(image, name="left")
    viewer.add_image(image.copy(), name="right")
    widget = widget_class(module, name)(viewer)
    run_widget(widget)
    said = widget.status.value + " ".join(notifications["error"])
    for leak in ("random_dots", "The parameter", "dimensional", "unexpected", "Traceback"):
        assert leak not in said, said
    if shape == (1, 1) and name not in ("MatchWidget", "StereoWidget"):
        assert "layer 'left' is blank" in said or "layer 'right' is blank" in said, said


def test_one_rule_for_two_valued_dot_files_cli_and_widgets(make_napari_viewer, run_widget,
                                                           tmp_path, capsys):
    import imageio.v3 as iio

    from napari_moire.cli import main

    dots = random_dots((128, 128), seed=2)
    moire = np.where(superimpose(dots, dots, 5.0, (50.0, 80.0)), 0, 255).astype(np.uint8)
    iio.imwrite(tmp_path / "moire.png", moire)  # black dots on white
    assert main(["center", str(tmp_path / "moire.png"), "--angle", "5", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)["centers"][0]
    viewer = make_napari_viewer()
    viewer.add_image(moire, name="Moiré (file)")
    widget = DetectWidget(viewer)
    widget.parameters.angle.value = 5.0
    (row,) = run_widget(widget).result.to_records()
    assert (row["center_row"], row["center_col"]) == (printed["center_row"],
                                                      printed["center_col"])
    assert np.hypot(row["center_row"] - 50.0, row["center_col"] - 80.0) < 0.5


# -- 9. no display: tests/_napari/test_launch.py (no Qt needed) -------------------------


# -- issue 16: promises the widgets must keep ---------------------------------------------
def test_match_opens_with_a_3d_image_in_the_viewer(viewer_with, run_widget, notifications):
    viewer = viewer_with("faces")
    viewer.add_image(np.zeros((4, 100, 100)), name="stack")
    widget = MatchWidget(viewer)
    assert viewer.layers["stack"] not in widget.inputs.candidates.value
    widget.inputs.probe.value = viewer.layers["stack"]  # chosen: refused then
    run_widget(widget)
    assert "2-D image" in notifications["error"][0]


@pytest.mark.parametrize("transform", [
    {"rotate": 30.0}, {"shear": [0.3]}, {"scale": (2.0, 0.5), "translate": (7.0, -3.0)},
    {"affine": [[1.0, 0.2, 5.0], [0.1, 1.0, -4.0], [0.0, 0.0, 1.0]]},
    {"rotate": -20.0, "shear": [0.2], "scale": (1.5, 1.5), "translate": (3.0, 2.0),
     "affine": [[0.9, 0.1, 1.0], [0.0, 1.1, 2.0], [0.0, 0.0, 1.0]]},
])
def test_outputs_carry_the_whole_layer_transform(transform, viewer_with, run_widget):
    viewer = viewer_with()
    dots = random_dots((128, 128), seed=1)
    moire = superimpose(dots, dots, angle=3.0, center=(50.0, 70.0))
    source = viewer.add_image(moire, name="moire", **transform)
    widget = DetectWidget(viewer)
    widget.parameters.angle.value = 3.0
    run_widget(widget)
    points = viewer.layers["moire ring centres"]
    centre = points.data[0]
    np.testing.assert_allclose(points.data_to_world(centre), source.data_to_world(centre),
                               atol=1e-6)
    acc = viewer.layers["moire accumulator"]
    rings = widget.output.result
    cell = np.asarray(rings.accumulator_origin) + 2.0 * rings.accumulator_scale
    np.testing.assert_allclose(acc.data_to_world((2.0, 2.0)), source.data_to_world(cell),
                               atol=1e-6)
    labels = viewer.layers["moire ring centre labels"]
    np.testing.assert_allclose(labels.affine.affine_matrix, source.affine.affine_matrix)


def test_bad_camera_metadata_is_a_notification(viewer_with, notifications):
    viewer = viewer_with("random_dots")
    widget = MeasureWidget(viewer)
    layer = viewer.layers["left"]
    for camera in ({"focal_px": "wide", "baseline": 1.0}, {"focal_px": float("nan")},
                   {"baseline": -5e9}, "f=1000"):
        layer.metadata = {"napari_moire": {"camera": camera}}
        widget.camera_button.native.click()
        assert widget.parameters.focal_px.value == 0.0
    assert len(notifications["warning"]) == 4


def test_moire_metadata_that_is_a_string_is_explained(viewer_with, run_widget, notifications):
    viewer = viewer_with()
    dots = random_dots((128, 128), seed=1)
    viewer.add_image(superimpose(dots, dots, 5.0), name="Moiré (mine)",
                     metadata={"napari_moire": "angle 5"})
    widget = DetectWidget(viewer)
    run_widget(widget)
    assert not notifications["error"]
    assert any("not a mapping" in m for m in notifications["info"])
    assert len(viewer.layers["Moiré (mine) ring centres"].data) == 1


def test_multiscale_labels_are_read_at_full_size(viewer_with, run_widget, notifications):
    viewer = viewer_with("two_regions")
    full = viewer.layers["regions"].data
    viewer.layers.remove("regions")
    viewer.add_labels([full, full[::2, ::2]], name="regions", multiscale=True)
    widget = MeasureWidget(viewer)
    run_widget(widget)
    assert not notifications["error"], notifications["error"]
    rows = {row["region"]: row for row in widget.table.rows}
    assert rows[1]["disparity"] == pytest.approx(4.0, abs=0.1)


def test_superimpose_slider_notices_in_place_edits(viewer_with, run_widget):
    viewer = viewer_with("random_dots")
    widget = SuperimposeWidget(viewer)
    run_widget(widget)
    widget.parameters.angle.value = 4.0
    right = viewer.layers["right"]
    right.data[:, :64] = False  # edited in place: same array object
    widget.parameters.angle.value = 4.5
    np.testing.assert_array_equal(viewer.layers["Moiré (left, right)"].data,
                                  superimpose(viewer.layers["left"].data, right.data, 4.5))
    right.data = np.zeros_like(right.data)  # replaced: re-rendered at once
    np.testing.assert_array_equal(viewer.layers["Moiré (left, right)"].data,
                                  viewer.layers["left"].data)


def test_match_refuses_what_the_machine_cannot_run_with_the_estimate(viewer_with, run_widget,
                                                                     notifications,
                                                                     monkeypatch):
    from napari_moire._qt import match as match_module

    monkeypatch.setattr(match_module, "_memory_limit", lambda: 1e6)  # almost no memory to spare
    viewer = viewer_with("faces")
    widget = MatchWidget(viewer)
    widget.parameters.max_shift.value = 20
    widget.parameters.max_rotation.value = 10.0
    assert widget.run() is None  # refused before any work starts
    message = notifications["error"][0]
    assert "GB" in message and "lower max shift" in message
    memory, _seconds = match_work((100, 100), 5, max_shift=20, max_rotation=10.0)
    assert memory > 1e6 and f"{memory / 1e9:.1f} GB" in message
    widget.parameters.max_shift.value = 2
    widget.parameters.max_rotation.value = 2.0
    run_widget(widget)
    assert widget.table.rows


def test_settings_json_written_is_readable_again(viewer_with, tmp_path, monkeypatch):
    monkeypatch.setenv("NAPARI_MOIRE_SETTINGS", str(tmp_path / "s"))
    viewer = viewer_with()
    widget = MatchWidget(viewer)
    widget.parameters.max_shift.value = 3
    saved = json.loads((tmp_path / "s" / "MatchWidget.json").read_text())
    assert saved["max_shift"] == 3 and "average" not in saved  # None: the core decides


# -- beyond: the Moiré explorer -------------------------------------------------------------
def test_explorer_rings_follow_the_dragged_centre_and_d_stays(viewer_with, run_widget, qtbot):
    from napari_moire._qt.explorer import ExplorerWidget
    from napari_moire.geometry import fixed_point_from_disparity

    viewer = viewer_with("random_dots")
    widget = ExplorerWidget(viewer)

    def shown():  # the detection runs off the GUI thread
        qtbot.waitUntil(lambda: not widget.detecting, timeout=30000)

    run_widget(widget)
    shown()
    centre = viewer.layers["rotation centre"]
    assert widget.inputs.center_points.value is centre and centre.mode == "select"
    moire = viewer.layers["Moiré (left, right)"]
    found = viewer.layers["Moiré (left, right) ring centres"]
    for point in ([40.0, 50.0], [80.0, 90.0], [63.5, 63.5]):
        centre.data = [point]  # what dragging it does
        assert moire.metadata["napari_moire"]["center"] == point
        shown()
        expected = fixed_point_from_disparity((0.0, 3.0), moire.metadata["napari_moire"]["angle"],
                                              point)
        np.testing.assert_allclose(found.data[0], expected, atol=1.0)
        label = viewer.layers["Moiré (left, right) ring centre labels"].features["label"][0]
        assert label.startswith("d = ") and label.endswith(" px")
        assert float(label[4:-3]) == pytest.approx(3.0, abs=0.05), label  # d stays
    widget.parameters.angle.value = 3.0  # the angle too
    shown()
    np.testing.assert_allclose(found.data[0], fixed_point_from_disparity(
        (0.0, 3.0), 3.0, [63.5, 63.5]), atol=1.0)


def test_explorer_finds_the_centre_again_when_detection_is_ticked(viewer_with, run_widget,
                                                                 qtbot):
    from napari_moire._qt.explorer import ExplorerWidget
    from napari_moire.geometry import fixed_point_from_disparity

    viewer = viewer_with("random_dots")
    widget = ExplorerWidget(viewer)
    run_widget(widget)
    qtbot.waitUntil(lambda: not widget.detecting, timeout=30000)
    widget.detect.value = False
    widget.parameters.angle.value = 3.0  # no detection: the centre stays where it was
    qtbot.waitUntil(lambda: not widget.detecting, timeout=30000)
    found = viewer.layers["Moiré (left, right) ring centres"]
    expected = fixed_point_from_disparity((0.0, 3.0), 3.0, [63.5, 63.5])
    assert np.hypot(*(found.data[0] - expected)) > 5.0
    widget.live.value = False  # the Moiré on screen stays; ticking detect still finds it
    widget.detect.value = True  # the centre of the Moiré on screen, at once
    qtbot.waitUntil(lambda: not widget.detecting, timeout=30000)
    np.testing.assert_allclose(found.data[0], expected, atol=1.0)


def test_explorer_slider_does_not_wait_and_a_stale_centre_never_shows(viewer_with, run_widget,
                                                                      qtbot, monkeypatch):
    """A detection held back: the slider moves on at once, and when the old detection
    ends, its centre (of an older Moiré) is not shown; the newest one is."""
    import threading

    from napari_moire._qt import explorer
    from napari_moire.geometry import fixed_point_from_disparity

    viewer = viewer_with("random_dots")
    widget = explorer.ExplorerWidget(viewer)
    run_widget(widget)
    qtbot.waitUntil(lambda: not widget.detecting, timeout=30000)
    found = viewer.layers["Moiré (left, right) ring centres"]
    shown = []
    found.events.data.connect(lambda *_: shown.append(np.array(found.data, copy=True)))

    release, calls = threading.Event(), []
    real = explorer.find_ring_centers

    def held(data, *args, **kwargs):
        calls.append(kwargs["angle"])
        if len(calls) == 1:
            assert release.wait(30)  # the first request waits until the newer ones are made
        return real(data, *args, **kwargs)

    monkeypatch.setattr(explorer, "find_ring_centers", held)
    widget.parameters.angle.value = 4.0  # its detection is held
    qtbot.waitUntil(lambda: len(calls) == 1, timeout=5000)
    for angle in (5.0, 7.0, 6.0):  # the slider is not held: the Moiré follows at once
        widget.parameters.angle.value = angle
        assert viewer.layers["Moiré (left, right)"].metadata["napari_moire"]["angle"] == angle
    assert widget.detecting
    release.set()
    qtbot.waitUntil(lambda: not widget.detecting, timeout=30000)
    assert calls == [4.0, 6.0]  # the waiting requests were replaced by the newest
    center = [63.5, 63.5]
    stale = fixed_point_from_disparity((0.0, 3.0), 4.0, center)
    newest = fixed_point_from_disparity((0.0, 3.0), 6.0, center)
    assert shown, "the newest request's centre is shown"
    assert np.hypot(*(newest - stale)) > 10.0  # the test can tell them apart
    for data in shown:  # (napari also reports the data it is about to replace)
        assert np.hypot(*(data[0] - stale)) > 5.0, "a stale centre was shown"
    np.testing.assert_allclose(shown[-1][0], newest, atol=1.0)


def test_closing_the_explorer_quits_its_ring_search_and_starts_no_other(viewer_with,
                                                                        run_widget, qtbot,
                                                                        monkeypatch):
    """Closed while a detection runs and another waits: the running one returns nothing
    (it ends in its thread), the waiting one never starts, nothing is shown or raised."""
    import threading

    from napari_moire._qt import explorer

    viewer = viewer_with("random_dots")
    widget = explorer.ExplorerWidget(viewer)
    run_widget(widget)
    qtbot.waitUntil(lambda: not widget.detecting, timeout=30000)
    names = [layer.name for layer in viewer.layers]
    release, calls = threading.Event(), []
    real = explorer.find_ring_centers

    def held(data, *args, **kwargs):
        calls.append(kwargs["angle"])
        assert release.wait(30)
        return real(data, *args, **kwargs)

    monkeypatch.setattr(explorer, "find_ring_centers", held)
    widget.parameters.angle.value = 4.0
    qtbot.waitUntil(lambda: len(calls) == 1, timeout=5000)
    widget.parameters.angle.value = 6.0  # waits for the running one
    worker = widget._detector
    returned, finished = [], []
    worker.returned.connect(returned.append)
    worker.finished.connect(lambda: finished.append(1))
    widget.native.deleteLater()
    qtbot.waitUntil(lambda: widget._closed, timeout=5000)
    assert not widget.detecting
    release.set()
    qtbot.waitUntil(lambda: bool(finished), timeout=30000)
    qtbot.wait(200)  # a waiting request would start now
    assert calls == [4.0] and not returned
    assert [layer.name for layer in viewer.layers] == names


# -- one serializer per result type: the widgets' tables are the results' records ----------
def test_the_tables_are_the_results_records(viewer_with, run_widget):
    from napari_moire._qt.stereo import StereoWidget
    from napari_moire.samples import CameraParameters

    viewer = viewer_with("two_regions")
    measure = MeasureWidget(viewer)
    for name, value in (("focal_px", 1000.0), ("baseline", 100.0), ("doffs", 2.0)):
        measure.parameters[name].value = value
    result = run_widget(measure).result
    camera = CameraParameters(1000.0, 100.0, 2.0, "mm")
    assert measure.table.rows == result.to_records(camera)
    run_widget(SuperimposeWidget(viewer))
    detect = DetectWidget(viewer)
    detect.parameters.max_centers.value = 2
    rings = run_widget(detect).result
    info = viewer.layers["Moiré (left, right)"].metadata["napari_moire"]
    assert detect.table.rows == rings.to_records(info["angle"], info["center"])
    assert {round(row["disparity"]) for row in detect.table.rows} == {0, 4}
    stereo = StereoWidget(viewer)
    stereo.parameters.max_disparity.value = 16
    dense = run_widget(stereo).result[0]
    assert stereo.table.rows == dense.to_records()

    faces = viewer_with("faces")
    match = MatchWidget(faces)
    ranking = run_widget(match).result
    names = [layer.name for layer in match.inputs.candidates.value]
    assert _same_records(match.table.rows, ranking.to_records(names=names))


def _same_records(a: list, b: list) -> bool:
    """Equal rows, a NaN equal to a NaN (a share that was not computed)."""
    def key(value):
        return "nan" if isinstance(value, float) and np.isnan(value) else value

    return [{k: key(v) for k, v in row.items()} for row in a] == \
        [{k: key(v) for k, v in row.items()} for row in b]
