"""Moiré disparity on real stereo tiles against phase correlation, scene by scene.

Protocol: 48 × 48 tiles (stride 24) of the left view whose ground truth is at least
90 % known and fronto-parallel (std < 0.5 px); the right tile is cut at the true
whole-pixel shift plus a random error of −2 … +2 px, so the residual disparity is up
to 2.5 px. ``measure_disparity(left_tile, right_tile, angle=5)`` measures it; "no
answer" counts as an infinite error. Peers on the same tiles in the same run:
``skimage.registration.phase_cross_correlation`` (upsample 100, its default
normalisation) and ``cv2.phaseCorrelate``.

The ablation splits napari-moire's answer into its stages on the same tiles and the same
dots (``dot_positions``, the "blobs" that ``measure_disparity`` uses): the fixed-point
vote peak alone (integer: the coarse step), the fit of the ring centre alone (started
from zero disparity, no votes), the fit from the vote peak on the σ = 1 px dots alone
(one scale, ``measure_points``), and that fit averaged over the dots of every scale of
``BLOB_SCALES`` (the number napari-moire reports). A paired bootstrap over the tiles
gives how far the difference to phase correlation is from noise, and the signed median
errors show what both methods share (a scene's ground truth offset from its images). Two
controls say what limits the number: the same tiles with the right tile made from the
left view itself, moved by a known sub-pixel shift (the measurement without a second
view's differences), and both methods scored against the mean of the tile's ground truth
instead of its median (they differ where a tile holds two ground-truth levels).

Whether a gap is the methods' or the ground truth's (Tsukuba's is integer, so every
residual of the protocol is a whole number): each method's sub-pixel response (the slope
of its answer against a known sub-pixel shift of the right view; below 1 is pixel
locking, which integer residuals would reward), the cut spread (how much the protocol's
whole-pixel cut, rather than the tile, changes an answer), each method's spread once its
own bias is taken out, what napari-moire's error follows (dots, texture), and the tiles
split into one ground-truth level and the rest, with a reference of another kind (direct
ZNCC of the tile against the whole right view, sub-pixel by cubic-spline sampling).

Sensor noise: the same tiles and controls with independent Gaussian noise of NOISE_LEVELS
gray levels (of 255) added to each tile, napari-moire against skimage PC; napari-moire
with its fine dots only (the answers found on the σ = 1 px blobs, without the second
chances on the other scales' and the dark blobs; still averaged over scales) and as it
reports.

Run: ``python benchmarks/bench_real_tiles.py`` (``--quick`` for every 4th tile).
Writes the ``bench_real_tiles`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage
from scipy.stats import spearmanr
from skimage.color import rgb2gray
from skimage.registration import phase_cross_correlation

sys.path.insert(0, str(Path(__file__).resolve().parent))
import napari_moire as nm  # noqa: E402
from _report import table, write_section  # noqa: E402
from _scenes import scenes  # noqa: E402
from napari_moire.disparity import default_max_disparity, measure_points  # noqa: E402
from napari_moire.dots import dot_positions  # noqa: E402
from napari_moire.geometry import image_center  # noqa: E402
from napari_moire.rings import known_apart, offset_votes  # noqa: E402

TILE, STRIDE, ANGLE = 48, 24, 5.0



def tiles(gt, rng, every=1):
    """(row, col, residual-free true disparity, cut shift) of the protocol's tiles."""
    out = []
    rows, cols = gt.shape
    k = 0
    for r in range(0, rows - TILE + 1, STRIDE):
        for c in range(0, cols - TILE + 1, STRIDE):
            patch = gt[r:r + TILE, c:c + TILE]
            known = np.isfinite(patch)
            if known.mean() < 0.9 or np.std(patch[known]) >= 0.5:
                continue
            truth = float(np.median(patch[known]))
            shift = int(round(truth)) + int(rng.integers(-2, 3))
            if c - shift < 0 or c - shift + TILE > cols:
                continue
            if k % every == 0:
                out.append((r, c, truth, shift))
            k += 1
    return out


def phase_skimage(left, right):
    shift, _, _ = phase_cross_correlation(left, right, upsample_factor=100)
    return float(shift[1])  # moving (right) shifted by +d registers with left


def phase_cv2(left, right):
    (dx, _), _ = cv2.phaseCorrelate(left.astype(np.float64), right.astype(np.float64))
    return float(-dx)


