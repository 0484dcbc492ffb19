"""Study (issue 9): why does sensor noise make measure_disparity refuse real tiles?

RESULT PLACEHOLDER

Run: ``python benchmarks/study_sensor_noise.py [--part diagnose variants fp] [--every N]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.color import rgb2gray

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_real_tiles as bench  # noqa: E402
import napari_moire as nm  # noqa: E402
from _scenes import scenes  # noqa: E402
from napari_moire import disparity, dots, rings  # noqa: E402
from napari_moire.disparity import default_max_disparity, measure_points  # noqa: E402
from napari_moire.dots import BLOB_SCALES, BLOB_SIGMA, BLOB_SIGMA_COARSE  # noqa: E402
from napari_moire.geometry import image_center  # noqa: E402
from study_dot_precision import _log_gain, noise_sd  # noqa: E402

ANGLE = bench.ANGLE
LEVELS = (0, *bench.NOISE_LEVELS)
CONDITIONS = ("real", "control")
#: A left dot corresponds when a right dot lies within this of it moved by the truth.
MATCH_TOL = 1.5
#: A noisy dot is the clean one "surviving" when within this of it.
SURVIVE_TOL = 0.5


def collect(seed=0, every=1):
    """The tiles of bench_real_tiles.run with its very draws (seeds `seed`, `seed` + 1,
    `seed` + 3, in its order): per tile the scene and, per condition and noise level, the
    pair (left, right, residual); level 0 is the pair without noise. With `every` > 1 only
    every `every`-th tile is kept (the draws of the others are still made)."""
    rng, control_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1)
    noise_rng = np.random.default_rng(seed + 3)
    out = []
    k = 0
    for name, left_rgb, right_rgb, gt in scenes():
        left, right = rgb2gray(left_rgb), rgb2gray(right_rgb)
        for r, c, truth, shift in bench.tiles(gt, rng):
            lt = left[r:r + bench.TILE, c:c + bench.TILE]
            rt = right[r:r + bench.TILE, c - shift:c - shift + bench.TILE]
            clean = {"real": (lt, rt, truth - shift),
                     "control": bench.control_tiles(left, r, c, shift - int(round(truth)),
                                                    float(control_rng.uniform(-0.5, 0.5)))}
            pairs = {(cond, 0): pair for cond, pair in clean.items()}
            for level in bench.NOISE_LEVELS:
                for cond in CONDITIONS:
                    a, b, res = clean[cond]
                    pairs[cond, level] = (a + noise_rng.normal(0.0, level / 255, a.shape),
                                          b + noise_rng.normal(0.0, level / 255, b.shape), res)
            if k % every == 0:
                out.append((name, pairs))
            k += 1
    return out


# --- 1. diagnosis ---------------------------------------------------------------------

REASONS = (("not significantly more", "significance < 5 sd"),
           ("too few dots to decide", "excess < 10 dots"),
           ("explains only", "confidence < 15 %"),
           ("another disparity pairs", "rival >= 60 %"),
           ("a blend of two", "blend"),
           ("edge of the search range", "edge of range"),
           ("dots, at least", "too few dots"),
           ("there are no dots", "no dots"))


def reason_kind(result):
    if result.found:
        return "found"
    for text, kind in REASONS:
        if text in result.reason:
            return kind
    return result.reason[:40]


def steps(left, right):
    """The two measurements measure_disparity makes before its average over scales: on the
    σ = 1 px blobs, and (where those say "no rings") on the σ = 2 px ones, with the fine
    dots' agreement; and the final result."""
    c = image_center(left.shape)
    reach = default_max_disparity(left.shape, ANGLE)
    fl, fr = dots.dot_positions(left), dots.dot_positions(right)
    cl = dots.dot_positions(left, sigma=BLOB_SIGMA_COARSE)
    cr = dots.dot_positions(right, sigma=BLOB_SIGMA_COARSE)
    fine = measure_points(fl, fr, ANGLE, c, reach)
    coarse = measure_points(cl, cr, ANGLE, c, reach)
    agree = coarse.found and disparity._fine_dots_agree(fl, fr, coarse, ANGLE, c)
    return fine, coarse, agree


