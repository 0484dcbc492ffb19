"""Study (issue 10): does fitting the Moiré windows on the dots of several blob scales
help the per-pixel map, as averaging over scales helped the tile measurement (issue 9,
``disparity.across_scales``)? Prints only.

The default map fits each 24 px window (stride 12) on one set of dots, the maxima of the
negative Laplacian of Gaussian at sigma 1 px. The variants fit every window on the dots
of each of `SCALES` (the same ``WINDOW_DENSITY`` per cell, the same acceptance rule, the
left image's dots found with the matcher as the default's are) and combine:

- ``windows``: per window, the scales whose fit passes the acceptance rule; the one with
  the most dots paired beyond chance (support − chance) is the reference, the scales
  within ``AGREE`` px of it are averaged, weighted by their dots paired beyond chance;
  the per-pixel residual is then spread from the windows as the default's;
- ``pixels``: each scale's per-pixel residual (the default's spreading), averaged per
  pixel over the scales that refined the pixel.

Per scene (one run each; the CPU ratios are the medians of ``ROUNDS`` rounds, each
running SGBM, the default and the variants one after the other): coverage of the
ground-truth-known pixels / SGBM's, bad-2 and median |error| on the pixels both the map
and SGBM cover (``bench_stereo.scores``), the CPU time against the default map (paired
per round) and against SGBM.

The script also prints, for the default map, the share of the pixels both cover that a
kept Moiré window refined and the median |error| there and on the rest; and, per scale,
the share of all windows fitted at all (at least ``MIN_DOTS`` dots of both images) and
kept, and the median |difference| of each scale's window residual to the sigma 1 px one
where both are kept.

Run: ``OMP_NUM_THREADS=1 python benchmarks/study_dense_scales.py`` (about 25 s on 2 cores).

Findings (2026-12-17, the 2-core development machine; not adopted):

- The median |error| on the pixels both cover barely moves: Motorcycle 0.143 → 0.141
  (windows) / 0.142 (pixels), Teddy 0.174 → 0.172 / 0.173, Books 0.249 → 0.244 / 0.247 px
  (SGBM 0.220, 0.188, 0.292); Tsukuba (whole-pixel truth) 0.131 → 0.132–0.133. Teddy
  stays at 0.92 × SGBM, far from the aim of 0.8 ×. Coverage is unchanged; bad-2 is
  unchanged or up by 0.02–0.03 points (Teddy 5.95 → 5.97–5.98 %, still below SGBM's
  7.46 %).
- The coarse scales cannot fill a 24 px window: at sigma 2 px only 1–5 % of the windows
  have enough Laplacian-of-Gaussian maxima (``MIN_DOTS``; 83–96 % at sigma 1 px) and 1–3 %
  are kept; at sigma 1.4 px 52–73 % have enough dots and 20–34 % are kept (41–59 % at
  sigma 1 px). So "1+1.4+2" is in effect "1+1.4". The tile measurement, where averaging
  over scales helped, fits 48 px tiles, which hold enough dots at every scale.
- Where two scales are both kept they agree to a median of 0.03–0.07 px, against a
  median error of 0.14–0.25 px: most of the error is common to all scales (what the
  window shares: the surface's slant and depth edges under a 24 px window, the coarse
  map's pre-warp), not the per-scale photometric and sampling noise that averaging
  removes. Larger windows for the coarse scales would bring back the tiling that the
  per-pixel map replaced.
- Where the default's error lies: a kept window refines 88 % of the pixels both cover on
  Motorcycle and Teddy, 66 % on Books (81 % on Tsukuba), at a median |error| of 0.132,
  0.156 and 0.190 px; the rest keep SGBM's parabola at 0.291, 0.500 and 0.417 px. Those
  unrefined pixels, not the precision of the refined ones, hold Teddy and Books above
  0.8 × SGBM; the sigma 1.4 px windows add few of them back (the "windows" variant takes
  any kept scale).
- The cost is not small: CPU time 1.05–1.16 × the default's with two scales per window,
  1.08–1.25 × with three, 1.05–1.30 × per pixel; on Tsukuba (the default 2.5–2.6 × SGBM's
  CPU time) that is 2.9–3.3 × SGBM's, at or over the target of 3 (the default's own
  CPU/SGBM moves by ±0.2 between runs on the shared machine: no safe margin).

Measured by the run above (3 rounds per scene; CPU/SGBM per round, its median):

==========  ===============  ==========  ======  ===========  ========
scene       variant          bad-2       median  CPU/default  CPU/SGBM
==========  ===============  ==========  ======  ===========  ========
motorcycle  default (1)      5.72 %      0.143   1.00         1.68
motorcycle  1+1.4 windows    5.72 %      0.141   1.08         1.81
motorcycle  1+1.4+2 pixels   5.72 %      0.142   1.27         2.13
tsukuba     default (1)      3.80 %      0.131   1.00         2.57
tsukuba     1+1.4 windows    3.80 %      0.133   1.14         2.93
tsukuba     1+1.4+2 windows  3.80 %      0.132   1.25         3.14
teddy       default (1)      5.95 %      0.174   1.00         1.92
teddy       1+1.4 windows    5.97 %      0.172   1.16         2.22
books       default (1)      5.98 %      0.249   1.00         1.85
books       1+1.4 windows    5.98 %      0.244   1.11         2.08
==========  ===============  ==========  ======  ===========  ========

(coverage / SGBM 0.969, 0.976, 0.971, 0.957 for every variant; SGBM's bad-2 6.37, 4.44,
7.46, 6.32 %.) A gain of 1–2 % of the median error for 8–25 % more CPU time, with Teddy still at
0.92 × SGBM: the default keeps one scale.
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _scenes import cpu_rounds, each_scene  # noqa: E402
from bench_stereo import SCENES, load_scene, scores, search_width, sgbm_standard  # noqa: E402
from napari_moire import disparity_map  # noqa: E402
from napari_moire._compiled import kernels  # noqa: E402
from napari_moire.stereo import _dense, _refine  # noqa: E402
from napari_moire.stereo._tiles import MIN_DOTS  # noqa: E402

#: Blob scales (sigma, px) studied: the default's 1 px, then half and a whole octave up.
SCALES = {"1+1.4": (1.0, 1.4142), "1+1.4+2": (1.0, 1.4142, 2.0)}
#: Largest difference (px) between a scale's window residual and the reference's.
AGREE = 0.5
#: Timing rounds per scene.
ROUNDS = 3

_KERNELS = kernels(_refine.__package__)
#: The per-scale window grids of the last variant run (for the agreement diagnostic).
RECORD: list = []


def dots_at(image, origin, stride, density, sigma):
    """``_refine.window_dots`` with the Laplacian of Gaussian at `sigma` px."""
    gauss, second = _refine._log_kernels(sigma)
    image = np.asarray(image, dtype=np.float32)
    border = cv2.BORDER_REPLICATE
    _, response, points = _KERNELS.blob_maxima(
        cv2.sepFilter2D(image, cv2.CV_32F, second, gauss, borderType=border),
        cv2.sepFilter2D(image, cv2.CV_32F, gauss, second, borderType=border))
    return _KERNELS.cell_dots(response, points, int(origin[0]), int(origin[1]), int(stride),
                              max(1, round(density * stride * stride)), _refine._UPSAMPLE)


def window_grid(left_dots, right_dots, coarse, rows, cols, first, window):
    """Each window's residual (px, NaN where not kept), dots paired beyond chance and
    whether it was fitted at all (enough dots and known pixels): the middle of
    ``_refine.moire_residual``."""
    bases, base_cells = left_dots
    partners, partner_cells = right_dots
    grid = np.full((len(rows), len(cols)), np.nan)
    excess = np.zeros(grid.shape)
    known = cv2.integral(np.isfinite(coarse).astype(np.uint8))
    cover = (known[np.ix_(rows + window, cols + window)] - known[np.ix_(rows, cols + window)]
             - known[np.ix_(rows + window, cols)] + known[np.ix_(rows, cols)])
    n_partners = np.bincount(_refine._members(partner_cells, first, grid.shape)[0],
                             minlength=grid.size).reshape(grid.shape)
    n_bases = np.bincount(_refine._members(base_cells, first, grid.shape)[0],
                          minlength=grid.size).reshape(grid.shape)
    eligible = ((cover >= 0.5 * window * window) & (n_bases >= MIN_DOTS)
                & (n_partners >= MIN_DOTS))
    residual, support, chance, count, fitted = _refine.fit_windows(
        bases, base_cells, partners, first, grid.shape, eligible)
    step = np.hypot(*residual.T) / _refine._UPSAMPLE
    kept = fitted & _refine.ring_rule(support, chance, count) & (step <= _refine.MAX_STEP)
    grid.ravel()[kept] = residual[kept, 1] / _refine._UPSAMPLE
    excess.ravel()[kept] = (support - chance)[kept]
    return grid, excess, eligible


def combine_windows(grids, excesses):
    """Per window: the excess-weighted mean of the kept scales within AGREE px of the
    kept scale with the largest excess (NaN where no scale was kept)."""
    grids, excesses = np.asarray(grids), np.asarray(excesses)
    kept = np.isfinite(grids)
    reference = np.take_along_axis(grids, np.argmax(np.where(kept, excesses, -1.0), axis=0)[
        None], axis=0)[0]
    with np.errstate(invalid="ignore"):
        use = kept & (np.abs(grids - reference) <= AGREE)
    weight = np.where(use, excesses, 0.0)
    total = weight.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, (weight * np.nan_to_num(grids)).sum(axis=0) / total, np.nan)


def multi_scale_residual(scales, how):
    """A replacement of ``_refine.moire_residual`` whose left dots are one set per scale."""
    def residual(left_dots, warped, coarse, origin, box, shape, window, density):
        r0, c0, r1, c1 = box
        stride = window // 2
        rows = _refine.moire_windows(r0 + origin[0], r1 + origin[0], shape[0], window) - origin[0]
        cols = _refine.moire_windows(c0 + origin[1], c1 + origin[1], shape[1], window) - origin[1]
        right_dots = [dots_at(warped, origin, stride, density, s) for s in scales]
        yield
        if not (len(rows) and len(cols)):
            return _refine._spread(np.full((len(rows), len(cols)), np.nan), rows, cols, box,
                                   window, coarse)
        first = ((rows[0] + origin[0]) // stride, (cols[0] + origin[1]) // stride)
        fits = [window_grid(lefts, rights, coarse, rows, cols, first, window)
                for lefts, rights in zip(left_dots, right_dots, strict=True)]
        RECORD.append([(grid, eligible) for grid, _, eligible in fits])
        if how == "windows":
            grid = combine_windows([f[0] for f in fits], [f[1] for f in fits])
            return _refine._spread(grid, rows, cols, box, window, coarse)
        spread = [_refine._spread(grid, rows, cols, box, window, coarse) for grid, _, _ in fits]
        refined = np.array([s[1] for s in spread])
        values = np.array([np.where(s[1], s[0], 0.0) for s in spread])
        n = refined.sum(axis=0)
        mean = np.where(n > 0, values.sum(axis=0) / np.maximum(n, 1), 0.0)
        return np.where(np.isfinite(coarse[r0:r1, c0:c1]), mean, np.nan).astype(
            np.float32), n > 0
    return residual


@contextlib.contextmanager
def variant(scales, how):
    """The map's Moiré step fitted on the dots of `scales`, combined `how`."""
    saved = _dense.window_dots, _dense.moire_residual
    _dense.window_dots = lambda image, origin, stride, density: [
        dots_at(image, origin, stride, density, s) for s in scales]
    _dense.moire_residual = multi_scale_residual(scales, how)
    try:
        yield
    finally:
        _dense.window_dots, _dense.moire_residual = saved


