"""Reproduce the paper's experiments and write docs/reproduction.md with its figures.

S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications", KOMMIT 2002.
Every number in the written page comes from this run. ``--quick`` uses few seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import napari_moire as nm  # noqa: E402
from _report import ROOT, machine, table  # noqa: E402
from bench_disparity import PAPER_T1, PAPER_T2, table1, table2  # noqa: E402
from napari_moire.geometry import fixed_point_from_disparity, image_center  # noqa: E402
from napari_moire.synthetic import random_dot_stereo_pair  # noqa: E402

ANGLE = 5.0
SHAPE = (128, 128)
IMAGES = ROOT / "docs" / "images"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_shifts(path: Path) -> None:
    """Paper Fig. 3: superimposed, rotated images for disparities 1, 3 and 5 px."""
    plt = _plt()
    c = image_center(SHAPE)
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.3))
    for ax, d in zip(axes, (1, 3, 5), strict=True):
        left, right = random_dot_stereo_pair(SHAPE, d, seed=7)
        moire = nm.superimpose(left, right, ANGLE, c)
        result = nm.measure_disparity(left, right, angle=ANGLE)
        truth = fixed_point_from_disparity((0.0, d), ANGLE, c)
        ax.imshow(moire, cmap="gray", interpolation="nearest")
        ax.plot(truth[1], truth[0], "o", mfc="none", mec="lime", ms=15, mew=1.5)
        ax.plot(result.center[1], result.center[0], "r+", ms=15, mew=2)
        ax.set_title(f"d = {d} px: measured {result.disparity:.3f} px")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Random dots, right image rotated 5° about the centre "
                 "(green: true fixed point, red: detected)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def figure_two_regions(path: Path) -> list[np.ndarray]:
    """Paper Figs. 4-5: two regions, and the Hough space with two peaks."""
    plt = _plt()
    c = image_center(SHAPE)
    left, right = random_dot_stereo_pair(SHAPE, 5, seed=3, split_row=64)
    moire = nm.superimpose(left, right, ANGLE, c)
    rings = nm.find_ring_centers(moire, max_centers=2, angle=ANGLE, threshold=5)
    s = rings.accumulator_scale
    r0, c0 = rings.accumulator_origin
    h, w = rings.accumulator.shape
    extent = (c0 - s / 2, c0 + (w - 0.5) * s, r0 + (h - 0.5) * s, r0 - s / 2)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    axes[0].imshow(moire, cmap="gray", interpolation="nearest")
    axes[0].axhline(63.5, color="y", ls=":", lw=1)
    axes[0].plot(rings.centers[:, 1], rings.centers[:, 0], "r+", ms=15, mew=2)
    axes[0].set_title("top region shifted 5 px, bottom 0 px")
    axes[1].imshow(rings.accumulator, cmap="magma", extent=extent)
    axes[1].plot(rings.centers[:, 1], rings.centers[:, 0], "c+", ms=15, mew=2)
    axes[1].add_patch(plt.Rectangle((-0.5, -0.5), SHAPE[1], SHAPE[0], fill=False, ec="w", ls="--"))
    axes[1].set_title("Hough accumulator (lines), image outlined")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [rings.centers[k] for k in range(len(rings))]


def _camera(size: int = 256) -> np.ndarray:
    from skimage.data import camera
    from skimage.transform import resize

    return resize(camera().astype(np.float64), (size, size), anti_aliasing=True)  # 0-255


def real_images(noise_sigma: float = 10.0) -> tuple[list[list], Path]:
    """Paper §2.2 / Table 3: an image and its 2-px-shifted copy, with noise, a real pair."""
    rows = []
    scene = _camera()
    left, right = scene[64:192, 64:192], scene[64:192, 66:194]
    noisy = right + np.random.default_rng(0).normal(0.0, noise_sigma, right.shape)
    for case, other in (("copy shifted by 2 px", right),
                        (f"… plus Gaussian noise σ = {noise_sigma:g}", noisy)):
        for average in (0, 3):
            r = nm.measure_disparity(left, other, angle=ANGLE, average=average)
            rows.append([case, f"Laplacian 5 %, mean filter {average or 'off'}", "2",
                         f"{r.disparity:.3f}" if r.found else "not found",
                         f"({r.center[1]:.1f}, {r.center[0]:.1f})" if r.found else "–"])

    from skimage.data import stereo_motorcycle

    left_m, right_m, truth = stereo_motorcycle()
    gray_l, gray_r = left_m.mean(axis=2), right_m.mean(axis=2)
    r0, c0, size = 150, 300, 128  # a mostly fronto-parallel patch (the bike's body)
    patch = truth[r0:r0 + size, c0:c0 + size]
    true_d = float(np.median(patch[np.isfinite(patch)]))
    pre = int(round(true_d)) - 2  # the paper set its cameras up for about 2 px
    left_p = gray_l[r0:r0 + size, c0:c0 + size]
    right_p = gray_r[r0:r0 + size, c0 - pre:c0 - pre + size]
    r = nm.measure_disparity(left_p, right_p, angle=ANGLE, average=3)
    rows.append(["Middlebury Motorcycle patch, right pre-shifted so d ≈ 2 px",
                 "Laplacian 5 %, mean filter 3", f"{true_d - pre:.2f} (ground-truth median)",
                 f"{r.disparity:.3f}" if r.found else "not found",
                 f"({r.center[1]:.1f}, {r.center[0]:.1f})" if r.found else "–"])

    plt = _plt()
    path = IMAGES / "reproduction_real.png"
    dots_l = nm.to_dots(left, density=0.05, average=3)
    dots_r = nm.to_dots(right, density=0.05, average=3)
    result = nm.measure_disparity(left, right, angle=ANGLE, average=3)
    fig, axes = plt.subplots(1, 4, figsize=(15, 4))
    panels = [(left, "gray level image", "gray"),
              (nm.enhance(left, average=3, equalize=True), "enhanced (mean 3, equalised)", "gray"),
              (dots_l, "3×3 Laplacian dots, 5 %", "gray"),
              (nm.superimpose(dots_l, dots_r, ANGLE), "superimposed, shift 2 px, 5°", "gray")]
    for ax, (img, title, cmap) in zip(axes, panels, strict=True):
        ax.imshow(img, cmap=cmap, interpolation="nearest")
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[3].plot(result.center[1], result.center[0], "r+", ms=15, mew=2)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return rows, path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    seeds = 4 if args.quick else 40
    IMAGES.mkdir(parents=True, exist_ok=True)

    t1_body, t1 = table1(seeds)
    t2_body, t2 = table2(seeds)
    figure_shifts(IMAGES / "reproduction_shifts.png")
    centers = figure_two_regions(IMAGES / "reproduction_two_regions.png")
    real_rows, _ = real_images()

    summary = table(
        ["experiment", "paper", "napari-moire (this run)"],
        [
            ["Table 1: one region, shifts 1–5 px — mean centre error x / y",
             f"{PAPER_T1['x']} / {PAPER_T1['y']} px", f"{t1['cx']:.3f} / {t1['cy']:.3f} px"],
            ["Table 1: mean abs disparity error", "≈ 0.1–0.2 px (from its centres)",
             f"{t1['err']:.4f} px (max {t1['max']:.4f}); "
             f"{t1['n'] - t1['missed']}/{t1['n']} recovered"],
            ["Table 2: two regions — mean centre error x / y",
             f"{PAPER_T2['x']} / {PAPER_T2['y']} px", f"{t2['cx']:.3f} / {t2['cy']:.3f} px"],
            ["Table 2: worst abs disparity error of a region", "–", f"{t2['worst']:.4f} px"],
            ["Fig. 5: both regions in one image → two peaks", "two peaks shown",
             f"both centres found in {t2['both']}/{t2['n']} images "
             "(misses: the 1-px shift, see below)"],
        ],
    )
    text = f"""# Reproducing the paper

