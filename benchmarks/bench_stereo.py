"""Disparity maps of a real stereo pair: napari-moire vs phase correlation vs OpenCV SGBM.

On the Middlebury 2014 Motorcycle pair shipped with scikit-image (downsampled 4x,
ground truth included), tile by tile where the ground truth is known, with the
variants of napari-moire that show what each part brings; the false-tile rate on
unrelated images (the validity test's k); depth in mm; timing, growth with image
size and with dask workers; a synthetic pair with a known disparity field; and
seven scikit-image photographs warped by known disparity fields (so nothing rests
on one pair). Writes the ``bench_stereo`` section of docs/benchmarks.md.

Run: ``nice -n 10 python benchmarks/bench_stereo.py`` (about 6 minutes on 2 cores).
"""

from __future__ import annotations

import time

import cv2
import numpy as np
from scipy import ndimage
from skimage import data
from skimage.color import rgb2gray
from skimage.registration import phase_cross_correlation

from _report import median_time, table, write_section
from napari_moire import depth_from_disparity, disparity_map, textured_stereo_pair
from napari_moire.stereo import SLANTED

FOCAL, BASELINE, DOFFS = 994.978, 193.001, 31.086  # calibration of the 4x-downsampled pair
MAX_DISPARITY = 72
FRONTO_SPREAD = 1.0  # px: ground-truth p90 - p10 within a tile below this = fronto-parallel


def sgbm_map(left_rgb, right_rgb, max_disparity=MAX_DISPARITY):
    """OpenCV StereoSGBM dense map (float px, NaN where it gives none)."""
    block = 5
    matcher = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=int(np.ceil(max_disparity / 16) * 16), blockSize=block,
        P1=8 * 3 * block**2, P2=32 * 3 * block**2, uniquenessRatio=10,
        speckleWindowSize=100, speckleRange=2, disp12MaxDiff=1, mode=cv2.STEREO_SGBM_MODE_SGBM,
    )
    dense = matcher.compute(left_rgb, right_rgb).astype(np.float64) / 16.0
    dense[dense < 0] = np.nan
    return dense


def per_tile_median(dense, bounds, min_fraction=0.1):
    out = np.full(len(bounds), np.nan)
    for k, (r0, c0, r1, c1) in enumerate(bounds):
        block = dense[r0:r1, c0:c1]
        values = block[np.isfinite(block)]
        if values.size >= min_fraction * block.size:
            out[k] = np.median(values)
    return out


def phase_correlation_tiles(left, right, bounds, coarse):
    """Sub-pixel disparity of each tile by phase correlation of the tile with the right
    window at the same coarse integer shift napari-moire found (NaN where it found none)."""
    out = np.full(len(bounds), np.nan)
    for k, (r0, c0, r1, c1) in enumerate(bounds):
        if not np.isfinite(coarse[k]):
            continue
        shift = int(coarse[k])
        window = right[r0:r1, c0 - shift : c1 - shift]
        # right(x) = left(x + δ): registering right onto left needs a shift of +δ.
        found, _, _ = phase_cross_correlation(left[r0:r1, c0:c1], window, upsample_factor=100,
                                              normalization=None)
        out[k] = shift + found[1]
    return out