def moire_stages(left, right):
    """The stages of measure_disparity on one tile pair, on its own dots: the vote
    peak alone, the fit alone (from zero disparity), the fit from the vote peak on the
    σ = 1 px dots alone (one scale: no average over BLOB_SCALES), and those dots."""
    points_l, points_r = dot_positions(left), dot_positions(right)
    reach = default_max_disparity(left.shape, ANGLE)
    votes = offset_votes(points_l, points_r, reach)
    coarse = float(votes.best()[0][1])
    alone = nm.measure_disparity(left, right, angle=ANGLE, guess=(0.0, 0.0))
    one = measure_points(points_l, points_r, ANGLE, image_center(left.shape), reach)
    return (coarse, alone.disparity if alone.found else np.nan,
            one.disparity if one.found else np.nan, points_l, points_r)


def fitted_pair_offsets(points_l, points_r, vector):
    """Horizontal offsets p − r of the pairs the fitted field explains, in the left dots'
    order (the reported fit is their mean: with a known rotation, a partner within the
    tolerance of A(p − δ − c) + c is one within it of p − δ)."""
    pairing = known_apart(points_l, points_r)
    ok, partner = pairing.find(pairing.bases - vector, pairing.tolerance)
    return pairing.bases[ok, 1] - partner[ok, 1]


def pair_offsets_median(points_l, points_r, vector):
    """Median of :func:`fitted_pair_offsets` (NaN without pairs)."""
    offsets = fitted_pair_offsets(points_l, points_r, vector)
    return float(np.median(offsets)) if len(offsets) else np.nan


def split_half_noise(points_l, points_r, vector):
    """Half the difference of the mean offsets of two interleaved halves of the fitted
    pairs (every other pair in raster order): the standard error that the pairs' own
    scatter (per-dot localisation noise, chance pairs) puts into their mean, without
    what all of a tile's pairs share (the views' differences, the ground truth)."""
    offsets = fitted_pair_offsets(points_l, points_r, vector)
    half = len(offsets) // 2
    if half < 2:
        return np.nan
    return abs(offsets[0:2 * half:2].mean() - offsets[1:2 * half:2].mean()) / 2


def _check_signs():
    rng = np.random.default_rng(0)
    scene = rng.random((48, 60))
    left, right = scene[:, 5:53], scene[:, 7:55]  # right[:, x] = left[:, x + 2]
    for name, fn in (("skimage", phase_skimage), ("cv2", phase_cv2)):
        assert abs(fn(left, right) - 2.0) < 0.2, (name, fn(left, right))


def summarize(errors):
    e = np.asarray(errors, dtype=np.float64)
    answered = np.isfinite(e)
    return {
        "median": float(np.median(np.where(answered, np.abs(e), np.inf))),
        "no_answer": 1.0 - answered.mean(),
        "within_05": float((np.abs(e[answered]) <= 0.5).sum() / len(e)),
        "gross": float((np.abs(e[answered]) > 1.0).sum() / max(answered.sum(), 1)),
    }


def signed_median(errors):
    """Median of the answered signed errors (a bias both methods share is the scene's)."""
    e = np.asarray(errors, dtype=np.float64)
    return float(np.median(e[np.isfinite(e)]))


def paired_gap(errors_a, errors_b, rng, draws=2000):
    """median|a| − median|b| over the tiles and its 90 % interval from a paired
    bootstrap of the tiles (no answer: infinite error)."""
    a = np.abs(np.where(np.isfinite(errors_a), errors_a, np.inf))
    b = np.abs(np.where(np.isfinite(errors_b), errors_b, np.inf))
    picks = rng.integers(0, len(a), (draws, len(a)))
    gaps = np.median(a[picks], axis=1) - np.median(b[picks], axis=1)
    lo, hi = np.percentile(gaps, [5, 95])
    return float(np.median(a) - np.median(b)), float(lo), float(hi)


