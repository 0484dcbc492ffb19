"""Recorded results of ``measure_disparity`` that speed work must not change.

A fixed set of inputs (random-dot pairs of several sizes, shifts and angles, with and
without `guess`; sub-pixel gray pairs; ambiguous periodic textures; unrelated noise;
a textured patch on a flat background; 48-px Motorcycle tiles; a region of `labels`;
the Hough-based estimators) and, in ``speed_reference.json``, what the code gave on
them when they were recorded. :func:`check` says which of them now differ beyond
1e-9 or in their reason. Re-record (``python benchmarks/bench_speed.py --record``)
only when a change of results is intended, and say so in the commit.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from skimage.color import rgb2gray

import napari_moire as nm
from napari_moire.synthetic import random_dot_stereo_pair

REFERENCE = Path(__file__).resolve().parent / "speed_reference.json"
FIELDS = ("disparity", "vertical", "center_row", "center_col", "confidence", "significance",
          "support", "chance", "score", "found", "reason", "estimator", "second")


def cases():
    """``(name, call)`` of every recorded case; ``call()`` returns a DisparityResult."""
    out = []

    def add(name, left, right, **kwargs):
        out.append((name, lambda: nm.measure_disparity(left, right, **kwargs)))

    for n, shift, angle, seed in ((48, 2.0, 5.0, 1), (64, 3.0, 5.0, 2), (128, 2.5, 5.0, 1),
                                  (128, -6.0, 5.0, 3), (128, 0.0, 5.0, 4), (128, 3.0, -5.0, 5),
                                  (128, 4.0, 20.0, 6), (128, 1.5, 45.0, 7), (256, 7.5, 5.0, 8),
                                  (512, 2.5, 5.0, 1), (512, -11.0, 3.0, 9), (1024, 2.5, 5.0, 1)):
        left, right = random_dot_stereo_pair((n, n), shift, seed=seed)
        add(f"dots {n} d={shift} angle={angle}", left, right, angle=angle)
    left, right = random_dot_stereo_pair((128, 128), 2.5, seed=1)
    add("dots 128 guess", left, right, guess=(0.0, 2.0))
    add("dots 128 guess far", left, right, guess=(0.0, 9.0))
    add("dots 128 max_disparity 4", left, right, max_disparity=4)
    add("dots 128 off-centre rotation", left, right, center=(30.0, 90.0))
    scene = nm.random_dots((200, 200), seed=11)
    add("dots vertical 3", scene[10:138, 10:138], scene[13:141, 15:143])
    add("dots vertical -4", scene[20:148, 20:148], scene[16:144, 21:149])
    rng = np.random.default_rng(12)
    gray = rng.random((160, 200))
    add("gray noise shift 4", gray[:128, 10:138], gray[:128, 6:134])
    add("gray noise shift 4 at 10 degrees", gray[:128, 10:138], gray[:128, 6:134], angle=10.0)
    add("gray noise 256", rng.random((256, 256)), rng.random((256, 256)))
    yy, xx = np.mgrid[0:128, 0:168]
    pattern = np.sin(2 * np.pi * xx / 23) + np.sin(2 * np.pi * yy / 17)
    for shift in (5, 16, 30):
        add(f"periodic shift {shift}", pattern[:, 40:], pattern[:, 40 - shift:168 - shift])
    stripes = np.sin(2 * np.pi * xx / 9)
    add("stripes", stripes[:, 20:148], stripes[:, 17:145])
    for k in range(4):
        add(f"unrelated noise {k}", rng.random((128, 128)), rng.random((128, 128)))
    for k in range(3):
        add(f"unrelated sparse dots {k}", rng.random((128, 128)) < 0.01,
            rng.random((128, 128)) < 0.01)
    for k in range(3):
        big = np.full((128, 138), 0.5)
        big[52:76, 52:76] = rng.random((24, 24))
        add(f"patch on flat {k}", big[:, 3:131], big[:, 0:128])
    few = np.zeros((128, 128), bool)
    few[[10, 50, 90], [10, 60, 30]] = True
    add("too few dots", few, rng.random((128, 128)) < 0.05)
    out.extend(_motorcycle_cases())
    left, right = random_dot_stereo_pair((128, 128), 3.0, seed=13)
    for estimator in ("moire", "subpixel-peak", "paper"):
        add(f"dots 128 estimator {estimator}", left, right, estimator=estimator)
    return out


def _motorcycle_cases():
    from _scenes import motorcycle
    from bench_real_tiles import TILE, tiles

    _, left_rgb, right_rgb, gt = motorcycle()
    left, right = rgb2gray(left_rgb), rgb2gray(right_rgb)
    out = []
    for r, c, _, s in tiles(gt, np.random.default_rng(0), 2):
        a, b = left[r:r + TILE, c:c + TILE], right[r:r + TILE, c - s:c - s + TILE]
        out.append((f"motorcycle tile {r},{c}", lambda a=a, b=b: nm.measure_disparity(a, b)))
    labels = np.zeros(left.shape, int)
    labels[40:140, 40:140] = 1
    labels[200:300, 300:420] = 2
    out.append(("motorcycle regions", lambda: nm.measure_disparity(left, right, labels=labels)))
    return out


def records():
    """name → list of record dicts (one per region) of every case."""
    out = {}
    for name, call in cases():
        result = call()
        entries = [(None, result), *(result.regions or {}).items()]
        out[name] = [{**r._record(region, None), "second": float(r.second)}
                     for region, r in entries]
    return out


def _same(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str) or isinstance(a, bool):
        return a == b
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= 1e-9 * max(1.0, abs(b))


def record() -> int:
    """Write the reference file; the number of cases."""
    rows = records()
    REFERENCE.write_text(json.dumps(rows, indent=1) + "\n")
    return len(rows)


def check():
    """``(cases checked, [differences])`` against the reference file."""
    want = json.loads(REFERENCE.read_text())
    got = records()
    bad = []
    for name, rows in want.items():
        now = got.get(name)
        if now is None or len(now) != len(rows):
            count = 0 if now is None else len(now)
            bad.append(f"{name}: {len(rows)} records recorded, {count} now")
            continue
        for old, new in zip(rows, now, strict=True):
            for key in FIELDS:
                if not _same(new[key], old[key]):
                    bad.append(f"{name} [{old['region']}] {key}: {old[key]!r} -> {new[key]!r}")
    return len(want), bad