def scene_study(name):
    left, right, truth = load_scene(name)
    width = search_width(truth)
    top = width - 1
    runs = {"default (sigma 1)": contextlib.nullcontext}
    for label, scales in SCALES.items():
        for how in ("windows", "pixels"):
            runs[f"{label} {how}"] = lambda scales=scales, how=how: variant(scales, how)
    agreement = agreement_between_scales(left, right, top, SCALES["1+1.4+2"])
    disparity_map(left, right, top)  # warm-up: compiled kernels, caches
    cpu, peer, maps = cpu_rounds(lambda: sgbm_standard(left, right, width), runs,
                                 lambda: disparity_map(left, right, top).disparity, ROUNDS)
    peer_coverage, peer_bad2, peer_median = scores(peer, truth, peer)
    base = np.asarray(cpu["default (sigma 1)"])
    print(f"\n{name}: SGBM bad-2 {peer_bad2:.2%}, median |error| {peer_median:.3f} px")
    print("  variant                coverage/SGBM  bad-2   median  /SGBM  CPU/default  "
          "CPU/SGBM")
    for label in runs:
        coverage, bad2, median = scores(maps[label], truth, peer)
        times = np.asarray(cpu[label])
        print(f"  {label:<22} {coverage / peer_coverage:13.3f}  {bad2:6.2%}  {median:6.3f}"
              f"  {median / peer_median if peer_median else float('inf'):5.2f}"
              f"  {np.median(times / base):11.2f}"
              f"  {np.median(times / np.asarray(cpu['peer'])):8.2f}")
    print(f"  sigma 1, 1.4, 2: windows with enough dots {agreement[0]}, kept {agreement[1]}; "
          f"median |residual difference| to sigma 1 where both are kept: {agreement[2]} px")
    share, on_refined, on_rest = refined_split(left, right, top, truth, peer)
    print(f"  default: {share:.0%} of the pixels both cover refined by a kept window, median "
          f"|error| {on_refined:.3f} px there, {on_rest:.3f} px on the others (SGBM's value)")