def limits_row(name, errs, rng):
    """One row of the limits table: the gap to skimage PC, both biases, the median of
    pairs, the same-view control, and both methods against the ground truth's mean."""
    gap, lo, hi = paired_gap(errs["moire"], errs["skimage"], rng)
    return [name, f"{gap:+.3f} ({lo:+.3f} … {hi:+.3f})", f"{signed_median(errs['moire']):+.3f}",
            f"{signed_median(errs['skimage']):+.3f}", f"{summarize(errs['median'])['median']:.3f}",
            f"{summarize(errs['control'])['median']:.3f}",
            f"{summarize(errs['control_skimage'])['median']:.3f}",
            f"{summarize(errs['moire_vs_mean'])['median']:.3f}",
            f"{summarize(errs['skimage_vs_mean'])['median']:.3f}"]


#: Columns of padding (reflected) around a view shifted for the control.
PAD = 8


def shifted_view(gray, shift):
    """`gray` padded by PAD columns each side and moved by a sub-pixel `shift` (Fourier
    shift theorem): ``out[:, PAD + x] == gray[:, x + shift]``."""
    padded = np.pad(gray, ((0, 0), (PAD, PAD)), mode="reflect")
    freq = np.fft.fftfreq(padded.shape[1])[None, :]
    return np.real(np.fft.ifft2(np.fft.fft2(padded) * np.exp(2j * np.pi * freq * shift)))


def control_tiles(left, r, c, error, fraction):
    """The control's tile pair: the right tile is the left view itself moved by a known
    sub-pixel `fraction` and cut `error` px off (no second view), and its residual."""
    lt = left[r:r + TILE, c:c + TILE]
    rt = shifted_view(left, fraction)[r:r + TILE, PAD + c - error:PAD + c - error + TILE]
    return lt, rt, fraction - error  # rt[:, x] == lt[:, x + residual]


def control_errors(lt, rt, residual):
    """Errors of napari-moire and skimage PC on the control's tile pair."""
    result = nm.measure_disparity(lt, rt, angle=ANGLE)
    return ((result.disparity if result.found else np.nan) - residual,
            phase_skimage(lt, rt) - residual)


#: Known sub-pixel shifts (px) added to the right view to probe each method's sub-pixel
#: response (1 = the answer follows the shift: no pull toward whole pixels).
FRACTIONS = (-0.4, -0.2, 0.0, 0.2, 0.4)
#: Whole-pixel cut errors (px) of the cut-consistency probe: the protocol's whole range.
CUTS = (-2, -1, 0, 1, 2)
#: A tile is "one surface" when this share of its known ground truth lies within
#: SURFACE_TOL px of the median (the protocol's truth); else it holds two levels.
SURFACE_SHARE, SURFACE_TOL = 0.9, 0.25


#: Standard deviations (gray levels of 255) of the sensor noise added to both tiles.
NOISE_LEVELS = (1, 2, 4)


def moire_answer(result):
    """napari-moire's answer (NaN: none) and its answer from the fine dots alone (NaN where
    only a second chance, on the coarse or on the bright and dark dots, found rings)."""
    final = result.disparity if result.found else np.nan
    second = "coarse dots" in result.reason or "bright and dark dots" in result.reason
    return final, np.nan if second else final


def noisy_errors(lt, rt, residual, sigma, rng):
    """Errors of napari-moire (as reported, fine dots only) and skimage PC with independent
    noise of `sigma` gray levels added to each tile."""
    a = lt + rng.normal(0.0, sigma / 255, lt.shape)
    b = rt + rng.normal(0.0, sigma / 255, rt.shape)
    final, fine = moire_answer(nm.measure_disparity(a, b, angle=ANGLE))
    return final - residual, fine - residual, phase_skimage(a, b) - residual


def methods(left_tile, right_tile):
    """napari-moire (NaN: no answer), skimage PC and cv2 PC on one tile pair."""
    result = nm.measure_disparity(left_tile, right_tile, angle=ANGLE)
    return (result.disparity if result.found else np.nan, phase_skimage(left_tile, right_tile),
            phase_cv2(left_tile, right_tile))


def subpixel_slopes(left, views, r, c, shift):
    """Per method, the slope of the answer against a known shift f of the right view
    (`views`: the right view moved by each of FRACTIONS, :func:`shifted_view`, so that the
    disparity becomes d + f); NaN where napari-moire leaves a fraction unanswered."""
    answers = np.array([methods(left[r:r + TILE, c:c + TILE],
                                view[r:r + TILE, PAD + c - shift:PAD + c - shift + TILE])
                        for view in views])
    return [np.polyfit(FRACTIONS, a, 1)[0] if np.isfinite(a).all() else np.nan
            for a in answers.T]


