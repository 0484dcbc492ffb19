"""Study (issue 9, Tsukuba): would another conversion of real tiles to dots close the gap to
phase correlation? Prints tables; writes no docs.

The tiles, cuts, same-view control and noise are those of ``bench_real_tiles.py`` (its
``tiles``, ``control_tiles``, seeds ``seed``, ``seed + 1``, ``seed + 3``). Each variant
turns the gray tile pair into another gray pair before ``measure_disparity(left, right,
angle=5)`` measures it as the protocol does (so the number still comes from the Moiré
stage), or changes which dots it fits, in three conditions: the real pair, the same-view
control and the real pair with 2 gray levels of independent noise. Cells: median |err|
(no answer: infinite) / no answer / gross (> 1 px) among answers; the gap column is the
variant's median |err| minus that of "before" (measure_disparity on one scale, as it was
before this study) with the 90 % interval of a paired bootstrap over the tiles. skimage
phase correlation on the untouched tiles is the reference row.

Variants (all but the last on the one-scale measurement):

1. Spectral whitening: the tile's Fourier transform divided by its magnitude (floored at
   a fraction of the mean magnitude), transformed back; the Moiré analogue of phase
   correlation's normalised cross-power spectrum (which is the cross-correlation of the
   two whitened tiles). Without a window (as skimage's PC), with a Hann window, and on the
   tile reflect-padded by 8 px (cropped back after).
2. Photometric normalisation between the views: local mean / contrast normalisation
   (Gaussian σ = 2, 4, 8, 16 px), the local mean alone removed, and the right tile's
   histogram matched to the left's.
3. Scales: σ = 0.7, 1.5 px blob dots alone (what the error does with the band); dots at
   σ = 1, 1.4, 2 px each measured with the search, the found answers averaged; and
   measure_disparity's decision kept, its answer fitted again from where it is on the
   dots of several scales and the accepted fits averaged (weights: their dots beyond
   chance, or equal).
4. Which maxima become dots: ranked by their response over the local RMS of the
   response (so they spread over the tile), positions unchanged.
5. Pairs whose gray levels agree: the one-scale answer's pairs (σ = 1 px dots), only the
   half or quarter whose 5 × 5 (or 3 × 3) gray patches around the two dots correlate best
   (zero-mean NCC) kept, their mean offset.
6. Adopted: ``measure_disparity`` as it is now, the answer averaged over the dots of
   ``BLOB_SCALES`` (σ = 1 to 2 px in quarter octaves, ``disparity.across_scales``; the
   fits within ``SCALE_AGREEMENT`` of the answer).

Result (seeds 0, 10, 20; measured before ``SCALE_AGREEMENT``, which leaves out 5 of 694
fits, benchmarks/study_scale_agreement.py): the average over scales improves Tsukuba
most (0.157 → 0.108 px, interval clear of zero; phase correlation 0.095) while
Motorcycle, Teddy and Books stay within their bootstrap noise, the control improves on
every scene and the 2-gray-level noise rows pooled (0.154 → 0.140); the decision, hence
no answer and false positives, is the one-scale measurement's. Local contrast
normalisation at σ = 8 px also helps Tsukuba (0.123) within the others' noise, but less,
by an amount that depends on its σ (none at 2 px, half at 16 px: a constant that could
only be tuned), and on top of the σ = 1, 1.4, 2 px average it did not help (seed 0:
Tsukuba 0.132 against 0.113). Whitening costs Motorcycle 0.1–0.2 px and the control
1.3–3.5×; ranking the maxima changes next to nothing; keeping the pairs whose gray
patches agree costs Motorcycle 0.02–0.03 px and the control on every scene. What is left
on Tsukuba is a bias (signed median −0.10 px on its one-level tiles, phase correlation
−0.05, direct ZNCC −0.14: ordered as the methods weight high frequencies, so presumably
a difference of the two views that depends on frequency, which integer ground truth
cannot arbitrate), not spread (0.088 against phase correlation's 0.090,
bench_real_tiles).

Run: ``python benchmarks/study_tile_conversion.py [--seeds 0] [--only NAME ...]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy import ndimage
from skimage.exposure import match_histograms

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_real_tiles as bench  # noqa: E402
import napari_moire as nm  # noqa: E402
import study_dot_precision  # noqa: E402
from napari_moire import disparity  # noqa: E402
from napari_moire.disparity import default_max_disparity, measure_points  # noqa: E402
from napari_moire.dots import dot_positions  # noqa: E402
from napari_moire.geometry import image_center  # noqa: E402
from napari_moire.rings import known_apart  # noqa: E402

SCENES = ("Motorcycle", "Tsukuba", "Teddy", "Books")
CONDITIONS = ("real", "control", "noise 2")


def collect(seed):
    """The protocol's tile pairs: real, same-view control, and 2 gray levels of noise."""
    return study_dot_precision.collect(seed, levels=(2,))


