"""Study (issue 10): why do some pixels get no kept Moiré window, and can a second chance
refine them? Prints only.

The default map refines SGBM's coarse map by Moiré fits in 24 px windows (stride 12) and
keeps SGBM's parabola value where no window around a pixel was kept
(``study_dense_scales``: those pixels hold Teddy and Books above 0.8 × SGBM's median
error). Per scene this script

1. characterises the pixels both the map and SGBM cover that no kept window refined: the
   first clause of the acceptance rule that the window whose centre is nearest fails
   (``REASONS``, in the order of ``_refine.moire_residual``: at least half the window's
   map known, ``MIN_DOTS`` dots in both images, the fit (``fit_entries``: at least 6 of
   its dots paired at every iteration), then ``ring_rule``'s significance, minimum excess
   and confidence, then ``MAX_STEP``); where the ground truth is a depth edge (its range in
   the ``EDGE_BOX`` box around the pixel ≥ 2 px), slanted (its range in the 24 px box
   ≥ 1 px) or flat; and how many have a NaN map pixel (occlusion, left-right failure)
   within 12 px;
2. tries two second chances for those pixels only (the refined ones keep the default's
   value): ``+ 48 px Moiré``, the same fit and acceptance rule in 48 px windows (stride
   24, the tile map's tile; the same dot density, the dots of both strides from one set of
   Laplacian-of-Gaussian candidates, only the windows over an unrefined pixel fitted), the
   residual spread by the same tent weights; ``+ LK``, ``_refine.lk_residual`` on the
   pre-warped right image with a zero coarse map (``refine="lk"`` started from the
   cubic pre-warp instead of its own bilinear warp).

It prints coverage / SGBM's, bad-2 and median |error| on the pixels both cover
(``bench_stereo.scores``), the second chance's share of those pixels and its median
|error| there (and the default's on the same pixels), and the CPU time against the default
and against SGBM (medians of ``ROUNDS`` paired rounds).

Run: ``OMP_NUM_THREADS=1 python benchmarks/study_unrefined.py`` (about 25 s on 2 cores).

Findings (2026-12-17, the 2-core development machine; not adopted):

- The unrefined pixels are not short of texture: the nearest window has too few dots for
  ≤ 1.3 % of them and a step over 1 px for none. Their windows' dots do not pair beyond
  chance: the minimum excess (10 dots) fails for 43–59 %, the fit itself (fewer than 6
  pairs) for 19–46 %, the significance for 9–23 %, half the window unknown for ≤ 5 %
  (Motorcycle / Tsukuba / Teddy / Books: min excess 59 / 55 / 48 / 43 %, not fitted
  19 / 22 / 32 / 46 %, significance 15 / 23 / 15 / 9 %). The pre-warped right window does
  not match the left one under one shift: the window straddles two depths or the coarse
  map is wrong there.
- They lie at depth edges and occlusions: 45 / 24 / 59 / 37 % of the unrefined pixels are
  within 4 px of a ground-truth jump of 2 px or more, against 19 / 12 / 18 / 17 % of the
  refined ones; 76 / 63 / 93 / 68 % have a NaN map pixel within 12 px (refined 33–43 %).
  At those edges SGBM's own error is 0.45 / 0.25 / 0.81 / 0.67 px (median): errors of the
  coarse match that no sub-pixel window can correct. Slanted surfaces are not the main
  cause: the refined pixels are more often on slants than the unrefined ones on three
  scenes (Books, 57 % of its unrefined pixels on slants against 34 % of the refined, is
  the exception).
- A second chance barely helps where it matters. The 48 px windows refine a further
  11 / 19 / 12 / 34 % of the pixels; on Teddy and Books their median |error| there moves
  0.500 → 0.490 and 0.396 → 0.395 px (Motorcycle 0.289 → 0.256; Tsukuba, whole-pixel
  truth, 0.062 → 0.114). Lucas–Kanade makes them worse on Teddy and Books (0.576, 0.449).
- The overall medians drop 1–4 % (48 px: 0.143 → 0.141, 0.174 → 0.171, 0.249 → 0.238;
  Teddy still 0.91 × SGBM) and bad-2 stays below SGBM's, but the CPU time is 1.13–1.18 ×
  the default's with 48 px windows (their fit costs about as much as the 24 px one: four
  times the dots per window, a quarter of the windows) and 1.20–1.36 × with LK, against a
  budget of 1.05 × (Tsukuba's default is 2.6–2.8 × SGBM's, the target 3: the variants
  reach 3.1 and 3.5). Neither is adopted; the aim of 0.8 × SGBM on Teddy and Books needs
  a better coarse map at depth edges, not a second sub-pixel fit.

Measured by the run above (3 rounds per scene; CPU/SGBM per round, its median):

==========  =============  =============  ======  ======  ===========  ========
scene       variant        coverage/SGBM  bad-2   median  CPU/default  CPU/SGBM
==========  =============  =============  ======  ======  ===========  ========
motorcycle  default        0.969          5.72 %  0.143   1.00         1.72
motorcycle  + 48 px Moiré  0.969          5.71 %  0.141   1.16         1.99
motorcycle  + LK           0.967          5.70 %  0.141   1.34         2.30
tsukuba     default        0.976          3.80 %  0.131   1.00         2.64
tsukuba     + 48 px Moiré  0.976          3.81 %  0.141   1.18         3.13
tsukuba     + LK           0.972          3.78 %  0.156   1.27         3.46
teddy       default        0.971          5.95 %  0.174   1.00         1.98
teddy       + 48 px Moiré  0.971          5.97 %  0.171   1.13         2.23
teddy       + LK           0.968          5.85 %  0.173   1.20         2.38
books       default        0.957          5.98 %  0.249   1.00         1.80
books       + 48 px Moiré  0.957          6.01 %  0.238   1.14         2.07
books       + LK           0.949          5.93 %  0.243   1.36         2.39
==========  =============  =============  ======  ======  ===========  ========

(SGBM's bad-2 6.37, 4.44, 7.46, 6.32 %, median 0.220, 0.000, 0.188, 0.292 px.)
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
from napari_moire.rings import MIN_CONFIDENCE, MIN_EXCESS, SIGNIFICANCE  # noqa: E402
from napari_moire.stereo import _dense, _refine  # noqa: E402
from napari_moire.stereo._tiles import MIN_DOTS  # noqa: E402

#: The default map's Moiré window (px).
WINDOW = 24
#: Box (px) whose truth range of 2 px or more marks a depth edge near a pixel.
EDGE_BOX = 9
#: The second chance's Moiré window (px): the tile map's tile.
LARGE = 48
#: Timing rounds per scene.
ROUNDS = 3
#: Why a window is not kept, in the order the clauses are tested (the first failing one).
REASONS = ("kept", "half unknown", "few dots", "not fitted", "significance", "min excess",
           "confidence", "step > 1 px")

_KERNELS = kernels(_refine.__package__)
#: Per run: the last block's recorded planes (one block per scene here).
RECORD: dict = {}


def both_strides(image, origin, density):
    """``_refine.window_dots`` at the default's stride and the large window's, from one
    set of candidates (one Laplacian-of-Gaussian filtering)."""
    _, response, points = _refine._blob_dots(image)
    return tuple(_KERNELS.cell_dots(response, points, int(origin[0]), int(origin[1]), stride,
                                    max(1, round(density * stride * stride)), _refine._UPSAMPLE)
                 for stride in (WINDOW // 2, LARGE // 2))


def only_cells(dots, cells, first, wanted, grow):
    """The dots in the cells of the `wanted` windows (each window covers its start cell
    and the next along each axis), the cells grown by `grow` (so that partners just
    outside can still pair): what the fit of those windows reads."""
    mask = np.zeros((wanted.shape[0] + 1, wanted.shape[1] + 1), bool)
    for di in (0, 1):
        for dj in (0, 1):
            mask[di:di + wanted.shape[0], dj:dj + wanted.shape[1]] |= wanted
    if grow:
        mask = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    i, j = cells[:, 0] - first[0], cells[:, 1] - first[1]
    inside = (i >= 0) & (j >= 0) & (i < mask.shape[0]) & (j < mask.shape[1])
    keep = np.zeros(len(cells), bool)
    keep[inside] = mask[i[inside], j[inside]]
    return dots[keep], cells[keep]


def window_grid(bases, base_cells, partners, partner_cells, coarse, rows, cols, first,
                window, wanted=None):
    """Each window's residual (px, NaN where not kept) and the first clause it fails
    (index in REASONS, 0 = kept): the middle of ``_refine.moire_residual``."""
    shape = (len(rows), len(cols))
    known = cv2.integral(np.isfinite(coarse).astype(np.uint8))
    cover = (known[np.ix_(rows + window, cols + window)] - known[np.ix_(rows, cols + window)]
             - known[np.ix_(rows + window, cols)] + known[np.ix_(rows, cols)])
    n_partners = np.bincount(_refine._members(partner_cells, first, shape)[0],
                             minlength=int(np.prod(shape))).reshape(shape)
    n_bases = np.bincount(_refine._members(base_cells, first, shape)[0],
                          minlength=int(np.prod(shape))).reshape(shape)
    half = cover >= 0.5 * window * window
    dots = (n_bases >= MIN_DOTS) & (n_partners >= MIN_DOTS)
    eligible = half & dots & (True if wanted is None else wanted)
    residual, support, chance, count, fitted = _refine.fit_windows(
        bases, base_cells, partners, first, shape, eligible)
    excess = support - chance
    room = count - chance
    with np.errstate(invalid="ignore", divide="ignore"):
        confidence = np.where(room > 0, np.clip(excess / np.where(room > 0, room, 1), 0, 1), 0)
    clauses = [half.ravel(), dots.ravel(), fitted,
               (count > 0) & (excess / np.sqrt(np.maximum(chance, 1.0)) >= SIGNIFICANCE),
               excess >= MIN_EXCESS, confidence >= MIN_CONFIDENCE,
               np.hypot(*residual.T) / _refine._UPSAMPLE <= _refine.MAX_STEP]
    reason = np.zeros(len(fitted), np.int64)
    for i, ok in reversed(list(enumerate(clauses, start=1))):
        reason[~ok] = i
    grid = np.full(shape, np.nan)
    kept = reason == 0
    grid.ravel()[kept] = residual[kept, 1] / _refine._UPSAMPLE
    return grid, reason.reshape(shape)


def nearest_window(grid, rows, cols, box, window):
    """Per pixel of `box`, the values of `grid` at the window whose centre is nearest."""
    r0, c0, r1, c1 = box
    stride = window // 2
    i = np.clip(np.rint((np.arange(r0, r1) - rows[0] - (window - 1) / 2) / stride), 0,
                len(rows) - 1).astype(int)
    j = np.clip(np.rint((np.arange(c0, c1) - cols[0] - (window - 1) / 2) / stride), 0,
                len(cols) - 1).astype(int)
    return grid[np.ix_(i, j)]


def windows_of(origin, box, shape, window, block_shape):
    r0, c0, r1, c1 = box
    rows = _refine.moire_windows(r0 + origin[0], r1 + origin[0], shape[0], window) - origin[0]
    cols = _refine.moire_windows(c0 + origin[1], c1 + origin[1], shape[1], window) - origin[1]
    rows = rows[(rows >= 0) & (rows + window <= block_shape[0])]
    cols = cols[(cols >= 0) & (cols + window <= block_shape[1])]
    return rows, cols


def studied_residual(how):
    """A replacement of ``_refine.moire_residual``: the default, plus the second chance
    `how` (None, "large" or "lk") on the pixels no kept window refined; records planes."""
    def residual(left_dots, warped, coarse, origin, box, shape, window, density):
        (bases, base_cells), large_left, left_gray = left_dots
        stride = window // 2
        if how == "large":
            (partners, partner_cells), large_right = both_strides(warped, origin, density)
        else:
            partners, partner_cells = _refine.window_dots(warped, origin, stride, density)
        yield
        rows, cols = windows_of(origin, box, shape, window, coarse.shape)
        first = ((rows[0] + origin[0]) // stride, (cols[0] + origin[1]) // stride)
        grid, reason = window_grid(bases, base_cells, partners, partner_cells, coarse, rows,
                                   cols, first, window)
        out, refined = _refine._spread(grid, rows, cols, box, window, coarse)
        RECORD.update(refined=refined.copy(), reason=nearest_window(reason, rows, cols, box,
                                                                    window))
        second = np.zeros_like(refined)
        if how == "large":
            rows, cols = windows_of(origin, box, shape, LARGE, coarse.shape)
            first = ((rows[0] + origin[0]) // (LARGE // 2), (cols[0] + origin[1]) // (LARGE // 2))
            # Only the large windows over a pixel the default left unrefined (a window
            # reaches the pixels of its own extent only, through the tent weights).
            r0, c0, r1, c1 = box
            todo = np.zeros(coarse.shape, np.uint8)
            todo[r0:r1, c0:c1] = ~refined & np.isfinite(coarse[r0:r1, c0:c1])
            todo = cv2.integral(todo)
            wanted = (todo[np.ix_(rows + LARGE, cols + LARGE)] - todo[np.ix_(rows, cols + LARGE)]
                      - todo[np.ix_(rows + LARGE, cols)] + todo[np.ix_(rows, cols)]) > 0
            grid, _ = window_grid(*only_cells(*large_left, first, wanted, 0),
                                  *only_cells(*large_right, first, wanted, 1), coarse, rows,
                                  cols, first, LARGE, wanted)
            extra, second = _refine._spread(grid, rows, cols, box, LARGE, coarse)
            second = second & ~refined
            out = np.where(second, extra, out).astype(np.float32)
        elif how == "lk":
            r0, c0, r1, c1 = box
            zero = np.where(np.isfinite(coarse), 0.0, np.nan)
            extra = _refine.lk_residual(left_gray, warped, zero)[r0:r1, c0:c1]
            second = ~refined & np.isfinite(extra)
            out = np.where(second, extra, out).astype(np.float32)
        RECORD["second"] = second
        return out, refined | second
    return residual


@contextlib.contextmanager
def variant(how):
    """The map with the study's Moiré step and second chance `how`."""
    saved = _dense.window_dots, _dense.moire_residual

    def dots(image, origin, stride, density):
        if how == "large":
            return (*both_strides(image, origin, density), image)
        return saved[0](image, origin, stride, density), None, image

    _dense.window_dots = dots
    _dense.moire_residual = studied_residual(how)
    try:
        yield
    finally:
        _dense.window_dots, _dense.moire_residual = saved