def correspondence(pl, pr, residual):
    """Fraction of left dots with a right dot within MATCH_TOL of where the truth puts it,
    and the same fraction 5 px off (chance)."""
    if len(pl) == 0 or len(pr) == 0:
        return 0.0, 0.0
    tree = cKDTree(pr)
    hit = np.isfinite(tree.query(pl - [0.0, residual], distance_upper_bound=MATCH_TOL)[0])
    off = np.isfinite(tree.query(pl - [0.0, residual + 5.0],
                                 distance_upper_bound=MATCH_TOL)[0])
    return hit.mean(), off.mean()


def survivors(clean, noisy):
    """Boolean per `clean` dot: a `noisy` dot within SURVIVE_TOL; and per `noisy` dot: a
    clean one within it."""
    if len(clean) == 0 or len(noisy) == 0:
        return np.zeros(len(clean), bool), np.zeros(len(noisy), bool)
    kept = np.isfinite(cKDTree(noisy).query(clean, distance_upper_bound=SURVIVE_TOL)[0])
    old = np.isfinite(cKDTree(clean).query(noisy, distance_upper_bound=SURVIVE_TOL)[0])
    return kept, old


def local_texture(gray, size=7):
    """Local standard deviation of the gray levels (size × size), in gray levels of 255."""
    m = ndimage.uniform_filter(gray, size)
    return 255 * np.sqrt(np.maximum(ndimage.uniform_filter(gray * gray, size) - m * m, 0))


def sample(image, points):
    cells = np.clip(np.rint(points).astype(np.int64), 0, np.array(image.shape) - 1)
    return image[cells[:, 0], cells[:, 1]]


def diagnose(tiles):
    """Prints: reasons of the refusals, the evidence behind them, the dots' correspondence
    and survival per scale, and where the dots that noise makes or removes sit."""
    records = []
    for name, pairs in tiles:
        for (cond, level), (a, b, res) in pairs.items():
            result = nm.measure_disparity(a, b, angle=ANGLE)
            fine, coarse, agree = steps(a, b)
            rec = {"scene": name, "cond": cond, "level": level, "found": result.found,
                   "final": reason_kind(result), "fine": reason_kind(fine),
                   "coarse": reason_kind(coarse) if fine.reason.startswith("no rings") else "-",
                   "agree": agree, "fine_ev": fine, "coarse_ev": coarse,
                   "err": abs(result.disparity - res) if result.found else np.inf}
            for s in BLOB_SCALES:
                pl, pr = dots.dot_positions(a, sigma=s), dots.dot_positions(b, sigma=s)
                rec[f"n_{s}"] = (len(pl) + len(pr)) / 2
                rec[f"match_{s}"] = correspondence(pl, pr, res)
                rec[f"dark_{s}"] = correspondence(dots.dot_positions(-a, sigma=s),
                                                  dots.dot_positions(-b, sigma=s), res)
            rec["texture"] = 255 * float(np.std(pairs["real", 0][0]))
            rec["pc"] = abs(bench.phase_skimage(a, b) - res)
            records.append(rec)
    print_refusals(records)
    print_evidence(records)
    print_correspondence(records)
    print_texture(records)
    print_where(tiles)
    return records


def print_refusals(records):
    print("\n## Refusals: reason of the reported answer (fine reason -> coarse retry reason)")
    for cond in CONDITIONS:
        for level in LEVELS:
            sel = [r for r in records if r["cond"] == cond and r["level"] == level]
            refused = [r for r in sel if not r["found"]]
            kinds = Counter((r["fine"], r["coarse"], "coarse found, fine disagree"
                             if r["coarse"] == "found" and not r["agree"] else "")
                            for r in refused)
            print(f"\n{cond} σ={level}: {len(refused)}/{len(sel)} no answer; "
                  f"by scene: " + ", ".join(
                      f"{s} {sum(1 for r in refused if r['scene'] == s)}/"
                      f"{sum(1 for r in sel if r['scene'] == s)}"
                      for s in dict.fromkeys(r["scene"] for r in sel)))
            for (f, c, extra), n in kinds.most_common():
                print(f"   {n:3d}  fine: {f:22s} coarse: {c:22s} {extra}")


def _ev(result):
    return (result.support, result.chance, result.significance, result.confidence,
            result.second)