# --- 1. whitening ---------------------------------------------------------------------

def whiten(gray, floor=0.01, window="none", pad=8):
    """`gray` with a flat amplitude spectrum: FFT / max(|FFT|, floor · mean |FFT|)."""
    g = np.asarray(gray, dtype=np.float64)
    if window == "pad":
        g = np.pad(g, pad, mode="reflect")
    g = g - g.mean()
    if window == "hann":
        g = g * np.outer(np.hanning(g.shape[0]), np.hanning(g.shape[1]))
    spectrum = np.fft.fft2(g)
    magnitude = np.abs(spectrum)
    white = np.real(np.fft.ifft2(spectrum / np.maximum(magnitude, floor * magnitude.mean())))
    return white[pad:-pad, pad:-pad] if window == "pad" else white


def each(fn, **kw):
    return lambda lt, rt: (fn(lt, **kw), fn(rt, **kw))


# --- 2. photometric normalisation -------------------------------------------------------

def local_normalise(gray, sigma=4.0):
    g = np.asarray(gray, dtype=np.float64)
    centred = g - ndimage.gaussian_filter(g, sigma, mode="reflect")
    contrast = np.sqrt(ndimage.gaussian_filter(centred ** 2, sigma, mode="reflect"))
    return centred / (contrast + 1e-3 * max(contrast.max(), 1e-12))


def histogram_matched(lt, rt):
    return lt, match_histograms(rt, lt)


# --- 3. scales ----------------------------------------------------------------------------

def measure_at(lt, rt, sigma):
    """measure_points on the blob dots at `sigma` (the fine step of measure_disparity)."""
    return measure_points(dot_positions(lt, sigma=sigma), dot_positions(rt, sigma=sigma),
                          bench.ANGLE, image_center(lt.shape),
                          default_max_disparity(lt.shape, bench.ANGLE))


def refined(lt, rt, sigmas=(1.0, 1.4, 2.0), weights="excess", convert=None):
    """measure_disparity decides (as it does today); its answer is then re-fitted on the
    blob dots at each of `sigmas` from it (``guess``: no search), and the re-fits the
    acceptance rule accepts are averaged, weighted by their pairs beyond chance."""
    if convert is not None:
        lt, rt = convert(lt, rt)
    first = nm.measure_disparity(lt, rt, angle=bench.ANGLE)
    if not first.found:
        return np.nan
    fits = []
    for s in sigmas:
        r = measure_points(dot_positions(lt, sigma=s), dot_positions(rt, sigma=s),
                           bench.ANGLE, image_center(lt.shape),
                           default_max_disparity(lt.shape, bench.ANGLE), guess=first.vector)
        if r.found:
            fits.append(r)
    if not fits:
        return first.disparity
    w = np.array([max(r.support - r.chance, 0.0) if weights == "excess" else 1.0
                  for r in fits])
    return float(np.average([r.disparity for r in fits], weights=w + 1e-9))


