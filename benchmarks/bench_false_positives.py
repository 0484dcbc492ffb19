"""How often napari-moire says "found" when there is nothing to find, and when it is wrong.

Every row is an adversarial case from the trust issue, with its trial count and the
rate of "found" answers (for unrelated inputs every "found" is a false positive) or of
wrong "found" answers (|error| > 1 px, for inputs with a true answer). Inputs are made
independently of napari-moire's own generators (numpy's default_rng, scikit-image
photographs) so that nothing is tuned to them.

Run: ``python benchmarks/bench_false_positives.py`` (``--trials N``, default 1000).
Writes the ``bench_false_positives`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from skimage import data
from skimage.color import rgb2gray

sys.path.insert(0, str(Path(__file__).resolve().parent))
import napari_moire as nm  # noqa: E402
from _report import table, write_section  # noqa: E402

SIZE = 128
#: Side (px) of the real-tiles protocol's tiles (bench_real_tiles.py).
TILE = 48



def _photos():
    names = ["camera", "astronaut", "coffee", "chelsea", "rocket", "coins", "moon", "page",
             "text", "brick", "grass", "gravel", "hubble_deep_field", "immunohistochemistry"]
    out = []
    for name in names:
        img = getattr(data, name)()
        out.append(rgb2gray(img[..., :3]) if img.ndim == 3 else img.astype(np.float64))
    return out


PHOTOS = _photos()


def crop(img, rng, size=SIZE):
    size = min(size, *img.shape[:2])
    r = rng.integers(0, img.shape[0] - size + 1)
    c = rng.integers(0, img.shape[1] - size + 1)
    return img[r:r + size, c:c + size]


def patch_on_flat(rng, size, texture=None):
    """A plain background with one textured patch of 1–5 % of the area, centred."""
    image = np.full((size, size), 0.5)
    side = int(round(size * np.sqrt(rng.uniform(0.01, 0.05))))
    r0 = (size - side) // 2
    image[r0:r0 + side, r0:r0 + side] = rng.random((side, side)) if texture is None else texture
    return image


# -- unrelated pairs: any "found" is false ------------------------------------------------

def noise_vs_noise(rng):
    return rng.random((SIZE, SIZE)), rng.random((SIZE, SIZE)), {}


def different_photos(rng):
    i, j = rng.choice(len(PHOTOS), 2, replace=False)
    return crop(PHOTOS[i], rng), crop(PHOTOS[j], rng), {}


def same_photo_elsewhere(rng):
    """Two crops of one photograph at least 40 px apart (same statistics, no match)."""
    img = PHOTOS[rng.integers(len(PHOTOS))]
    while True:
        a = rng.integers(0, img.shape[0] - SIZE + 1, 2)
        b = rng.integers(0, img.shape[1] - SIZE + 1, 2)
        if np.hypot(a[0] - a[1], b[0] - b[1]) >= 40:
            break
    return img[a[0]:a[0] + SIZE, b[0]:b[0] + SIZE], img[a[1]:a[1] + SIZE, b[1]:b[1] + SIZE], {}


def tiles_different_photos(rng):
    """Two unrelated 48² tiles (the real-tiles protocol's size, where the coarse dots
    get their second chance most often), each with its own sensor noise of 0–4 gray levels."""
    i, j = rng.choice(len(PHOTOS), 2, replace=False)
    noise = rng.uniform(0, 4 / 255)
    return (crop(PHOTOS[i], rng, TILE) + rng.normal(0, noise, (TILE, TILE)),
            crop(PHOTOS[j], rng, TILE) + rng.normal(0, noise, (TILE, TILE)), {})


def tiles_noise(rng):
    """Two unrelated 48² tiles of faint texture drowned in noise (as flat real tiles are)."""
    return (0.5 + 0.01 * rng.random((TILE, TILE)) + rng.normal(0, 2 / 255, (TILE, TILE)),
            0.5 + 0.01 * rng.random((TILE, TILE)) + rng.normal(0, 2 / 255, (TILE, TILE)), {})


def flat_different_patches(size):
    def make(rng):
        return patch_on_flat(rng, size), patch_on_flat(rng, size), {}
    return make


def sparse_dots(rng):
    return rng.random((SIZE, SIZE)) < 0.005, rng.random((SIZE, SIZE)) < 0.005, {}


def brick_elsewhere(rng):
    brick = PHOTOS[9]
    return crop(brick, rng), crop(brick, rng), {}


def periodic_pure(rng):
    """A noiseless periodic texture (period 23 × 17 px) shifted: every answer is an alias."""
    period_x, period_y = 23, 17
    yy, xx = np.mgrid[0:SIZE, 0:SIZE + 40]
    phase = rng.uniform(0, 2 * np.pi, 2)
    pattern = np.sin(2 * np.pi * xx / period_x + phase[0]) + np.sin(2 * np.pi * yy / period_y
                                                                    + phase[1])
    s = int(rng.integers(1, 40))
    return pattern[:, 40:], pattern[:, 40 - s:SIZE + 40 - s], {}


def every_angle(rng):
    angle = float(rng.uniform(1, 89.999) * rng.choice([-1, 1]))
    return rng.random((SIZE, SIZE)), rng.random((SIZE, SIZE)), {"angle": angle}


def dots_every_angle(rng):
    angle = float(rng.uniform(1, 89.999) * rng.choice([-1, 1]))
    return rng.random((SIZE, SIZE)) < 0.05, rng.random((SIZE, SIZE)) < 0.05, {"angle": angle}


def blank_left(rng):
    return np.zeros((SIZE, SIZE), bool), rng.random((SIZE, SIZE)) < 0.05, {}


def few_left(rng):
    left = np.zeros((SIZE, SIZE), bool)
    left[tuple(rng.integers(0, SIZE, (2, 3)))] = True
    return left, rng.random((SIZE, SIZE)) < 0.05, {}


UNRELATED = [
    ("noise vs noise (128², θ = 5°)", noise_vs_noise),
    ("different photographs (128² crops)", different_photos),
    ("one photograph, crops ≥ 40 px apart", same_photo_elsewhere),
    ("different photographs, 48² tiles with 0–4 gray levels of noise", tiles_different_photos),
    ("faint texture in noise, 48² tiles", tiles_noise),
    ("flat background, different patches (128²)", flat_different_patches(128)),
    ("flat background, different patches (256²)", flat_different_patches(256)),
    ("sparse dots, density 0.005", sparse_dots),
    ("brick texture, crops from different places", brick_elsewhere),
    ("noiseless periodic texture (23 × 17 px), shifted 1–39 px", periodic_pure),
    ("noise vs noise, every angle 1–90° (either sense)", every_angle),
    ("random dot images (5 %), every angle 1–90°", dots_every_angle),
    ("blank left vs dots", blank_left),
    ("3 dots vs dots", few_left),
]


# -- pairs with a true answer: a "found" far from it is wrong -----------------------------

def patch_shifted(rng):
    big = np.full((SIZE, SIZE + 10), 0.5)
    side = int(round(SIZE * np.sqrt(rng.uniform(0.01, 0.05))))
    r0 = (SIZE - side) // 2
    big[r0:r0 + side, r0:r0 + side] = rng.random((side, side))
    d = int(rng.integers(-4, 5))  # right[:, x] == left[:, x - d]: disparity -d
    return big[:, 5:SIZE + 5], big[:, 5 - d:SIZE + 5 - d], {}, -float(d)


def photo_shifted(rng):
    img = PHOTOS[rng.integers(len(PHOTOS))]
    r = rng.integers(0, img.shape[0] - SIZE + 1)
    c = rng.integers(6, img.shape[1] - SIZE - 5)
    d = int(rng.integers(-5, 6))
    left = img[r:r + SIZE, c:c + SIZE]
    right = img[r:r + SIZE, c - d:c - d + SIZE]  # right[:, x] == left[:, x - d]: disparity -d
    return left, right, {}, -float(d)


def photo_itself_any_angle(rng):
    img = crop(PHOTOS[rng.integers(len(PHOTOS))], rng)
    angle = float(rng.uniform(0.5, 89.999) * rng.choice([-1, 1]))
    return img, img, {"angle": angle}, 0.0


RELATED = [
    ("textured patch on a flat background, shifted −4 … 4 px", patch_shifted),
    ("photograph crop, shifted −5 … 5 px", photo_shifted),
    ("photograph against itself, every angle 0.5–90° (either sense)", photo_itself_any_angle),
]


def photo_ring_centres(rng):
    """find_ring_centers on the dots of a plain photograph: it holds no rings."""
    return nm.find_ring_centers(nm.to_dots(crop(PHOTOS[rng.integers(len(PHOTOS))], rng,
                                                256))).found


def unrelated_superimposed(rng):
    """find_ring_centers on two unrelated random-dot images overlaid."""
    return nm.find_ring_centers((rng.random((SIZE, SIZE)) < 0.05)
                                | (rng.random((SIZE, SIZE)) < 0.05)).found


DETECTOR = [
    ("find_ring_centers: dots of a plain photograph (256² crops)", photo_ring_centres),
    ("find_ring_centers: two unrelated dot images overlaid", unrelated_superimposed),
]


def run(trials: int, seed: int = 1):
    rows_unrelated, rows_related = [], []
    for name, found_in in DETECTOR:
        rng = np.random.default_rng(seed)
        found = sum(bool(found_in(rng)) for _ in range(trials))
        rows_unrelated.append([name, trials, found, f"{100 * found / trials:.2f} %"])
        print(rows_unrelated[-1])
    for name, make in UNRELATED:
        rng = np.random.default_rng(seed)
        found = 0
        t0 = time.perf_counter()
        for _ in range(trials):
            left, right, kw = make(rng)
            found += nm.measure_disparity(left, right, **kw).found
        rows_unrelated.append([name, trials, found, f"{100 * found / trials:.2f} %"])
        print(rows_unrelated[-1], f"{time.perf_counter() - t0:.0f} s")
    for name, make in RELATED:
        rng = np.random.default_rng(seed)
        found = wrong = 0
        for _ in range(trials):
            left, right, kw, truth = make(rng)
            result = nm.measure_disparity(left, right, **kw)
            found += result.found
            wrong += result.found and abs(result.disparity - truth) > 1.0
        rows_related.append([name, trials, f"{100 * found / trials:.1f} %",
                             f"{100 * wrong / max(found, 1):.2f} %"])
        print(rows_related[-1])
    return rows_unrelated, rows_related


def report(rows_unrelated, rows_related):
    body = "\n".join([
        "Each case is drawn afresh per trial from numpy's `default_rng(1)` and scikit-image "
        "photographs; `measure_disparity(left, right)` with its defaults (θ = 5° unless the "
        "row says otherwise). Target: unrelated pairs found in ≤ 0.5 % of trials.",
        "",
        "### Unrelated pairs: every \"found\" is a false positive",
        "",
        table(["case", "trials", "found", "rate"], rows_unrelated),
        "",
        "### Pairs with a true answer: how often found, and how often wrong when found",
        "",
        table(["case", "trials", "found", "wrong (|err| > 1 px) among found"], rows_related),
    ])
    worst = max(rows_unrelated, key=lambda row: row[2])
    trials = rows_unrelated[0][1]
    wrong = max(rows_related, key=lambda row: float(row[3].rstrip(" %")))
    headlines = [
        (f"unrelated and adversarial pairs ({len(rows_unrelated)} cases × {trials} trials): "
         "worst rate of \"found\"", f"{worst[3]} ({worst[0]})", "target ≤ 0.5 %"),
        ("pairs with a true answer: worst rate of wrong (> 1 px) answers among found",
         f"{wrong[3]} ({wrong[0]})", "—"),
    ]
    write_section("bench_false_positives", "False positives: unrelated and adversarial inputs",
                  body, headlines=headlines)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=1000)
    args = parser.parse_args()
    report(*run(args.trials))