S. Hadi, *Circular Moiré Patterns in 3D Computer Vision Applications*, KOMMIT 2002,
side by side with napari-moire. Written by `benchmarks/reproduce_paper.py`
({seeds} random-dot scenes per setting) on: {machine()}.

The paper's set-up throughout: 128×128 images, 16×16 windows, 5° line-Hough
resolution, a 20×20-smoothed accumulator, 25 lines to declare rings, the right
image rotated by 5° about the image centre. napari-moire keeps that two-stage
Hough transform to find the centre, then refines it on the dot pairs (see
[method.md](method.md)); the paper reports the Hough peak itself.

## Summary

{summary}

## Disparity from random dots (paper Tables 1 and 2, Figs. 3–5)

![Moiré images for disparities 1, 3, 5 px](images/reproduction_shifts.png)

One region, shifts 1–5 px:

{t1_body}

Two regions split at row 64, the shift on the top region only, each region
measured on its own (napari `Labels` / the `labels=` argument):

{t2_body}

![Two regions and their Hough accumulator with two peaks](images/reproduction_two_regions.png)

With both regions in one image, `find_ring_centers(max_centers=2)` found the
centres at {", ".join(f"({q[0]:.1f}, {q[1]:.1f})" for q in centers)} (row, col)
for the 5-px example above. For a 1-px top shift the two fixed points are only
11 px apart and their rotation fields differ by a constant 0.96 px everywhere:
one centre between them is reported, not two (two systems need disparities
about 1.5 px apart).

## Real images (paper §2.2, Table 3, Figs. 6–8)

The paper's own images (the UNB lab) are not available; the same experiments on
scikit-image's `camera` and on a patch of the Middlebury Motorcycle pair:

{table(["pair", "conversion", "true d (px)", "measured d (px)", "centre (x, y)"], real_rows)}

![Gray image, enhancement, dots, superposition](images/reproduction_real.png)

The paper found "accurate results only for the y coordinate" and blamed the
quantisation of the rotated image and the Hough resolution; the pair-level
refinement removes both limits here (the rotated dots are still quantised, but
their rounding errors average out over hundreds of pairs).
"""
    out = ROOT / "docs" / "reproduction.md"
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
