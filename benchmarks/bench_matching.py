"""Moiré matching: the decision's error rates, identification and speed, against NCC, SAD, SSIM.

Face sets (gallery = the first photo of each person; a set that is not there is skipped
with a message, and the script exits with status 2 when none is):

- ORL (../shared/datasets/orl_faces: 40 people x 10 photos, 112 x 92);
- AR (../shared/datasets/ar_faces: 99 people x 14 images, 60 x 43).

Per set, in one run and on the same probes:

1. **The decision** (``match(...).is_match`` with its defaults, one rule for every set):
   genuine pairs = a gallery photo plus Gaussian noise against itself, impostor pairs =
   that noisy photo against every other person's gallery photo; accept rates of both at
   each noise level (the false-reject rate is 1 − the genuine accept rate);
2. **same-photo identification**: rank-1 and ROC AUC of the score (and of NCC
   ``cv2.matchTemplate`` TM_CCOEFF_NORMED, SAD, SSIM) at each noise level;
3. **different-photo identification**: every other photo of a person as the probe;
4. ROC curves of (2) at σ = 20 and of (3) (docs/images/matching_roc.png);
5. the paper's rule (``method="paper"``) on a subset: genuine and impostor accept rates;
6. not faces: scikit-image photographs and textures with noise, shift + rotation, contrast;
7. time per comparison against NCC at the ORL size and at 320 x 243, and identify against
   1 000 prepared images (ORL photos, mirrored and shifted copies).

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_matching.py`` (about 5 minutes on 2
cores; ``--quick``: one seed and fewer levels). Writes the ``bench_matching`` section of
docs/benchmarks.md and the decision table of docs/matching.md. ``--variants`` (about 5
minutes) writes only the study of score variants in docs/matching.md: different-photo
rank-1 chosen on half of the identities and reported on the other half.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from dataclasses import replace
from pathlib import Path

import cv2
import imageio.v3 as iio
import numpy as np
from scipy import ndimage
from skimage import data, transform
from skimage.metrics import structural_similarity

from _report import ROOT, median_time, table, write_section
from napari_moire import dots, identify_many, match
from napari_moire.matching import (
    DEFAULT_FAR,
    _pairs,
    _settings,
    add_noise,
    identify,
    prepare_gallery,
)

DATASETS = ROOT.parent / "shared" / "datasets"
ROC_PLOT = ROOT / "docs" / "images" / "matching_roc.png"
MATCHING_DOC = ROOT / "docs" / "matching.md"
SPEED_TARGET = 3.0
TARGETS = "false accepts ≤ 1 % at σ = 0; genuine accepted ≥ 99 % up to σ = 20, ≥ 90 % at σ = 40"


# ------------------------------------------------------------------------- data


def load_orl(folder: Path):
    if not (folder / "s1" / "1.pgm").is_file():
        return None
    return np.array([[iio.imread(folder / f"s{s + 1}" / f"{k + 1}.pgm") for k in range(10)]
                     for s in range(40)])


def load_ar(folder: Path):
    people = sorted(p for p in folder.glob("s*") if p.is_dir()) if folder.is_dir() else []
    if not people:
        return None
    return np.array([[iio.imread(f) for f in sorted(p.glob("*.png"))] for p in people])


SETS = {
    "ORL": (lambda: load_orl(DATASETS / "orl_faces"), "40 people × 10 photos, 112 × 92"),
    "AR": (lambda: load_ar(DATASETS / "ar_faces"), "99 people × 14 images, 60 × 43"),
}


# ------------------------------------------------------------------------- measures


def ncc(probe, image) -> float:
    return float(cv2.matchTemplate(np.asarray(probe, np.float32), np.asarray(image, np.float32),
                                   cv2.TM_CCOEFF_NORMED)[0, 0])


def ssim(probe, image) -> float:
    return float(structural_similarity(np.asarray(probe, np.float64),
                                       np.asarray(image, np.float64), data_range=255.0))


def sad(probe, image) -> float:
    return -float(np.abs(np.asarray(probe, np.float64) - image).sum())


PEERS = {"NCC": ncc, "SAD": sad, "SSIM": ssim}
MEASURES = ["Moiré score", *PEERS]


def matrices(probes, gallery, peers=True) -> dict:
    """name -> (P, G) scores; 'decision' -> (P, G) bool; 'share' -> the decision statistic."""
    batch = identify_many(probes, gallery, scheduler="synchronous", progress=False)
    out = {"Moiré score": batch.scores, "decision": batch.is_match, "share": batch.shares}
    if peers:
        gallery_f = [np.asarray(g, np.float64) for g in gallery]
        for name, fn in PEERS.items():
            out[name] = np.array([[fn(p, g) for g in gallery_f] for p in probes])
    return out


def split(values, truth):
    mask = np.zeros(values.shape, dtype=bool)
    mask[np.arange(len(values)), truth] = True
    return values[mask], values[~mask]


def rank1(scores, truth) -> float:
    return float(np.mean(np.argmax(np.nan_to_num(scores, nan=-np.inf), axis=1) == truth))


def auc(scores, truth) -> float:
    """Mann-Whitney U / (positives × negatives), ties counted half."""
    pos, neg = (np.nan_to_num(v, nan=-np.inf) for v in split(scores, truth))
    _, inverse, counts = np.unique(np.concatenate([pos, neg]), return_inverse=True,
                                   return_counts=True)
    starts = np.cumsum(counts) - counts
    ranks = (starts + (counts + 1) / 2.0)[inverse]
    u = ranks[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2.0
    return float(u / (len(pos) * len(neg)))


def roc(scores, truth):
    pos, neg = (np.nan_to_num(v, nan=-np.inf) for v in split(scores, truth))
    cuts = np.unique(np.concatenate([pos, neg]))[::-1]
    return (np.array([np.mean(neg >= c) for c in cuts]),
            np.array([np.mean(pos >= c) for c in cuts]))


def pct(x) -> str:
    return f"{100 * x:.1f} %"


# ------------------------------------------------------------------------- protocols


def noise_protocol(name, faces, sigmas, seeds) -> dict:
    """Same photo plus noise against the gallery: decision rates, rank-1, AUC per σ."""
    gallery = list(faces[:, 0])
    truth = np.arange(len(gallery))
    out = {}
    for sigma in sigmas:
        runs = []
        for seed in seeds:
            probes = [add_noise(g, sigma, 1000 * seed + k) for k, g in enumerate(gallery)]
            runs.append(matrices(probes, gallery, peers=seed == seeds[0]))
        genuine = np.concatenate([split(r["decision"], truth)[0] for r in runs])
        impostor = np.concatenate([split(r["decision"], truth)[1] for r in runs])
        row = {"genuine": float(genuine.mean()), "impostor": float(impostor.mean()),
               "n_genuine": genuine.size, "n_impostor": impostor.size,
               "runs": runs}
        for m in MEASURES:
            usable = [r for r in runs if m in r]
            row[m] = (np.mean([rank1(r[m], truth) for r in usable]),
                      np.mean([auc(r[m], truth) for r in usable]))
        out[sigma] = row
        print(f"  {name} σ={sigma:g}: genuine {row['genuine']:.3f} impostor "
              f"{row['impostor']:.4f} rank-1 " + ", ".join(
                  f"{m} {row[m][0]:.2f}" for m in MEASURES), flush=True)
    return out


def other_photo_protocol(name, faces) -> tuple[dict, dict, np.ndarray]:
    gallery = list(faces[:, 0])
    people, photos = faces.shape[:2]
    probes = [faces[s, p] for s in range(people) for p in range(1, photos)]
    truth = np.repeat(np.arange(people), photos - 1)
    m = matrices(probes, gallery)
    genuine, impostor = (v.mean() for v in split(m["decision"], truth))
    result = {k: (rank1(m[k], truth), auc(m[k], truth)) for k in MEASURES}
    result["decision"] = (float(genuine), float(impostor), len(probes))
    print(f"  {name} other photos: " + ", ".join(f"{k} {result[k][0]:.3f}" for k in MEASURES),
          flush=True)
    return result, m, truth


def paper_protocol(faces, sigmas, n=8) -> list:
    """The paper's rule on n people: an image (plus noise) against itself and the others."""
    gallery = list(faces[:n, 0])
    rows = []
    for sigma in sigmas:
        probes = [add_noise(g, sigma, k) for k, g in enumerate(gallery)]
        batch = identify_many(probes, gallery, scheduler="synchronous", progress=False,
                              method="paper")
        truth = np.arange(n)
        genuine, impostor = split(batch.is_match, truth)
        rows.append([f"{sigma:g}", pct(genuine.mean()), pct(impostor.mean()),
                     pct(rank1(batch.scores, truth))])
    return rows