def cut_spread(left, right, r, c, truth):
    """Per method, the standard deviation over the CUTS of the tile's disparity (the answer
    plus the cut): what the protocol's cut changes in an answer, with no ground truth."""
    cols = right.shape[1]
    out = []
    for err in CUTS:
        shift = int(round(truth)) + err
        if c - shift < 0 or c - shift + TILE > cols:
            return [np.nan] * 3
        out.append(np.array(methods(left[r:r + TILE, c:c + TILE],
                                    right[r:r + TILE, c - shift:c - shift + TILE])) + shift)
    return list(np.std(out, axis=0))


def direct_zncc(left, right, r, c, shift):
    """Reference sub-pixel disparity of a tile (residual to `shift`): the d that maximises the
    zero-mean NCC of the left tile with the whole right view sampled at x − d (cubic
    spline, so no tile edge), searched over the protocol's ±2.5 px, then to 0.005 px."""
    tile = left[r:r + TILE, c:c + TILE]
    rows, cols = np.mgrid[r:r + TILE, c:c + TILE].astype(np.float64)
    a = tile - tile.mean()
    coeffs = ndimage.spline_filter(right, order=3)

    def cost(d):
        b = ndimage.map_coordinates(coeffs, [rows, cols - d], order=3, prefilter=False,
                                    mode="reflect")
        b = b - b.mean()
        return -float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))

    coarse = np.arange(shift - 2.5, shift + 2.5 + 1e-9, 0.05)
    best = coarse[np.argmin([cost(d) for d in coarse])]
    fine = np.arange(best - 0.05, best + 0.05 + 1e-9, 0.005)
    return float(fine[np.argmin([cost(d) for d in fine])]) - shift


def one_surface(patch, truth):
    """Whether a tile's known ground truth is one level (see SURFACE_SHARE)."""
    known = patch[np.isfinite(patch)]
    return bool(np.mean(np.abs(known - truth) <= SURFACE_TOL) >= SURFACE_SHARE)


def run(every=1, seed=0):
    _check_signs()
    rng = np.random.default_rng(seed)
    control_rng = np.random.default_rng(seed + 1)  # the protocol's draws stay as they were
    noise_rng = np.random.default_rng(seed + 3)
    results, probes = {}, {}
    conf_rows = []
    for name, left_rgb, right_rgb, gt in scenes():
        left, right = rgb2gray(left_rgb), rgb2gray(right_rgb)
        errs = {k: [] for k in ("moire", "coarse", "alone", "one_scale", "median", "skimage",
                                "cv2",
                                "control", "control_skimage", "moire_vs_mean",
                                "skimage_vs_mean", "zncc", "fine_only")}
        for level in NOISE_LEVELS:
            for kind in ("noisy", "noisy_fine", "noisy_skimage", "noisy_control",
                         "noisy_control_fine", "noisy_control_skimage"):
                errs[f"{kind}_{level}"] = []
        probe = {"slopes": [], "cut_spread": [], "one_surface": [], "dots": [], "texture": [],
                 "split_half": []}
        views = [shifted_view(right, f) for f in FRACTIONS]
        times = {k: 0.0 for k in ("moire", "skimage", "cv2")}
        for r, c, truth, shift in tiles(gt, rng, every):
            lt = left[r:r + TILE, c:c + TILE]
            rt = right[r:r + TILE, c - shift:c - shift + TILE]
            residual = truth - shift
            t0 = time.perf_counter()
            result = nm.measure_disparity(lt, rt, angle=ANGLE)
            times["moire"] += time.perf_counter() - t0
            final, fine = moire_answer(result)
            errs["fine_only"].append(fine - residual)
            coarse, alone, one_scale, points_l, points_r = moire_stages(lt, rt)
            errs["moire"].append(final - residual)
            errs["coarse"].append(coarse - residual)
            errs["alone"].append(alone - residual)
            errs["one_scale"].append(one_scale - residual)
            errs["median"].append((pair_offsets_median(points_l, points_r, result.vector)
                                   if result.found else np.nan) - residual)
            if result.found:
                conf_rows.append((name, result.confidence, abs(final - residual)))
            for key, fn in (("skimage", phase_skimage), ("cv2", phase_cv2)):
                t0 = time.perf_counter()
                errs[key].append(fn(lt, rt) - residual)
                times[key] += time.perf_counter() - t0
            known = gt[r:r + TILE, c:c + TILE]
            mean_residual = float(np.nanmean(known)) - shift
            errs["moire_vs_mean"].append(final - mean_residual)
            errs["skimage_vs_mean"].append(errs["skimage"][-1] + residual - mean_residual)
            pair = control_tiles(left, r, c, shift - int(round(truth)),
                                 float(control_rng.uniform(-0.5, 0.5)))
            control = control_errors(*pair)
            errs["control"].append(control[0])
            errs["control_skimage"].append(control[1])
            for level in NOISE_LEVELS:
                for prefix, (a, b, res) in (("noisy", (lt, rt, residual)),
                                            ("noisy_control", pair)):
                    for key, e in zip(("", "_fine", "_skimage"),
                                      noisy_errors(a, b, res, level, noise_rng), strict=True):
                        errs[f"{prefix}{key}_{level}"].append(e)
            errs["zncc"].append(direct_zncc(left, right, r, c, shift) - residual)
            probe["slopes"].append(subpixel_slopes(left, views, r, c, shift))
            probe["cut_spread"].append(cut_spread(left, right, r, c, truth))
            probe["one_surface"].append(one_surface(known, truth))
            probe["dots"].append(len(points_l))
            probe["split_half"].append(split_half_noise(points_l, points_r, result.vector)
                                       if result.found else np.nan)
            probe["texture"].append(float(np.std(lt)))
        results[name] = ({k: summarize(v) for k, v in errs.items()}, len(errs["moire"]), times,
                         errs)
        probes[name] = {k: np.array(v) for k, v in probe.items()}
        print(name, len(errs["moire"]), {k: round(v["median"], 3) for k, v in
                                         results[name][0].items()})
    return results, conf_rows, probes