def print_evidence(records):
    print("\n## Evidence of the fine (σ = 1 px) fit: median support / chance / sd / confidence"
          " / rival, found tiles and refused tiles")
    print("| cond | σ | fine outcome | tiles | support | chance | sd | confidence | rival |"
          " coarse: support | chance | sd |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for cond in CONDITIONS:
        for level in LEVELS:
            sel = [r for r in records if r["cond"] == cond and r["level"] == level]
            for kind in dict.fromkeys(r["fine"] for r in sel):
                group = [r for r in sel if r["fine"] == kind]
                ev = np.median([_ev(r["fine_ev"]) for r in group], axis=0)
                cv = np.median([_ev(r["coarse_ev"])[:3] for r in group], axis=0)
                print(f"| {cond} | {level} | {kind} | {len(group)} | {ev[0]:.0f} | {ev[1]:.1f} |"
                      f" {ev[2]:.1f} | {ev[3]:.2f} | {ev[4]:.2f} | {cv[0]:.0f} | {cv[1]:.1f} |"
                      f" {cv[2]:.1f} |")


def print_correspondence(records):
    print("\n## Dots per view and share of left dots with a partner within 1.5 px of the truth"
          " (chance: 5 px off), median over tiles, per scale")
    print("| scene | cond | σ | " + " | ".join(f"blob σ={s:.2f}: dots, match, chance"
                                               for s in BLOB_SCALES) + " |")
    print("|---|---|---|" + "---|" * len(BLOB_SCALES))
    for scene in dict.fromkeys(r["scene"] for r in records):
        for cond in CONDITIONS:
            for level in LEVELS:
                sel = [r for r in records if r["scene"] == scene and r["cond"] == cond
                       and r["level"] == level]
                cells = []
                for s in BLOB_SCALES:
                    m = np.median([r[f"match_{s}"] for r in sel], axis=0)
                    cells.append(f"{np.median([r[f'n_{s}'] for r in sel]):.0f}, "
                                 f"{100 * m[0]:.0f} %, {100 * m[1]:.0f} %")
                print(f"| {scene} | {cond} | {level} | " + " | ".join(cells) + " |")
    print("\nDark blobs (the bright blobs of the negated tile), the same figures:")
    for scene in dict.fromkeys(r["scene"] for r in records):
        for level in LEVELS:
            sel = [r for r in records if r["scene"] == scene and r["cond"] == "real"
                   and r["level"] == level]
            print(f"| {scene} | real | {level} | " + " | ".join(
                "{:.0f} %, {:.0f} %".format(*(100 * np.median([r[f"dark_{s}"] for r in sel],
                                                              axis=0)))
                for s in BLOB_SCALES) + " |")


#: A tile is "flat" below this standard deviation of its gray levels (of 255).
FLAT = 5.0


def print_texture(records):
    print(f"\n## No answer on flat tiles (gray-level sd < {FLAT:g} of 255) and the others, real"
          " pairs; skimage PC's median |err| on each")
    print("| scene | flat tiles | σ | flat: no answer | PC median | others: no answer |"
          " PC median |")
    print("|---|---|---|---|---|---|---|")
    for scene in dict.fromkeys(r["scene"] for r in records):
        for level in LEVELS:
            sel = [r for r in records if r["scene"] == scene and r["cond"] == "real"
                   and r["level"] == level]
            flat = [r for r in sel if r["texture"] < FLAT]
            rest = [r for r in sel if r["texture"] >= FLAT]

            def share(group):
                return f"{100 * np.mean([not r['found'] for r in group]):.0f} %" if group else "–"

            def pc(group):
                return f"{np.median([r['pc'] for r in group]):.3f}" if group else "–"

            print(f"| {scene} | {len(flat)} of {len(sel)} | {level} | {share(flat)} | {pc(flat)} |"
                  f" {share(rest)} | {pc(rest)} |")


def print_where(tiles):
    """Where noise moves the σ = 1 px dots of the real left tiles: the share of clean dots
    that survive (a noisy dot within 0.5 px), by the clean response in units of the noise's
    LoG standard deviation and by local texture."""
    print("\n## Where noise moves the dots (left real tiles, σ = 1 px blobs)")
    gain = _log_gain(BLOB_SIGMA)
    for level in bench.NOISE_LEVELS:
        snr_kept, snr_lost, tex_kept, tex_lost, tex_new, tex_old = [], [], [], [], [], []
        n_clean = n_noisy = n_new = 0
        for _, pairs in tiles:
            a0 = pairs["real", 0][0]
            a = pairs["real", level][0]
            clean, noisy = dots.dot_positions(a0), dots.dot_positions(a)
            kept, old = survivors(clean, noisy)
            response = -ndimage.gaussian_laplace(a0, BLOB_SIGMA, mode="reflect")
            snr = sample(response, clean) / (gain * level / 255)
            tex = local_texture(a0)
            snr_kept += list(snr[kept])
            snr_lost += list(snr[~kept])
            tex_kept += list(sample(tex, clean[kept]))
            tex_lost += list(sample(tex, clean[~kept]))
            tex_old += list(sample(tex, noisy[old]))
            tex_new += list(sample(tex, noisy[~old]))
            n_clean += len(clean)
            n_noisy += len(noisy)
            n_new += int((~old).sum())
        snr_all = np.array(snr_kept + snr_lost)
        kept_all = np.r_[np.ones(len(snr_kept)), np.zeros(len(snr_lost))]
        print(f"\nσ = {level}: clean dots {n_clean}, survive {len(snr_kept)} "
              f"({100 * len(snr_kept) / n_clean:.0f} %); noisy dots {n_noisy}, new {n_new} "
              f"({100 * n_new / n_noisy:.0f} %)")
        print("  clean dot response / noise LoG sd, median: survivors "
              f"{np.median(snr_kept):.1f}, lost {np.median(snr_lost):.1f}")
        edges = [0, 2, 3, 4, 6, 8, 12, 1e9]
        print("  survival by response/noise: " + ", ".join(
            f"{lo:g}-{hi:g}: {100 * kept_all[(snr_all >= lo) & (snr_all < hi)].mean():.0f} % "
            f"(n={int(((snr_all >= lo) & (snr_all < hi)).sum())})"
            for lo, hi in zip(edges[:-1], edges[1:], strict=True)
            if ((snr_all >= lo) & (snr_all < hi)).any()))
        print(f"  local texture (7x7 sd, gray levels), median: survivors {np.median(tex_kept):.1f},"
              f" lost {np.median(tex_lost):.1f}; noisy dots that were there "
              f"{np.median(tex_old):.1f}, new {np.median(tex_new):.1f}")


# --- 2. variants ----------------------------------------------------------------------

DEFAULT_BLOBS = dots._blob_positions
_KERNEL = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], dtype=np.float64)


