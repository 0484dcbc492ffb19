"""Disparity from Moiré rings: the paper's Tables 1-2 and sub-pixel shifts.

Peers on the same pairs, in the same run: skimage.registration.phase_cross_correlation
(upsample_factor=100) and cv2.phaseCorrelate. Writes section 'bench_disparity' of
docs/benchmarks.md. ``--quick`` runs a few seeds only (for checking the script). The
time of ``measure_disparity`` is measured by ``bench_speed.py``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
from skimage.registration import phase_cross_correlation

sys.path.insert(0, str(Path(__file__).resolve().parent))
import napari_moire as nm  # noqa: E402
from _report import table, write_section  # noqa: E402
from napari_moire.geometry import fixed_point_from_disparity, image_center  # noqa: E402
from napari_moire.synthetic import random_dot_stereo_pair  # noqa: E402

ANGLE = 5.0
SHAPE = (128, 128)
PAPER_T1 = {"x": 0.27, "y": 0.85}
PAPER_T2 = {"x": 0.13, "y": 1.78}


def pcc_disparity(left, right) -> float:
    """d from skimage: the column shift that registers right onto left."""
    shift, _, _ = phase_cross_correlation(left.astype(np.float64), right.astype(np.float64),
                                          upsample_factor=100)
    return float(shift[1])


def cv2_disparity(left, right) -> float:
    """d from OpenCV's phaseCorrelate, which reports the shift of right relative to left."""
    (dx, _dy), _ = cv2.phaseCorrelate(left.astype(np.float64), right.astype(np.float64))
    return float(-dx)


def _sign_check():
    left, right = random_dot_stereo_pair(SHAPE, 3, seed=99)
    for fn in (pcc_disparity, cv2_disparity):
        value = fn(left, right)
        assert abs(value - 3) < 0.5, f"{fn.__name__} sign convention broken: {value}"


def table1(seeds: int) -> tuple[str, dict]:
    c = image_center(SHAPE)
    rows, all_err, all_cx, all_cy, missed = [], [], [], [], 0
    for d in range(1, 6):
        err, cx, cy = [], [], []
        truth = fixed_point_from_disparity((0.0, d), ANGLE, c)
        for seed in range(1, seeds + 1):
            left, right = random_dot_stereo_pair(SHAPE, d, seed=seed)
            r = nm.measure_disparity(left, right, angle=ANGLE)
            if not r.found:
                missed += 1
                continue
            err.append(abs(r.disparity - d))
            cy.append(abs(r.center[0] - truth[0]))
            cx.append(abs(r.center[1] - truth[1]))
        rows.append([d, f"({truth[1]:.2f}, {truth[0]:.2f})", f"{np.mean(cx):.3f}",
                     f"{np.mean(cy):.3f}", f"{np.mean(err):.4f}", f"{np.median(err):.4f}",
                     f"{np.max(err):.4f}", f"{len(err)}/{seeds}"])
        all_err += err
        all_cx += cx
        all_cy += cy
    summary = {"cx": np.mean(all_cx), "cy": np.mean(all_cy), "err": np.mean(all_err),
               "max": np.max(all_err), "missed": missed, "n": 5 * seeds}
    body = table(["shift d", "true centre (x, y)", "mean centre error x", "mean centre error y",
                  "mean abs(d error)", "median", "max", "found"], rows)
    body += (f"\n\nAll shifts: mean centre error x {summary['cx']:.3f} px, y {summary['cy']:.3f} px"
             f" (paper: {PAPER_T1['x']} / {PAPER_T1['y']}); mean |disparity error| "
             f"{summary['err']:.4f} px (target ≤ 0.05), max {summary['max']:.4f} px; "
             f"{summary['n'] - missed}/{summary['n']} pairs recovered.")
    return body, summary