def general_images() -> tuple[list, list]:
    """scikit-image photographs and smoothed random textures, gray 0-255, 128 x 128."""
    names = ["camera", "moon", "coins", "text", "brick", "grass", "gravel", "page", "clock",
             "horse", "astronaut", "coffee", "chelsea", "rocket"]
    images = []
    for name in names:
        image = np.asarray(getattr(data, name)(), dtype=np.float64)
        if image.ndim == 3:
            image = image[..., :3] @ np.array([0.2125, 0.7154, 0.0721])
        images.append(transform.resize(image, (128, 128), anti_aliasing=True))
    rng = np.random.default_rng(0)
    for scale in (1, 2, 4):
        names.append(f"texture σ={scale}")
        images.append(ndimage.gaussian_filter(rng.random((128, 128)), scale))
    return [255 * (im - im.min()) / np.ptp(im) for im in images], names


def general_protocol() -> str:
    images, names = general_images()
    truth = np.arange(len(images))

    def shifted_rotated(im, k):
        moved = ndimage.shift(im, (2, -2), mode="nearest")
        return transform.rotate(moved, 1.0, mode="edge", preserve_range=True)

    cases = {
        "σ = 10 noise": lambda im, k: add_noise(im, 10.0, k),
        "σ = 20 noise": lambda im, k: add_noise(im, 20.0, k),
        "σ = 40 noise": lambda im, k: add_noise(im, 40.0, k),
        "shift (2, −2) px + 1° rotation": shifted_rotated,
        "contrast × 0.6 + 40": lambda im, k: 0.6 * im + 40.0,
        "gamma 0.6": lambda im, k: 255.0 * (im / 255.0) ** 0.6,
    }
    rows = []
    for label, perturb in cases.items():
        m = matrices([perturb(im, k) for k, im in enumerate(images)], images)
        genuine, impostor = split(m["decision"], truth)
        rows.append([label, *(pct(rank1(m[n], truth)) for n in MEASURES),
                     f"{pct(genuine.mean())} / {pct(impostor.mean())}"])
    return (f"{len(images)} images ({', '.join(names)}), 128 × 128, each probe against all "
            "of them. Rank-1 rate, and the decision's genuine / impostor accept rates:\n\n"
            + table(["probe", *MEASURES, "decision: genuine / impostor"], rows))


