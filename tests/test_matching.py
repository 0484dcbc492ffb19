"""Contract of napari_moire.matching: match and its decision, identify, identify_many, the
noise experiment, and the conventional measures of the paper's eqs. (2) and (3)."""

from __future__ import annotations

import dataclasses
import re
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
from napari_moire.matching import (
    DEFAULT_FAR,
    PAIRS_THRESHOLD,
    PreparedGallery,
    add_noise,
    prepare_gallery,
    read_images,
)
from napari_moire.matching._pairs import _gray_channels, contrast_response
from napari_moire.matching._settings import settings

ROOT = Path(__file__).resolve().parents[1]
ORL = ROOT.parent / "shared" / "datasets" / "orl_faces"
AR = ROOT.parent / "shared" / "datasets" / "ar_faces"


def _faces(n=5, shape=(112, 92)) -> list:
    """Face-like images: a textured oval of a different texture each, at the same place on
    a plain background (where the dots of different images crowd into the same places)."""
    rows, cols = np.mgrid[: shape[0], : shape[1]]
    oval = ((rows - 0.5 * shape[0]) / (0.4 * shape[0])) ** 2 + \
        ((cols - 0.5 * shape[1]) / (0.35 * shape[1])) ** 2 <= 1.0
    soft = ndimage.gaussian_filter(oval.astype(float), 5.0)
    images = []
    for k in range(n):
        rng = np.random.default_rng(100 + k)
        texture = ndimage.gaussian_filter(rng.normal(size=shape), 1.5)
        face = 60.0 + soft * (100.0 + 450.0 * texture)
        images.append(np.clip(np.rint(face), 0, 255).astype(np.uint8))
    return images


GALLERY = _faces()  # five 112 x 92 uint8 face-like images
CAMERA = transform.resize(data.camera().astype(float), (128, 128), anti_aliasing=True) * 255


# ------------------------------------------------------------------------- match: contract


def test_match_result_is_a_frozen_record_with_the_documented_fields():
    result = match(GALLERY[0], GALLERY[0])
    assert isinstance(result, MatchResult)
    with pytest.raises(dataclasses.FrozenInstanceError):
        result.score = 0.0
    assert isinstance(result.score, float) and isinstance(result.found, bool)
    assert result.is_match == result.found and result.confidence == 1.0 - result.p_value
    assert result.center.shape == (2,) and result.shift.shape == (2,)
    np.testing.assert_array_equal(result.center, image_center(GALLERY[0].shape))
    assert result.moire.dtype == bool and result.moire.shape == GALLERY[0].shape
    assert result.method == "pairs" and result.angle == 3.0 and result.reason == ""
    kinds = _gray_channels(GALLERY[0].astype(np.float64), "a", settings(GALLERY[0].shape))
    assert len(kinds) == 2  # bright and dark, 5 % of the pixels each
    for dots in kinds:
        assert np.count_nonzero(dots) == pytest.approx(0.05 * dots.size, abs=2)
    assert result.dots == sum(map(np.count_nonzero, kinds))  # every dot falls inside b
    assert result.far == DEFAULT_FAR and np.isnan(result.accumulator_count)
    assert np.isfinite(match(GALLERY[0], GALLERY[0], method="paper").accumulator_count)
    with pytest.raises(TypeError):
        MatchResult(True, "")  # keyword-built


def test_an_image_matches_itself_and_not_another(unchanged):
    a, b = GALLERY[0].copy(), GALLERY[1].copy()
    with unchanged(a, b):
        same = match(a, a)
        other = match(a, b)
    assert same.found and same.score == pytest.approx(1.0) and same.share == pytest.approx(1.0)
    assert same.significance > 15 and same.p_value < 1e-30  # measured: 20.0, 2.3e-87
    np.testing.assert_allclose(same.shift, 0.0, atol=1e-9)
    assert same.rotation == 0.0
    # measured 0.33: their dots crowd into the same oval (the score's chance is image-wide)
    assert not other.found and other.score < 0.45 and other.share < PAIRS_THRESHOLD
    assert other.reason.startswith("no match")
    assert other.threshold == pytest.approx(PAIRS_THRESHOLD)