def multiscale(lt, rt, sigmas=(1.0, 1.4, 2.0)):
    found = [r for r in (measure_at(lt, rt, s) for s in sigmas) if r.found]
    if not found:
        return np.nan
    w = np.array([max(r.support - r.chance, 0.0) for r in found])
    return float(np.average([r.disparity for r in found], weights=w + 1e-9))


# --- 4. which maxima become dots ------------------------------------------------------

def blob_maxima(response):
    """The interior pixels ``(rows, cols)`` of `response`, row-major, that are positive,
    at least their eight neighbours and above 1e-9 of its largest magnitude (the blob
    dots' maxima), and their values."""
    if min(response.shape) < 3:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0)
    inner = response[1:-1, 1:-1]
    peak = (inner > 0.0) & (inner > 1e-9 * np.abs(response).max())
    height, width = response.shape
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            peak &= inner >= response[dr:height - 2 + dr, dc:width - 2 + dc]
    rows, cols = np.nonzero(peak)
    return rows + 1, cols + 1, inner[rows, cols]


def parabola_vertices(response, rows, cols):
    """``(row, col)`` of each pixel moved to the vertices of the parabolas through the
    `response` about it along its column and along its row (0 where one opens upwards
    or is flat, within half a pixel): the blob dots' positions."""
    def vertex(before, at, after):
        curvature = before - 2.0 * at + after
        with np.errstate(divide="ignore", invalid="ignore"):
            offset = np.where(curvature < 0, 0.5 * (before - after) / curvature, 0.0)
        return np.clip(offset, -0.5, 0.5)

    at = response[rows, cols]
    return np.column_stack([
        rows + vertex(response[rows - 1, cols], at, response[rows + 1, cols]),
        cols + vertex(response[rows, cols - 1], at, response[rows, cols + 1])])


def uniform_ranking(scale=8.0):
    """_blob_positions with the maxima ranked by their response over the local RMS of the
    response (Gaussian `scale` px), positions unchanged: dots spread over the tile instead
    of gathering where its contrast is highest."""
    from napari_moire import dots

    def blobs(gray, density, sigma=dots.BLOB_SIGMA):
        response = -ndimage.gaussian_laplace(np.asarray(gray, dtype=np.float64), float(sigma))
        rows, cols, values = blob_maxima(response)
        rms = np.sqrt(ndimage.gaussian_filter(response ** 2, scale, mode="reflect"))
        values = values / np.maximum(rms[rows, cols], 1e-12)
        k = min(max(int(round(density * gray.size)), 1), len(values))
        if k < len(values):
            keep = np.argsort(values)[::-1][:k]
            rows, cols = rows[np.sort(keep)], cols[np.sort(keep)]
        return parabola_vertices(response, rows, cols)

    return blobs


def patched(blobs, inner=None):
    from napari_moire import dots

    def run(lt, rt):
        saved, dots._blob_positions = dots._blob_positions, blobs
        try:
            return inner(lt, rt) if inner else nm.measure_disparity(lt, rt, angle=bench.ANGLE)
        finally:
            dots._blob_positions = saved

    return run


# --- 5. pairs whose gray levels agree -------------------------------------------------