def noise_mad(gray):
    """Robust estimate of the pixel noise's standard deviation: the MAD of the response to
    Immerkær's kernel (a fine Laplacian blind to planes), over its norm (6); texture moves
    a minority of its values, which the median ignores."""
    response = ndimage.convolve(np.asarray(gray, dtype=np.float64), _KERNEL)[1:-1, 1:-1]
    return 1.4826 * float(np.median(np.abs(response - np.median(response)))) / 6


ESTIMATORS = {"mad": noise_mad, "immerkaer": noise_sd}
_GAINS = {}


def log_gain(sigma):
    """Standard deviation of −LoG(σ) of unit white noise."""
    if sigma not in _GAINS:
        _GAINS[sigma] = _log_gain(sigma)
    return _GAINS[sigma]


def once_per_view(estimate):
    """`estimate` computed once per gray view (blob_scales asks for it at every scale)."""
    last = {}

    def cached(gray):
        key = hash(gray.tobytes())
        if key not in last:
            if len(last) > 4:
                last.clear()
            last[key] = estimate(gray)
        return last[key]

    return cached


def thresholded_blobs(k, estimator="mad"):
    """The product's blob dots with the maxima below `k` noise standard deviations of the
    response (the tile's noise estimated by `estimator`, times the LoG's gain) left out
    before the target density is applied."""
    estimate = once_per_view(ESTIMATORS[estimator])

    def blobs(gray, density, sigma=BLOB_SIGMA):
        response = dots._negative_log(gray, float(sigma))
        loops = dots.kernels(dots.__package__)
        rows, cols, values = loops.local_maxima(response)
        strong = values > k * estimate(gray) * log_gain(float(sigma))
        rows, cols, values = rows[strong], cols[strong], values[strong]
        n = min(max(int(round(density * gray.size)), 1), len(values))
        if n < len(values):
            threshold = np.partition(values, len(values) - n)[len(values) - n]
            keep = values > threshold if np.count_nonzero(values >= threshold) > n else \
                values >= threshold
            rows, cols = rows[keep], cols[keep]
        return loops.parabola_vertices(response, rows, cols)

    return blobs


