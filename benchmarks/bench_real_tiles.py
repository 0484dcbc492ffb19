"""Moiré disparity on real stereo tiles against phase correlation, scene by scene.

Protocol: 48 × 48 tiles (stride 24) of the left view whose ground truth is at least
90 % known and fronto-parallel (std < 0.5 px); the right tile is cut at the true
whole-pixel shift plus a random error of −2 … +2 px, so the residual disparity is up
to 2.5 px. ``measure_disparity(left_tile, right_tile, angle=5)`` measures it; "no
answer" counts as an infinite error. Peers on the same tiles in the same run:
``skimage.registration.phase_cross_correlation`` (upsample 100, its default
normalisation) and ``cv2.phaseCorrelate``.

The ablation splits napari-moire's answer into its stages on the same tiles: the
fixed-point vote peak alone (integer: the coarse step), and the fit of the ring
centre from it (the Moiré stage, the number napari-moire reports).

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
from skimage.color import rgb2gray
from skimage.registration import phase_cross_correlation

sys.path.insert(0, str(Path(__file__).resolve().parent))
import napari_moire as nm  # noqa: E402
from _report import table, write_section  # noqa: E402
from _scenes import scenes  # noqa: E402
from napari_moire.disparity import default_max_disparity  # noqa: E402
from napari_moire.rings import offset_votes  # noqa: E402

TILE, STRIDE, ANGLE = 48, 24, 5.0


#: The package modules whose code these figures rest on.
SOURCES = ("rings.py", "disparity.py", "dots.py", "geometry.py", "_validate.py")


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
    """(vote peak alone, final answer) of measure_disparity on one tile pair."""
    result = nm.measure_disparity(left, right, angle=ANGLE)
    dots_l = nm.to_dots(left, density=0.05)
    dots_r = nm.to_dots(right, density=0.05)
    votes = offset_votes(np.argwhere(dots_l), np.argwhere(dots_r),
                         default_max_disparity(left.shape, ANGLE))
    coarse = float(votes.best()[0][1])
    final = result.disparity if result.found else np.nan
    return coarse, final, result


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


def run(every=1, seed=0):
    _check_signs()
    rng = np.random.default_rng(seed)
    results = {}
    conf_rows = []
    for name, left_rgb, right_rgb, gt in scenes():
        left, right = rgb2gray(left_rgb), rgb2gray(right_rgb)
        errs = {k: [] for k in ("moire", "coarse", "skimage", "cv2")}
        times = {k: 0.0 for k in ("moire", "skimage", "cv2")}
        for r, c, truth, shift in tiles(gt, rng, every):
            lt = left[r:r + TILE, c:c + TILE]
            rt = right[r:r + TILE, c - shift:c - shift + TILE]
            residual = truth - shift
            t0 = time.perf_counter()
            coarse, final, result = moire_stages(lt, rt)
            times["moire"] += time.perf_counter() - t0
            errs["moire"].append(final - residual)
            errs["coarse"].append(coarse - residual)
            if result.found:
                conf_rows.append((name, result.confidence, abs(final - residual)))
            for key, fn in (("skimage", phase_skimage), ("cv2", phase_cv2)):
                t0 = time.perf_counter()
                errs[key].append(fn(lt, rt) - residual)
                times[key] += time.perf_counter() - t0
        results[name] = ({k: summarize(v) for k, v in errs.items()}, len(errs["moire"]), times,
                         errs)
        print(name, len(errs["moire"]), {k: round(v["median"], 3) for k, v in
                                         results[name][0].items()})
    return results, conf_rows


def report(results, conf_rows, every):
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
        "rotation about it explains, and is what `measure_disparity` reports (with its "
        "acceptance rule; the coarse column answers on every tile).",
        "",
        table(["scene", "coarse alone: median |err|", "coarse: gross", "coarse + Moiré fit "
               "(reported): median |err|", "no answer"],
              [[name, f"{s['coarse']['median']:.3f}", f"{100 * s['coarse']['gross']:.1f} %",
                f"{s['moire']['median']:.3f}", f"{100 * s['moire']['no_answer']:.1f} %"]
               for name, (s, n, _, _) in results.items()]),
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
    pooled = {k: summarize(np.concatenate([e[k] for *_, e in results.values()]))
              for k in ("moire", "skimage", "cv2")}
    headlines = [
        (f"real stereo tiles ({', '.join(results)}; 48 px, residual ≤ 2.5 px): pooled median "
         "|error| / no answer",
         f"{pooled['moire']['median']:.3f} px / {100 * pooled['moire']['no_answer']:.1f} %",
         f"skimage phase_cross_correlation {pooled['skimage']['median']:.3f} px, "
         f"cv2.phaseCorrelate {pooled['cv2']['median']:.3f} px"),
        ("same tiles: gross errors (> 1 px) among napari-moire's answers",
         f"{100 * pooled['moire']['gross']:.1f} %",
         f"phase correlation (answers every tile): {100 * pooled['skimage']['gross']:.1f} % / "
         f"{100 * pooled['cv2']['gross']:.1f} %"),
    ]
    write_section("bench_real_tiles", "Real stereo tiles: napari-moire vs phase correlation",
                  "\n".join(body), SOURCES, headlines)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="every 4th tile")
    args = parser.parse_args()
    every = 4 if args.quick else 1
    res, conf = run(every)
    report(res, conf, every)
