"""A "found" must be right: every reproduction of the trust issue, as a regression test.

Each case is either answered correctly or not found with a reason; unrelated inputs are
never found. Inputs come from numpy's default_rng and scikit-image, not from the
package's own generators, so that nothing here is tuned to them.
"""

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from skimage import data
from skimage.color import rgb2gray

import napari_moire as nm
from napari_moire import disparity
from napari_moire.cli import main
from napari_moire.rings import MIN_CONFIDENCE, MIN_EXCESS, SIGNIFICANCE, RingEvidence


def right_or_not_found(result, truth, tol):
    if result.found:
        assert abs(result.disparity - truth) < tol, result
    else:
        assert np.isnan(result.disparity) and result.reason.startswith(("no ", "ambiguous"))


@pytest.fixture(scope="module")
def motorcycle():
    left, right, gt = data.stereo_motorcycle()
    return rgb2gray(left), rgb2gray(right), gt


def test_motorcycle_region_is_right_or_not_found(motorcycle):
    left, right, gt = motorcycle
    labels = np.zeros(left.shape, int)
    labels[40:140, 40:140] = 1
    truth = float(np.median(gt[40:140, 40:140][np.isfinite(gt[40:140, 40:140])]))
    region = nm.measure_disparity(left, right, labels=labels).regions[1]
    right_or_not_found(region, truth, 0.5)
    if region.found:
        assert abs(region.vector[0]) < 1.0


def test_a_photo_shifted_by_whole_pixels_is_measured_in_a_region(motorcycle):
    left = motorcycle[0]
    shifted = np.zeros_like(left)
    shifted[:, :-9] = left[:, 9:]  # right[:, x] == left[:, x + 9]: disparity +9
    labels = np.zeros(left.shape, int)
    labels[40:140, 40:140] = 1
    region = nm.measure_disparity(left, shifted, labels=labels).regions[1]
    assert region.found and region.disparity == pytest.approx(9.0, abs=0.05)
    crop = nm.measure_disparity(left[40:140, 40:140], shifted[40:140, 40:140])
    assert crop.found and crop.disparity == pytest.approx(9.0, abs=0.05)


def test_blank_and_nearly_blank_images_are_not_found():
    rng = np.random.default_rng(1)
    dots = rng.random((128, 128)) < 0.05
    blank = np.zeros((128, 128), bool)
    few = blank.copy()
    few[[10, 50, 90], [10, 60, 30]] = True
    for left, right in ((blank, dots), (few, dots), (dots, blank), (dots, few)):
        for guess in (None, (0.0, 2.0)):
            result = nm.measure_disparity(left, right, guess=guess)
            assert not result.found and "dots, at least" in result.reason
    labels = np.zeros((128, 128), int)
    labels[:40, :40] = 1
    left = dots.copy()
    left[:40, :40] = False
    region = nm.measure_disparity(left, dots, labels=labels).regions[1]
    assert not region.found and region.chance == 0 and "left image has 0 dots" in region.reason


def test_sparse_unrelated_dots_are_never_found():
    rng = np.random.default_rng(2)
    found = sum(nm.measure_disparity(rng.random((128, 128)) < 0.005,
                                     rng.random((128, 128)) < 0.005).found for _ in range(200))
    assert found == 0


def patch_on_flat(rng, size=128, side=24):
    image = np.full((size, size + 10), 0.5)
    r0 = (size - side) // 2
    image[r0:r0 + side, r0:r0 + side] = rng.random((side, side))
    return image


def test_a_textured_patch_on_a_flat_background_is_right_or_not_found():
    rng = np.random.default_rng(3)
    for _ in range(20):
        big = patch_on_flat(rng)
        left, right = big[:, 3:131], big[:, 0:128]  # right[:, x] == left[:, x - 3]
        right_or_not_found(nm.measure_disparity(left, right), -3.0, 0.05)