def _photographs(shape, n=10) -> list:
    names = ["camera", "moon", "coins", "text", "brick", "grass", "gravel", "page", "clock",
             "horse", "astronaut", "coffee", "chelsea", "rocket"][:n]
    images = []
    for name in names:
        image = np.asarray(getattr(data, name)(), dtype=np.float64)
        if image.ndim == 3:
            image = image[..., :3] @ np.array([0.2125, 0.7154, 0.0721])
        images.append(np.clip(transform.resize(image, shape, anti_aliasing=True,
                                               preserve_range=True), 0, 255).astype(np.uint8))
    return images


def _variants(images: list, n: int) -> list:
    """`n` distinct images from `images`: as they are, mirrored, flipped, shifted."""
    out = []
    for move in (lambda im: im, np.fliplr, np.flipud,
                 lambda im: np.roll(im, (3, -2), axis=(0, 1)),
                 lambda im: np.roll(np.fliplr(im), (-2, 3), axis=(0, 1)),
                 lambda im: np.roll(np.flipud(im), (5, 4), axis=(0, 1)),
                 lambda im: np.roll(im, (-6, 7), axis=(0, 1))):
        out += [move(im) for im in images]
    return out[:n]


def timing(faces_by_set: dict, repeats: int) -> tuple[str, list]:
    """Time per comparison: NCC, match(a, b), identify_many over distinct images, and
    identify against a prepared gallery; rows (label, ms, ratio to NCC) for the headlines.

    identify_many's time includes preparing the gallery and the probes (amortised over
    the probes × gallery comparisons of the call).
    """
    sizes = [(f"{n} {f.shape[2]} × {f.shape[3]}", list(f.reshape(-1, *f.shape[2:])[:200]))
             for n, f in faces_by_set.items()]
    sizes.append(("320 × 243 (photographs)", _variants(_photographs((243, 320), 14), 98)))
    rows, ratios = [], []
    for label, gallery in sizes:
        probes = [add_noise(g, 10.0, k) for k, g in enumerate(gallery[:5])]
        a, b = probes[0], gallery[1]
        t_ncc = median_time(lambda a=a, b=b: ncc(a, b), repeats * 20)
        t_match = median_time(lambda a=a, b=b: match(a, b), repeats)
        t_batch = median_time(lambda p=probes, g=gallery[:20]: identify_many(
            p, g, scheduler="synchronous", progress=False), max(2, repeats // 2))
        t_batch /= len(probes) * 20
        prepared = prepare_gallery(gallery)
        small = prepare_gallery(gallery[:1])
        t_ready = median_time(lambda g=prepared, p=probes[2]: identify(p, g), repeats)
        t_probe = median_time(lambda g=small, p=probes[2]: identify(p, g), repeats)
        per = t_ready / len(gallery)
        marginal = (t_ready - t_probe) / (len(gallery) - 1)
        rows.append([label, f"{t_ncc * 1e3:.3f}", f"{t_match * 1e3:.2f}",
                     f"{t_batch * 1e3:.3f}", f"{t_batch / t_ncc:.1f}×", len(gallery),
                     f"{t_probe * 1e3:.1f}", f"{per * 1e3:.3f}", f"{per / t_ncc:.1f}×",
                     f"{marginal * 1e3:.3f}", f"{marginal / t_ncc:.1f}×"])
        ratios.append((label, per, per / t_ncc))
    return ("identify_many over 5 probes × 20 gallery images includes preparing the gallery "
            "and the probes. `identify(probe, prepare_gallery(gallery))`: the probe's own "
            "preparation (its dots at every searched rotation, measured against a gallery of "
            "one) is paid once per probe; per comparison = the whole call / gallery images, "
            "and the marginal cost of one more gallery image.\n\n"
            + table(["image size", "NCC (ms)", "match(a, b) (ms, both images converted)",
                     "identify_many per comparison (ms)", "/ NCC", "gallery images",
                     "probe preparation (ms)", "per comparison, gallery prepared (ms)",
                     "/ NCC", "one more gallery image (ms)", "/ NCC"], rows)), ratios


def large_gallery(faces, repeats: int) -> tuple[str, dict]:
    """identify against 1 000 prepared images: every ORL photo, its mirror image, and 200
    of them shifted by (3, −2) px; probes are photos plus noise."""
    photos = list(faces.reshape(-1, *faces.shape[2:]))
    gallery = (photos + [np.fliplr(p) for p in photos]
               + [np.roll(p, (3, -2), axis=(0, 1)) for p in photos[:200]])[:1000]
    start = time.perf_counter()
    prepared = prepare_gallery(gallery)
    t_prepare = time.perf_counter() - start
    times, right = [], 0
    trials = [(k, sigma) for k in (11, 123, 277) for sigma in (5.0, 20.0)][:2 * repeats]
    for trial, (k, sigma) in enumerate(trials):
        start = time.perf_counter()
        result = identify(add_noise(photos[k], sigma, trial), prepared)
        times.append(time.perf_counter() - start)
        right += result.best == k and result.found
    out = {"images": len(gallery), "prepare": t_prepare, "time": float(np.median(times)),
           "worst": float(np.max(times)), "right": right, "trials": len(times)}
    text = (f"{len(gallery)} images {faces.shape[2]} × {faces.shape[3]} (every ORL photo, "
            "its mirror image, 200 of them shifted by (3, −2) px), prepared once by "
            f"`prepare_gallery` in {t_prepare:.1f} s. `identify(probe, prepared)` for "
            f"{len(times)} probes (photos plus noise σ = 5 or 20): median "
            f"**{out['time']:.2f} s**, slowest {out['worst']:.2f} s; the probe's photo ranked "
            f"first and matched for {right} of {len(times)}.")
    return text, out


# ------------------------------------------------------------------------- variants


def _plain_response(gray, name, to_dots, window, floor, step=None):
    """The paper's Laplacian of the enhanced image as it is (the dots before)."""
    return -ndimage.convolve(dots.enhance(gray, to_dots["average"], to_dots["equalize"]),
                             dots._LAPLACIAN, mode="reflect")


def _log_response(gray, name, to_dots, window, floor, step=None):
    """The Laplacian of the logarithm of the enhanced image (light made additive)."""
    smooth = dots.enhance(gray, to_dots["average"], to_dots["equalize"])
    logged = np.log(smooth - smooth.min() + floor * np.ptp(smooth))
    return -ndimage.convolve(logged, dots._LAPLACIAN, mode="reflect")


def _normalized_response(gray, name, to_dots, window, floor, step=None):
    """The Laplacian after a local mean-std normalisation of the gray image (window px,
    the deviation floored at 5 % of the image's)."""
    g = np.asarray(gray, np.float64)
    mean = ndimage.uniform_filter(g, window, mode="reflect")
    spread = np.sqrt(np.maximum(ndimage.uniform_filter(g * g, window, mode="reflect")
                                - mean * mean, 0.0))
    return _plain_response((g - mean) / (spread + 0.05 * g.std()), name, to_dots, window,
                           floor)


def _clahe_response(gray, name, to_dots, window, floor, step=None):
    """The Laplacian after CLAHE (skimage equalize_adapthist, 8 px tiles, clip 0.02)."""
    from skimage.exposure import equalize_adapthist

    g = np.asarray(gray, np.float64)
    g = equalize_adapthist((g - g.min()) / np.ptp(g), kernel_size=8, clip_limit=0.02)
    return _plain_response(g, name, to_dots, window, floor)


def _local_rms(response):
    """Local RMS of a response (15 px), plus 10 % of its image-wide RMS."""
    power = response * response
    return (np.sqrt(np.maximum(ndimage.uniform_filter(power, 15), 0.0))
            + 0.1 * np.sqrt(power.mean()))


def _rms_response(gray, name, to_dots, window, floor, step=None):
    """The Laplacian over its local RMS."""
    response = _plain_response(gray, name, to_dots, window, floor)
    return response / _local_rms(response)


def _mixed_response(gray, name, to_dots, window, floor, step=None):
    """The Laplacian over the geometric mean of the local brightness and its local RMS."""
    smooth = dots.enhance(gray, to_dots["average"], to_dots["equalize"])
    light = (ndimage.uniform_filter(smooth, window, mode="reflect") - smooth.min()
             + floor * np.ptp(smooth))
    response = _plain_response(gray, name, to_dots, window, floor)
    return response / np.sqrt(light * _local_rms(response))


def _orientation_channels(gray, name, s, step=None):
    """Each kind of dot split by the local gradient: nearer horizontal or vertical."""
    smooth = ndimage.uniform_filter(np.asarray(gray, np.float64), 3)
    vertical = np.abs(ndimage.sobel(smooth, 1)) > np.abs(ndimage.sobel(smooth, 0))
    return tuple(c & side for c in _PRODUCT["_gray_channels"](gray, name, s, step)
                 for side in (vertical, ~vertical))


def _multiscale_channels(gray, name, s, step=None):
    """Bright and dark dots after a 3×3 and after a 5×5 mean filter."""
    coarse = replace(s, to_dots=dict(s.to_dots, average=5))
    return (_PRODUCT["_gray_channels"](gray, name, s, step)
            + _PRODUCT["_gray_channels"](gray, name, coarse, step))


def _coarse_rms_channels(gray, name, s, step=None):
    """The product's dots at full size; at half size (the comparison without a null),
    the Laplacian over its local RMS."""
    if s.null:
        return _PRODUCT["_gray_channels"](gray, name, s, step)
    response = _rms_response(gray, name, s.to_dots, *s.lighting)
    return dots._select_top(response, s.density), dots._select_top(-response, s.density)


#: A variant replaces the default only if its half-A rank-1 (mean of the sets) is more
#: than this above the default's; then the best on half A wins.
TIE = 0.005

_PRODUCT = {"contrast_response": _pairs.contrast_response,
            "_gray_channels": _pairs._gray_channels}
_CONSTANTS = {name: getattr(_settings, name) for name in
              ("COARSE_WEIGHT", "COARSE_RANGE", "LIGHTING_WINDOW", "LIGHTING_FLOOR")}

#: The score at one size only: no coarse comparison at half size.
ONE_SIZE = {"COARSE_WEIGHT": 0.0}

#: name -> (replaced functions of the product, replaced constants of its settings, match
#: options, a candidate). The default is the entry with nothing replaced. Candidates keep
#: the full-size comparison's kinds of dot and alignments (the cost of every comparison;
#: the half-size one adds a quarter of the pixels) and the options the decision's rates
#: were measured at (density, tolerance). The others are measured and shown with their
#: time.
VARIANTS = {
    "plain Laplacian dots (before), one size": ({"contrast_response": _plain_response},
                                                ONE_SIZE, {}, True),
    "plain Laplacian dots (before), + half size, weight 0.5, 4× the search":
        ({"contrast_response": _plain_response}, {}, {}, True),
    "Laplacian of the log image": ({"contrast_response": _log_response}, {}, {}, True),
    "Laplacian after local mean-std normalisation (9 px)":
        ({"contrast_response": _normalized_response}, {}, {}, True),
    "Laplacian after CLAHE": ({"contrast_response": _clahe_response}, {}, {}, True),
    "Laplacian over its local RMS (15 px)": ({"contrast_response": _rms_response}, {}, {},
                                             True),
    "Laplacian over √(brightness × local RMS)": ({"contrast_response": _mixed_response},
                                                 {}, {}, True),
    "Laplacian over the local brightness, 3 px": ({}, {"LIGHTING_WINDOW": 3}, {}, True),
    "Laplacian over the local brightness, 9 px": ({}, {}, {}, True),
    "Laplacian over the local brightness, 25 px": ({}, {"LIGHTING_WINDOW": 25}, {}, True),
    "… floor 0.003 of the range": ({}, {"LIGHTING_FLOOR": 0.003}, {}, True),
    "… one size": ({}, ONE_SIZE, {}, True),
    "… half size, weight 0.5, 6× the search": ({}, {"COARSE_RANGE": 6}, {}, True),
    "… half size, weight 1, 6× the search":
        ({}, {"COARSE_RANGE": 6, "COARSE_WEIGHT": 1.0}, {}, True),
    "… half size, weight 0.25, 4× the search": ({}, {"COARSE_WEIGHT": 0.25}, {}, True),
    "… at half size the Laplacian over its local RMS":
        ({"_gray_channels": _coarse_rms_channels}, {}, {}, True),
    "… tolerance 2 px": ({}, {}, {"tolerance": 2.0}, False),
    "… density 0.08": ({}, {}, {"density": 0.08}, False),
    "… dots split by gradient orientation (4 kinds)":
        ({"_gray_channels": _orientation_channels}, {}, {}, False),
    "… multi-scale dots (3 and 5 px mean filter, 4 kinds)":
        ({"_gray_channels": _multiscale_channels}, {}, {}, False),
    "… wider shift search (max_shift = 4)": ({}, {}, {"max_shift": 4}, False),
}


@contextlib.contextmanager
def _variant(replaced: dict, constants: dict):
    try:
        for name, fn in replaced.items():
            setattr(_pairs, name, fn)
        for name, value in constants.items():
            setattr(_settings, name, value)
        yield
    finally:
        for name, fn in _PRODUCT.items():
            setattr(_pairs, name, fn)
        for name, value in _CONSTANTS.items():
            setattr(_settings, name, value)


def _label(replaced: dict, constants: dict, options: dict) -> str:
    """The variant's name with "(default)" when it is the product as it is."""
    same = not replaced and not options and all(
        _CONSTANTS[k] == v for k, v in constants.items())
    return " (default)" if same else ""


def _other_photo_rank1(faces, options) -> float:
    people, photos = faces.shape[:2]
    probes = [faces[s, p] for s in range(people) for p in range(1, photos)]
    truth = np.repeat(np.arange(people), photos - 1)
    batch = identify_many(probes, list(faces[:, 0]), scheduler="synchronous", progress=False,
                          **options)
    return rank1(batch.scores, truth)


def variants_study(faces_by_set: dict) -> str:
    """Different-photo rank-1 of score variants: chosen on the even-numbered people of each
    set (half A), reported on the odd-numbered ones (half B), each half its own gallery;
    the candidates keep the cost of the full-size comparison (``VARIANTS``)."""
    halves = {h: {n: f[h::2] for n, f in faces_by_set.items()} for h in (0, 1)}
    timed = _variants(_photographs((243, 320), 14), 98)
    probe = add_noise(timed[7], 10.0, 0)
    rows, candidates, default = [], [], None
    for label, (replaced, constants, options, candidate) in VARIANTS.items():
        label += _label(replaced, constants, options)
        rates = {}
        with _variant(replaced, constants):
            for h, sets in halves.items():
                rates[h] = {n: _other_photo_rank1(f, options) for n, f in sets.items()}
            prepared = prepare_gallery(timed, **options)
            t_ncc = median_time(lambda: ncc(probe, timed[1]), 200)  # beside it: the load drifts
            ratio = median_time(lambda g=prepared: identify(probe, g), 7) / len(timed) / t_ncc
        means = {h: float(np.mean(list(r.values()))) for h, r in rates.items()}
        if label.endswith("(default)"):
            default = means[0]
        if candidate:
            candidates.append((label, means[0]))
        rows.append([label, *(pct(rates[h][n]) for h in (0, 1) for n in faces_by_set),
                     pct(means[0]), pct(means[1]), "yes" if candidate else "no",
                     f"{ratio:.1f}×"])
        print(f"  {label}: A {means[0]:.3f} B {means[1]:.3f} {ratio:.2f}× NCC", flush=True)
    for name, fn in PEERS.items():
        rates = {h: {n: _peer_rank1(f, fn) for n, f in sets.items()} for h, sets in halves.items()}
        means = {h: float(np.mean(list(r.values()))) for h, r in rates.items()}
        rows.append([f"peer: {name}", *(pct(rates[h][n]) for h in (0, 1) for n in faces_by_set),
                     pct(means[0]), pct(means[1]), "—", "—"])
    better = [(rate, label) for label, rate in candidates if rate > default + TIE]
    chosen = max(better)[1] if better else next(
        label for label, _ in candidates if label.endswith("(default)"))
    header = ["score variant", *(f"A: {n}" for n in faces_by_set),
              *(f"B: {n}" for n in faces_by_set), "A: mean of sets", "B: mean of sets",
              "candidate (full-size cost kept)",
              f"per comparison / NCC ({len(timed)} images 320 × 243 prepared)"]
    counts = ", ".join(f"{n}: {len(h[n])} people" for n in faces_by_set for h in (halves[0],))
    return (f"Different-photo rank-1 (gallery = each person's first photo, probes = the "
            f"others), half A = the even-numbered people of each set ({counts}), half B = "
            "the odd-numbered ones, each half its own gallery. Candidates keep the "
            "full-size comparison's kinds of dot and alignments (the half-size comparison "
            "adds a quarter of the pixels); the others multiply its cost. Time: `identify` "
            "against a prepared gallery of the largest images the speed target "
            f"(≤ {SPEED_TARGET:g}× NCC) covers, per comparison and relative to NCC on the "
            "same images, timed beside it (one run: the machine's load moves it). The "
            "choice, among the candidates: the best mean of the sets on half A if it beats "
            f"the default's by more than {100 * TIE:g} points, else the default — "
            f"**{chosen}**; half B reports it.\n\n" + table(header, rows))


def _peer_rank1(faces, fn) -> float:
    gallery = [np.asarray(g, np.float64) for g in faces[:, 0]]
    people, photos = faces.shape[:2]
    probes = [faces[s, p] for s in range(people) for p in range(1, photos)]
    truth = np.repeat(np.arange(people), photos - 1)
    return rank1(np.array([[fn(p, g) for g in gallery] for p in probes]), truth)


# ------------------------------------------------------------------------- report


def roc_figure(curves: dict, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.2 * len(curves), 7.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(curves), squeeze=False)
    for col, (set_name, panels) in enumerate(curves.items()):
        for row, (title, (m, truth, point)) in enumerate(panels.items()):
            ax = axes[row, col]
            for name in ["share", *MEASURES]:
                far, tar = roc(m[name], truth)
                label = "Moiré share (decision)" if name == "share" else name
                ax.plot(np.maximum(far, 1e-4), tar, label=label)
            ax.plot(*point, "k*", ms=10, label=f"Moiré decision (far={DEFAULT_FAR:g})")
            ax.set_xscale("log")
            ax.set_xlim(1e-4, 1)
            ax.set_ylim(0, 1.01)
            ax.set_xlabel("impostor accept rate")
            ax.set_ylabel("genuine accept rate")
            ax.set_title(f"{set_name}: {title}", fontsize=10)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="lower right")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def decision_table(noise: dict) -> str:
    sigmas = list(next(iter(noise.values())))
    header = ["σ", *(f"{s}: genuine accepted / impostors accepted" for s in noise)]
    rows = []
    for sigma in sigmas:
        rows.append([f"{sigma:g}", *(f"{pct(noise[s][sigma]['genuine'])} / "
                                     f"{pct(noise[s][sigma]['impostor'])}" for s in noise)])
    counts = "; ".join(f"{s}: {noise[s][sigmas[0]]['n_genuine']} genuine and "
                       f"{noise[s][sigmas[0]]['n_impostor']} impostor pairs per level"
                       for s in noise)
    return (f"`match(a, b).is_match` with its defaults (far = {DEFAULT_FAR:g}, share ≥ 0.5), "
            f"the same rule for every set ({counts}). Targets: {TARGETS}.\n\n"
            + table(header, rows))


def write_matching_doc(text: str, marker: str = "decision-table") -> None:
    """Replace a generated table (between its markers) in docs/matching.md."""
    doc = MATCHING_DOC.read_text(encoding="utf-8")
    begin, end = f"<!-- begin {marker} -->", f"<!-- end {marker} -->"
    if begin not in doc:
        print(f"bench_matching: {MATCHING_DOC} has no {begin} marker; table not written",
              file=sys.stderr)
        return
    head, rest = doc.split(begin, 1)
    tail = rest.split(end, 1)[1]
    MATCHING_DOC.write_text(f"{head}{begin}\n{text}\n{end}{tail}", encoding="utf-8")


def headlines(noise: dict, photos: dict, ratios: list, large) -> list:
    """Rows (task, napari-moire, peers) of the README's table."""
    sets = list(noise)
    top = 40 if 40 in noise[sets[0]] else max(noise[sets[0]])
    rows = [[f"face decision, one rule ({', '.join(sets)}): impostors accepted at σ = 0; "
             f"genuine accepted at σ = 20 and {top:g}",
             "; ".join(f"{s} {pct(noise[s][0]['impostor'])}, "
                       f"{pct(noise[s].get(20, noise[s][top])['genuine'])}, "
                       f"{pct(noise[s][top]['genuine'])}" for s in sets),
             f"target {TARGETS}"],
            [f"face identification, a different photo ({', '.join(photos)}): rank-1",
             ", ".join(f"{s} {pct(photos[s]['Moiré score'][0])}" for s in photos),
             "; ".join(f"{s}: " + ", ".join(f"{m} {pct(photos[s][m][0])}" for m in PEERS)
                       for s in photos)],
            ["identify per comparison against a prepared gallery (probe preparation included)",
             ", ".join(f"{label} {t * 1e3:.2f} ms ({r:.1f}× NCC)" for label, t, r in ratios),
             f"NCC cv2.matchTemplate on the same images; target ≤ {SPEED_TARGET:g}×"]]
    if large is not None:
        rows.append([f"identify against {large['images']} prepared images (ORL size)",
                     f"{large['time']:.2f} s per probe (median; slowest {large['worst']:.2f} s)",
                     "target < 1 s"])
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed, fewer noise levels")
    parser.add_argument("--variants", action="store_true",
                        help="only the study of score variants (the table in docs/matching.md)")
    args = parser.parse_args(argv)
    faces_by_set, absent = {}, []
    for name, (load, _) in SETS.items():
        faces = load()
        if faces is None:
            absent.append(name)
            print(f"bench_matching: the {name} faces are not in {DATASETS}; that set is "
                  "skipped", file=sys.stderr)
        else:
            faces_by_set[name] = faces
    if not faces_by_set:
        print("bench_matching: no face set found; nothing was written", file=sys.stderr)
        return 2
    if args.variants:
        write_matching_doc(variants_study(faces_by_set), "variant-table")
        return 0
    sigmas = (0, 20, 40) if args.quick else (0, 5, 10, 20, 40, 80)
    seeds = (0,) if args.quick else (0, 1, 2)
    start = time.perf_counter()
    noise, photos, curves, paper = {}, {}, {}, {}
    for name, faces in faces_by_set.items():
        print(name, flush=True)
        noise[name] = noise_protocol(name, faces, sigmas, seeds)
        photos[name], m_photo, t_photo = other_photo_protocol(name, faces)
        s20 = 20 if 20 in noise[name] else sigmas[-1]
        run = noise[name][s20]["runs"][0]
        truth = np.arange(len(faces))
        same_point = (max(run["decision"][~np.eye(len(truth), dtype=bool)].mean(), 1e-4),
                      np.diag(run["decision"]).mean())
        other_point = (max(photos[name]["decision"][1], 1e-4), photos[name]["decision"][0])
        curves[name] = {f"same photo, σ = {s20}": (run, truth, same_point),
                        "different photo": (m_photo, t_photo, other_point)}
        paper[name] = paper_protocol(faces, sigmas)
    roc_figure(curves, ROC_PLOT)
    print("general images", flush=True)
    general_text = general_protocol()
    print("timing", flush=True)
    timing_text, ratios = timing(faces_by_set, 3 if args.quick else 7)
    large_text, large = ("", None)
    if "ORL" in faces_by_set:
        large_text, large = large_gallery(faces_by_set["ORL"], 1 if args.quick else 3)

    decision = decision_table(noise)
    parts = [
        "Face sets: " + "; ".join(f"**{n}** ({SETS[n][1]})" for n in faces_by_set)
        + (f". Not found, skipped: {', '.join(absent)}" if absent else "")
        + f". Gallery = the first photo of each person. Noise: Gaussian σ in gray levels, "
        f"rounded and clipped to 0–255, {len(seeds)} seed(s) per level. Peers: NCC "
        "(`cv2.matchTemplate` TM_CCOEFF_NORMED on same-size images), SAD, SSIM "
        "(`skimage.metrics.structural_similarity`), in the same run on the same probes."
        + (" **Quick run.**" if args.quick else ""),
        "### 1. The decision (same photo + noise vs other people)",
        decision,
        "### 2. Same-photo identification: rank-1 / ROC AUC",
    ]
    for name in noise:
        rows = [[f"{s:g}", *(f"{pct(noise[name][s][m][0])} / {noise[name][s][m][1]:.4f}"
                             for m in MEASURES)] for s in noise[name]]
        parts += [f"**{name}**:", table(["σ", *MEASURES], rows)]
    parts.append("### 3. Different-photo identification (every other photo as the probe)")
    rows = []
    for name, r in photos.items():
        genuine, impostor, n = r["decision"]
        rows.append([name, n, *(f"{pct(r[m][0])} / {r[m][1]:.3f}" for m in MEASURES),
                     f"{pct(genuine)} / {pct(impostor)}"])
    parts += ["Rank-1 / ROC AUC; the decision's accept rates of the same person's other "
              "photos / of other people:",
              table(["set", "probes", *MEASURES, "decision: same person / others"], rows),
              f"![ROC curves]({ROC_PLOT.relative_to(ROOT / 'docs').as_posix()})",
              "### 4. The paper's rule (`method=\"paper\"`, 8 people per set)"]
    for name, rows in paper.items():
        parts += [f"**{name}**:", table(["σ", "genuine accepted", "impostors accepted",
                                         "rank-1"], rows)]
    parts += ["### 5. Not faces: photographs and textures", general_text,
              "### 6. Time per comparison", timing_text]
    if large is not None:
        parts += ["### 7. Identification against 1 000 images", large_text]
    parts.append(f"_Whole run: {time.perf_counter() - start:.0f} s._")
    write_section("bench_matching", "Moiré matching: decision, identification, speed",
                  "\n\n".join(parts), headlines=headlines(noise, photos, ratios, large))
    write_matching_doc(decision)
    return 0


if __name__ == "__main__":
    sys.exit(main())
