"""Study (issue 9): why do 1–2 gray levels of sensor noise make measure_disparity refuse real
tiles, and what would fix it without a false positive more? Prints tables; writes no docs.

The tiles, cuts, same-view control and noise are those of ``bench_real_tiles.py`` with its
very draws (its ``tiles``, ``control_tiles``, seeds ``seed``, ``seed + 1``, ``seed + 3`` in
its order, so variant 0 reproduces its sensor-noise table exactly): 177 tiles of Motorcycle,
Tsukuba, Teddy and Books, ``measure_disparity(left, right, angle=5)``, independent Gaussian
noise of σ = 0, 1, 2, 4 gray levels (of 255) on each tile, real pairs and the control.
Parts: ``diagnose`` (why the refusals), ``variants`` (each a patch of the product's functions
for the duration of a run; src is untouched), ``timing`` and ``fp`` (bench_false_positives'
``measure_disparity`` cases, its builders and seed, 1000 trials, plus one case of this study:
two 48² tiles of one real scene ≥ 40 px apart with 0–4 gray levels of noise).

Diagnosis (real pairs; the numbers are the printed tables')
----------------------------------------------------------
* Reasons. No answer on 13 / 21 / 49 of the 177 tiles at σ = 1 / 2 / 4 (Motorcycle 8 / 13 /
  18 of 35). Two causes: the fine (σ = 1 px) dots' fit short of SIGNIFICANCE (8 / 15 / 33
  tiles), after which the coarse (σ = 2 px) second chance falls short of it too (4 / 13 /
  21), of MIN_EXCESS (1 / 0 / 8), meets a rival (3 / 1 / 3) or finds an answer the fine
  dots do not agree with (0 / 1 / 1); and a rival ≥ AMBIGUITY on the fine dots, after which
  the product tries nothing else (5 / 6 / 16 tiles, and the 2 refusals without noise).
  MIN_CONFIDENCE, the blend check (BLEND_TOLERANCE) and the edge of the search range
  refuse none.
* Numbers. The refused fine fits at σ = 2 pair a median 64 dots where 40.6 pair by chance
  (3.6 sd, confidence 0.32); the found ones 79 against 39.6 (7.1 sd, 0.61). At 5 % density
  and a 1.5 px partner radius chance pairs 35–40 % of the dots, so a fit must pair about
  two thirds of them to reach 5 sd: the rule has little margin per dot, and noise takes
  support away and adds dots. The rivals that refuse fine fits under noise are rivals of a
  weakened answer (median ratio 0.68–0.77): the coarser dots, with a fifteenth of the
  chance pairs, find the same answer without a rival (variant 16).
* Dots that correspond (a right dot within 1.5 px of where the truth puts the left one;
  chance: 5 px off), σ = 1 px blobs, median over tiles, σ = 0 → 1 / 2 / 4: Motorcycle 73 %
  (chance 33 %) → 67 / 64 / 56 %, Tsukuba 80 → 76 / 73 / 64 %, Teddy 81 → 77 / 72 / 59 %,
  Books 86 → 82 / 76 / 66 % (control: 89–92 % without noise). The coarser scales keep about
  the same share with far less chance (σ = 2 px on Motorcycle: 75 % (5 %) → 65 / 52 / 48 %)
  but hold a quarter of the dots (22–34 per tile). The dark blobs (maxima of +LoG, which
  the product does not use) correspond as well as the bright ones at every scale and level
  (Motorcycle σ = 1 px: 75 % → 67 / 58 / 56 %).
* Where noise moves the dots (left real tiles, σ = 1 px blobs): at σ = 1, 75 % of the clean
  dots survive (a noisy dot within 0.5 px) and 28 % of the noisy dots are new; at σ = 2,
  60 % and 45 %; at σ = 4, 43 % and 61 %. Survival follows the clean response in units of
  the noise's LoG standard deviation: 28 % below 2, 49 % at 2–3, 72 % at 4–6, 90 % above
  12 (σ = 1). The lost and the new dots sit on weak detail: a local (7 × 7) gray-level sd of
  3.0 gray levels around them against 9.2 around the survivors (σ = 1), so noise replaces
  the density target's weakest dots by noise dots in the same low-texture parts.
* The tiles' own noise (MAD of Immerkær's fine Laplacian): Motorcycle 0.60 gray levels,
  Tsukuba 1.13, Teddy 1.47, Books 1.79 before any is added (1.24 / 2.16 / 4.20 on Motorcycle
  with 1 / 2 / 4 added). The Middlebury tiles answer 97–100 % with more noise of their own
  than Motorcycle has at σ = 1: what fails is detail at the level of the noise, not noise.
* Flat tiles (the median of the tile's local 7 × 7 gray-level sd below 2 gray levels):
  12 of Motorcycle's 35 tiles, 2 of Books', none of Tsukuba's and Teddy's. Motorcycle's
  flat tiles lose 50 / 75 / 100 % at σ = 1 / 2 / 4 (its other tiles 9 / 17 / 26 %). On
  the 14 flat tiles at σ = 2 the blobs of σ = 1 / 1.41 / 2 / 2.83 / 4 px correspond 46 /
  34 / 28 / 36 / 37 % against chance 38 / 23 / 9 / 0 / 0 % (66–71 % without noise), with
  115 / 71 / 33 / 16 / 6 dots: about 6–9 dots beyond chance at any scale, short of
  MIN_EXCESS at the coarse scales and of SIGNIFICANCE at the fine ones. No rule on these
  dots can answer them. Phase correlation still answers them: median |err| 0.297 px without noise,
  0.292 / 0.379 / 0.585 px with (its other tiles: 0.219, then 0.209 / 0.228 / 0.259).

Variants (no answer on the real tiles pooled at σ = 0 / 1 / 2 / 4, Motorcycle at σ = 1 / 2,
pooled median |err| at σ = 0 / 2, control's no answer at σ = 2; the product first)
-------------------------------------------------------------------------------------------
Measured before variant 16 was adopted: "0 product" below is measure_disparity as it was at
commit 213097a (the σ = 1 px dots, the σ = 2 px dots after "no rings"), and the variants
were patches of it. Since the adoption "0 product" (and "16", its alias) is variant 16;
the patches 3, 6–8 and 11–15, made of that version's ladder and dark-dot helpers, duplicate
parts of the product now and were removed (run them from 213097a); the others patch the
new product.

====================================  =========================  ===========  =============  =====
variant                               pooled no answer            Motorcycle   median |err|   ctrl
====================================  =========================  ===========  =============  =====
0 product                             1.1 / 7.3 / 11.9 / 27.7 %  22.9 / 37.1  0.100 / 0.140  10.7
1a threshold 2 sd (MAD) of noise      0.6 / 6.2 / 11.3 / 26.6 %  17.1 / 34.3  0.102 / 0.137  10.7
1b threshold 3 sd                     1.1 / 7.9 / 13.6 / 36.2 %  25.7 / 40.0  0.103 / 0.146  13.6
1c threshold 4 sd                     1.1 / 7.3 / 21.5 / 42.4 %  25.7 / 48.6  0.104 / 0.164  20.9
1d threshold 3 sd (Immerkær)          1.1 / 6.2 / 14.7 / 35.6 %  22.9 / 42.9  0.102 / 0.154  14.7
2a pre-smoothing 0.5 px / gray level  1.1 / 7.3 / 13.6 / 52.5 %  25.7 / 42.9  0.103 / 0.143   9.0
2b pre-smoothing 1 px / gray level    8.5 / 14.1 / 70.6 / 100 %  20.0 / 74.3  0.121 / inf    70.1
3 ladder of scales                    1.1 / 5.6 / 10.2 / 24.3 %  17.1 / 31.4  0.100 / 0.136   9.0
4 SIGNIFICANCE 4                      1.1 / 6.2 / 11.9 / 28.8 %  20.0 / 40.0  0.100 / 0.140  13.0
5a sharp second chance (0.75 px)      1.1 / 5.6 / 10.7 / 22.6 %  17.1 / 37.1  0.100 / 0.140   9.6
6 ladder + 5a                         1.1 / 4.5 / 9.0 / 19.2 %   11.4 / 31.4  0.100 / 0.136   7.3
8 ladder + 5a + 1a                    0.6 / 4.0 / 8.5 / 18.1 %    5.7 / 28.6  0.102 / 0.133   8.5
9 bright + dark dots, always          1.1 / 2.3 / 6.8 / 18.6 %    2.9 / 25.7  0.111 / 0.126   6.2
12 dark dots as a second chance       1.1 / 3.4 / 7.9 / 19.2 %    5.7 / 28.6  0.100 / 0.134   6.2
13 ladder, dark dots on every rung    1.1 / 2.8 / 7.3 / 15.8 %    2.9 / 25.7  0.100 / 0.130   5.1
15 ladder, then dark dots (σ = 1, 2)  1.1 / 3.4 / 7.3 / 18.1 %    5.7 / 25.7  0.100 / 0.130   5.6
16 as 15, also after a fine rival     0.0 / 0.6 / 4.5 / 9.6 %     2.9 / 20.0  0.100 / 0.127   4.0
====================================  =========================  ===========  =============  =====

(the printed tables have every scene, σ and the control; 5b, 7, 10, 11 and 14 are other
combinations of the same pieces and add nothing beyond them). No variant makes a gross
(> 1 px) answer on the real tiles or the control, except 1b and 1c (one each at σ = 4).

* Dots chosen by a response threshold relative to the tile's noise (MAD of Immerkær's fine
  Laplacian, times the LoG's noise gain) before the density target: 2 sd helps a little,
  3–4 sd refuses more. The strong dots that remain clump on a tile's edges, where the
  chance level (scaled to the partners' local density) stays high, so fewer dots lose
  more support than chance (seen on a few of Motorcycle's tiles, not tabulated here).
* Pre-smoothing matched to the estimated noise (a Gaussian of `factor` px per estimated
  gray level) is worse at every strength: a Gaussian of s before a LoG of σ is a LoG of
  √(σ² + s²), so it moves every scale of BLOB_SCALES coarser and loses the finest detail,
  and since the Middlebury tiles carry 1–2 gray levels of their own it smooths them
  without added noise too (2b: Teddy 22.9 % no answer at σ = 0). A per-tile choice of
  scale from the noise estimate is the same thing; the ladder (3) lets the dots decide.
* The decision is not too strict: at SIGNIFICANCE 4 hardly a tile more is answered (the
  refused fits are at a median 3.6 sd, and some it accepts then meet a rival with no
  second chance after it), and any lower level trades the look-elsewhere margin that the
  false-positive table rests on. A sharper partner radius (0.75 px) for a second decision
  helps a little (5a), as does searching every scale of BLOB_SCALES in turn rather than only
  σ = 2 px (3, "ladder", the coarse second chance's rule: the fine dots must agree at 2 sd).
* What helps most is more independent evidence, not another threshold: the dark blobs,
  paired only among themselves (9, 12, 13, 15, 16). Measuring always on bright + dark dots
  (9) halves the control's error (0.011 → 0.007 px pooled) but makes the real tiles worse
  without noise (0.100 → 0.111 px; Tsukuba 0.108 → 0.128), so the dark dots serve best as a
  second chance whose number is refitted on the bright dots (12–16: every answer the product
  gives stays bit for bit). Dark dots on every rung of the ladder (13) found one of the 1000
  unrelated real-scene tile pairs (a look at it: 5.6 sd, confidence 0.24, on the
  σ = 1.41 px rung): too many tries; 15 and 16 try them once (σ = 1 px, with the
  product's σ = 2 px retry).
* The fine dots' rival is the largest cause left after the dark dots (16 tiles at σ = 4):
  16 runs the same second chances after it as after "no rings" (each retry keeps its own
  rival check, blend check and the fine dots' agreement). No answer falls from 1.1 to 0.0 %
  without noise and from 7.3 / 11.9 / 27.7 % to 0.6 / 4.5 / 9.6 % at σ = 1 / 2 / 4 (σ = 2
  by scene: Motorcycle 37.1 → 20.0 %, Tsukuba 10.0 → 2.5 %, Teddy 4.2 → 0 %, Books 3.7 →
  0 %; control 10.7 → 4.0 %), with no gross answer, and the pooled median |err| at σ = 2
  from 0.140 to 0.127 px (skimage PC 0.131, bench_real_tiles). Motorcycle's 7 tiles it
  still refuses at σ = 2 are all flat tiles (median local sd 0.91–1.01 gray levels).

False positives (1000 trials per case, ``--part fp``): the product, 15 and 16 are found on
exactly the same unrelated pairs: brick texture from different places 0.3 % (the product's
3), every other case 0 of 1000, including the study's unrelated real-scene tiles with
noise; 13 found 1 of those (0.1 %). On pairs with a true answer, 15 and 16 find the
textured patch on a flat background in 100 % of trials (product 92.1 %) and every
photograph crop and photograph against itself, with 0 wrong (> 1 px) answers.
After the adoption the product gives the same table (brick 0.3 %, every other unrelated
case 0 of 1000, the textured patch 100 %, 0 wrong).

Time, before the adoption (the variants in turn on each tile, best of 3 calls): the product
took 2.54 / 2.66 / 2.54 ms per tile on average at σ = 0 / 1 / 2; variant 16 1.00 / 1.15 /
1.25 times that (15: 1.00 / 1.12 / 1.19), all of it on the tiles the product refused (1.5
ms there, refusals are quick), which cost 2.7 / 4.5 / 4.6 times as much (about 7 ms: up to
five more searches and a measurement on twice the dots); the tiles it answered took the
same time. After it (``--part timing``: the product by the stage that answered, best of 3
calls per tile, σ = 0 / 1 / 2; a faster machine state than the run before): answers of the
σ = 1 px dots 1.88 / 1.93 / 1.96 ms (170 / 155 / 139 tiles), of the σ = 2 px dots after "no
rings" 2.06 / 2.10 / 2.16 ms (5 / 9 / 17), of the later second chances 2.50 / 3.45 / 3.86 ms
(2 / 12 / 13), refusals – / 4.43 / 3.62 ms (0 / 1 / 8). Timed while other work shared the 2
cores.

Adopted (measure_disparity's second chances): variant 16, in src as (a) the coarse second chance of
``measure_disparity`` run after a fine-dot rival as well as after "no rings", on each scale
of BLOB_SCALES in turn (σ = 1.19 … 2 px; today only σ = 2 px) with today's rule (the fine
dots agree at FINE_AGREEMENT), and (b) where that finds nothing, one more measurement on the
bright and the dark blobs of σ = 1 px (its own σ = 2 px retry included), the two kinds paired
only within their kind, its number refitted on the bright dots of BLOB_SCALES as
``across_scales`` does (``across_scales(..., own=False)``). The study paired the kinds
apart by moving the dark dots of both views DARK_APART image sizes along the columns (exact
under any rotation about c: A(p + V) − A(r + V) = A(p − r), so every search, fit, chance
level and check runs unchanged, except the partners' density, counted on whole-pixel
cells that the moved partners fall into otherwise: about 1 % on the chance level); src does
the same in one place, ``rings.kinds_apart``,
after a ``labels`` region's dots are chosen and with the least safe V along the dots' longer
axis, so no compiled loop changes. Two differences from the patch: after a fine-dot rival
the σ = 2 px dots are tried first, as after "no rings" (``SECOND_SCALES``), and the bright
dots' refit starts from the bright-and-dark answer itself rather than from its average over
the bright-and-dark scales; on every 2nd tile the answers differ on 25 of 712 pairs, by
0.005–0.4 px, no answer 24 against 25, pooled median |err| at σ = 4 0.161 against 0.175
px. It changes no answer the product gave before and no false-positive rate measured.
What it does not fix: Motorcycle at σ = 2 keeps 20 % no answer (7 tiles): its flat tiles,
whose detail is at the noise level, where the dots of every scale (σ = 1 to 4 px) leave 6–9
dots beyond chance. Dots cannot answer these; a measure that integrates every gray level (as
phase correlation does) would have to, or the tile be larger.

Run: ``python benchmarks/study_sensor_noise.py`` (all parts, about 25 min on 2 cores;
``--part diagnose variants timing fp``, ``--variants NAME ...``, ``--only SCENE ...``,
``--every N``, ``--trials N``).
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
from napari_moire import disparity, dots, geometry, rings  # noqa: E402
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
    """The two measurements measure_disparity makes before its average over scales, on the
    σ = 1 px blobs and on the σ = 2 px ones (which it makes where the former say "no
    rings"), and whether the fine dots agree with the coarse answer."""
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
            rec["texture"] = float(np.median(local_texture(pairs["real", 0][0])))
            rec["pc"] = abs(bench.phase_skimage(a, b) - res)
            records.append(rec)
    print_refusals(records)
    print_evidence(records)
    print_correspondence(records)
    print_texture(records)
    print_flat_scales(tiles)
    print_noise(tiles)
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


#: A tile is "flat" where the median of its local (7 × 7) standard deviation of gray levels
#: is below this (gray levels of 255): most of it holds no detail above a little noise.
FLAT = 2.0


def print_texture(records):
    print(f"\n## No answer on flat tiles (median local 7 x 7 gray-level sd < {FLAT:g} of 255) "
          "and the others, real pairs; skimage PC's median |err| on each")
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


#: Scales (px) of the blobs looked at on the flat tiles: BLOB_SCALES' ends and beyond.
FLAT_SCALES = (1.0, 1.41, 2.0, 2.83, 4.0)


def print_flat_scales(tiles):
    """On the flat real tiles: dots per view, share of left dots corresponding and chance,
    median over the tiles, for blobs of FLAT_SCALES, without added noise and with σ = 2."""
    flat = [p for _, p in tiles if np.median(local_texture(p["real", 0][0])) < FLAT]
    print(f"\n## The {len(flat)} flat real tiles: dots, corresponding share, chance (medians)")
    for level in (0, 2):
        cells = []
        for s in FLAT_SCALES:
            rows = []
            for p in flat:
                a, b, res = p["real", level]
                pl, pr = dots.dot_positions(a, sigma=s), dots.dot_positions(b, sigma=s)
                rows.append((len(pl), *correspondence(pl, pr, res)))
            n, hit, off = np.median(rows, axis=0)
            cells.append(f"σ = {s:g} px: {n:.0f}, {100 * hit:.0f} %, {100 * off:.0f} %")
        print(f"added noise {level}: " + "; ".join(cells))


def print_noise(tiles):
    """The tiles' own noise: the median over the real left tiles of :func:`noise_mad` (gray
    levels of 255), without the added noise and with it."""
    print("\n## Noise of the real left tiles (MAD of Immerkær's fine Laplacian, gray levels;"
          " median over the tiles)")
    for scene in dict.fromkeys(name for name, _ in tiles):
        views = [p for n, p in tiles if n == scene]
        noise = [255 * np.median([noise_mad(p["real", level][0]) for p in views])
                 for level in LEVELS]
        print(f"{scene}: " + ", ".join(f"added σ = {level}: {n:.2f}"
                                       for level, n in zip(LEVELS, noise, strict=True)))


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
        matrix = geometry.rotation_matrix(angle) - np.eye(2)
        fit = rings.fit_known_apart(left_points, right_points, angle, center, sharp.center,
                                    matrix)
        vector = geometry.disparity_from_fixed_point(fit.center, angle, center)
        if not fit.inliers or np.hypot(*(vector - sharp.vector)) > disparity.SCALE_AGREEMENT:
            vector = sharp.vector
        return replace(sharp, disparity=float(vector[1]), vector=vector,
                       center=geometry.fixed_point_from_disparity(vector, angle, center),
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


#: How a product answer came, by its reason: the σ = 1 px dots, the σ = 2 px dots after
#: "no rings" (the two steps before variant 16's adoption), or a later second chance.
STAGES = ("σ = 1 px dots", "σ = 2 px after no rings", "later second chances", "refused")


def stage(result):
    """Which of STAGES gave `result`."""
    if not result.found:
        return STAGES[3]
    if "bright and dark dots" in result.reason or "coarse dots (σ = 1." in result.reason \
            or "(σ = 2 px; the fine ones: ambiguous" in result.reason:
        return STAGES[2]
    return STAGES[1] if "coarse dots (σ = 2 px" in result.reason else STAGES[0]


def timing(tiles, repeats=3):
    """The product's time per real tile (the best of `repeats` calls) at σ = 0, 1, 2, by
    the stage that answered (STAGES)."""
    print("\n## Time per real tile (best of 3 calls), by the stage that answered")
    print("| σ | " + " | ".join(f"{s}: tiles, mean (ms), median (ms)" for s in STAGES) + " |")
    print("|---|" + "---|" * len(STAGES))
    for level in (0, 1, 2):
        times = {s: [] for s in STAGES}
        for _, pairs in tiles:
            a, b, _ = pairs["real", level]
            best = np.inf
            for _ in range(repeats):
                t0 = time.perf_counter()
                result = nm.measure_disparity(a, b, angle=ANGLE)
                best = min(best, time.perf_counter() - t0)
            times[stage(result)].append(1000 * best)
        print(f"| {level} | " + " | ".join(
            f"{len(t)}, {np.mean(t):.2f}, {np.median(t):.2f}" if t else "0, –, –"
            for t in times.values()) + " |")
        sys.stdout.flush()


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
    "4 SIGNIFICANCE 4": [(rings, "SIGNIFICANCE", 4.0)],
    "5a sharp second chance 0.75 px": [(disparity, "measure_points", sharp_second_chance(0.75))],
    "5b sharp second chance 1.0 px": [(disparity, "measure_points", sharp_second_chance(1.0))],
    "9 bright + dark dots": [(dots, "_blob_positions", typed_blobs())],
    "10 bright + dark dots, threshold 2 sd": [
        (dots, "_blob_positions", typed_blobs(thresholded_blobs(2.0)))],
    # Adopted (measure_disparity's second chances): the product since then.
    "16 as 15, also after a rival on the fine dots": [],
}

def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", nargs="+", default=["diagnose", "variants", "timing", "fp"],
                        choices=["diagnose", "variants", "timing", "fp"])
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--variants", nargs="+", default=None)
    parser.add_argument("--trials", type=int, default=1000)
    parser.add_argument("--only", nargs="+", default=None, help="scenes")
    args = parser.parse_args()
    tiles = []
    if {"diagnose", "variants", "timing"} & set(args.part):
        t0 = time.perf_counter()
        tiles = [t for t in collect(every=args.every) if not args.only or t[0] in args.only]
        print(f"{len(tiles)} tiles ({time.perf_counter() - t0:.0f} s)")
    if "diagnose" in args.part:
        diagnose(tiles)
    if "variants" in args.part:
        print_variants(tiles, args.variants or list(VARIANTS))
    if "timing" in args.part:
        timing(tiles)
    if "fp" in args.part:
        false_positives(args.variants or ["0 product"], args.trials)
    return 0


if __name__ == "__main__":
    sys.exit(main())
