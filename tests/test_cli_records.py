"""One serializer per result type: ``to_records()``, which the CLI and the widgets share."""

from __future__ import annotations

import json

import imageio.v3 as iio
import numpy as np
import pytest

import napari_moire as nm
from napari_moire.cli import main
from napari_moire.samples import CameraParameters, face_set, random_dot_pair, two_region_pair
from napari_moire.stereo import STATUS, textured_stereo_pair

DISPARITY_KEYS = ["region", "disparity", "found", "vertical", "center_row", "center_col",
                  "confidence", "significance", "support", "chance", "score", "estimator",
                  "angle", "reason"]


def test_disparity_records_one_per_region_with_depth():
    sample = two_region_pair()
    result = nm.measure_disparity(sample.left, sample.right, labels=sample.labels)
    rows = result.to_records()
    assert [row["region"] for row in rows] == [1, 2]  # no "whole image" row for two regions
    assert list(rows[0]) == DISPARITY_KEYS
    for row, value in zip(rows, (1, 2), strict=True):
        r = result.regions[value]
        assert row["disparity"] == r.disparity and row["vertical"] == r.vector[0]
        assert (row["center_row"], row["center_col"]) == tuple(r.center)
        assert row["found"] is r.found and row["reason"] == r.reason
    camera = CameraParameters(focal_px=1000.0, baseline=100.0, doffs=2.0, unit="cm")
    pair = random_dot_pair(3.0)
    (whole,) = nm.measure_disparity(pair.left, pair.right).to_records(camera)
    assert whole["found"] and whole["disparity"] == pytest.approx(3.0, abs=0.1)
    assert whole["region"] == "whole image" and whole["unit"] == "cm"
    assert whole["depth"] == nm.depth_from_disparity(whole["disparity"], 1000.0, 100.0, 2.0)
    assert list(whole)[:4] == ["region", "disparity", "depth", "unit"]


def test_not_found_is_nan_with_its_reason():
    rng = np.random.default_rng(3)
    (row,) = nm.measure_disparity(rng.random((96, 96)), rng.random((96, 96))).to_records()
    assert row["found"] is False and np.isnan(row["disparity"]) and row["reason"]


def test_ring_centre_records_and_the_disparity_they_imply():
    dots = nm.random_dots((128, 128), seed=1)
    center = (63.5, 63.5)
    moire = nm.superimpose(dots, np.roll(dots, -3, axis=1), 5.0, center)  # d = +3
    rings = nm.find_ring_centers(moire, angle=5.0)
    (row,) = rings.to_records(5.0, center)
    assert row["rank"] == 1 and (row["center_row"], row["center_col"]) == tuple(rings.centers[0])
    assert row["disparity"] == pytest.approx(3.0, abs=0.15) and abs(row["vertical"]) < 0.15
    assert row["support"] == rings.support[0] and row["estimator"] == "moire"
    assert "disparity" not in rings.to_records()[0]  # the rotation unknown: no disparity
    assert nm.find_ring_centers(nm.random_dots((96, 96), seed=5)).to_records() == []


def test_ranking_records_name_the_gallery_and_say_what_the_decision_rested_on():
    faces = face_set()
    ranking = nm.identify(faces.probe, faces.gallery)
    rows = ranking.to_records(top=2, probe="p", names=faces.names)
    assert [row["rank"] for row in rows] == [1, 2] and rows[0]["probe"] == "p"
    assert rows[0]["gallery"] == faces.names[faces.probe_index] and rows[0]["is_match"]
    best = rows[0]
    assert best["reason"].startswith(f"share {best['share']:.2f} ≥ {best['threshold']:.2f} "
                                     "needed")  # the decision's statistic, not the score
    assert best["share"] >= best["threshold"] and not rows[1]["is_match"]
    assert (" < " in rows[1]["reason"]) or ("not beyond chance" in rows[1]["reason"])
    for row in ranking.to_records():  # the reason never contradicts the decision
        assert row["is_match"] == (" ≥ " in row["reason"]), row
    (single,) = nm.match(faces.probe, faces.gallery[faces.probe_index]).to_records()
    assert single["is_match"] and single["score"] == pytest.approx(rows[0]["score"])
    assert set(single) == set(rows[0]) - {"probe", "rank", "gallery"}


def test_map_records_one_per_status():
    left, right = textured_stereo_pair((64, 128), 9.3, seed=1)
    result = nm.disparity_map(left, right, max_disparity=20)
    rows = result.to_records()
    assert {row["status"]: row["pixels"] for row in rows} == result.reasons()
    assert all(STATUS[row["code"]] == row["status"] for row in rows)
    assert sum(row["share"] for row in rows) == pytest.approx(1.0)


def test_the_cli_prints_the_records(tmp_path, capsys):
    sample = random_dot_pair(3.0)
    for name, image in (("left", sample.left), ("right", sample.right)):
        iio.imwrite(tmp_path / f"{name}.png", (image * 255).astype(np.uint8))
    assert main(["disparity", str(tmp_path / "left.png"), str(tmp_path / "right.png"),
                 "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    (expected,) = nm.measure_disparity(sample.left, sample.right).to_records()  # dot files
    assert list(printed) == list(expected)
    assert printed["disparity"] == pytest.approx(expected["disparity"], abs=1e-12)
    assert printed["reason"] == expected["reason"]
