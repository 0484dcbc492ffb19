"""The layer builders of the results, on napari layers without a viewer (no Qt)."""

import numpy as np
from napari.layers import Image

from napari_moire import Moire, measure_disparity
from napari_moire._napari.layers import moire_info
from napari_moire._napari.results import (
    best_candidate_layer,
    dots_layer,
    moire_layer,
    summarize,
)
from napari_moire.samples import two_region_pair


def _source(name="left", shape=(64, 80)):
    return Image(np.zeros(shape), name=name, scale=(2.0, 0.5), translate=(10.0, -3.0))


def test_moire_layer_records_what_the_detector_reads_back():
    a, b = _source("left"), _source("right")
    rng = np.random.default_rng(0)
    moire = Moire.from_dots(rng.random((64, 80)) < 0.05, rng.random((64, 80)) < 0.05, 4.5,
                            (31.5, 39.5), (1.0, -2.0))
    data, meta, kind = moire_layer(a, b, moire)
    np.testing.assert_array_equal(data, moire.image)
    assert kind == "image" and meta["name"] == "Moiré (left, right)"
    info, problem = moire_info(Image(data, metadata=meta["metadata"]))
    assert problem == "" and info["angle"] == 4.5
    np.testing.assert_array_equal(info["center"], (31.5, 39.5))
    np.testing.assert_array_equal(info["shift"], (1.0, -2.0))
    assert meta["metadata"]["napari_moire"]["output"] is True
    np.testing.assert_allclose(meta["scale"], (2.0, 0.5))


def test_dots_layer_is_placed_like_its_source_and_says_what_made_it():
    source = _source("camera")
    data, meta, _ = dots_layer(source, np.ones((64, 80), bool), {"density": 0.05},
                               visible=False)
    assert meta["name"] == "camera dots" and meta["visible"] is False
    assert meta["metadata"]["napari_moire"]["density"] == 0.05
    np.testing.assert_allclose(meta["translate"], (10.0, -3.0))


def test_best_candidate_is_beside_the_probe():
    probe = _source("probe")
    _, meta, _ = best_candidate_layer(probe, np.zeros((64, 80), bool), 3.0, "face 2")
    right_edge = -3.0 + 0.5 * 80  # world column of the probe's right border
    assert meta["translate"][1] > right_edge and meta["translate"][0] == 10.0
    assert meta["metadata"]["napari_moire"]["best"] == "face 2"


def test_regions_give_their_own_rows_and_no_whole_image_row():
    pair = two_region_pair()
    left = Image(pair.left.astype(float), name="left")
    result = measure_disparity(pair.left, pair.right, 5.0, pair.labels)
    rows, layers, message, notice = summarize(left, result, None, pair.labels)
    assert [row["region"] for row in rows] == [1, 2]
    assert message.startswith("region 1: d = ") and notice == ""
    points, labels = layers
    assert list(points[1]["features"]["region"]) == ["region 1", "region 2"]
    assert labels[2] == "shapes"
    # a region's label sits in its region: its box's left edge is inside the image
    assert all(0 <= box[:, 1].min() < pair.left.shape[1] for box, k in
               zip(labels[0], labels[1]["shape_type"], strict=True) if k == "rectangle")


def test_a_label_layer_of_the_same_shapes_is_updated_in_place_else_made_anew():
    from napari.components import ViewerModel

    from napari_moire._napari.layers import add_outputs, label_layer

    viewer, source = ViewerModel(), _source("moire", (128, 128))
    first = add_outputs(viewer, [label_layer(source, "labels", [[20.0, 30.0]], ["d = +2.50 px"],
                                             "yellow")])[0]
    moved = add_outputs(viewer, [label_layer(source, "labels", [[90.0, 40.0]], ["d = -1.25 px"],
                                             "yellow")])[0]
    assert moved is first and len(viewer.layers) == 1  # the live explorer's case: no re-add
    assert list(moved.text.values) == ["d = -1.25 px"]
    assert np.allclose(moved.data[0][:, 0].mean(), 90.0)  # the box moved with its anchor
    two = add_outputs(viewer, [label_layer(source, "labels", [[10.0, 10.0], [60.0, 60.0]],
                                           ["a", "b"], "yellow")])[0]
    assert two is not first and two.nshapes == 2 and list(two.text.values) == ["a", "b"]
    recoloured = add_outputs(viewer, [label_layer(source, "labels", [[10.0, 10.0],
                                                                     [60.0, 60.0]],
                                                  ["a", "b"], "cyan")])[0]
    assert recoloured is not two and np.allclose(recoloured.edge_color, [0.0, 1.0, 1.0, 1.0])