def test_different_patches_on_a_flat_background_are_never_found():
    rng = np.random.default_rng(4)
    for size in (128, 256):
        found = sum(nm.measure_disparity(patch_on_flat(rng, size)[:, :size],
                                         patch_on_flat(rng, size)[:, :size]).found
                    for _ in range(50))
        assert found == 0


def test_a_noiseless_periodic_texture_is_ambiguous_not_answered():
    yy, xx = np.mgrid[0:128, 0:168]
    pattern = np.sin(2 * np.pi * xx / 23) + np.sin(2 * np.pi * yy / 17)
    for shift in (5, 16, 30):
        result = nm.measure_disparity(pattern[:, 40:], pattern[:, 40 - shift:168 - shift])
        # Any answer would be one of shift + k·23 picked arbitrarily.
        assert not result.found, result


def test_a_sparse_periodic_texture_beyond_the_search_range_is_ambiguous_not_aliased():
    # 48² tiles of a period-17 × 14 texture moved 11 px, beyond the search range (6 px):
    # the σ = 1 px dots are too few, and the bright and dark dots found the alias
    # +5.9 px (11 − 17) at 17 sd when their rival was looked for at repeats up to
    # 12 px only; the period (17 px) is within half the tile
    yy, xx = np.mgrid[0:48, 0:88]
    pattern = np.sin(2 * np.pi * xx / 17) + np.sin(2 * np.pi * yy / 14)
    for seed in range(5):
        rng = np.random.default_rng(seed)
        left, right = (pattern[:, s:s + 48] + rng.normal(0, 6 / 255, (48, 48))
                       for s in (20, 9))
        result = nm.measure_disparity(left, right)
        assert not result.found and result.reason.startswith(disparity.RIVAL), result
        # both disparities named: the alias (17 − 11 px) and its repeat a period (14 px)
        # above or below
        named = re.search(r"\(([-+.\d]+), vertical ([-+.\d]+) px, against ([-+.\d]+), "
                          r"vertical ([-+.\d]+) px\)", result.reason)
        rival, rival_rows, alias, alias_rows = map(float, named.groups())
        assert abs(alias - 6) < 0.5 and abs(alias_rows) < 0.5, result.reason
        assert abs(rival - 6) < 0.5 and abs(abs(rival_rows) - 14) < 0.5, result.reason
        assert "on the bright and dark dots" in result.reason
        # a search range that reaches the period refuses it on the fine dots alike
        wide = nm.measure_disparity(left, right, max_disparity=20)
        assert not wide.found and wide.reason.startswith(disparity.RIVAL), wide


def test_two_surfaces_2_px_apart_are_ambiguous_not_averaged():
    cam = data.camera() / 255.0
    left = cam[200:328, 200:328]
    halves = np.hstack([cam[200:328, 204:332][:, :64], cam[200:328, 206:334][:, 64:]])
    # One fit between d = 4 and d = 6 pairs the dots of both halves within 1.5 px.
    blend = nm.measure_disparity(left, halves)
    assert not blend.found and blend.reason.startswith("ambiguous: a blend of two"), blend
    # A single shift of the same view stays found, and right.
    single = nm.measure_disparity(left, cam[200:328, 204:332])
    assert single.found and abs(single.disparity - 4.0) < 0.1, single


