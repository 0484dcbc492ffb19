"""The headless demo behind ``napari-moire demo``: the paper's experiments, end to end."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .disparity import measure_disparity
from .geometry import fixed_point_from_disparity, image_center
from .hough import find_ring_centers
from .superimpose import superimpose
from .synthetic import random_dot_stereo_pair

ANGLE = 5.0
SHAPE = (128, 128)


def _two_region_labels(shape, split_row: int) -> np.ndarray:
    labels = np.full(shape, 2, dtype=np.int32)
    labels[:split_row] = 1
    return labels


def single_region_table(seeds: int) -> list[dict]:
    """The paper's Table 1: one region, shifts 1-5 px, θ = 5°, `seeds` scenes each."""
    c = image_center(SHAPE)
    rows = []
    for d in range(1, 6):
        measured, centers = [], []
        for seed in range(1, seeds + 1):
            left, right = random_dot_stereo_pair(SHAPE, d, seed=seed)
            result = measure_disparity(left, right, angle=ANGLE)
            measured.append(result.disparity)
            centers.append(result.center)
        truth = fixed_point_from_disparity((0.0, d), ANGLE, c)
        centers = np.array(centers)
        rows.append({
            "shift": d,
            "true_center": truth,
            "mean_center": np.nanmean(centers, axis=0),
            "center_error": np.nanmean(np.abs(centers - truth), axis=0),
            "mean_disparity": float(np.nanmean(measured)),
            "mean_abs_error": float(np.nanmean(np.abs(np.array(measured) - d))),
            "found": int(np.isfinite(measured).sum()),
            "seeds": seeds,
        })
    return rows


def two_region_table(seeds: int, split_row: int = 64) -> list[dict]:
    """The paper's Table 2: rows above `split_row` shifted by 1, 3, 5 px, the rest not."""
    labels = _two_region_labels(SHAPE, split_row)
    rows = []
    for d in (1, 3, 5):
        errors = {1: [], 2: []}
        for seed in range(1, seeds + 1):
            left, right = random_dot_stereo_pair(SHAPE, d, seed=seed, split_row=split_row)
            regions = measure_disparity(left, right, angle=ANGLE, labels=labels).regions
            errors[1].append(regions[1].disparity - d)
            errors[2].append(regions[2].disparity)
        rows.append({
            "shift": d,
            "top_mean_abs_error": float(np.nanmean(np.abs(errors[1]))),
            "bottom_mean_abs_error": float(np.nanmean(np.abs(errors[2]))),
            "found": int(np.isfinite(errors[1]).sum() + np.isfinite(errors[2]).sum()),
            "measurements": 2 * seeds,
        })
    return rows


def real_image_rows(shift: int = 2, noise_sigma: float = 10.0) -> list[dict]:
    """The paper's real-image experiment: a gray image and its copy shifted by `shift`."""
    from skimage.data import camera
    from skimage.transform import resize

    scene = resize(camera().astype(np.float64), (256, 256), anti_aliasing=True)
    left = scene[64:192, 64:192]
    right = scene[64:192, 64 + shift : 192 + shift]
    noisy = right + np.random.default_rng(0).normal(0.0, noise_sigma, right.shape)  # gray levels
    rows = []
    for name, other in (("shifted copy", right), (f"shifted + noise σ={noise_sigma:g}", noisy)):
        result = measure_disparity(left, other, angle=ANGLE, average=3)
        rows.append({"case": name, "shift": shift, "disparity": result.disparity,
                     "found": result.found, "reason": result.reason})
    return rows


def _figure(path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = image_center(SHAPE)
    left, right = random_dot_stereo_pair(SHAPE, 3, seed=1)
    single = superimpose(left, right, ANGLE, c)
    rings = find_ring_centers(single, angle=ANGLE)
    truth = fixed_point_from_disparity((0.0, 3.0), ANGLE, c)

    left2, right2 = random_dot_stereo_pair(SHAPE, 5, seed=1, split_row=64)
    double = superimpose(left2, right2, ANGLE, c)
    two = find_ring_centers(double, max_centers=2, angle=ANGLE, threshold=5)

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.6))
    axes[0].imshow(single, cmap="gray", interpolation="nearest")
    axes[0].plot(truth[1], truth[0], "o", mfc="none", mec="lime", ms=14, label="true fixed point")
    axes[0].plot(rings.centers[:, 1], rings.centers[:, 0], "r+", ms=14, mew=2, label="detected")
    axes[0].set_title("disparity 3 px, θ = 5°")
    axes[0].legend(loc="lower right", fontsize=8)
    axes[1].imshow(double, cmap="gray", interpolation="nearest")
    axes[1].plot(two.centers[:, 1], two.centers[:, 0], "r+", ms=14, mew=2)
    axes[1].set_title("two regions (top shifted 5 px): two centres")
    extent = _extent(two)
    axes[2].imshow(two.accumulator, cmap="magma", extent=extent, origin="upper")
    axes[2].plot(two.centers[:, 1], two.centers[:, 0], "c+", ms=14, mew=2)
    axes[2].add_patch(plt.Rectangle((-0.5, -0.5), SHAPE[1], SHAPE[0], fill=False, ec="w", ls="--"))
    axes[2].set_title("Hough accumulator (image outlined)")
    for ax in axes:
        ax.set_xlabel("col")
        ax.set_ylabel("row")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _extent(rings) -> tuple[float, float, float, float]:
    """matplotlib extent (left, right, bottom, top) of the accumulator in image px."""
    s = rings.accumulator_scale
    r0, c0 = rings.accumulator_origin
    h, w = rings.accumulator.shape
    return (c0 - s / 2, c0 + (w - 0.5) * s, r0 + (h - 0.5) * s, r0 - s / 2)


def run_demo(figure: Path, seeds: int = 10, echo=print) -> dict:
    """Run the experiments, print their tables, write the figure; return the numbers."""
    echo(f"napari-moire demo: random-dot stereo pairs {SHAPE[0]}x{SHAPE[1]}, θ = {ANGLE:g}°, "
         f"{seeds} scenes per row\n")
    single = single_region_table(seeds)
    echo("Single region (paper Table 1)")
    echo(" shift | true centre (row, col) | detected centre (mean) | centre error (row, col)"
         " | measured disparity | mean |error| | found")
    for r in single:
        echo(f" {r['shift']:5d} | ({r['true_center'][0]:7.2f}, {r['true_center'][1]:6.2f})"
             f"      | ({r['mean_center'][0]:7.2f}, {r['mean_center'][1]:6.2f})"
             f"       | ({r['center_error'][0]:.2f}, {r['center_error'][1]:.2f})"
             f"            | {r['mean_disparity']:18.3f} | {r['mean_abs_error']:13.3f}"
             f" | {r['found']}/{r['seeds']}")
    two = two_region_table(seeds)
    echo("\nTwo regions split at row 64, shift on the top only (paper Table 2)")
    echo(" shift | top mean |error| | bottom mean |error| (true 0) | found")
    for r in two:
        echo(f" {r['shift']:5d} | {r['top_mean_abs_error']:16.3f} |"
             f" {r['bottom_mean_abs_error']:28.3f} | {r['found']}/{r['measurements']}")
    real = real_image_rows()
    echo("\nReal image (camera, 128x128 crop, Laplacian dots at 5 %, mean filter 3)")
    for r in real:
        value = f"{r['disparity']:.3f} px" if r["found"] else f"not found ({r['reason']})"
        echo(f" {r['case']:<24} true {r['shift']} px, measured {value}")
    _figure(figure)
    echo(f"\nfigure: {figure}")
    return {"single": single, "two_regions": two, "real": real}