def local_range(truth, size):
    """Range (max − min) of the known truth in a `size` box around each pixel."""
    kernel = np.ones((size, size), np.uint8)
    high = cv2.dilate(np.where(np.isfinite(truth), truth, -np.inf).astype(np.float32), kernel)
    low = cv2.erode(np.where(np.isfinite(truth), truth, np.inf).astype(np.float32), kernel)
    with np.errstate(invalid="ignore", over="ignore"):
        return high - low


def characterise(name, left, right, top, truth, peer):
    """Why the default leaves pixels unrefined: the failing clause of the nearest window,
    the ground truth's range around them, unknown pixels nearby."""
    with variant(None):
        estimate = disparity_map(left, right, top).disparity
    refined, reason = RECORD["refined"], RECORD["reason"]
    common = np.isfinite(truth) & np.isfinite(estimate) & np.isfinite(peer)
    error = np.abs(estimate - truth)
    rest = common & ~refined
    print(f"  default: {refined[common].mean():.0%} of the pixels both cover refined; "
          f"median |error| refined {np.median(error[common & refined]):.3f}, "
          f"rest {np.median(error[rest]):.3f} px")
    print("  unrefined pixels by the nearest window's first failing clause "
          "(share of the unrefined, median |error|):")
    for i, label in enumerate(REASONS):
        part = rest & (reason == i)
        if part.any():
            print(f"    {label:<14} {part.sum() / rest.sum():6.1%}  {np.median(error[part]):.3f}")
    near, box = local_range(truth, EDGE_BOX), local_range(truth, WINDOW)
    unknown_near = cv2.dilate((~np.isfinite(estimate)).astype(np.uint8),
                              np.ones((WINDOW,) * 2, np.uint8)).astype(bool)
    edge = near >= 2
    print("  by the truth around the pixel      refined (median)  unrefined (median)")
    for label, part in (("depth edge (9 px range >= 2)", edge),
                        ("slant (24 px range >= 1)", ~edge & (box >= 1)),
                        ("flat (24 px range < 1)", ~edge & (box < 1))):
        cells = []
        for where in (common & refined, rest):
            median = np.median(error[where & part]) if (where & part).any() else np.nan
            cells.append(f"{(where & part).sum() / where.sum():7.1%} ({median:.3f})")
        print(f"    {label:<30} {cells[0]:>17}  {cells[1]:>17}")
    print(f"  a NaN map pixel within 12 px: refined {unknown_near[common & refined].mean():.0%}"
          f", unrefined {unknown_near[rest].mean():.0%}")