def test_moire_is_the_documented_superposition():
    from napari_moire import rotate_dots

    result = match(GALLERY[2], GALLERY[3])

    def dots(image):  # bright and dark blobs of the Laplacian over the local brightness
        s = settings(image.shape)
        response = contrast_response(image.astype(float), "image", s.to_dots, *s.lighting)
        k = round(0.05 * image.size)
        return ((response >= np.sort(response.ravel())[-k])
                | (-response >= np.sort(-response.ravel())[-k]))

    expected = dots(GALLERY[2]) | rotate_dots(dots(GALLERY[3]), 3.0)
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
    assert result.found and result.score == pytest.approx(1.0)
    assert not match(dots, random_dots((96, 96), 0.05, seed=98765)).is_match


def test_brightness_and_contrast_do_not_change_the_dots():
    face = GALLERY[3].astype(np.float64)
    dimmer = match(face, 0.5 * face + 30.0)  # the same dots, up to ties broken by rounding
    assert dimmer.is_match
    assert dimmer.score == pytest.approx(match(face, face).score, abs=0.01)


def test_the_dots_follow_each_places_contrast_not_the_light():
    """Light multiplies gray levels: the dots are the Laplacian over the local brightness,
    so an image lit unevenly keeps its dots where the plain Laplacian's crowd into the lit
    side."""
    rng = np.random.default_rng(7)
    texture = 100.0 * np.exp(0.35 * ndimage.gaussian_filter(rng.normal(size=(96, 96)), 1.5)
                             / 0.19)
    light = np.exp(np.linspace(np.log(0.15), 0.0, 96))[None, :]  # 6.7 × brighter on the right
    lit = texture * light
    s = settings(lit.shape)
    for even, uneven in zip(_gray_channels(texture, "even", s), _gray_channels(lit, "lit", s),
                            strict=True):
        assert np.count_nonzero(even & uneven) >= 0.75 * np.count_nonzero(even)  # 0.93, 0.83
        assert np.count_nonzero(uneven[:, :48]) >= 0.35 * np.count_nonzero(uneven)  # 0.56
    plain, plain_lit = to_dots(texture, average=3), to_dots(lit, average=3)
    assert np.count_nonzero(plain & plain_lit) < 0.65 * np.count_nonzero(plain)  # 0.57
    assert np.count_nonzero(plain_lit[:, :48]) < 0.15 * np.count_nonzero(plain_lit)  # 0.08
    assert match(texture, lit).is_match


def test_default_enhancement_depends_on_the_method():
    probe = add_noise(GALLERY[1], 20.0, seed=0)
    assert match(probe, GALLERY[1]).score == match(probe, GALLERY[1], average=3).score
    paper = match(probe, GALLERY[1], method="paper")  # the paper's enhancement: averaging
    assert paper.score == match(probe, GALLERY[1], method="paper", average=3).score


# ------------------------------------------------------------------------- robustness


def test_noise_is_survived_with_the_enhancement_stage():
    probe = add_noise(GALLERY[2], 20.0, seed=3)
    result = identify(probe, GALLERY)
    assert result.best == 2
    assert result.scores[2] > 2 * np.delete(result.scores, 2).max()  # measured 0.54 vs 0.15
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
    found = match(CAMERA, rotated, max_rotation=2.0)
    assert found.found and found.rotation == pytest.approx(1.5, abs=0.4)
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


def test_the_paper_rule_counts_lines_against_the_windows_that_hold_dots():
    square = random_dots((128, 128), 0.05, seed=7)
    result = match(square, square, method="paper")
    assert result.method == "paper" and result.found
    assert result.paper_windows == 64 and result.threshold == 25.0  # the paper's set-up
    assert result.score == result.accumulator_count >= 25.0
    face = match(GALLERY[0], GALLERY[0], method="paper")
    assert face.paper_windows <= 42  # 112 x 92: 7 x 6 windows
    assert face.threshold == pytest.approx(25.0 * face.paper_windows / 64)
    plain = np.zeros((128, 128), dtype=bool)
    plain[32:96, 32:96] = random_dots((64, 64), 0.05, seed=3)  # dots on a plain background
    on_plain = match(plain, plain, method="paper")
    assert on_plain.paper_windows == 16 and on_plain.threshold == pytest.approx(6.25)
    assert on_plain.found, on_plain.reason  # 25 lines of 64 windows would refuse it
    assert match(GALLERY[0], GALLERY[0], method="paper", threshold=40.0).threshold == 40.0
    refused = match(square, square, method="paper", threshold=1000.0)
    assert not refused.found and "1000.0 are needed" in refused.reason
    assert "64 windows that hold dots" in refused.reason