def spread_row(name, errs, probe):
    """Bias-free spread of both methods and what napari-moire's error follows."""
    moire = np.asarray(errs["moire"])
    ok = np.isfinite(moire)

    def spread(e):
        e = np.asarray(e)[np.isfinite(e)]
        return f"{np.median(np.abs(e - np.median(e))):.3f}"

    return [name, spread(moire), f"{np.nanmedian(probe['split_half']):.3f}",
            spread(errs["skimage"]), f"{np.median(probe['dots']):.0f}",
            *(f"{spearmanr(np.abs(moire[ok]), probe[k][ok])[0]:+.2f}" for k in ("dots", "texture"))]


def surface_rows(results, probes, rng):
    """Rows of the one-surface / two-level table, scene by scene."""
    rows = []
    for name, (*_, errs) in results.items():
        for label, want in (("one level", True), ("mixed or sloped", False)):
            sel = probes[name]["one_surface"] == want
            if not sel.any():
                continue
            e = {k: np.asarray(errs[k])[sel] for k in ("moire", "skimage", "zncc")}
            gap, lo, hi = paired_gap(e["moire"], e["skimage"], rng)
            rows.append([name, int(sel.sum()), label,
                         *(f"{summarize(e[k])['median']:.3f}" for k in e),
                         *(f"{signed_median(e[k]):+.3f}" for k in e),
                         f"{gap:+.3f} ({lo:+.3f} … {hi:+.3f})"])
    return rows


def noise_rows(results):
    """Rows of the sensor-noise table, scene by scene and pooled, at each NOISE_LEVELS."""
    scored = [*((name, s) for name, (s, *_) in results.items()),
              ("pooled", pooled_summaries(results))]
    rows = []
    for name, s in scored:
        for level in NOISE_LEVELS:
            row = [name, level]
            for prefix in ("noisy", "noisy_control"):
                row += [f"{s[f'{prefix}_{level}']['median']:.3f}",
                        f"{100 * s[f'{prefix}_{level}']['no_answer']:.1f} %",
                        f"{100 * s[f'{prefix}_fine_{level}']['no_answer']:.1f} %",
                        f"{s[f'{prefix}_skimage_{level}']['median']:.3f}"]
            rows.append(row)
    return rows


def pooled_summaries(results):
    """:func:`summarize` of every error kind over the tiles of all scenes."""
    errs = [e for *_, e in results.values()]
    return {k: summarize(np.concatenate([e[k] for e in errs])) for k in errs[0]}