def smoothed_blobs(factor, estimator="mad"):
    """The product's blob dots of the tile smoothed first by a Gaussian whose σ grows with
    the estimated noise: σ_s = `factor` · noise (gray levels of 255) px."""
    estimate = ESTIMATORS[estimator]

    def blobs(gray, density, sigma=BLOB_SIGMA):
        s = factor * 255 * estimate(gray)
        g = ndimage.gaussian_filter(gray, s, mode="reflect") if s > 0.05 else gray
        return DEFAULT_BLOBS(g, density, sigma)

    return blobs


def typed_blobs(inner=None):
    """The bright blobs of `inner` (default the product's) and the dark ones (the bright
    blobs of the negated view) as one dot set, the dark ones moved by DARK_APART px along
    the columns in both views: a rotation about c maps a dot moved by V to its image moved
    by A V, so the dark dots pair among themselves exactly as before, and never with a
    bright dot (the two kinds are DARK_APART apart). Twice the dots, with the chance level
    of each kind: no search, fit, decision or check of the product changes."""
    inner = DEFAULT_BLOBS if inner is None else inner

    def blobs(gray, density, sigma=BLOB_SIGMA):
        bright = inner(gray, density, sigma)
        dark = inner(-gray, density, sigma)
        return np.vstack([bright, dark + [0.0, DARK_APART * max(gray.shape)]])

    return blobs


#: How far apart (in image sizes) typed_blobs puts the dark dots from the bright ones.
DARK_APART = 3


@contextmanager
def patched(obj, **attrs):
    old = {k: getattr(obj, k) for k in attrs}
    for k, v in attrs.items():
        setattr(obj, k, v)
    try:
        yield
    finally:
        for k, v in old.items():
            setattr(obj, k, v)


PRODUCT = nm.measure_disparity


def ladder(sigmas):
    """measure_disparity, and where it finds no rings the search again on the blobs of each
    of `sigmas` in turn (the coarse second chance's rule: the fine dots must agree), the first
    found averaged over BLOB_SCALES."""
    def measure(left, right, angle=5.0, **kw):
        result = PRODUCT(left, right, angle=angle, **kw)
        if (result.found or kw or np.asarray(left).dtype == bool
                or np.asarray(right).dtype == bool or not result.reason.startswith("no rings")):
            return result
        left, right = (np.asarray(v, dtype=np.float64) for v in (left, right))
        c = image_center(left.shape)
        reach = default_max_disparity(left.shape, angle)
        scales = dict(zip(BLOB_SCALES, zip(dots.blob_scales(left, BLOB_SCALES),
                                           dots.blob_scales(right, BLOB_SCALES),
                                           strict=True), strict=True))
        fl, fr = scales[BLOB_SIGMA]
        for s in sigmas:
            retry = disparity.measure_points(*scales[s], angle, c, reach)
            if retry.found and disparity._fine_dots_agree(fl, fr, retry, angle, c):
                others = [p for t, p in scales.items() if t != s]
                retry = replace(retry, reason=f"{retry.reason}, on σ = {s:.2f} px")
                return disparity.across_scales(retry, others, angle, c)
        return result
    return measure


