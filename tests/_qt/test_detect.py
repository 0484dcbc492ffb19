"""The Find ring centres widget: Points and accumulator where the core says, registered."""

from __future__ import annotations

import numpy as np

from napari_moire import find_ring_centers, random_dots, superimpose
from napari_moire._qt.detect import DetectWidget
from napari_moire._qt.superimpose import SuperimposeWidget


def test_centres_and_accumulator_overlay_an_offset_anisotropic_image(viewer_with, run_widget,
                                                                     freeze):
    viewer = viewer_with()
    dots = random_dots((128, 128), seed=1)
    moire = superimpose(dots, dots, angle=3.0, center=(50.0, 70.0))
    viewer.add_image(moire, name="moire", scale=(2.0, 3.0), translate=(5.0, 7.0))
    intact = freeze(viewer)
    widget = DetectWidget(viewer)
    widget.parameters.angle.value = 3.0
    run_widget(widget)

    expected = find_ring_centers(moire, angle=3.0)
    points = viewer.layers["moire ring centres"]
    np.testing.assert_allclose(points.data, expected.centers)
    np.testing.assert_allclose(points.data, [[50.0, 70.0]], atol=1.0)
    np.testing.assert_allclose(points.scale, (2.0, 3.0))
    np.testing.assert_allclose(points.translate, (5.0, 7.0))
    np.testing.assert_allclose(points.features["score"], expected.scores)
    np.testing.assert_array_equal(points.features["support"], expected.support)
    labels = viewer.layers["moire ring centre labels"]
    assert list(labels.features["label"]) == [f"{expected.scores[0]:.0f} lines"]
    box = labels.data[0]  # beside the marker, not over it
    assert box[:, 1].min() > expected.centers[0, 1]
    assert box[:, 0].min() < expected.centers[0, 0] < box[:, 0].max()
    np.testing.assert_allclose(labels.translate, (5.0, 7.0))

    acc = viewer.layers["moire accumulator"]
    np.testing.assert_array_equal(acc.data, expected.accumulator)
    origin = np.asarray(expected.accumulator_origin)
    np.testing.assert_allclose(acc.translate, (5.0, 7.0) + origin * (2.0, 3.0))
    np.testing.assert_allclose(acc.scale, (2.0, 3.0))
    # the accumulator's peak lands on the (unrefined) peak centre of the core, in world space
    coarse = find_ring_centers(moire, angle=3.0, refine=False).centers[0]
    peak = np.unravel_index(np.argmax(acc.data), acc.data.shape)
    np.testing.assert_allclose(acc.data_to_world(peak), points.data_to_world(coarse))

    assert widget.table.rows[0]["center_row"] == expected.centers[0, 0]
    intact()


def test_two_regions_give_two_centres_and_their_disparities(viewer_with, run_widget):
    viewer = viewer_with("two_regions")
    superimposer = SuperimposeWidget(viewer)
    run_widget(superimposer)
    widget = DetectWidget(viewer)
    widget.inputs.moire.value = viewer.layers["Moiré (left, right)"]
    widget.parameters.max_centers.value = 2
    widget.parameters.angle.value = 5.0
    run_widget(widget)
    points = viewer.layers["Moiré (left, right) ring centres"]
    assert len(points.data) == 2
    disparities = sorted(row["disparity"] for row in widget.table.rows)
    np.testing.assert_allclose(disparities, [0.0, 4.0], atol=0.15)


def test_no_rings_is_a_normal_outcome(viewer_with, run_widget, notifications):
    viewer = viewer_with()
    viewer.add_image(random_dots((96, 96), seed=5), name="noise")
    widget = DetectWidget(viewer)
    run_widget(widget)
    points = viewer.layers["noise ring centres"]
    assert len(points.data) == 0
    assert widget.status.value.startswith("no ring"), widget.status.value
    assert notifications["info"] and not notifications["error"]
    assert widget.table.rows == []


def test_impossible_window_is_reported(viewer_with, run_widget, notifications):
    viewer = viewer_with()
    viewer.add_image(random_dots((32, 32), seed=5), name="small")
    widget = DetectWidget(viewer)
    widget.parameters.window.value = 64
    run_widget(widget)
    assert "window" in notifications["error"][0]
    assert len(viewer.layers) == 1


def test_a_superimposed_layer_gives_its_angle(viewer_with, run_widget):
    viewer = viewer_with("two_regions")
    run_widget(SuperimposeWidget(viewer))
    layer = viewer.layers["Moiré (left, right)"]
    angle = layer.metadata["napari_moire"]["angle"]
    widget = DetectWidget(viewer)
    widget.inputs.moire.value = layer
    widget.parameters.max_centers.value = 2
    assert widget.parameters.angle.value == 0.0  # "known angle" left at unknown
    run_widget(widget)
    expected = find_ring_centers(layer.data.astype(bool), 2, angle=angle)
    fitted = find_ring_centers(layer.data.astype(bool), 2)
    assert not np.allclose(expected.centers, fitted.centers)  # the angle changes the answer
    np.testing.assert_array_equal(viewer.layers["Moiré (left, right) ring centres"].data,
                                  expected.centers)