def report(results, conf_rows, probes, every, seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for name, (s, n, times, _) in results.items():
        rows.append([name, n,
                     f"{s['moire']['median']:.3f}", f"{100 * s['moire']['no_answer']:.1f} %",
                     f"{100 * s['moire']['gross']:.1f} %",
                     f"{s['skimage']['median']:.3f}", f"{100 * s['skimage']['within_05']:.0f} %",
                     f"{s['cv2']['median']:.3f}", f"{100 * s['cv2']['within_05']:.0f} %",
                     f"{times['moire'] / max(times['skimage'], 1e-9):.1f}×"])
    body = [
        "Protocol (the module docstring of the script): 48 × 48 tiles, stride 24, ground "
        "truth ≥ 90 % known and std < 0.5 px, right tile cut at the true whole-pixel shift "
        "plus −2 … +2 px; no answer counts as an infinite error in the median. "
        f"{'Every tile' if every == 1 else f'Every {every}th tile'}.",
        "",
        table(["scene", "tiles", "napari-moire median |err|", "no answer",
               "gross (> 1 px) among answers", "skimage PC median", "skimage ≤ 0.5 px",
               "cv2 PC median", "cv2 ≤ 0.5 px", "time vs skimage"], rows),
        "",
        "### Ablation: which stage gives the number",
        "",
        "The coarse step is the peak of the exact fixed-point votes of left–right dot pairs "
        "(an integer disparity); the Moiré stage fits the ring centre on every pair the "
        "rotation about it explains, on the σ = 1 px dots (one scale), then from that answer "
        "on the dots of each scale of `BLOB_SCALES` (σ = 1 to 2 px in quarter octaves), the "
        "fits averaged with weights their dots beyond chance: that is what "
        "`measure_disparity` reports (with its acceptance rule; the coarse column answers "
        "on every tile).",
        "",
        table(["scene", "coarse alone: median |err|", "coarse: gross",
               "Moiré fit alone (from 0): median |err|", "no answer",
               "coarse + Moiré fit, one scale (σ = 1 px): median |err|", "no answer",
               "coarse + Moiré fit over scales, fine dots only: median |err|", "no answer",
               "coarse + Moiré fit (reported): median |err|", "no answer"],
              [[name, f"{s['coarse']['median']:.3f}", f"{100 * s['coarse']['gross']:.1f} %",
                f"{s['alone']['median']:.3f}", f"{100 * s['alone']['no_answer']:.1f} %",
                f"{s['one_scale']['median']:.3f}",
                f"{100 * s['one_scale']['no_answer']:.1f} %",
                f"{s['fine_only']['median']:.3f}", f"{100 * s['fine_only']['no_answer']:.1f} %",
                f"{s['moire']['median']:.3f}", f"{100 * s['moire']['no_answer']:.1f} %"]
               for name, (s, n, _, _) in results.items()]),
        "",
        "The coarse step alone is an integer; the fit alone (from zero disparity, so "
        "within its reach only) and the fit from the coarse step give the sub-pixel "
        "number: the reported figure comes from the Moiré fit, averaged over the dot "
        "scales. One scale: the fit on the σ = 1 px dots alone (`measure_points`: no "
        "average over scales and no second chances; issue 9: the views' differences "
        "move all of one scale's pairs alike, benchmarks/study_tile_conversion.py). Fine "
        "dots only: the answers "
        "that the σ = 1 px blob dots found; where they find no rings or a rival, "
        "`measure_disparity` measures again on the blobs of the other scales (σ = 2 px "
        "first) and then on the bright and dark σ = 1 px blobs, each kind paired with its "
        "own (`SECOND_SCALES`, `rings.kinds_apart`), which the reported column includes.",
        "",
        "### Sensor noise",
        "",
        "The same tiles with independent Gaussian noise of σ gray levels (of 255) added to "
        "each tile of the pair: the real tiles, and the same-view control (the left view "
        "moved by a known sub-pixel shift, so the noise is the pair's only difference). "
        "napari-moire as reported, and with its fine dots only (no second chances; "
        "still averaged over scales); "
        "no answer counts as an infinite error in the median.",
        "",
        table(["scene", "noise (gray levels)", "real: napari-moire median |err|", "no answer",
               "fine dots only: no answer", "skimage PC median |err|",
               "control: napari-moire median |err|", "no answer",
               "fine dots only: no answer", "skimage PC median |err|"],
              noise_rows(results)),
        "",
        "### How far from noise, and what limits it",
        "",
        "Gap = napari-moire's median |err| minus skimage phase correlation's (negative: "
        "napari-moire ahead), with its 90 % interval from a paired bootstrap of the "
        "tiles (2000 draws). Signed medians: the bias of each method's answers; a bias "
        "both share is the ground truth's offset from the images, which no method "
        "removes. Median of pairs: the reported number is the mean offset of its pairs, "
        "pooled over the accepted scales; this column is the median of the σ = 1 px pairs "
        "at that answer; "
        "their median follows the dominant surface where a tile holds two surfaces "
        "about a pixel apart (Tsukuba's integer ground truth is the median of such a "
        "tile), at the cost of more noise elsewhere, which is why the mean is kept. "
        "Control: the same tiles, the right tile replaced by the left view itself moved "
        "by a random known −0.5 … +0.5 px (Fourier shift) and cut with the same whole-pixel "
        "error: what the sub-pixel measurement gives without a second view's differences. "
        "vs GT mean: median |err| against the mean of the tile's ground truth instead of "
        "its median (the protocol's truth); they differ where a tile holds two ground-truth "
        "levels, as half of Tsukuba's tiles do (its integer labels 5 and 6 in steps): the "
        "mean of the pairs follows the mean, phase correlation's peak the larger level.",
        "",
        table(["scene", "gap to skimage PC (90 % interval)", "napari-moire signed median",
               "skimage PC signed median", "median of pairs: median |err|",
               "control: napari-moire median |err|", "control: skimage PC median |err|",
               "vs GT mean: napari-moire", "vs GT mean: skimage PC"],
              [limits_row(name, e, rng) for name, e in
               [*((name, e) for name, (*_, e) in results.items()),
                ("pooled", {k: np.concatenate([e[k] for *_, e in results.values()])
                            for k in ("moire", "skimage", "median", "control",
                                      "control_skimage", "moire_vs_mean",
                                      "skimage_vs_mean")})]]),
        "",
        "### Is the gap the methods' or the ground truth's?",
        "",
        "Sub-pixel response: the right view moved by known shifts f of "
        f"{', '.join(f'{f:+.1f}' for f in FRACTIONS)} px (Fourier shift, so the tile's "
        "disparity becomes d + f), the slope of each method's answer against f, median over "
        "the tiles: 1 means the answer follows a sub-pixel shift; below 1, it is pulled "
        "toward whole pixels (pixel locking), which would favour a method on Tsukuba, whose "
        "ground truth and hence every residual of the protocol is a whole number. Cut "
        "spread: the same tile cut at each whole-pixel error of the protocol "
        f"({', '.join(f'{e:+d}' for e in CUTS)} px), the standard deviation of the tile's "
        "disparity (answer plus cut) over the cuts, median over the tiles: what the "
        "protocol's cut, rather than the tile, puts into an answer (no ground truth needed).",
        "",
        table(["scene", "sub-pixel slope: napari-moire", "skimage PC", "cv2 PC",
               "cut spread (px): napari-moire", "skimage PC", "cv2 PC"],
              [[name, *(f"{np.nanmedian(probes[name]['slopes'][:, m]):.2f}" for m in range(3)),
                *(f"{np.nanmedian(probes[name]['cut_spread'][:, m]):.3f}" for m in range(3))]
               for name in results]),
        "",
        "Bias or spread: spread is the median |err − signed median| of the answered tiles "
        "(the error left once each method's own bias in the scene is taken out; the bias is "
        "the signed median of the limits table above). What napari-moire's error follows: the "
        "Spearman rank correlation over the scene's answered tiles of its |err| with the "
        "number of dots of the left tile (`dot_positions`) and with the tile's texture (the "
        "standard deviation of its gray levels); negative: the error falls as the dots or "
        "the texture grow. Split-half noise: per answered tile, the fitted pairs (the "
        "σ = 1 px dots) split into two interleaved halves, half the difference of their mean "
        "offsets, median over the tiles: the part of napari-moire's spread that the pairs' "
        "own scatter (each dot's localisation noise, chance pairs) puts into their mean. What "
        "the spread has beyond it is shared by all of a tile's pairs (the two views' "
        "differences, the ground truth), which more precise dots do not remove; the dots "
        "of other scales remove part of it (the reported answer is averaged over "
        "`BLOB_SCALES`, the split halves use the σ = 1 px pairs alone).",
        "",
        table(["scene", "spread: napari-moire", "of it split-half noise", "skimage PC",
               "dots per tile (median)",
               "rank corr. of napari-moire |err| with dots", "with texture"],
              [spread_row(name, errs, probes[name]) for name, (*_, errs) in results.items()]),
        "",
        "One level: at least "
        f"{100 * SURFACE_SHARE:.0f} % of the tile's known ground truth within "
        f"{SURFACE_TOL} px of its median (the protocol's truth); mixed or sloped: the "
        "others (on Tsukuba, tiles across a step between two integer labels). Direct ZNCC: a "
        "reference of another kind, the sub-pixel disparity that maximises the zero-mean "
        "normalised cross-correlation of the left tile with the whole right view "
        "(cubic-spline sampling, so no tile edge), found by a search over the protocol's "
        "±2.5 px. Signed medians: where each method puts the tiles relative to the ground "
        "truth. Direct ZNCC and phase correlation both compare gray levels, so they can "
        "share an error that napari-moire does not have, or the reverse: their agreement "
        "is no ground truth. Gap as above (napari-moire minus skimage PC, 90 % interval).",
        "",
        table(["scene", "tiles", "tiles of", "napari-moire median |err|", "skimage PC",
               "direct ZNCC", "signed: napari-moire", "skimage PC", "direct ZNCC",
               "gap to skimage PC (90 % interval)"],
              surface_rows(results, probes, np.random.default_rng(seed + 2))),
        "",
        "### Calibration: gross errors among answers, by confidence",
        "",
    ]
    conf = np.array([c for _, c, _ in conf_rows]) if conf_rows else np.zeros(0)
    err = np.array([e for _, _, e in conf_rows]) if conf_rows else np.zeros(0)
    edges = [0.0, 0.2, 0.4, 0.6, 0.8, 1.01]
    crow = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (conf >= lo) & (conf < hi)
        crow.append([f"{lo:.1f}–{min(hi, 1.0):.1f}", int(sel.sum()),
                     f"{100 * (err[sel] > 1).mean():.1f} %" if sel.any() else "–",
                     f"{np.median(err[sel]):.3f}" if sel.any() else "–"])
    body.append(table(["confidence", "answers", "gross (> 1 px)", "median |err|"], crow))
    pooled = pooled_summaries(results)
    headlines = [
        (f"real stereo tiles ({', '.join(results)}; 48 px, residual ≤ 2.5 px): pooled median "
         "|error| / no answer",
         f"{pooled['moire']['median']:.3f} px / {100 * pooled['moire']['no_answer']:.1f} %",
         f"skimage phase_cross_correlation {pooled['skimage']['median']:.3f} px, "
         f"cv2.phaseCorrelate {pooled['cv2']['median']:.3f} px"),
        (f"same tiles, scene by scene ({' / '.join(results)}): median |error|",
         " / ".join(f"{r[0]['moire']['median']:.3f}" for r in results.values()) + " px",
         "skimage phase_cross_correlation "
         + " / ".join(f"{r[0]['skimage']['median']:.3f}" for r in results.values()) + " px"),
        ("same tiles with 2 gray levels of sensor noise added: pooled median |error| / no "
         "answer", f"{pooled['noisy_2']['median']:.3f} px / "
         f"{100 * pooled['noisy_2']['no_answer']:.1f} %",
         f"skimage phase_cross_correlation {pooled['noisy_skimage_2']['median']:.3f} px"),
        ("same tiles: gross errors (> 1 px) among napari-moire's answers",
         f"{100 * pooled['moire']['gross']:.1f} %",
         f"phase correlation (answers every tile): {100 * pooled['skimage']['gross']:.1f} % / "
         f"{100 * pooled['cv2']['gross']:.1f} %"),
    ]
    write_section("bench_real_tiles", "Real stereo tiles: napari-moire vs phase correlation",
                  "\n".join(body), headlines=headlines)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="every 4th tile")
    args = parser.parse_args()
    every = 4 if args.quick else 1
    res, conf, probes = run(every)
    report(res, conf, probes, every)
