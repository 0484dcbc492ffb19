"""Study (issue 9): would more precise dots, weighted pairs or more dots close the gap to
phase correlation on the real tiles? Prints tables; writes no docs.

The tiles, cuts, same-view control and noise are those of ``bench_real_tiles.py`` (its
``tiles``, ``control_tiles``, seeds ``seed``, ``seed + 1``, ``seed + 3``); each tile pair
is measured as the protocol does, ``measure_disparity(left, right, angle=5)``, in four
conditions: the real pair, the same-view control, and the real pair with 2 and with 4
gray levels of independent noise. Cells are median |err| (no answer: infinite), no
answer and gross (> 1 px) among answers; a variant is chosen on Motorcycle + Teddy and
confirmed on Tsukuba + Books (and the noise rows).

1. Weights of the fit, on the pairs of the reported answer: the reported fit is the mean
   offset of the pairs within the tolerance of the field (``fitted_pair_offsets``); it
   is re-fitted here from the reported answer (pairs re-found each iteration) with the
   pairs weighted by inverse variance from the σ = 1 px blob response's curvature
   across the disparity (position error ≈ noise / curvature, both dots of a pair), the
   same with a floor (a dot's variance σ_r² / (2 curvature²), the parabola vertex's,
   σ_r the tile's noise by Immerkær's estimate times the LoG's noise gain, plus the pairs'
   robust variance beyond it as a term all pairs share), and Huber's
   M-estimate (k = 1.345 robust sd, the textbook 95 % efficiency).
2. Sub-pixel rules for the dots, end to end (``napari_moire.dots._blob_positions``
   replaced): the default parabola vertex along rows and columns, a 2-D quadratic fitted
   to the 3 × 3 neighbourhood, a Gaussian (parabola of the log), and the maximum of the
   cubic-spline interpolated response (Newton steps).
3. More dots: the σ = 1 px maxima available against those kept at the default density.
4. Split-half noise against the spread (see ``bench_real_tiles.split_half_noise``).

Run: ``python benchmarks/study_dot_precision.py [--seeds 0 10 20]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.color import rgb2gray

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_real_tiles as bench  # noqa: E402
import napari_moire as nm  # noqa: E402
from napari_moire import dots  # noqa: E402
from napari_moire.rings import TOLERANCE_BETWEEN  # noqa: E402

SCENES = ("Motorcycle", "Tsukuba", "Teddy", "Books")
CONDITIONS = ("real", "control", "noise 2", "noise 4")
#: Pooled rows: a variant is chosen on the first group and confirmed on the second.
GROUPS = {"Motorcycle + Teddy (choice)": ("Motorcycle", "Teddy"),
          "Tsukuba + Books (confirmation)": ("Tsukuba", "Books"), "pooled": SCENES}
DEFAULT_BLOBS = dots._blob_positions


def collect(seed, levels=(2, 4)):
    """Every tile pair of the protocol in each condition: (scene, condition, left, right,
    residual); the conditions are the real pair, the same-view control and the real pair
    with independent noise of each of `levels` gray levels ("noise 2", ...)."""
    rng, control_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1)
    noise_rng = np.random.default_rng(seed + 3)
    out = []
    for name, left_rgb, right_rgb, gt in bench.scenes():
        left, right = rgb2gray(left_rgb), rgb2gray(right_rgb)
        for r, c, truth, shift in bench.tiles(gt, rng):
            lt = left[r:r + bench.TILE, c:c + bench.TILE]
            rt = right[r:r + bench.TILE, c - shift:c - shift + bench.TILE]
            pairs = {"real": (lt, rt, truth - shift),
                     "control": bench.control_tiles(left, r, c, shift - int(round(truth)),
                                                    float(control_rng.uniform(-0.5, 0.5)))}
            for level in levels:
                pairs[f"noise {level}"] = (lt + noise_rng.normal(0, level / 255, lt.shape),
                                           rt + noise_rng.normal(0, level / 255, rt.shape),
                                           truth - shift)
            out += [(name, cond, *pair) for cond, pair in pairs.items()]
    return out


# --- 2. sub-pixel rules -------------------------------------------------------------

def _maxima(gray, density, sigma):
    """The −LoG(σ) response and the maxima the default keeps (before its refinement)."""
    response = -ndimage.gaussian_laplace(gray, sigma, mode="reflect")
    inner = response[1:-1, 1:-1]
    peaks = inner == ndimage.maximum_filter(response, size=3, mode="nearest")[1:-1, 1:-1]
    rows, cols = np.nonzero(peaks & (inner > 1e-9 * float(np.abs(response).max())))
    rows, cols = rows + 1, cols + 1
    values = response[rows, cols]
    k = min(max(int(round(density * gray.size)), 1), len(values))
    if k < len(values):
        threshold = np.partition(values, len(values) - k)[len(values) - k]
        keep = values > threshold if np.count_nonzero(values >= threshold) > k else \
            values >= threshold
        rows, cols = rows[keep], cols[keep]
    return response, rows, cols


def quadratic_2d(response, rows, cols):
    dr, dc = (g.ravel() for g in np.mgrid[-1:2, -1:2])
    design = np.column_stack([np.ones(9), dr, dc, dr ** 2, dr * dc, dc ** 2])
    patch = np.stack([response[rows + a, cols + b] for a, b in zip(dr, dc, strict=True)], 1)
    _, gr, gc, hrr, hrc, hcc = (patch @ np.linalg.pinv(design).T).T
    det = 4 * hrr * hcc - hrc ** 2
    ok = (det > 0) & (hrr < 0)
    det = np.where(ok, det, 1.0)
    step = np.column_stack([(-2 * hcc * gr + hrc * gc) / det, (hrc * gr - 2 * hrr * gc) / det])
    return np.column_stack([rows, cols]) + np.clip(np.where(ok[:, None], step, 0), -0.5, 0.5)


def gaussian_vertex(response, rows, cols):
    def vertex(before, at, after):
        ok = (before > 0) & (at > 0) & (after > 0)
        b, a, f = (np.log(np.where(ok, x, 1.0)) for x in (before, at, after))
        curvature = b - 2 * a + f
        ok &= curvature < 0
        return np.where(ok, 0.5 * (b - f) / np.where(ok, curvature, -1.0), 0.0)

    at = response[rows, cols]
    return np.column_stack([
        rows + np.clip(vertex(response[rows - 1, cols], at, response[rows + 1, cols]), -.5, .5),
        cols + np.clip(vertex(response[rows, cols - 1], at, response[rows, cols + 1]), -.5, .5)])


def spline_maximum(response, rows, cols, steps=4, h=0.25):
    coeffs = ndimage.spline_filter(response, order=3, mode="mirror")

    def f(p):
        return ndimage.map_coordinates(coeffs, p.T, order=3, prefilter=False, mode="mirror")

    start = np.column_stack([rows, cols]).astype(np.float64)
    p = start.copy()
    for _ in range(steps):
        f0, fr1, fr0 = f(p), f(p + [h, 0]), f(p - [h, 0])
        fc1, fc0 = f(p + [0, h]), f(p - [0, h])
        hrc = (f(p + [h, h]) - f(p + [h, -h]) - f(p + [-h, h]) + f(p + [-h, -h])) / (4 * h * h)
        gr, gc = (fr1 - fr0) / (2 * h), (fc1 - fc0) / (2 * h)
        hrr, hcc = (fr1 - 2 * f0 + fr0) / h ** 2, (fc1 - 2 * f0 + fc0) / h ** 2
        det = hrr * hcc - hrc ** 2
        ok = (det > 0) & (hrr < 0)
        det = np.where(ok, det, 1.0)
        step = np.column_stack([-(hcc * gr - hrc * gc) / det, -(hrr * gc - hrc * gr) / det])
        p = start + np.clip(p + np.clip(np.where(ok[:, None], step, 0), -.5, .5) - start,
                            -0.75, 0.75)
    return p


RULES = {"parabola (default)": None, "2-D quadratic": quadratic_2d,
         "Gaussian": gaussian_vertex, "cubic spline": spline_maximum}


def blobs_with(rule):
    if rule is None:
        return DEFAULT_BLOBS

    def blobs(gray, density, sigma=dots.BLOB_SIGMA):
        return rule(*_maxima(gray, density, sigma))

    return blobs


# --- 1. weights of the fit ----------------------------------------------------------

def dot_features(gray, sigma):
    points = dots.dot_positions(gray, sigma=sigma)
    response = -ndimage.gaussian_laplace(gray, sigma, mode="reflect")
    cells = np.rint(points).astype(np.int64)
    r = np.clip(cells[:, 0], 1, gray.shape[0] - 2)
    c = np.clip(cells[:, 1], 1, gray.shape[1] - 2)
    curvature = 2 * response[r, c] - response[r, c - 1] - response[r, c + 1]
    return points, np.maximum(curvature, 1e-12)


def noise_sd(gray):
    """Immerkær's estimate of the pixel noise's standard deviation."""
    kernel = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], dtype=np.float64)
    return np.sqrt(np.pi / 2) * np.abs(ndimage.convolve(gray, kernel)[1:-1, 1:-1]).mean() / 6


def _log_gain(sigma):
    delta = np.zeros((21, 21))
    delta[10, 10] = 1.0
    return float(np.sqrt((ndimage.gaussian_laplace(delta, sigma) ** 2).sum()))


def robust_var(x):
    return (1.4826 * np.median(np.abs(x - np.median(x)))) ** 2


def weighted_refit(left, right, vector, sigma, scheme, iterations=20):
    """The mean-of-pairs fit from `vector` with the pairs weighted by `scheme`."""
    (pl, cl), (pr, cr) = dot_features(left, sigma), dot_features(right, sigma)
    noise = [noise_sd(left) * _log_gain(sigma), noise_sd(right) * _log_gain(sigma)]
    tree, v = cKDTree(pr), np.asarray(vector, dtype=np.float64)
    for _ in range(iterations):
        dist, idx = tree.query(pl - v, distance_upper_bound=TOLERANCE_BETWEEN)
        ok = np.isfinite(dist)
        if ok.sum() < 6:
            return np.nan
        offsets, res = pl[ok] - pr[idx[ok]], pl[ok, 1] - pr[idx[ok], 1] - v[1]
        local = 1 / cl[ok] ** 2 + 1 / cr[idx[ok]] ** 2
        if scheme == "inverse variance":
            w = 1 / local
        elif scheme == "inverse variance, floor":
            local = 0.5 * (noise[0] ** 2 / cl[ok] ** 2 + noise[1] ** 2 / cr[idx[ok]] ** 2)
            w = 1 / (local + max(robust_var(res) - np.median(local), 0.0))
        elif scheme == "Huber":
            k = 1.345 * max(np.sqrt(robust_var(res)), 1e-3)
            w = np.minimum(1.0, k / np.maximum(np.abs(res), 1e-12))
        else:
            w = np.ones(len(res))
        new = (w[:, None] * offsets).sum(0) / w.sum()
        done = np.hypot(*(new - v)) < 1e-4
        v = new
        if done:
            break
    return float(v[1])


SCHEMES = ("equal (default)", "inverse variance", "inverse variance, floor", "Huber")


# --- tables -------------------------------------------------------------------------

def cell(errors):
    e = np.asarray(errors, dtype=np.float64)
    fin = np.isfinite(e)
    gross = (np.abs(e[fin]) > 1).mean() if fin.any() else 0.0
    return (f"{np.median(np.where(fin, np.abs(e), np.inf)):.3f} / {100 * (1 - fin.mean()):.1f} % "
            f"/ {100 * gross:.1f} %")


def print_table(title, columns, errs):
    print(f"\n{title}\ncells: median |err| / no answer / gross among answers")
    print("| condition | scene | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 2) + "|")
    for cond in CONDITIONS:
        for scene, names in (*((s, (s,)) for s in SCENES), *GROUPS.items()):
            print(f"| {cond} | {scene} | " + " | ".join(
                cell(sum((errs[col][(s, cond)] for s in names), [])) for col in columns) + " |")


def main(seeds):
    pairs = [p for seed in seeds for p in collect(seed)]
    reported, rules = [], {name: {} for name in RULES}
    for name, rule in RULES.items():
        dots._blob_positions = blobs_with(rule)
        try:
            for scene, cond, lt, rt, residual in pairs:
                result = nm.measure_disparity(lt, rt, angle=bench.ANGLE)
                rules[name].setdefault((scene, cond), []).append(
                    result.disparity - residual if result.found else np.nan)
                if rule is None:
                    reported.append(result)
        finally:
            dots._blob_positions = DEFAULT_BLOBS
    weights = {s: {} for s in SCHEMES}
    split, spread = {}, {}
    for (scene, cond, lt, rt, residual), result in zip(pairs, reported, strict=True):
        sigma = dots.BLOB_SIGMA_COARSE if "coarse dots" in result.reason else dots.BLOB_SIGMA
        for scheme in SCHEMES:
            value = weighted_refit(lt, rt, result.vector, sigma, scheme) if result.found \
                else np.nan
            weights[scheme].setdefault((scene, cond), []).append(value - residual)
        if result.found:
            split.setdefault((scene, cond), []).append(bench.split_half_noise(
                dots.dot_positions(lt), dots.dot_positions(rt), result.vector))
            spread.setdefault((scene, cond), []).append(result.disparity - residual)
    print_table("1. Weights of the fit (re-fitted from the reported answer)", SCHEMES, weights)
    print_table("2. Sub-pixel rule of the dots (end to end)", list(RULES), rules)
    print("\n3. σ = 1 px maxima per real left tile, median: available / kept")
    for scene in SCENES:
        tiles = [p for p in pairs if p[0] == scene and p[1] == "real"]
        available = [len(_maxima(p[2], 0.999, dots.BLOB_SIGMA)[1]) for p in tiles]
        kept = [len(dots.dot_positions(p[2])) for p in tiles]
        print(f"{scene}: {np.median(available):.0f} / {np.median(kept):.0f}")
    print("\n4. Split-half noise / spread (median |err - signed median|), answered tiles")
    for cond in CONDITIONS:
        print(cond, ", ".join(
            f"{s} {np.nanmedian(split[(s, cond)]):.3f} / "
            f"{np.median(np.abs(np.subtract(spread[(s, cond)], np.median(spread[(s, cond)])))):.3f}"
            for s in SCENES))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    main(parser.parse_args().seeds)