def table2(seeds: int) -> tuple[str, dict]:
    c = image_center(SHAPE)
    labels = np.full(SHAPE, 2, dtype=np.int32)
    labels[:64] = 1
    rows, worst, both_found, cx, cy = [], 0.0, 0, [], []
    for d in (1, 3, 5):
        errs = {1: [], 2: []}
        truth = {1: fixed_point_from_disparity((0.0, d), ANGLE, c), 2: c}
        for seed in range(1, seeds + 1):
            left, right = random_dot_stereo_pair(SHAPE, d, seed=seed, split_row=64)
            regions = nm.measure_disparity(left, right, angle=ANGLE, labels=labels).regions
            for k, true_d in ((1, d), (2, 0)):
                errs[k].append(abs(regions[k].disparity - true_d))
                cy.append(abs(regions[k].center[0] - truth[k][0]))
                cx.append(abs(regions[k].center[1] - truth[k][1]))
            moire = nm.superimpose(left, right, ANGLE, c)
            rings = nm.find_ring_centers(moire, max_centers=2, angle=ANGLE, threshold=5)
            found = [min(np.hypot(*(q - truth[k])) for q in rings.centers) < 3 for k in (1, 2)]
            both_found += all(found) and len(rings.centers) == 2
        worst = max(worst, np.nanmax(errs[1]), np.nanmax(errs[2]))
        rows.append([d, f"{np.nanmean(errs[1]):.4f}", f"{np.nanmax(errs[1]):.4f}",
                     f"{np.nanmean(errs[2]):.4f}", f"{np.nanmax(errs[2]):.4f}",
                     f"{int(np.isnan(errs[1]).sum() + np.isnan(errs[2]).sum())}"])
    body = table(["top shift d", "top mean abs err", "top max", "bottom (d=0) mean abs err",
                  "bottom max", "not found"], rows)
    summary = {"worst": worst, "both": both_found, "n": 3 * seeds,
               "cx": float(np.nanmean(cx)), "cy": float(np.nanmean(cy))}
    body += (f"\n\nRegions measured separately (labels): worst |disparity error| {worst:.4f} px "
             f"(target: each within 0.1 px); mean centre error x {summary['cx']:.3f} px, "
             f"y {summary['cy']:.3f} px (paper: {PAPER_T2['x']} / {PAPER_T2['y']}). "
             "Both regions in "
             f"one image, `max_centers=2`: both centres found within 3 px in "
             f"{both_found}/{summary['n']} images.")
    return body, summary


def subpixel(seeds: int) -> tuple[str, dict]:
    shifts = (0.5, 1.25, 2.5, 3.75, 4.5)
    rows = []
    totals = {"moire": [], "pcc": [], "cv2": []}
    for d in shifts:
        errs = {"moire": [], "pcc": [], "cv2": []}
        for seed in range(1, seeds + 1):
            left, right = random_dot_stereo_pair(SHAPE, d, seed=seed)
            errs["moire"].append(abs(nm.measure_disparity(left, right, angle=ANGLE).disparity - d))
            errs["pcc"].append(abs(pcc_disparity(left, right) - d))
            errs["cv2"].append(abs(cv2_disparity(left, right) - d))
        for k in totals:
            totals[k] += errs[k]
        rows.append([d] + [f"{np.nanmean(errs[k]):.4f} / {np.nanmedian(errs[k]):.4f}"
                           for k in ("moire", "pcc", "cv2")])
    rows.append(["all"] + [f"**{np.nanmean(totals[k]):.4f}** / {np.nanmedian(totals[k]):.4f}"
                           for k in ("moire", "pcc", "cv2")])
    body = table(["true d (px)", "napari-moire mean / median abs err",
                  "skimage phase_cross_correlation (upsample 100)", "cv2.phaseCorrelate"], rows)
    body += ("\n\nDots rendered from real-valued positions (Park–Miller), both images "
             "rounded to the pixel grid, 5 % density, 128×128, θ = 5°.")
    return body, {k: float(np.nanmean(v)) for k, v in totals.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="a few seeds, for a smoke run")
    args = parser.parse_args(argv)
    seeds = 4 if args.quick else 40
    _sign_check()
    sections = []
    body, s1 = table1(seeds)
    sections.append(f"### Paper Table 1 set-up: one region, shifts 1–5 px, θ = 5°, "
                    f"{seeds} seeds\n\n" + body)
    body, s2 = table2(seeds)
    sections.append(f"### Paper Table 2 set-up: two regions split at row 64, {seeds} seeds\n\n"
                    + body)
    body, s3 = subpixel(seeds)
    sections.append(f"### Sub-pixel shifts, {seeds} seeds per shift\n\n" + body)
    write_section("bench_disparity", "Disparity from Moiré rings (issue 2)", "\n\n".join(sections))
    print(s1, s2, s3)
    return 0


if __name__ == "__main__":
    sys.exit(main())