def agreeing_pairs(lt, rt, keep=0.5, half=2):
    """The one-scale answer re-fitted on the pairs whose (2·half + 1)² gray patches
    around the two dots agree best (zero-mean NCC, bilinear sampling): the `keep`
    fraction of the pairs with the highest NCC, their mean offset (the fit of those
    pairs; bench_real_tiles.fitted_pair_offsets pairs as the fit does)."""
    first = nm.measure_disparity(lt, rt, angle=bench.ANGLE)
    if not first.found:
        return np.nan
    points_l, points_r = dot_positions(lt), dot_positions(rt)
    pairing = known_apart(points_l, points_r)
    ok, partner = pairing.find(pairing.bases - first.vector, pairing.tolerance)
    p, r = pairing.bases[ok], partner[ok]
    if len(p) < 10:
        return first.disparity
    grid = np.mgrid[-half:half + 1, -half:half + 1].reshape(2, -1).T.astype(np.float64)

    def patches(image, points):
        where = (points[:, None, :] + grid[None]).reshape(-1, 2).T
        values = ndimage.map_coordinates(image, where, order=1, mode="reflect")
        values = values.reshape(len(points), -1)
        return values - values.mean(axis=1, keepdims=True)

    a, b = patches(lt, p), patches(rt, r)
    ncc = (a * b).sum(1) / np.sqrt((a * a).sum(1) * (b * b).sum(1) + 1e-30)
    best = np.argsort(ncc)[::-1][:max(10, int(round(keep * len(ncc))))]
    return float(first.disparity + (p[best, 1] - r[best, 1]).mean()
                 - (p[:, 1] - r[:, 1]).mean())


# --- variants -------------------------------------------------------------------------------

#: The reference of the gaps: measure_disparity as it was before this study (σ = 1 px dots,
#: the σ = 2 px second chance, one scale).
BASE = "before: one scale"
#: The variant that measure_disparity now is (the others run on its one-scale answer).
PRODUCT = "adopted: measure_disparity, averaged over BLOB_SCALES"


def default(lt, rt):
    return lt, rt


PAIR_VARIANTS = {
    BASE: default,
    PRODUCT: default,
    "whiten, no window, floor 0.01": each(whiten),
    "whiten, no window, floor 0.1": each(whiten, floor=0.1),
    "whiten, no window, floor 0.3": each(whiten, floor=0.3),
    "whiten, Hann, floor 0.1": each(whiten, floor=0.1, window="hann"),
    "whiten, reflect pad, floor 0.1": each(whiten, floor=0.1, window="pad"),
    "local contrast (σ 4)": each(local_normalise),
    "histogram matched": histogram_matched,
    "local contrast (σ 2)": each(local_normalise, sigma=2.0),
    "local contrast (σ 8)": each(local_normalise, sigma=8.0),
    "local contrast (σ 16)": each(local_normalise, sigma=16.0),
    "local mean removed (σ 4), no contrast": each(
        lambda g: g - ndimage.gaussian_filter(g, 4.0, mode="reflect")),
}
DIRECT_VARIANTS = {
    "σ 0.7 dots alone": lambda lt, rt: measure_at(lt, rt, 0.7),
    "σ 1.5 dots alone": lambda lt, rt: measure_at(lt, rt, 1.5),
    "σ 1, 1.4, 2 combined": multiscale,
    "decided as today, refit σ 1, 1.4, 2 (excess weights)": refined,
    "decided as today, refit σ 1, 1.4, 2 (equal weights)":
        lambda lt, rt: refined(lt, rt, weights="equal"),
    "decided as today, refit σ 1, 2": lambda lt, rt: refined(lt, rt, (1.0, 2.0)),
    "decided as today, refit σ 1, 1.2, 1.4, 1.7, 2":
        lambda lt, rt: refined(lt, rt, (1.0, 1.19, 1.41, 1.68, 2.0)),
    "decided as today, refit σ 1, 1.4, 2, 2.8":
        lambda lt, rt: refined(lt, rt, (1.0, 1.41, 2.0, 2.83)),
    "decided as today, refit σ 1.4, 2 (not 1)": lambda lt, rt: refined(lt, rt, (1.41, 2.0)),
    "maxima ranked against local RMS (8 px)": patched(uniform_ranking(8.0)),
    "maxima ranked against local RMS (4 px)": patched(uniform_ranking(4.0)),
    "maxima ranked against local RMS (8 px), refit σ 1 … 2 in quarter octaves":
        patched(uniform_ranking(8.0),
                lambda lt, rt: refined(lt, rt, (1.0, 1.19, 1.41, 1.68, 2.0))),
    "pairs whose 5 × 5 gray patches agree best (top half)": agreeing_pairs,
    "pairs whose 5 × 5 gray patches agree best (top quarter)":
        lambda lt, rt: agreeing_pairs(lt, rt, keep=0.25),
    "pairs whose 3 × 3 gray patches agree best (top half)":
        lambda lt, rt: agreeing_pairs(lt, rt, half=1),
    "local contrast σ 4, refit σ 1, 1.4, 2":
        lambda lt, rt: refined(lt, rt, convert=each(local_normalise)),
}