def test_the_decision_is_at_the_chosen_false_accept_rate():
    probe = add_noise(GALLERY[1], 40.0, seed=5)
    result = match(probe, GALLERY[1])
    assert result.found and result.p_value <= result.far
    strict = match(probe, GALLERY[1], far=result.p_value / 2)
    assert not strict.found and "not beyond chance" in strict.reason
    assert strict.p_value == result.p_value  # the statistic does not depend on far
    with pytest.warns(DeprecationWarning, match="far"):
        old = match(probe, GALLERY[1], min_significance=5.0)
    assert old.far == pytest.approx(2.87e-7, rel=0.01)
    with pytest.raises(ValueError, match="far"):
        match(probe, GALLERY[1], far=1.5)


def test_similar_but_different_images_are_weak_rings_not_a_match():
    """Two faces share where their dots are: beyond chance, but far from a copy's."""
    shares = [match(GALLERY[i], GALLERY[j]) for i in range(5) for j in range(5) if i != j]
    assert not any(r.found for r in shares)
    assert max(r.share for r in shares) < PAIRS_THRESHOLD


def test_unrelated_pairs_are_not_matches():
    rng = np.random.default_rng(0)
    found = 0
    for trial in range(40):
        pair = []
        for _ in range(2):  # a textured patch (1-5 % of the area) on a flat background
            image = np.full((128, 128), 100.0)
            side = int(rng.integers(13, 29))
            r, c = rng.integers(0, 128 - side, size=2)
            image[r:r + side, c:c + side] += 60 * rng.random((side, side))
            pair.append(image)
        found += match(*pair).found
        sparse = [random_dots((128, 128), 0.005, seed=1000 * trial + k) for k in (1, 2)]
        found += match(*sparse).found
        turned = transform.rotate(GALLERY[trial % 5].astype(float), 8.0, preserve_range=True,
                                  mode="edge")
        found += match(GALLERY[(trial + 1) % 5], turned).found
    assert found == 0


def test_too_few_dots_is_no_match_with_a_reason():
    dots = np.zeros((32, 32), dtype=bool)
    dots[::10, ::10] = True  # 16 dots
    result = match(dots, dots)
    assert not result.is_match and "at least" in result.reason
    empty = match(np.zeros((32, 32), dtype=bool), dots)
    assert not empty.is_match and empty.dots == 0 and np.isnan(empty.score)


def test_a_record_without_a_share_says_why():
    """A NaN share after rings beyond chance: too few dots (then the score is NaN too),
    or a noisy copy that keeps no ring pairs (expected excess ≤ 0)."""
    from napari_moire.matching.score import match_record

    common = dict(threshold=0.5, share=np.nan, significance=9.0, p_value=1e-9,
                  shift=(0.0, 0.0), rotation=0.0, method="pairs", far=1e-6)
    few = match_record(False, np.nan, **common)["reason"]
    assert few.startswith("fewer than 20 dots of a fall inside b")
    weak = match_record(False, 0.4, **common)["reason"]
    assert weak.startswith("a noisy copy keeps no ring pairs beyond chance")
    assert "dots" not in weak and "copy" in few
    chance = match_record(False, 0.4, **dict(common, p_value=0.1))["reason"]
    assert chance.startswith("ring pairs not beyond chance")


def test_the_score_adds_a_coarse_comparison_at_half_size_with_a_wider_search(monkeypatch):
    from napari_moire.matching import _settings
    from napari_moire.matching._settings import COARSE_RANGE, settings

    s = settings((112, 92))
    assert s.coarse.shape == (56, 46) and s.coarse.coarse is None and not s.coarse.null
    assert s.coarse.max_shift * 2 >= COARSE_RANGE * s.max_shift
    assert s.coarse.rotations == tuple(COARSE_RANGE * v for v in s.rotations)
    assert settings((112, 92), method="paper").coarse is None
    assert settings((14, 40)).coarse is None  # 7 × 20 px: 7 dots of a kind
    assert settings((17, 400)).coarse is None  # 8 rows cannot hold the ±4 px search
    assert settings((18, 400)).coarse.max_shift == 4
    # a face moved by 5 px, beyond the full-size search: the coarse comparison finds it
    moved = np.roll(GALLERY[0], (5, -5), axis=(0, 1))
    ranking = identify(moved, GALLERY)
    assert ranking.best == 0 and not ranking.found
    assert ranking.scores[0] > np.max(ranking.scores[1:]) + 0.1  # measured 0.47, 0.29
    monkeypatch.setattr(_settings, "COARSE_WEIGHT", 0.0)  # full size alone: lost
    assert settings((112, 92)).coarse is None
    one_size = identify(moved, GALLERY).scores
    assert one_size[0] < np.max(one_size[1:]) + 0.05  # measured 0.31, 0.27