def test_a_period_2_checkerboard_is_ambiguous_not_averaged():
    yy, xx = np.mgrid[0:128, 0:132]
    board = ((yy // 2 + xx // 2) % 2).astype(float)
    # Shifted by one period: the answers (±2, 0), (0, ±2) lie 2.8 px apart, and a fit
    # at their midpoint (−1, −1) pairs every dot within 1.5 px.
    result = nm.measure_disparity(board[:, 4:], board[:, 2:130])
    assert not result.found and result.reason.startswith("ambiguous"), result


@pytest.mark.parametrize("angle", [45.0, 70.0, 89.999, -60.0])
def test_unrelated_noise_at_large_angles_is_never_found(angle):
    rng = np.random.default_rng(5)
    assert not any(nm.measure_disparity(rng.random((128, 128)), rng.random((128, 128)),
                                        angle=angle).found for _ in range(30))


def test_a_plain_photograph_holds_no_ring_centre(tmp_path, capsys):
    import imageio.v3 as iio

    path = tmp_path / "astronaut.png"
    iio.imwrite(path, data.astronaut())
    assert main(["center", str(path)]) == 3
    assert "no rings" in capsys.readouterr().out
    for photo in (data.camera(), rgb2gray(data.coffee()), data.brick()):
        assert not nm.find_ring_centers(nm.to_dots(photo)).found


ANGLES = [0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 13.0, 20.0, 30.0, 45.0, 60.0, 75.0, 89.999, -5.0, -45.0]


@pytest.mark.parametrize("angle", ANGLES)
def test_an_image_against_itself_is_found_at_every_angle(angle):
    for image in (rgb2gray(data.astronaut())[::2, ::2], data.camera()[::2, ::2]):
        result = nm.measure_disparity(image, image, angle=angle)
        assert result.found, (angle, result.reason)
        assert abs(result.disparity) < 1e-6 and abs(result.vector[0]) < 1e-6


@pytest.mark.parametrize("shift", [2, 3])
@pytest.mark.parametrize("density", [0.02, 0.05, 0.1])
def test_a_photo_against_its_shifted_copy_is_found(shift, density):
    rgba = data.astronaut()[100:356, 100:356 + shift]
    rgba = np.concatenate([rgba, np.full(rgba.shape[:2] + (1,), 255, rgba.dtype)], axis=-1)
    left, right = rgba[:, shift:], rgba[:, :-shift]  # right[:, x] == left[:, x - shift]
    for a, b in ((left, right), (rgb2gray(left[..., :3]), rgb2gray(right[..., :3]))):
        result = nm.measure_disparity(a, b, density=density)
        assert result.found and result.disparity == pytest.approx(-shift, abs=0.01)


def test_the_acceptance_rule_has_one_home_and_needs_every_criterion():
    strong = RingEvidence(support=200, chance=40.0, spread=np.sqrt(40.0), bases=220)
    assert strong.accepted and strong.confidence == pytest.approx(160 / 180)
    weak_sd = RingEvidence(support=40 + int(SIGNIFICANCE * np.sqrt(40)) - 1, chance=40.0,
                           spread=np.sqrt(40.0), bases=400)
    assert "sd" in weak_sd.reason()
    few = RingEvidence(support=int(MIN_EXCESS), chance=0.5, spread=1.0, bases=12)
    assert "too few dots" in few.reason()
    diluted = RingEvidence(support=1800, chance=1600.0, spread=40.0, bases=4000)
    assert diluted.confidence < MIN_CONFIDENCE and "explains only" in diluted.reason()
    assert "no dots" in RingEvidence.none().reason()


MOON = data.moon() / 255.0  # low contrast: sensor noise moves its fine blobs


def noisy_views(rng, shift, noise, size=48):
    """A moon tile and the same view moved by a sub-pixel `shift` (Fourier shift:
    ``right[:, x] == left[:, x + shift]``), each with its own noise of `noise` gray levels."""
    r, c = rng.integers(0, MOON.shape[0] - size), rng.integers(0, MOON.shape[1] - size - 16)
    base = MOON[r:r + size, c:c + size + 16]
    freq = np.fft.fftfreq(base.shape[1])[None, :]
    moved = np.real(np.fft.ifft2(np.fft.fft2(base) * np.exp(2j * np.pi * freq * shift)))
    return tuple(view[:, 8:8 + size] + rng.normal(0, noise / 255, (size, size))
                 for view in (base, moved))


def test_coarse_dots_answer_where_noise_moves_the_fine_ones():
    rng = np.random.default_rng(0)
    results = [nm.measure_disparity(*noisy_views(rng, 1.3, 2.0)) for _ in range(16)]
    found = [r for r in results if r.found]
    coarse = [r for r in found if "on the coarse dots (σ = 2 px" in r.reason]
    # measured: 15 of 16 found, 9 of them on the coarse dots, |err| at most 0.64 px
    assert len(found) >= 12 and len(coarse) >= 6
    assert all(abs(r.disparity - 1.3) < 1.0 for r in found)
    assert np.median([abs(r.disparity - 1.3) for r in found]) < 0.3


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1.0, 89.0), st.sampled_from([-1, 1]),
       st.sampled_from(["noise", "dots", "patch", "noisy tiles"]))