def answer(value):
    if isinstance(value, float):
        return value
    return value.disparity if value.found else np.nan


def run_variant(name, pairs):
    """Errors of variant `name` per (scene, condition). Every variant but PRODUCT runs on
    measure_disparity's answer on one scale, as it was before it averaged over
    BLOB_SCALES (no other scale to average over)."""
    errs = {}
    saved = disparity.BLOB_SCALES
    if name != PRODUCT:
        disparity.BLOB_SCALES = ()
    try:
        for scene, cond, lt, rt, residual in pairs:
            if name in PAIR_VARIANTS:
                a, b = PAIR_VARIANTS[name](lt, rt)
                value = nm.measure_disparity(a, b, angle=bench.ANGLE)
            else:
                value = DIRECT_VARIANTS[name](lt, rt)
            errs.setdefault((scene, cond), []).append(answer(value) - residual)
    finally:
        disparity.BLOB_SCALES = saved
    return errs


def paired_gap(errors_a, errors_b, rng, draws=2000):
    """bench_real_tiles.paired_gap with no answer as a 100 px error (finite, so that two
    no-answers tie instead of giving NaN)."""
    a, b = (np.where(np.isfinite(e), np.abs(e), 100.0) for e in (errors_a, errors_b))
    picks = rng.integers(0, len(a), (draws, len(a)))
    gaps = np.median(a[picks], axis=1) - np.median(b[picks], axis=1)
    lo, hi = np.percentile(gaps, [5, 95])
    return float(np.median(a) - np.median(b)), float(lo), float(hi)


def cell(errors):
    s = bench.summarize(errors)
    return f"{s['median']:.3f} / {100 * s['no_answer']:.1f} % / {100 * s['gross']:.1f} %"


def main(seeds, only):
    pairs = [p for seed in seeds for p in collect(seed)]
    names = only or [*PAIR_VARIANTS, *DIRECT_VARIANTS]
    names = [n for n in names if n not in (BASE, PRODUCT)] + [PRODUCT]
    results = {BASE: run_variant(BASE, pairs)}
    pc = {}
    for scene, cond, lt, rt, residual in pairs:
        pc.setdefault((scene, cond), []).append(bench.phase_skimage(lt, rt) - residual)
    for name in names:
        results[name] = run_variant(name, pairs)
    rng = np.random.default_rng(0)
    for cond in CONDITIONS:
        print(f"\n### {cond}\ncells: median |err| / no answer / gross among answers; gap: "
              "variant − before median |err| (90 % paired bootstrap)")
        print("| variant | " + " | ".join(f"{s} | gap" for s in SCENES) + " | pooled |")
        print("|---" * (2 * len(SCENES) + 2) + "|")
        for name, errs in (("skimage PC (reference)", pc), *results.items()):
            row = [name]
            for s in SCENES:
                row.append(cell(errs[(s, cond)]))
                gap, lo, hi = paired_gap(errs[(s, cond)], results[BASE][(s, cond)], rng)
                row.append(f"{gap:+.3f} ({lo:+.3f} … {hi:+.3f})")
            row.append(cell(sum((errs[(s, cond)] for s in SCENES), [])))
            print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--only", nargs="+", default=None)
    args = parser.parse_args()
    main(args.seeds, args.only)