def refined_split(left, right, top, truth, peer):
    """The default map's median |error| on the pixels both cover, split into those a kept
    Moiré window refined and those left with SGBM's parabola; and the refined share."""
    refined = np.zeros(truth.shape, bool)
    original = _dense.moire_residual

    def recording(left_dots, warped, coarse, origin, box, shape, window, density):
        out = yield from original(left_dots, warped, coarse, origin, box, shape, window,
                                  density)
        refined[origin[0] + box[0]:origin[0] + box[2],
                origin[1] + box[1]:origin[1] + box[3]] = out[1]
        return out

    _dense.moire_residual = recording
    try:
        estimate = disparity_map(left, right, top).disparity
    finally:
        _dense.moire_residual = original
    common = np.isfinite(truth) & np.isfinite(estimate) & np.isfinite(peer)
    error = np.abs(estimate - truth)
    return (refined[common].mean(), np.median(error[common & refined]),
            np.median(error[common & ~refined]))


def agreement_between_scales(left, right, top, scales):
    """Per scale, the share of all windows fitted (enough dots, ``MIN_DOTS``) and kept,
    and the median |difference| of each scale's window residual to the first scale's
    where both are kept."""
    RECORD.clear()
    with variant(scales, "windows"):
        disparity_map(left, right, top)
    per_scale = list(zip(*RECORD, strict=True))
    stacks = [np.concatenate([g.ravel() for g, _ in fits]) for fits in per_scale]
    fitted = ", ".join(f"{np.concatenate([e.ravel() for _, e in fits]).mean():.0%}"
                       for fits in per_scale)
    kept = ", ".join(f"{np.isfinite(g).mean():.0%}" for g in stacks)
    differences = []
    for g in stacks[1:]:
        both = np.isfinite(g) & np.isfinite(stacks[0])
        differences.append(f"{np.median(np.abs(g - stacks[0])[both]):.3f}")
    return fitted, kept, ", ".join(differences)


def main() -> int:
    return each_scene(scene_study, SCENES)


if __name__ == "__main__":
    sys.exit(main())