def test_images_smaller_than_a_window_have_no_accumulator_count():
    dots = random_dots((14, 40), 0.1, seed=5)
    result = match(dots, dots)
    assert np.isnan(result.accumulator_count) and result.found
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
        ({"far": 0.0}, ValueError, "far"),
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
        # match correlates by FFT, a gallery by matrix products, both in float32:
        # measured agreement 4e-8
        assert result.scores[k] == pytest.approx(single.score, rel=1e-6, abs=1e-6)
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
    assert [c for c in calls if c[0]] == [(k, 5) for k in range(1, 6)]  # compared
    assert calls[:5] == [(0, 5)] * 5 and result.method == "paper"  # gallery prepared, probe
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
    with pytest.raises(TypeError, match="progress must be a callable"):
        identify(GALLERY[0], GALLERY, progress=5)
    with pytest.raises(ValueError, match="no image files"):
        identify(GALLERY[0], tmp_path)
    with pytest.raises(ValueError, match="not a folder"):
        identify(GALLERY[0], tmp_path / "missing")
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="broken.png"):
        read_images(tmp_path)


def test_a_prepared_gallery_gives_the_same_answers_block_after_block():
    """A gallery larger than one block of the batched comparison (64 images) is prepared
    once; every image's numbers are those of one match() at a time."""
    images = [ndimage.gaussian_filter(np.random.default_rng(k).random((48, 40)), 1.5) * 255
              for k in range(70)]
    prepared = prepare_gallery(images, max_rotation=2.0)
    assert isinstance(prepared, PreparedGallery) and len(prepared) == 70
    assert len(prepared.bank.blocks) == 2
    calls = []
    probe = add_noise(images[66], 20.0, seed=1)
    result = identify(probe, prepared, progress=lambda *a: calls.append(a))
    # after each block, then after each block of the half-size comparison (done = total)
    assert len(prepared.bank.coarse.blocks) == 2
    assert [c for c in calls if c[0]] == [(64, 70), (70, 70), (70, 70), (70, 70)]
    assert calls[0] == (0, 70)  # the probe's rotations are prepared first
    assert result.best == 66 and result.found and result.is_match.sum() == 1
    np.testing.assert_array_equal(result.scores, identify(probe, images, max_rotation=2.0).scores)
    for k in (0, 63, 64, 66, 69):
        single = match(probe, images[k], max_rotation=2.0)
        assert result.scores[k] == pytest.approx(single.score, rel=1e-6, abs=1e-6)
        if single.p_value <= single.far:
            assert result.shares[k] == pytest.approx(single.share, rel=1e-5, abs=1e-6)
        else:  # no match whatever the share: its noisy copy is not simulated
            assert np.isnan(result.shares[k]) and not result.is_match[k]
        assert result.p_values[k] == pytest.approx(single.p_value, rel=1e-3, abs=1e-300)
        np.testing.assert_array_equal(result.shifts[k], single.shift)
        assert result.rotations[k] == single.rotation
    batch = identify_many([probe, images[3]], prepared, scheduler="synchronous", progress=False)
    np.testing.assert_array_equal(batch.best, [66, 3])
    with pytest.raises(ValueError, match="prepared.*leave out max_shift"):
        identify(probe, prepared, max_shift=1)
    with pytest.raises(ValueError, match="leave out angle=5"):
        identify_many([probe], prepared, 5.0)
    with pytest.raises(ValueError, match="48x40"):
        identify(probe[:40], prepared)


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


def test_noise_experiment_takes_any_seed_numpy_takes():
    result = noise_experiment(GALLERY[:2], sigmas=(10,), seeds=[2**70])
    assert result.seeds == (2**70,) and result.rank1[0] == 1.0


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
    big = np.full((3, 3), 1e300)
    assert sum_abs_diff(big, -big) == pytest.approx(1.8e301)
    with pytest.raises(ValueError, match="normalise"):
        sum_abs_diff(np.full((30, 30), 1e306), np.full((30, 30), -1e306))


def test_normalized_correlation_is_opencvs_tm_ccoeff_normed():
    a, b = GALLERY[0].astype(np.float32), GALLERY[1].astype(np.float32)
    expected = cv2.matchTemplate(a, b, cv2.TM_CCOEFF_NORMED)[0, 0]
    assert normalized_correlation(a, b) == pytest.approx(float(expected), abs=1e-5)
    assert normalized_correlation(a, 3 * a + 7) == pytest.approx(1.0)
    assert np.isnan(normalized_correlation(np.ones((4, 4)), a[:4, :4]))
    for scale in (1e-200, 1e200, 1e300):
        assert normalized_correlation(np.float64(scale) * a, b) == pytest.approx(
            float(expected), abs=1e-5)