def scene_study(name):
    left, right, truth = load_scene(name)
    width = search_width(truth)
    top = width - 1
    peer = sgbm_standard(left, right, width)
    peer_coverage, peer_bad2, peer_median = scores(peer, truth, peer)
    print(f"\n{name}: SGBM bad-2 {peer_bad2:.2%}, median |error| {peer_median:.3f} px")
    characterise(name, left, right, top, truth, peer)
    runs = {"default": contextlib.nullcontext, "+ 48 px Moiré": lambda: variant("large"),
            "+ LK": lambda: variant("lk")}
    disparity_map(left, right, top)  # warm-up
    cpu, _, results = cpu_rounds(
        lambda: sgbm_standard(left, right, width), runs,
        lambda: (disparity_map(left, right, top).disparity, RECORD.get("second")), ROUNDS)
    maps = {label: found for label, (found, _) in results.items()}
    seconds = {label: second for label, (_, second) in results.items()}
    base = np.asarray(cpu["default"])
    common = np.isfinite(truth) & np.isfinite(peer)
    print("  variant         coverage/SGBM  bad-2   median  /SGBM  2nd-chance share  its median"
          "  CPU/default  CPU/SGBM")
    for label in runs:
        coverage, bad2, median = scores(maps[label], truth, peer)
        times = np.asarray(cpu[label])
        second = seconds[label] if label != "default" else None
        if second is not None:
            part = common & second & np.isfinite(maps[label])
            share = f"{part.sum() / (common & np.isfinite(maps[label])).sum():16.1%}"
            its = f"{np.median(np.abs(maps[label] - truth)[part]):10.3f}"
            was = np.median(np.abs(maps["default"] - truth)[part & np.isfinite(maps['default'])])
            its += f" (was {was:.3f})"
        else:
            share, its = f"{'':16}", f"{'':10}"
        print(f"  {label:<15} {coverage / peer_coverage:13.3f}  {bad2:6.2%}  {median:6.3f}"
              f"  {median / peer_median if peer_median else np.inf:5.2f}  {share}  {its}"
              f"  {np.median(times / base):11.2f}"
              f"  {np.median(times / np.asarray(cpu['peer'])):8.2f}")


def main() -> int:
    return each_scene(scene_study, SCENES)


if __name__ == "__main__":
    sys.exit(main())