def sharp_second_chance(tol=disparity.BLEND_TOLERANCE, then=None):
    """``disparity.measure_points``, and where it finds no rings the same search, fit,
    decision and rival check once more on partners within `tol` px (a sharper test: chance
    falls with the tolerance's area, sub-pixel partners under noise mostly stay within it);
    the number of an answer found so is the usual fit (TOLERANCE_BETWEEN) from there, kept
    where it lands within SCALE_AGREEMENT. `then`: the measure_points to wrap."""
    inner = measure_points if then is None else then

    def sharp_pairing(*args):
        return replace(rings.known_apart(*args), tolerance=tol)

    def measure(left_points, right_points, angle, center, max_disparity, guess=None,
                ping=None):
        result = inner(left_points, right_points, angle, center, max_disparity, guess, ping)
        if result.found or not result.reason.startswith("no rings: the best"):
            return result
        with patched(disparity, known_apart=sharp_pairing):
            sharp = inner(left_points, right_points, angle, center, max_disparity, guess, ping)
        if not sharp.found:
            return result
        matrix = rings.rotation_matrix(angle) - np.eye(2)
        fit = rings.fit_known_apart(left_points, right_points, angle, center, sharp.center,
                                    matrix)
        vector = disparity.disparity_from_fixed_point(fit.center, angle, center)
        if not fit.inliers or np.hypot(*(vector - sharp.vector)) > disparity.SCALE_AGREEMENT:
            vector = sharp.vector
        return replace(sharp, disparity=float(vector[1]), vector=vector,
                       center=disparity.fixed_point_from_disparity(vector, angle, center),
                       reason=f"{sharp.reason}, partners within {tol:g} px")
    return measure


@contextmanager
def applied(patches):
    """The (module, attribute, replacement) `patches` applied for the block."""
    old = [(obj, attr, getattr(obj, attr)) for obj, attr, _ in patches]
    for obj, attr, value in patches:
        setattr(obj, attr, value)
    try:
        yield
    finally:
        for obj, attr, value in reversed(old):
            setattr(obj, attr, value)


def variant(name):
    """Apply the variant `name` (see VARIANTS) for the duration of a block."""
    return applied(VARIANTS[name])


def dark_second_chance(chain=PRODUCT, bright=(), typed=(), second=None):
    """`chain` (a measure_disparity) under the `bright` patches, and where it finds no rings
    `second` (default `chain`) under the `typed` patches (bright and dark dots,
    :func:`typed_blobs`); the number of an answer found so is fitted again from there on
    the bright dots of every scale of BLOB_SCALES, the fits the acceptance rule accepts
    within SCALE_AGREEMENT averaged (weights: their dots beyond chance), the typed answer's
    own where none is."""
    def measure(left, right, angle=5.0, **kw):
        with applied(bright):
            result = chain(left, right, angle=angle, **kw)
        if (result.found or kw or np.asarray(left).dtype == bool
                or np.asarray(right).dtype == bool or not result.reason.startswith("no rings")):
            return result
        with applied(typed):
            answer = (chain if second is None else second)(left, right, angle=angle, **kw)
        if not answer.found:
            return result
        c = image_center(np.shape(left))
        matrix = rings.rotation_matrix(angle) - np.eye(2)
        start = disparity.fixed_point_from_disparity(answer.vector, angle, c)
        vectors, weights = [], []
        with applied(bright):
            views = [dots.blob_scales(np.asarray(v, dtype=np.float64), BLOB_SCALES)
                     for v in (left, right)]
        for pl, pr in zip(*views, strict=True):
            fit = disparity._refit(pl, pr, start, matrix, angle, c)
            if fit is None:
                continue
            vector = disparity.disparity_from_fixed_point(fit.center, angle, c)
            if np.hypot(*(vector - answer.vector)) <= disparity.SCALE_AGREEMENT:
                vectors.append(vector)
                weights.append(fit.evidence.excess)
        vector = np.average(vectors, axis=0, weights=weights) if vectors else answer.vector
        return replace(answer, disparity=float(vector[1]), vector=vector,
                       center=disparity.fixed_point_from_disparity(vector, angle, c),
                       reason=f"{answer.reason}; on bright and dark dots, the number from "
                              f"{len(vectors)} scales of bright dots")
    return measure


def evaluate(tiles, name):
    """Errors (NaN: no answer) per (scene, condition, level), and the mean time per call
    on the real pairs without noise and with σ = 2 (ms)."""
    errors, times = {}, {}
    with variant(name):
        for scene, pairs in tiles:
            for key, (a, b, res) in pairs.items():
                t0 = time.perf_counter()
                result = nm.measure_disparity(a, b, angle=ANGLE)
                times.setdefault(key, []).append(time.perf_counter() - t0)
                errors.setdefault((scene, *key), []).append(
                    result.disparity - res if result.found else np.nan)
    return ({k: np.array(v) for k, v in errors.items()},
            [1000 * np.mean(times["real", level]) for level in (0, 2)])


