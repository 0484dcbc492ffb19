"""The Match widget: a probe against candidate layers, ranked with yes/no."""

from __future__ import annotations

import numpy as np
import pytest

from napari_moire import identify, match
from napari_moire._qt.match import MatchWidget

FACES = ["face A", "face B", "face C", "face D", "face E"]


def test_probe_is_identified_among_the_faces(viewer_with, run_widget, freeze):
    viewer = viewer_with("faces")
    intact = freeze(viewer)
    widget = MatchWidget(viewer)
    assert widget.inputs.probe.value is viewer.layers["probe"]
    assert [layer.name for layer in widget.inputs.candidates.value] == FACES
    run_widget(widget)

    probe = viewer.layers["probe"].data
    expected = identify(probe, [viewer.layers[name].data for name in FACES])
    rows = widget.table.rows
    assert [row["rank"] for row in rows] == [1, 2, 3, 4, 5]
    assert [row["gallery"] for row in rows] == [FACES[k] for k in expected.order]
    assert rows[0]["gallery"] == "face C" and rows[0]["is_match"] is True
    assert [row["is_match"] for row in rows[1:]] == [False] * 4
    np.testing.assert_allclose([row["score"] for row in rows], expected.scores[expected.order])

    moire = viewer.layers["Moiré (probe, best candidate)"]
    np.testing.assert_array_equal(moire.data, match(probe, viewer.layers["face C"].data).moire)
    # beside the probe, not over it
    probe_layer = viewer.layers["probe"]
    assert moire.translate[0] == probe_layer.translate[0]
    assert moire.translate[1] >= probe_layer.translate[1] + probe.shape[1]
    assert rows[0]["reason"].startswith("share ") and " ≥ " in rows[0]["reason"]
    assert all(" ≥ " not in row["reason"] for row in rows[1:])
    assert widget.status.value.startswith("best: face C, a match")
    intact()


def test_one_candidate_that_does_not_match(viewer_with, run_widget, notifications):
    viewer = viewer_with("faces")
    widget = MatchWidget(viewer)
    widget.inputs.candidates.value = [viewer.layers["face A"]]
    run_widget(widget)
    (row,) = widget.table.rows
    assert row["gallery"] == "face A" and row["is_match"] is False
    assert notifications["info"] and "no candidate matches" in notifications["info"][0]
    assert not notifications["error"]


def test_paper_method_uses_its_threshold(viewer_with, run_widget):
    viewer = viewer_with("faces")
    widget = MatchWidget(viewer)
    widget.parameters.method.value = "paper"
    assert widget.parameters.threshold.enabled and not widget.parameters.tolerance.enabled
    widget.parameters.threshold.value = 5.0
    widget.parameters.average.value = 3
    run_widget(widget)
    probe = viewer.layers["probe"].data
    expected = identify(probe, [viewer.layers[name].data for name in FACES], method="paper",
                        threshold=5.0, average=3)
    scores = {row["gallery"]: row["score"] for row in widget.table.rows}
    assert scores["face C"] == pytest.approx(expected.scores[2])
    assert all(row["threshold"] == 5.0 for row in widget.table.rows)
    best = viewer.layers[widget.table.rows[0]["gallery"]].data
    np.testing.assert_array_equal(  # the Moiré is match()'s, made without a second search
        viewer.layers["Moiré (probe, best candidate)"].data,
        match(probe, best, method="paper", threshold=5.0, average=3).moire)


def test_no_candidates_is_refused(viewer_with, run_widget, notifications):
    viewer = viewer_with("faces")
    widget = MatchWidget(viewer)
    widget.inputs.candidates.value = []
    run_widget(widget)
    assert "choose one or more candidate" in notifications["error"][0]
    assert widget.table.rows == []


def test_the_probe_as_its_own_candidate_matches_perfectly(viewer_with, run_widget):
    viewer = viewer_with("faces")
    widget = MatchWidget(viewer)
    widget.inputs.candidates.value = [viewer.layers["face A"], viewer.layers["probe"]]
    run_widget(widget)
    best, other = widget.table.rows
    assert best["gallery"] == "probe" and best["is_match"] is True
    assert other["gallery"] == "face A" and best["score"] > other["score"]


def test_candidates_of_another_size_are_an_error(viewer_with, run_widget, notifications):
    viewer = viewer_with("faces")
    viewer.open_sample("napari-moire", "random_dots")
    widget = MatchWidget(viewer)
    widget.inputs.candidates.value = [viewer.layers["left"]]
    run_widget(widget)
    assert notifications["error"] and "size" in notifications["error"][0]