# ------------------------------------------------------------------------- face sets


def _load(name):
    if name == "ORL":
        if not (ORL / "s1" / "1.pgm").is_file():
            pytest.skip(f"the ORL faces are not at {ORL} (40 folders s1..s40 of 10 PGM photos)")
        return np.stack([np.stack([iio.imread(ORL / f"s{s}" / f"{k}.pgm") for k in (1, 2)])
                         for s in range(1, 41)])
    people = sorted(AR.glob("s*"))[:40] if AR.is_dir() else []
    if not people:
        pytest.skip(f"the AR faces are not at {AR} (folders sNNN of 14 PNG images)")
    return np.stack([np.stack([iio.imread(f) for f in sorted(p.glob("*.png"))[:2]])
                     for p in people])


@pytest.fixture(scope="module", params=["ORL", "AR"])
def faces(request):
    return request.param, _load(request.param)


def test_the_decision_meets_its_error_targets_on_every_face_set(faces):
    """The benchmark's decision targets (docs/matching.md), on 40 people of each set."""
    name, images = faces
    gallery = list(images[:, 0])
    off = ~np.eye(len(gallery), dtype=bool)
    for sigma, least in ((0, 1.0), (20, 0.99), (40, 0.9)):
        probes = [add_noise(g, sigma, seed=k) for k, g in enumerate(gallery)]
        batch = identify_many(probes, gallery, scheduler="synchronous", progress=False)
        assert np.diag(batch.is_match).mean() >= least, (name, sigma)
        if sigma == 0:  # measured 0 % (ORL) and 0.01 % (AR, all 99 people)
            assert batch.is_match[off].mean() <= 0.01, name
        if sigma <= 20:
            np.testing.assert_array_equal(batch.best, np.arange(len(gallery)))
            pos, neg = np.diag(batch.scores), batch.scores[off]
            assert (pos[:, None] > neg[None]).mean() >= 0.99  # ROC AUC


def test_other_photos_are_ranked_as_in_the_benchmark(faces):
    name, images = faces
    batch = identify_many(list(images[:, 1]), list(images[:, 0]), scheduler="synchronous",
                          progress=False)
    rate = np.mean(batch.best == np.arange(len(images)))
    # measured 90 % / 97.5 % of these 40 probes; the benchmark, all photos: 78.1 % / 77.9 %
    assert rate >= {"ORL": 0.85, "AR": 0.925}[name]


def test_the_decision_table_in_the_docs_is_the_benchmarks():
    """docs/matching.md's table is written by benchmarks/bench_matching.py, not by hand."""
    pattern = r"<!-- begin decision-table -->\n(.*?)\n<!-- end decision-table -->"
    doc = re.search(pattern, (ROOT / "docs" / "matching.md").read_text(encoding="utf-8"), re.S)
    assert doc, "docs/matching.md lost its decision table markers"
    report = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    assert doc.group(1).strip() in report, (
        "docs/matching.md's decision table is stale: run benchmarks/bench_matching.py")


def test_large_images_are_compared_one_at_a_time_with_progress_after_each():
    """Past the kernel's bytes a block is one image: progress (and a widget's Cancel)
    comes after each comparison, not after the whole gallery; the numbers do not change."""
    from napari_moire.matching._pairs import block_size
    from napari_moire.matching._settings import settings

    assert block_size(settings((112, 92), 3.0)) == 64
    assert block_size(settings((512, 512), 3.0)) == 1
    images = [ndimage.gaussian_filter(np.random.default_rng(k).random((512, 512)), 1.5) * 255
              for k in range(3)]
    calls = []
    probe = add_noise(images[1], 10.0, seed=0)
    result = identify(probe, images, progress=lambda *a: calls.append(a))
    done = [d for d, total in calls]
    assert {total for _, total in calls} == {3} and done == sorted(done) and done[-1] == 3
    assert sorted(set(done)) == [0, 1, 2, 3]
    rotations = len(settings((512, 512), 3.0).rotations)
    assert len(calls) >= 3 * 2 + rotations + 3 * rotations  # no long step without a call
    assert result.best == 1 and result.found
    assert result.scores[1] == pytest.approx(match(probe, images[1]).score, rel=1e-6)