def cell(e):
    answered = np.isfinite(e)
    med = np.median(np.where(answered, np.abs(e), np.inf))
    gross = int((np.abs(e[answered]) > 1).sum())
    return f"{med:.3f} / {100 * (1 - answered.mean()):.1f} % / {gross}"


def print_variants(tiles, names):
    print("\n## Variants: median |err| (no answer: inf) / no answer / gross (> 1 px) answers")
    sc = list(dict.fromkeys(t[0] for t in tiles))
    results = {}
    for name in names:
        errors, (clean_ms, noisy_ms) = evaluate(tiles, name)
        results[name] = errors
        print(f"\n### {name} (mean time per real tile: {clean_ms:.2f} ms without noise, "
              f"{noisy_ms:.2f} ms with σ = 2)")
        print("| condition | σ | " + " | ".join(sc) + " | pooled |")
        print("|---|---|" + "---|" * (len(sc) + 1))
        for cond in CONDITIONS:
            for level in LEVELS:
                row = [cell(errors[s, cond, level]) for s in sc]
                row.append(cell(np.concatenate([errors[s, cond, level] for s in sc])))
                print(f"| {cond} | {level} | " + " | ".join(row) + " |")
        sys.stdout.flush()
    return results


# --- 3. false positives -----------------------------------------------------------------

def scene_tiles_elsewhere(views):
    """A case builder: two 48² tiles of one scene's left view at least 40 px apart, each with
    its own noise of 0–4 gray levels (unrelated tiles with the statistics of the real ones,
    where the second chances of the variants run most)."""
    def make(rng):
        view = views[rng.integers(len(views))]
        while True:
            a = rng.integers(0, view.shape[0] - bench.TILE + 1, 2)
            b = rng.integers(0, view.shape[1] - bench.TILE + 1, 2)
            if np.hypot(a[0] - a[1], b[0] - b[1]) >= 40:
                break
        noise = rng.uniform(0, 4 / 255)
        return tuple(view[r:r + bench.TILE, c:c + bench.TILE]
                     + rng.normal(0, noise, (bench.TILE, bench.TILE))
                     for r, c in zip(a, b, strict=True)) + ({},)
    return make


def false_positives(names, trials):
    """bench_false_positives' measure_disparity cases (its builders and seed) under each
    variant, and unrelated tiles of the real scenes with noise: found on unrelated pairs,
    and found / wrong (> 1 px) on pairs with an answer."""
    import bench_false_positives as fp

    views = [rgb2gray(left) for _, left, _, _ in scenes()]
    unrelated = [*fp.UNRELATED, ("real scenes, 48² tiles ≥ 40 px apart, 0–4 gray levels of "
                                 "noise", scene_tiles_elsewhere(views))]
    print(f"\n## False positives ({trials} trials per case, default_rng(1) as the benchmark)")
    print("| variant | " + " | ".join(n for n, _ in unrelated) + " | worst | "
          + " | ".join(f"{n}: found / wrong" for n, _ in fp.RELATED) + " |")
    print("|---|" + "---|" * (len(unrelated) + 1 + len(fp.RELATED)))
    for name in names:
        cells, worst = [], 0
        t0 = time.perf_counter()
        with variant(name):
            for _, make in unrelated:
                rng = np.random.default_rng(1)
                found = sum(bool(nm.measure_disparity(l, r, **kw).found)
                            for l, r, kw in (make(rng) for _ in range(trials)))
                worst = max(worst, found)
                cells.append(f"{100 * found / trials:.1f} %")
            related = []
            for _, make in fp.RELATED:
                rng = np.random.default_rng(1)
                found = wrong = 0
                for _ in range(trials):
                    left, right, kw, truth = make(rng)
                    result = nm.measure_disparity(left, right, **kw)
                    found += result.found
                    wrong += result.found and abs(result.disparity - truth) > 1.0
                related.append(f"{100 * found / trials:.1f} % / {wrong}")
        print(f"| {name} | " + " | ".join(cells) + f" | {100 * worst / trials:.1f} % | "
              + " | ".join(related) + f" | ({time.perf_counter() - t0:.0f} s)")
        sys.stdout.flush()