def test_no_found_result_on_unrelated_inputs(seed, angle, sense, kind):
    rng = np.random.default_rng(seed)
    noise = rng.uniform(0, 4 / 255)

    def make():
        if kind == "noise":
            return rng.random((96, 96))
        if kind == "dots":
            return rng.random((96, 96)) < rng.uniform(0.005, 0.2)
        if kind == "noisy tiles":  # where the coarse dots get their second chance
            r, c = rng.integers(0, MOON.shape[0] - 48, 2)
            return MOON[r:r + 48, c:c + 48] + rng.normal(0, noise, (48, 48))
        return patch_on_flat(rng, 96, int(rng.integers(8, 30)))[:, :96]

    result = nm.measure_disparity(make(), make(), angle=sense * angle)
    assert not result.found, result


def test_second_chances_answer_noisy_tiles_that_the_fine_and_coarse_dots_refuse():
    rng = np.random.default_rng(0)
    results = [nm.measure_disparity(*noisy_views(rng, 1.3, 3.0)) for _ in range(32)]
    found = [r for r in results if r.found]
    # answered by a chance after the σ = 1 and 2 px dots: refused without the ladder
    between = [r for r in found if "on the coarse dots (σ = 1." in r.reason]
    kinds = [r for r in found if "bright and dark dots" in r.reason]
    later = between + kinds
    # measured: 31 of 32 found (17 without the ladder), 14 of them by the ladder (9 on the
    # bright and dark dots, 5 on the σ = 1.41 and 1.68 px ones), |err| at most 0.56 px,
    # median 0.10 px
    assert len(found) >= 27 and len(later) >= 10 and len(between) >= 3
    # the bright and dark dots' answer refitted on the bright dots of all 5 scales alone
    assert all(re.search(r"(averaged over the dots of [1-5] of 5 scales|no fit on the dots of "
                         r"the 5 scales accepts it)$", r.reason) for r in kinds)
    assert all(abs(r.disparity - 1.3) < 0.8 for r in found)
    assert np.median([abs(r.disparity - 1.3) for r in found]) < 0.2
    # a refusal keeps the fine dots' reason and evidence
    assert all(r.reason.startswith(("no rings", "ambiguous")) and r.support > 0
               for r in results if not r.found)


def test_unrelated_noisy_tiles_stay_unanswered_after_every_second_chance(monkeypatch):
    # two moon tiles at least 40 px apart, each with its own noise: every one of them is
    # refused by the fine dots and so goes through every second chance
    rng = np.random.default_rng(3)
    for _ in range(60):
        while True:
            rows, cols = (rng.integers(0, n - 48, 2) for n in MOON.shape)
            if np.hypot(rows[0] - rows[1], cols[0] - cols[1]) >= 40:
                break
        noise = rng.uniform(0, 4 / 255)
        a, b = (MOON[r:r + 48, c:c + 48] + rng.normal(0, noise, (48, 48))
                for r, c in zip(rows, cols, strict=True))
        result = nm.measure_disparity(a, b, angle=5.0)
        assert not result.found, result.reason
        assert result.reason.startswith(("no rings", "ambiguous"))
        # the refusal is the fine dots' own, as without the second chances
        monkeypatch.setattr(disparity, "RETRIED", ())
        fine = nm.measure_disparity(a, b, angle=5.0)
        monkeypatch.undo()
        assert repr(result) == repr(fine)