def gray_to_rgb8(image):
    """A [0, 1] gray image as the 8-bit RGB that SGBM takes."""
    return np.repeat(np.clip(image * 255, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def truth_per_tile(gt, bounds, tile):
    """Ground-truth median and spread (p90 - p10) per full tile with >= 50 % known pixels."""
    median = np.full(len(bounds), np.nan)
    spread = np.full(len(bounds), np.nan)
    for k, (r0, c0, r1, c1) in enumerate(bounds):
        if r1 - r0 < tile or c1 - c0 < tile:
            continue
        block = gt[r0:r1, c0:c1]
        known = block[np.isfinite(block)]
        if known.size >= 0.5 * block.size:
            median[k] = np.median(known)
            spread[k] = np.percentile(known, 90) - np.percentile(known, 10)
    return median, spread


def accuracy_row(name, estimate, truth, subset):
    known = subset & np.isfinite(truth)
    n = int(known.sum())
    got = known & np.isfinite(estimate)
    err = np.abs(estimate[got] - truth[got])
    if err.size == 0:
        return [name, n, "0 %", "–", "–", "–", "–"]
    return [name, n, f"{got.sum() / n:.0%}", f"{np.median(err):.3f}",
            f"{np.percentile(err, 90):.2f}", f"{np.mean(err <= 1):.0%}",
            f"{np.sum(err <= 1) / n:.0%}"]


ACC_HEADER = ["method", "tiles", "coverage", "median abs err (px)", "p90 abs err (px)",
              "within 1 px (of measured)", "within 1 px (of all)"]


#: napari-moire runs shown next to the default, each changing one thing.
VARIANTS = {
    "napari-moire (default: blobs, upsample 2, sheared search, k = 3)": {},
    "napari-moire, every tile with rings (min_confidence 0)": {"min_confidence": 0.0},
    "napari-moire, dots on the pixel grid (upsample 1)": {"upsample": 1},
    "napari-moire, unsheared search only (max_slant 0)": {"max_slant": 0.0},
    "napari-moire, Harris-corner dots": {"dots": "corners"},
    "napari-moire, the paper's 3x3 Laplacian dots": {"dots": "highpass"},
}


def motorcycle_section(left_rgb, right_rgb, gt, tile):
    left, right = rgb2gray(left_rgb), rgb2gray(right_rgb)
    maps = {name: disparity_map(left_rgb, right_rgb, tile=tile, max_disparity=MAX_DISPARITY,
                                **options) for name, options in VARIANTS.items()}
    default, every = list(maps.values())[:2]
    bounds = default.tile_bounds
    truth, spread = truth_per_tile(gt, bounds, tile)
    sgbm = per_tile_median(sgbm_map(left_rgb, right_rgb), bounds)
    phase = phase_correlation_tiles(left, right, bounds, every.tile_coarse)
    everything = np.ones(len(bounds), dtype=bool)
    fronto = spread < FRONTO_SPREAD
    common = np.isfinite(default.tile_disparity) & np.isfinite(sgbm) & np.isfinite(phase)
    methods = [(name, result.tile_disparity) for name, result in maps.items()]
    methods += [("phase_cross_correlation (same coarse shift, upsample 100)", phase),
                ("OpenCV StereoSGBM, per-tile median", sgbm)]
    parts = []
    for title, subset in (("all tiles with ground truth", everything),
                          (f"fronto-parallel tiles (ground-truth spread < {FRONTO_SPREAD} px)",
                           fronto),
                          ("tiles every method measured (napari-moire default valid)", common)):
        rows = [accuracy_row(name, est, truth, subset) for name, est in methods]
        parts.append(f"**Tile {tile} px, {title}:**\n\n" + table(ACC_HEADER, rows))
    slanted = np.any(np.abs(default.tile_gradient) * tile / 2 > SLANTED, axis=1)
    known = np.isfinite(truth) & default.tile_valid
    parts.append(
        f"Tile {tile} px: of the {known.sum()} valid tiles with ground truth, "
        f"{np.sum(slanted & known)} are slanted by their `tile_gradient` (disparity changing "
        f"by more than {SLANTED:g} px from centre to edge); their median error is "
        f"{np.nanmedian(np.abs(default.tile_disparity - truth)[slanted & known]):.3f} px, "
        "that of the others "
        f"{np.nanmedian(np.abs(default.tile_disparity - truth)[~slanted & known]):.3f} px.")
    if tile == 48:
        trade = []
        for threshold in (0.0, 1.0, 2.0, 3.0, 4.0, 5.0):
            est = np.where(every.tile_confidence >= threshold, every.tile_disparity, np.nan)
            trade.append([f"{threshold:g}"] + accuracy_row("", est, truth, everything)[1:]
                         + accuracy_row("", est, truth, fronto)[2:4])
        parts.append(
            f"**Tile {tile} px, napari-moire confidence threshold k vs coverage** "
            "(last two columns: fronto-parallel tiles):\n\n"
            + table(["min_confidence"] + ACC_HEADER[1:] + ["fp coverage", "fp median err"],
                    trade))
    return "\n\n".join(parts), default, truth, spread, sgbm


def depth_table(moire, truth, spread, sgbm):
    ok = np.isfinite(moire.tile_disparity) & np.isfinite(truth) & (spread < 2.0)
    picks = np.flatnonzero(ok)
    if picks.size == 0:
        return "No valid tile with a low ground-truth spread: no depth comparison."
    picks = picks[np.argsort(truth[picks])][np.linspace(0, picks.size - 1, 6).astype(int)]
    rows = []
    for k in np.unique(picks):
        z_true = depth_from_disparity(truth[k], FOCAL, BASELINE, DOFFS)
        z_moire = depth_from_disparity(moire.tile_disparity[k], FOCAL, BASELINE, DOFFS)
        z_sgbm = depth_from_disparity(sgbm[k], FOCAL, BASELINE, DOFFS)
        row, col = moire.tile_centers[k]
        rows.append([f"({row:.0f}, {col:.0f})", f"{truth[k]:.2f}", f"{z_true:.0f}",
                     f"{z_moire:.0f}", f"{z_moire - z_true:+.0f}", f"{z_sgbm:.0f}",
                     f"{z_sgbm - z_true:+.0f}"])
    return table(["tile centre (row, col)", "truth d (px)", "truth Z (mm)", "napari-moire Z",
                  "error (mm)", "SGBM Z", "error (mm)"], rows)


def mosaic(image, factor):
    """2x pixels: two copies side by side; 4x: 2 x 2 copies (same disparities)."""
    if factor == 1:
        return image
    wide = np.concatenate([image, image], axis=1)
    return wide if factor == 2 else np.concatenate([wide, wide], axis=0)


def timing_section(left_rgb, right_rgb, tile):
    rows = []
    for factor in (1, 2, 4):
        lft, rgt = mosaic(left_rgb, factor), mosaic(right_rgb, factor)
        lg, rg = rgb2gray(lft), rgb2gray(rgt)
        coarse = disparity_map(lft, rgt, tile=tile, max_disparity=MAX_DISPARITY,
                               min_confidence=0.0)
        t_moire = median_time(lambda lft=lft, rgt=rgt: disparity_map(
            lft, rgt, tile=tile, max_disparity=MAX_DISPARITY), repeats=2, warmup=0)
        t_sgbm = median_time(lambda lft=lft, rgt=rgt: sgbm_map(lft, rgt), repeats=3)
        t_phase = median_time(lambda lg=lg, rg=rg, c=coarse: phase_correlation_tiles(
            lg, rg, c.tile_bounds, c.tile_coarse), repeats=2, warmup=0)
        rows.append([f"{factor}x ({lft.shape[0]}x{lft.shape[1]})", f"{t_moire:.2f}",
                     f"{t_phase:.2f}", f"{t_sgbm:.3f}", f"{t_moire / t_sgbm:.0f}x",
                     f"{t_moire / t_phase:.1f}x"])
    return table(["pixels", "napari-moire (s)", "phase corr. on tiles (s)", "SGBM (s)",
                  "napari-moire / SGBM", "napari-moire / phase corr."], rows)


def dask_section(left_rgb, right_rgb, tile):
    from distributed import Client, LocalCluster

    lft, rgt = mosaic(left_rgb, 4), mosaic(right_rgb, 4)
    lg, rg = rgb2gray(lft), rgb2gray(rgt)
    start = time.perf_counter()
    eager = disparity_map(lg, rg, tile=tile, max_disparity=MAX_DISPARITY)
    rows = [["in memory (no dask)", f"{time.perf_counter() - start:.2f}", "–"]]
    chunks = (tile * 5, tile * 8)
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster):
            lazy = disparity_map(lg, rg, tile=tile, max_disparity=MAX_DISPARITY, chunks=chunks)
            lazy.compute()  # warm the workers (imports)
            start = time.perf_counter()
            result = disparity_map(lg, rg, tile=tile, max_disparity=MAX_DISPARITY,
                                   chunks=chunks).compute()
            elapsed = time.perf_counter() - start
        same = np.array_equal(result.tile_disparity, eager.tile_disparity, equal_nan=True)
        rows.append([f"dask.distributed, {workers} worker process(es), chunks {chunks}",
                     f"{elapsed:.2f}", "yes" if same else "NO"])
    return (f"4x pixels ({lg.shape[0]}x{lg.shape[1]}), tile {tile}:\n\n"
            + table(["run", "time (s)", "identical to in-memory"], rows))


def synthetic_section(tile):
    shape = (256, 384)

    def field(rows, cols):  # two fronto-parallel planes and a slanted one
        return np.where(cols < 128, 12.3, np.where(cols < 256, 31.7, 20.0 + 0.04 * (rows - 128)))

    left, right = textured_stereo_pair(shape, field, seed=11)
    truth_map = field(*np.mgrid[: shape[0], : shape[1]].astype(float))
    moire = disparity_map(left, right, tile=tile, max_disparity=48)
    moire_all = disparity_map(left, right, tile=tile, max_disparity=48, min_confidence=0.0)
    bounds = moire.tile_bounds
    truth = np.array([np.median(truth_map[r0:r1, c0:c1]) for r0, c0, r1, c1 in bounds])
    spread = np.array([np.ptp(truth_map[r0:r1, c0:c1]) for r0, c0, r1, c1 in bounds])
    step_free = spread < 1.0  # tiles not straddling a step between planes
    sgbm = per_tile_median(sgbm_map(gray_to_rgb8(left), gray_to_rgb8(right), max_disparity=48),
                           bounds)
    phase = phase_correlation_tiles(left, right, bounds, moire_all.tile_coarse)
    rows = [accuracy_row(name, est, truth, step_free) for name, est in (
        ("napari-moire (default)", moire.tile_disparity),
        ("napari-moire (min_confidence 0)", moire_all.tile_disparity),
        ("phase_cross_correlation (same coarse shift)", phase),
        ("OpenCV StereoSGBM, per-tile median", sgbm))]
    return (f"Rendered blob texture {shape[0]}x{shape[1]}, planes at d = 12.3 and 31.7 px and "
            f"a plane slanted in rows (d = 20 + 0.04 (row - 128)), tile {tile}, tiles not "
            "straddling a step:\n\n" + table(ACC_HEADER, rows))


PHOTOS = ("camera", "astronaut", "coffee", "chelsea", "brick", "gravel", "grass")


def warped_pair(image, disparity, noise, seed):
    """A stereo pair from a photograph: the scene at twice the resolution is warped by
    twice `disparity` (given at right-image pixels, ``right(x) = left(x + d)``), then both
    views are 2x2-binned (same sampling, no interpolation advantage for either) and get
    Gaussian noise. Returns left, right and the disparity at the left pixels (NaN where
    it has no partner)."""
    scene = image.astype(np.float64)
    scene = (scene - scene.min()) / np.ptp(scene)
    rows, cols = (n // 2 * 2 for n in scene.shape)
    scene = scene[:rows, :cols]
    rr, cc = np.mgrid[:rows, :cols].astype(np.float64)
    fine = 2.0 * disparity((rr - 0.5) / 2.0, (cc - 0.5) / 2.0)
    warped = ndimage.map_coordinates(scene, [rr, cc + fine], order=3, mode="reflect")

    def binned(a):
        return a.reshape(rows // 2, 2, cols // 2, 2).mean(axis=(1, 3))

    rng = np.random.default_rng(seed)
    left = binned(scene) + rng.normal(0.0, noise, (rows // 2, cols // 2))
    right = binned(warped) + rng.normal(0.0, noise, (rows // 2, cols // 2))
    lr, lc = np.mgrid[: rows // 2, : cols // 2].astype(np.float64)
    x_right = lc - disparity(lr, lc)
    for _ in range(20):  # the right pixel of each left pixel: x_r = x_l - d(x_r)
        x_right = lc - disparity(lr, x_right)
    truth = disparity(lr, x_right)
    lost = (x_right < 0) | (np.abs(lc - truth - x_right) > 0.01)
    return left, right, np.where(lost, np.nan, truth)


def photo_fields():
    def steps(rows, cols):  # three fronto-parallel planes and a floor-like slant
        return np.where(cols < 75, 12.3, np.where(cols < 150, 31.7, np.where(
            cols < 210, 20.6, 18.0 + 0.04 * (rows - 128))))

    def smooth(rows, cols):
        return 25.0 + 8.0 * np.sin(2 * np.pi * cols / 210.0) + 0.02 * (rows - 128)

    return {"steps": steps, "smooth": smooth}


def photo_pairs(noise=0.01):
    from skimage.color import rgb2gray as gray

    images = {"camera": data.camera(), "astronaut": gray(data.astronaut()),
              "coffee": gray(data.coffee()), "chelsea": gray(data.chelsea()),
              "brick": data.brick(), "gravel": data.gravel(), "grass": data.grass()}
    pairs = {}
    for k, (name, image) in enumerate(images.items()):
        for field_name, field in photo_fields().items():
            pairs[f"{name}/{field_name}"] = warped_pair(image, field, noise, seed=k)
    return pairs


def photos_section(pairs, tile):
    pooled = {}
    for left, right, truth_map in pairs.values():
        moire = disparity_map(left, right, tile=tile, max_disparity=48)
        every = disparity_map(left, right, tile=tile, max_disparity=48, min_confidence=0.0)
        bounds = moire.tile_bounds
        truth, spread = truth_per_tile(truth_map, bounds, tile)
        phase = phase_correlation_tiles(left, right, bounds, every.tile_coarse)
        sgbm = per_tile_median(sgbm_map(gray_to_rgb8(left), gray_to_rgb8(right), 48), bounds)
        for name, est in (("napari-moire (default)", moire.tile_disparity),
                          ("napari-moire (min_confidence 0)", every.tile_disparity),
                          ("phase_cross_correlation (same coarse shift)", phase),
                          ("OpenCV StereoSGBM, per-tile median", sgbm)):
            pooled.setdefault(name, []).append((est, truth, spread))
    parts = []
    for title, fronto in (("all tiles with ground truth", False),
                          (f"fronto-parallel tiles (spread < {FRONTO_SPREAD} px)", True)):
        rows = []
        for name, chunks in pooled.items():
            est, truth, spread = (np.concatenate(c) for c in zip(*chunks, strict=True))
            subset = spread < FRONTO_SPREAD if fronto else np.ones(len(est), dtype=bool)
            rows.append(accuracy_row(name, est, truth, subset))
        parts.append(f"**Tile {tile} px, {title}:**\n\n" + table(ACC_HEADER, rows))
    return "\n\n".join(parts)


def null_section(pairs, tile):
    """False valid tiles when the right image shows another scene (the validity test's k)."""
    names = list(pairs)
    confidence, n_tiles = [], 0
    for k, name in enumerate(names):
        left = pairs[name][0]
        other = pairs[names[(k + 3) % len(names)]][1]  # another photograph
        rows, cols = min(left.shape[0], other.shape[0]), min(left.shape[1], other.shape[1])
        result = disparity_map(left[:rows, :cols], other[:rows, :cols], tile=tile,
                               max_disparity=48, min_confidence=0.0)
        n_tiles += len(result.tile_valid)
        confidence.append(result.tile_confidence[result.tile_valid])
    confidence = np.concatenate(confidence)
    rows = [[f"{k:g}", f"{np.sum(confidence >= k)}", f"{np.sum(confidence >= k) / n_tiles:.2%}"]
            for k in (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)]
    return (f"{len(names)} pairs whose right image is another photograph (tile {tile}, search "
            f"0..48 px, {n_tiles} tiles): tiles that would be valid at each k.\n\n"
            + table(["min_confidence k", "false valid tiles", "of all tiles"], rows))


def main():
    left_rgb, right_rgb, gt = data.stereo_motorcycle()
    gt = np.where(np.isfinite(gt), gt, np.nan).astype(np.float64)
    sections = []
    accuracy48, moire48, truth48, spread48, sgbm48 = motorcycle_section(left_rgb, right_rgb, gt, 48)
    accuracy32, *_ = motorcycle_section(left_rgb, right_rgb, gt, 32)
    sections += [accuracy48, accuracy32]
    pairs = photo_pairs()
    sections.append("**Unrelated images: how often a tile passes the validity test "
                    "support > chance + k·sqrt(chance):**\n\n" + null_section(pairs, 48))
    sections.append("**Depth of a few tiles (tile 48; Z = f B / (d + doffs), f = 994.978 px, "
                    "B = 193.001 mm, doffs = 31.086 px):**\n\n"
                    + depth_table(moire48, truth48, spread48, sgbm48))
    sections.append("**Time for the whole map (tile 48; sizes are mosaics of the pair):**\n\n"
                    + timing_section(left_rgb, right_rgb, 48))
    sections.append("**Dask workers (the machine has 2 cores):**\n\n"
                    + dask_section(left_rgb, right_rgb, 48))
    sections.append("**Synthetic pair with a known disparity field:**\n\n" + synthetic_section(32))
    sections.append(
        "**Photographs warped by known disparity fields** (" + ", ".join(PHOTOS) + " from "
        "`skimage.data`; each warped by a field of three fronto-parallel planes and a "
        "floor-like slant, and by a smooth field 17-33 px, at twice the resolution, then both "
        "views 2x2-binned, noise sigma 0.01; search 0..48 px):\n\n"
        + photos_section(pairs, 48) + "\n\n" + photos_section(pairs, 32))
    intro = (
        "Middlebury 2014 Motorcycle from `skimage.data.stereo_motorcycle()` (500x741, "
        "disparities 7-60 px), search range 0..72 px. Each tile's truth is the median of its "
        "known ground-truth pixels (tiles with >= 50 % known). Phase correlation gets the same "
        "integer coarse shift napari-moire's search found for the tile (without it, a 48 px "
        "tile cannot register shifts of tens of pixels), unsheared; it has no validity test, "
        "so it reports every tile with a coarse shift. SGBM (blockSize 5, P1 = 8·3·25, "
        "P2 = 32·3·25, uniqueness 10, speckle filter) gives a dense map; a tile's value is the "
        "median of its valid pixels (>= 10 % needed). 'Within 1 px (of all)' counts "
        "unmeasured tiles as misses."
    )
    write_section("bench_stereo", "Disparity maps on a real stereo pair",
                  intro + "\n\n" + "\n\n".join(sections))


if __name__ == "__main__":
    main()
