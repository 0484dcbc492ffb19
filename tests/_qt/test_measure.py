"""The Measure disparity / depth widget: regions, depth, table, canvas points, CSV."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from napari_moire import depth_from_disparity, measure_disparity
from napari_moire._qt.measure import MeasureWidget


def test_two_regions_measured_one_by_one(viewer_with, run_widget, freeze):
    viewer = viewer_with("two_regions")
    viewer.layers["left"].translate = (3.0, 4.0)
    intact = freeze(viewer)
    widget = MeasureWidget(viewer)
    assert widget.inputs.regions.value is viewer.layers["regions"]
    run_widget(widget)

    left, right = viewer.layers["left"].data, viewer.layers["right"].data
    expected = measure_disparity(left, right, 5.0, viewer.layers["regions"].data)
    rows = {row["region"]: row for row in widget.table.rows}
    assert set(rows) == {1, 2}  # no single disparity for the whole
    assert rows[1]["disparity"] == pytest.approx(expected.regions[1].disparity)
    assert rows[1]["disparity"] == pytest.approx(4.0, abs=0.1)
    assert rows[2]["disparity"] == pytest.approx(0.0, abs=0.1)
    assert not any(key.startswith("depth") for key in rows[1])

    points = viewer.layers["left disparity"]
    np.testing.assert_allclose(points.data, [expected.regions[1].center,
                                             expected.regions[2].center])
    np.testing.assert_allclose(points.translate, (3.0, 4.0))
    labels = viewer.layers["left disparity labels"]
    assert labels.features["label"][0].startswith("region 1: d = +")
    assert rows[1]["reason"].startswith("rings: ")
    intact()


def test_depth_needs_both_camera_fields(viewer_with, run_widget):
    viewer = viewer_with("random_dots")
    widget = MeasureWidget(viewer)
    widget.parameters.focal_px.value = 1000.0
    run_widget(widget)
    assert not any(key.startswith("depth") for key in widget.table.rows[0])

    widget.parameters.baseline.value = 100.0
    widget.parameters.doffs.value = 2.0
    run_widget(widget)
    row = widget.table.rows[0]
    assert row["disparity"] == pytest.approx(3.0, abs=0.1)
    assert row["depth"] == pytest.approx(
        depth_from_disparity(row["disparity"], 1000.0, 100.0, 2.0))
    assert ", Z = " in viewer.layers["left disparity labels"].features["label"][0]


def test_camera_from_the_motorcycle_metadata(viewer_with):
    viewer = viewer_with("motorcycle")
    widget = MeasureWidget(viewer)
    widget.inputs.left.value = viewer.layers["motorcycle left"]
    widget.camera_button.native.click()
    assert widget.parameters.focal_px.value == pytest.approx(994.978)
    assert widget.parameters.baseline.value == pytest.approx(193.001)
    assert widget.parameters.doffs.value == pytest.approx(31.086)


def test_defaults_have_no_camera(viewer_with):
    widget = MeasureWidget(viewer_with("motorcycle"))
    assert widget.parameters.focal_px.value == 0.0
    assert widget.parameters.baseline.value == 0.0


def test_export_csv_button(viewer_with, run_widget, tmp_path, monkeypatch):
    viewer = viewer_with("two_regions")
    widget = MeasureWidget(viewer)
    run_widget(widget)
    target = tmp_path / "disparity.csv"
    from qtpy.QtWidgets import QFileDialog

    monkeypatch.setattr(QFileDialog, "getSaveFileName",
                        staticmethod(lambda *args, **kwargs: (str(target), "CSV files")))
    widget.table.export_button.native.click()
    with target.open() as handle:
        records = list(csv.DictReader(handle))
    assert [r["region"] for r in records] == ["1", "2"]
    assert float(records[1]["disparity"]) == widget.table.rows[1]["disparity"]


def test_unrelated_images_find_no_rings(viewer_with, run_widget, notifications):
    viewer = viewer_with()
    rng = np.random.default_rng(3)
    viewer.add_image(rng.random((96, 96)) < 0.05, name="left")
    viewer.add_image(rng.random((96, 96)) < 0.05, name="right")
    widget = MeasureWidget(viewer)
    run_widget(widget)
    row = widget.table.rows[0]
    assert row["found"] is False and np.isnan(row["disparity"]) and row["reason"]
    assert len(viewer.layers["left disparity"].data) == 0
    assert widget.status.value == row["reason"] and widget.status.value.startswith("no rings")
    assert not notifications["error"]


def test_mismatched_labels_are_refused(viewer_with, run_widget, notifications):
    viewer = viewer_with("random_dots")
    viewer.add_labels(np.ones((10, 10), dtype=np.int32), name="small regions")
    widget = MeasureWidget(viewer)
    widget.inputs.regions.value = viewer.layers["small regions"]
    run_widget(widget)
    assert "Labels layer" in notifications["error"][0]
    assert "left disparity" not in viewer.layers


def test_rerun_updates_points_and_labels_in_place(viewer_with, run_widget):
    viewer = viewer_with("two_regions")
    widget = MeasureWidget(viewer)
    run_widget(widget)
    points = viewer.layers["left disparity"]
    assert len(points.data) == 2
    widget.inputs.regions.value = None  # the whole of a two-region scene: no single answer
    run_widget(widget)
    assert viewer.layers["left disparity"] is points
    assert len(points.data) == 0 and len(viewer.layers["left disparity labels"].data) == 0
    (row,) = widget.table.rows
    assert row["region"] == "whole image" and row["found"] is False and row["reason"]
    viewer.layers["right"].data = np.roll(viewer.layers["left"].data, -3, axis=1)
    run_widget(widget)  # one disparity everywhere: one point, one label
    assert viewer.layers["left disparity"] is points
    assert list(points.features["region"]) == ["whole image"]
    labels = viewer.layers["left disparity labels"]
    assert list(labels.features["label"]) == [points.features["label"][0]]
    assert labels.features["label"][0].startswith("whole image: d = +3.00")
