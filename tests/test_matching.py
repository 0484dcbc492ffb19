"""Contract of napari_moire.similarity: match, identify, identify_many, the noise experiment,
and the conventional measures of the paper's eqs. (2) and (3)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import imageio.v3 as iio
import numpy as np
import pytest
from scipy import ndimage
from skimage import data, transform

from napari_moire import (
    BatchIdentifyResult,
    IdentifyResult,
    MatchResult,
    NoiseExperimentResult,
    identify,
    identify_many,
    match,
    noise_experiment,
    normalized_correlation,
    plot_noise_experiment,
    random_dots,
    sum_abs_diff,
    to_dots,
)
from napari_moire.geometry import image_center
from napari_moire.samples import face_set
from napari_moire.similarity import PAIRS_THRESHOLD, add_noise, read_images

ORL = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "orl_faces"
FACES = face_set()
GALLERY = FACES.gallery  # five ORL faces, 112 x 92 uint8
CAMERA = transform.resize(data.camera().astype(float), (128, 128), anti_aliasing=True) * 255


# ------------------------------------------------------------------------- match: contract


def test_match_result_is_a_frozen_record_with_the_documented_fields():
    result = match(GALLERY[0], GALLERY[0])
    assert isinstance(result, MatchResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.score = 0.0
    assert isinstance(result.score, float) and isinstance(result.is_match, bool)
    assert result.center.shape == (2,) and result.shift.shape == (2,)
    np.testing.assert_array_equal(result.center, image_center(GALLERY[0].shape))
    assert result.moire.dtype == bool and result.moire.shape == GALLERY[0].shape
    assert result.method == "pairs" and result.angle == 3.0 and result.reason == ""
    assert 0 < result.dots <= np.count_nonzero(to_dots(GALLERY[0], average=3))
    assert np.isfinite(result.accumulator_count)


def test_an_image_matches_itself_and_not_another(unchanged):
    a, b = GALLERY[0].copy(), GALLERY[1].copy()
    with unchanged(a, b):
        same = match(a, a)
        other = match(a, b)
    assert same.is_match and same.score > 0.9 and same.paired > same.chance
    assert same.significance > 20
    np.testing.assert_allclose(same.shift, 0.0, atol=1e-9)
    assert same.rotation == 0.0
    assert not other.is_match and other.score < PAIRS_THRESHOLD
    assert other.reason.startswith("no match") and "below" in other.reason
    assert other.threshold == pytest.approx(PAIRS_THRESHOLD)


def test_moire_is_the_documented_superposition():
    from napari_moire import rotate_dots

    result = match(GALLERY[2], GALLERY[3])
    expected = to_dots(GALLERY[2], average=3) | rotate_dots(to_dots(GALLERY[3], average=3), 3.0)
    np.testing.assert_array_equal(result.moire, expected)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int32, np.float32, np.float64])
def test_any_real_dtype_gives_the_same_result(dtype):
    reference = match(GALLERY[4], add_noise(GALLERY[4], 10.0, seed=1))
    converted = match(GALLERY[4].astype(dtype), add_noise(GALLERY[4], 10.0, seed=1).astype(dtype))
    assert converted.score == pytest.approx(reference.score)
    assert converted.is_match == reference.is_match


def test_rgb_inputs_are_converted_to_gray():
    rgb = np.repeat(GALLERY[0][..., None], 3, axis=2)  # gray weights sum to 1 up to rounding
    result = match(rgb, GALLERY[0])
    assert result.is_match
    assert result.score == pytest.approx(match(GALLERY[0], GALLERY[0]).score, abs=0.01)


def test_bool_inputs_are_dot_images():
    dots = random_dots((96, 96), 0.05, seed=4)
    result = match(dots, dots)
    assert result.is_match and result.score > 0.8 and result.paired > 0.9
    assert not match(dots, random_dots((96, 96), 0.05, seed=98765)).is_match


def test_brightness_and_contrast_do_not_change_the_dots():
    face = GALLERY[3].astype(np.float64)
    dimmer = match(face, 0.5 * face + 30.0)  # the same dots, up to ties broken by rounding
    assert dimmer.is_match
    assert dimmer.score == pytest.approx(match(face, face).score, abs=0.01)


def test_default_enhancement_depends_on_the_method():
    probe = add_noise(GALLERY[1], 20.0, seed=0)
    assert match(probe, GALLERY[1]).score == match(probe, GALLERY[1], average=3).score
    paper = match(probe, GALLERY[1], method="paper")
    assert paper.score == match(probe, GALLERY[1], method="paper", average=0).score


# ------------------------------------------------------------------------- robustness


def test_noise_is_survived_with_the_enhancement_stage():
    probe = add_noise(GALLERY[2], 20.0, seed=3)
    result = identify(probe, GALLERY)
    assert result.best == 2
    assert result.scores[2] > 3 * np.delete(result.scores, 2).max()
    assert match(probe, GALLERY[2]).score > 2 * match(probe, GALLERY[2], average=0).score
    assert identify(add_noise(GALLERY[2], 10.0, seed=3), GALLERY).identified


def test_a_shift_is_found_and_reported_as_b_of_p_equals_a_of_p_plus_delta():
    face = GALLERY[0]
    shifted = ndimage.shift(face.astype(float), (-2, 1), mode="nearest")  # b(p) = a(p + (2, -1))
    found = match(face, shifted)
    assert found.is_match
    np.testing.assert_allclose(found.shift, [2, -1], atol=0.2)
    unsearched = match(face, shifted, max_shift=0, max_rotation=0)
    assert unsearched.score < found.score - 0.3


def test_a_small_rotation_is_found_with_its_sign():
    rotated = transform.rotate(CAMERA, 1.5, preserve_range=True, mode="edge")  # CCW on screen
    found = match(CAMERA, rotated)
    assert found.is_match and found.rotation == pytest.approx(1.5, abs=0.4)
    assert match(CAMERA, rotated, max_rotation=0).score < found.score


def test_not_only_faces():
    images = [CAMERA]
    for name in ("coins", "moon", "brick", "astronaut"):
        image = np.asarray(getattr(data, name)(), dtype=float)
        if image.ndim == 3:
            image = image @ [0.2125, 0.7154, 0.0721]
        images.append(transform.resize(image, (128, 128), anti_aliasing=True))
    images.append(ndimage.gaussian_filter(np.random.default_rng(0).random((128, 128)), 2))
    images = [255 * (im - im.min()) / np.ptp(im) for im in images]
    for k, image in enumerate(images):
        moved = transform.rotate(ndimage.shift(image, (1, 2), mode="nearest"), -1.0,
                                 preserve_range=True, mode="edge")
        result = identify(moved, images)
        assert result.best == k
        assert result.is_match[k] and result.is_match.sum() == 1


# ------------------------------------------------------------------------- decisions, thresholds


def test_the_paper_rule_is_available_with_its_threshold_scaled_by_windows():
    square = random_dots((128, 128), 0.05, seed=7)
    result = match(square, square, method="paper")
    assert result.method == "paper" and result.is_match
    assert result.threshold == 25.0  # 128 x 128: the paper's 64 windows
    assert result.score == result.accumulator_count >= 25.0
    face = match(GALLERY[0], GALLERY[0], method="paper")
    assert face.threshold == pytest.approx(25.0 * 42 / 64)  # 112 x 92: 7 x 6 windows
    assert match(GALLERY[0], GALLERY[0], method="paper", threshold=40.0).threshold == 40.0
    refused = match(square, square, method="paper", threshold=1000.0)
    assert not refused.is_match and "1000.0 are needed" in refused.reason


def test_the_pairs_threshold_rises_when_few_dots_make_the_score_uncertain():
    big = match(random_dots((128, 128), 0.05, seed=1), random_dots((128, 128), 0.05, seed=2))
    small = match(random_dots((24, 24), 0.05, seed=1), random_dots((24, 24), 0.05, seed=2))
    assert big.threshold == pytest.approx(PAIRS_THRESHOLD)
    assert small.threshold > big.threshold
    lowered = match(GALLERY[0], GALLERY[1], threshold=0.01)  # the standard error binds
    assert not lowered.is_match and lowered.threshold > 0.01
    assert match(GALLERY[0], GALLERY[1], threshold=0.01, min_significance=0).is_match


def test_too_few_dots_is_no_match_with_a_reason():
    dots = np.zeros((32, 32), dtype=bool)
    dots[::10, ::10] = True  # 16 dots
    result = match(dots, dots)
    assert not result.is_match and "at least" in result.reason
    empty = match(np.zeros((32, 32), dtype=bool), dots)
    assert not empty.is_match and empty.dots == 0 and np.isnan(empty.score)


def test_images_smaller_than_a_window_have_no_accumulator_count():
    dots = random_dots((12, 40), 0.1, seed=5)
    result = match(dots, dots)
    assert np.isnan(result.accumulator_count) and result.is_match
    with pytest.raises(ValueError, match="window"):
        match(dots, dots, method="paper")


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, error, text",
    [
        ({"angle": 0.0}, ValueError, "non-zero"),
        ({"method": "hough"}, ValueError, "method"),
        ({"tolerance": 0.1}, ValueError, "tolerance"),
        ({"max_shift": 100}, ValueError, "max_shift"),
        ({"max_shift": 1.5}, TypeError, "max_shift"),
        ({"max_rotation": 50.0}, ValueError, "max_rotation"),
        ({"threshold": -1.0}, ValueError, "threshold"),
        ({"density": 1.5}, ValueError, "density"),
        ({"conversion": "edges"}, ValueError, "method"),
    ],
)
def test_impossible_options_are_refused(kwargs, error, text):
    with pytest.raises(error, match=text):
        match(GALLERY[0], GALLERY[1], **kwargs)


def test_bad_images_are_refused_with_what_to_do():
    with pytest.raises(ValueError, match="same shape"):
        match(GALLERY[0], GALLERY[0][:100])
    with pytest.raises(ValueError, match="NaN"):
        match(np.full((64, 64), np.nan), CAMERA[:64, :64])
    with pytest.raises(ValueError, match="constant"):
        match(np.zeros((64, 64)), CAMERA[:64, :64])
    with pytest.raises(ValueError, match="2-D image"):
        match(np.stack(GALLERY[:2]), np.stack(GALLERY[:2]))
    with pytest.raises(TypeError):
        match("face.png", GALLERY[0])
    with pytest.raises(ValueError, match="dots"):
        match(np.ones((32, 32), dtype=bool), np.ones((32, 32), dtype=bool))


# ------------------------------------------------------------------------- identify


def test_identify_ranks_and_scores_in_gallery_order(unchanged):
    probe = add_noise(GALLERY[3], 10.0, seed=2)
    stack = np.stack(GALLERY)
    with unchanged(probe, stack):
        result = identify(probe, stack)
    assert isinstance(result, IdentifyResult)
    assert result.order.dtype.kind == "i" and sorted(result.order) == list(range(5))
    assert result.best == result.order[0] == 3 and result.identified
    assert np.all(np.diff(result.scores[result.order]) <= 0)
    for k, image in enumerate(GALLERY):  # the same numbers as one match() at a time
        single = match(probe, image)
        assert result.scores[k] == pytest.approx(single.score)
        assert result.is_match[k] == single.is_match
        assert result.thresholds[k] == pytest.approx(single.threshold)
        np.testing.assert_allclose(result.shifts[k], single.shift)
    assert result.names == ("0", "1", "2", "3", "4")


def test_identify_takes_a_stack_a_list_or_a_folder(tmp_path):
    probe = GALLERY[1]
    as_stack = identify(probe, np.stack(GALLERY))
    as_list = identify(probe, list(GALLERY))
    for k, image in enumerate(GALLERY):
        suffix = (".pgm", ".png", ".tif")[k % 3]
        folder = tmp_path / f"s{10 - k}"  # natural order: s6 ... s10
        folder.mkdir()
        iio.imwrite(folder / f"1{suffix}", image)
    (tmp_path / "notes.txt").write_text("not an image")
    as_folder = identify(probe, tmp_path)
    np.testing.assert_allclose(as_stack.scores, as_list.scores)
    np.testing.assert_allclose(as_folder.scores, as_stack.scores[::-1])
    assert as_folder.names == ("s6/1.png", "s7/1.pgm", "s8/1.tif", "s9/1.png", "s10/1.pgm")
    assert as_folder.names[as_folder.best] == "s9/1.png"


def test_identify_reports_progress_and_takes_match_options():
    calls = []
    result = identify(GALLERY[0], GALLERY, method="paper", progress=lambda *a: calls.append(a))
    assert calls == [(k, 5) for k in range(1, 6)] and result.method == "paper"
    with pytest.raises(TypeError, match="unknown option"):
        identify(GALLERY[0], GALLERY, tolerence=2.0)


def test_identify_refuses_bad_galleries(tmp_path):
    with pytest.raises(ValueError, match="stack"):
        identify(GALLERY[0], GALLERY[0])
    with pytest.raises(ValueError, match="empty"):
        identify(GALLERY[0], [])
    with pytest.raises(ValueError, match="gallery image 1 is 100x92"):
        identify(GALLERY[0], [GALLERY[0], GALLERY[1][:100]])
    with pytest.raises(TypeError, match="gallery"):
        identify(GALLERY[0], 42)
    with pytest.raises(ValueError, match="no image files"):
        identify(GALLERY[0], tmp_path)
    with pytest.raises(ValueError, match="not a folder"):
        identify(GALLERY[0], tmp_path / "missing")
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="broken.png"):
        read_images(tmp_path)


# ------------------------------------------------------------------------- identify_many (dask)


def test_identify_many_gives_identify_scores_on_every_scheduler():
    probes = [add_noise(GALLERY[k], 15.0, seed=k) for k in (4, 0, 2)]
    expected = np.stack([identify(p, GALLERY).scores for p in probes])
    for scheduler, workers in (("synchronous", None), ("threads", 2), ("processes", 2)):
        batch = identify_many(probes, GALLERY, scheduler=scheduler, num_workers=workers,
                              chunk_size=1, progress=False)
        assert isinstance(batch, BatchIdentifyResult)
        np.testing.assert_allclose(batch.scores, expected)
        np.testing.assert_array_equal(batch.best, [4, 0, 2])
        assert batch.is_match.shape == (3, 5) and batch.is_match[[0, 1, 2], [4, 0, 2]].all()


def test_identify_many_shows_a_progress_bar(capsys):
    identify_many(GALLERY[:2], GALLERY, scheduler="synchronous")
    assert "100%" in capsys.readouterr().err


def test_identify_many_runs_on_a_distributed_cluster():
    distributed = pytest.importorskip("distributed")
    probes = [GALLERY[1], GALLERY[3]]
    expected = identify_many(probes, GALLERY, scheduler="synchronous", progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            on_client = identify_many(probes, GALLERY, client=client, progress=False)
        by_address = identify_many(probes, GALLERY, client=cluster.scheduler_address,
                                   progress=False)
    np.testing.assert_allclose(on_client.scores, expected.scores)
    np.testing.assert_allclose(by_address.scores, expected.scores)


def test_identify_many_refuses_bad_options():
    with pytest.raises(ValueError, match="scheduler"):
        identify_many(GALLERY[:1], GALLERY, scheduler="cluster")
    with pytest.raises(TypeError, match="client"):
        identify_many(GALLERY[:1], GALLERY, client=3, progress=False)
    with pytest.raises(TypeError, match="unknown option"):
        identify_many(GALLERY[:1], GALLERY, colour=True)


# ------------------------------------------------------------------------- noise experiment


def test_noise_experiment_scores_fall_with_noise_and_the_true_pair_stays_first():
    result = noise_experiment(GALLERY, probe=2, sigmas=(0, 20, 80), seeds=(0, 1))
    assert isinstance(result, NoiseExperimentResult)
    assert result.true_scores.shape == result.best_other_scores.shape == (3, 2)
    np.testing.assert_array_equal(result.rank1[:2], [1.0, 1.0])
    assert result.true_is_match[0].all() and (result.false_matches[0] == 0).all()
    means = result.true_scores.mean(axis=1)
    assert means[0] > means[1] > means[2]
    rows = result.table()
    assert [r["sigma"] for r in rows] == [0.0, 20.0, 80.0] and rows[0]["rank1"] == 1.0


def test_noise_experiment_refuses_bad_input():
    with pytest.raises(ValueError, match="two images"):
        noise_experiment(GALLERY[:1])
    with pytest.raises(ValueError, match="probe"):
        noise_experiment(GALLERY, probe=5)
    with pytest.raises(ValueError, match="sigma"):
        noise_experiment(GALLERY, sigmas=(-1,))


def test_the_noise_plot_is_a_png(tmp_path):
    result = noise_experiment(GALLERY, sigmas=(0, 40), seeds=(0,))
    path = tmp_path / "noise.png"
    figure = plot_noise_experiment(result, path, title="test")
    assert figure.axes[0].get_title() == "test"
    image = iio.imread(path)
    assert image.ndim == 3 and image.shape[0] > 100
    with pytest.raises(TypeError):
        plot_noise_experiment({"sigmas": [0]})


def test_add_noise_keeps_integer_images_in_range():
    noisy = add_noise(np.array([[0, 255]], dtype=np.uint8), 50.0, seed=0)
    assert noisy.dtype == np.uint8
    np.testing.assert_array_equal(add_noise(GALLERY[0], 0.0, seed=0), GALLERY[0])
    assert add_noise(np.zeros((3, 3)), 1.0, seed=0).dtype == np.float64


# ------------------------------------------------------------------------- eqs. (2) and (3)


def test_sum_abs_diff():
    assert sum_abs_diff(GALLERY[0], GALLERY[0]) == 0.0
    a, b = np.array([[0, 10]], np.uint8), np.array([[10, 0]], np.uint8)  # no uint8 wrap-around
    assert sum_abs_diff(a, b) == 20.0 == sum_abs_diff(b, a)
    with pytest.raises(ValueError, match="same shape"):
        sum_abs_diff(GALLERY[0], GALLERY[0][:10])


def test_normalized_correlation_is_opencvs_tm_ccoeff_normed():
    a, b = GALLERY[0].astype(np.float32), GALLERY[1].astype(np.float32)
    expected = cv2.matchTemplate(a, b, cv2.TM_CCOEFF_NORMED)[0, 0]
    assert normalized_correlation(a, b) == pytest.approx(float(expected), abs=1e-5)
    assert normalized_correlation(a, 3 * a + 7) == pytest.approx(1.0)
    assert np.isnan(normalized_correlation(np.ones((4, 4)), a[:4, :4]))


# ------------------------------------------------------------------------- ORL faces


@pytest.fixture(scope="module")
def orl():
    if not (ORL / "s1" / "1.pgm").is_file():
        pytest.skip(f"the ORL faces are not at {ORL} (40 folders s1..s40 of 10 PGM photos)")
    return np.stack([np.stack([iio.imread(ORL / f"s{s}" / f"{k}.pgm") for k in (1, 2)])
                     for s in range(1, 41)])


def test_orl_noisy_probes_are_all_identified(orl):
    gallery = list(orl[:, 0])
    probes = [add_noise(g, 20.0, seed=k) for k, g in enumerate(gallery)]
    batch = identify_many(probes, gallery, scheduler="synchronous", progress=False)
    np.testing.assert_array_equal(batch.best, np.arange(40))
    pos = batch.scores[np.arange(40), np.arange(40)]
    neg = batch.scores[~np.eye(40, dtype=bool)]
    assert (pos[:, None] > neg[None]).mean() >= 0.99  # ROC AUC


def test_orl_other_photos_are_mostly_identified(orl):
    batch = identify_many(list(orl[:, 1]), list(orl[:, 0]), scheduler="synchronous",
                          progress=False)
    assert np.mean(batch.best == np.arange(40)) >= 0.6  # normalised correlation: 75 %