VARIANTS = {
    "0 product": [],
    "1a threshold 2 sd (MAD)": [(dots, "_blob_positions", thresholded_blobs(2.0))],
    "1b threshold 3 sd (MAD)": [(dots, "_blob_positions", thresholded_blobs(3.0))],
    "1c threshold 4 sd (MAD)": [(dots, "_blob_positions", thresholded_blobs(4.0))],
    "1d threshold 3 sd (Immerkaer)": [(dots, "_blob_positions",
                                       thresholded_blobs(3.0, "immerkaer"))],
    "2a smoothing 0.5 px per gray level": [(dots, "_blob_positions", smoothed_blobs(0.5))],
    "2b smoothing 1 px per gray level": [(dots, "_blob_positions", smoothed_blobs(1.0))],
    "3 ladder of scales": [(nm, "measure_disparity", ladder(BLOB_SCALES[1:]))],
    "4 SIGNIFICANCE 4": [(rings, "SIGNIFICANCE", 4.0)],
    "5a sharp second chance 0.75 px": [(disparity, "measure_points", sharp_second_chance(0.75))],
    "5b sharp second chance 1.0 px": [(disparity, "measure_points", sharp_second_chance(1.0))],
    "6 ladder + sharp 0.75 px": [(disparity, "measure_points", sharp_second_chance(0.75)),
                                 (nm, "measure_disparity", ladder(BLOB_SCALES[1:]))],
    "7 ladder + threshold 2 sd": [(dots, "_blob_positions", thresholded_blobs(2.0)),
                                  (nm, "measure_disparity", ladder(BLOB_SCALES[1:]))],
    "8 ladder + sharp + threshold 2 sd": [
        (dots, "_blob_positions", thresholded_blobs(2.0)),
        (disparity, "measure_points", sharp_second_chance(0.75)),
        (nm, "measure_disparity", ladder(BLOB_SCALES[1:]))],
    "9 bright + dark dots": [(dots, "_blob_positions", typed_blobs())],
    "10 bright + dark dots, threshold 2 sd": [
        (dots, "_blob_positions", typed_blobs(thresholded_blobs(2.0)))],
    "12 dark dots as a second chance": [(nm, "measure_disparity", dark_second_chance(
        typed=[(dots, "_blob_positions", typed_blobs())]))],
    "13 dark dots as a second chance + ladder": [(nm, "measure_disparity", dark_second_chance(
        ladder(BLOB_SCALES[1:]), typed=[(dots, "_blob_positions", typed_blobs())]))],
    "14 dark dots as a second chance + 8": [(nm, "measure_disparity", dark_second_chance(
        ladder(BLOB_SCALES[1:]),
        bright=[(dots, "_blob_positions", thresholded_blobs(2.0)),
                (disparity, "measure_points", sharp_second_chance(0.75))],
        typed=[(dots, "_blob_positions", typed_blobs(thresholded_blobs(2.0))),
               (disparity, "measure_points", sharp_second_chance(0.75))]))],
    "15 ladder, then dark dots as a second chance": [(nm, "measure_disparity", dark_second_chance(
        ladder(BLOB_SCALES[1:]), typed=[(dots, "_blob_positions", typed_blobs())],
        second=PRODUCT))],
    "11 bright + dark dots + 8": [
        (dots, "_blob_positions", typed_blobs(thresholded_blobs(2.0))),
        (disparity, "measure_points", sharp_second_chance(0.75)),
        (nm, "measure_disparity", ladder(BLOB_SCALES[1:]))],
}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", nargs="+", default=["diagnose"])
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--variants", nargs="+", default=None)
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--only", nargs="+", default=None, help="scenes")
    args = parser.parse_args()
    tiles = []
    if {"diagnose", "variants"} & set(args.part):
        t0 = time.perf_counter()
        tiles = [t for t in collect(every=args.every) if not args.only or t[0] in args.only]
        print(f"{len(tiles)} tiles ({time.perf_counter() - t0:.0f} s)")
    if "diagnose" in args.part:
        diagnose(tiles)
    if "variants" in args.part:
        print_variants(tiles, args.variants or list(VARIANTS))
    if "fp" in args.part:
        false_positives(args.variants or list(VARIANTS), args.trials)
    return 0


if __name__ == "__main__":
    sys.exit(main())
