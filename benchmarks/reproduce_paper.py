"""Reproduce the paper's experiments rung by rung and write docs/reproduction.md.

S. Hadi, "Circular Moiré Patterns in 3D Computer Vision Applications", KOMMIT 2002.
Every experiment runs each centre estimator of the ladder (``paper`` →
``subpixel-peak`` → ``moire`` → ``pairs``, see ``find_ring_centers``) on the same
trials, beside the peers. The per-trial numbers go to
``benchmarks/reproduction_results.json`` and the page is rendered from that file
alone, so tests/test_reproduction.py can check both against the code.

    python benchmarks/reproduce_paper.py            # 40 seeds, as the paper's tables
    python benchmarks/reproduce_paper.py --quick    # 4 seeds, to check the script
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import napari_moire as nm  # noqa: E402
from _report import ROOT, machine, table  # noqa: E402
from bench_disparity import cv2_disparity, pcc_disparity  # noqa: E402
from napari_moire.geometry import fixed_point_from_disparity, image_center  # noqa: E402
from napari_moire.hough import (  # noqa: E402
    PEAK_ESTIMATORS,
    dominant_lines,
    normal_votes,
    window_hough_lines,
)
from napari_moire.similarity import SIGMA_PER_PAPER_LEVEL  # noqa: E402
from napari_moire.synthetic import random_dot_stereo_pair  # noqa: E402

ANGLE = 5.0
SHAPE = (128, 128)
SPLIT = 64
LADDER = ("paper", "subpixel-peak", "moire", "pairs")
PAPER = {"t1": (0.27, 0.85), "t2": (0.13, 1.78), "noise_level": 14}
PAPER_THRESHOLD = 25.0
RESULTS = ROOT / "benchmarks" / "reproduction_results.json"
DOC = ROOT / "docs" / "reproduction.md"
IMAGES = ROOT / "docs" / "images"
CENTER = image_center(SHAPE)


def _measure(left, right, estimator, **kw):
    """measure_disparity with one rung; the peak rungs report their peak whatever its
    height (threshold 0), the paper's 25-line decision is counted apart."""
    if estimator in PEAK_ESTIMATORS:
        kw = {"threshold": 0.0, **kw}
    return nm.measure_disparity(left, right, angle=ANGLE, estimator=estimator, **kw)


def _centre_errors(result, truth) -> dict:
    return {"found": bool(result.found), "score": float(result.score),
            "cx": float(abs(result.center[1] - truth[1])),
            "cy": float(abs(result.center[0] - truth[0]))}


def table1_trial(d: int, seed: int) -> dict:
    """Paper Table 1, one scene: every rung and both peers on the same pair."""
    left, right = random_dot_stereo_pair(SHAPE, d, seed=seed)
    truth = fixed_point_from_disparity((0.0, d), ANGLE, CENTER)
    out = {"d": d, "seed": seed}
    for e in LADDER:
        r = _measure(left, right, e)
        out[e] = {**_centre_errors(r, truth), "err": float(abs(r.disparity - d))}
    out["skimage"] = {"err": abs(pcc_disparity(left, right) - d)}
    out["cv2"] = {"err": abs(cv2_disparity(left, right) - d)}
    return out


def table2_trial(d: int, seed: int) -> dict:
    """Paper Table 2, one scene: two regions, each measured on its own (labels)."""
    left, right = random_dot_stereo_pair(SHAPE, d, seed=seed, split_row=SPLIT)
    labels = np.full(SHAPE, 2, dtype=np.int32)
    labels[:SPLIT] = 1
    truths = {1: (d, fixed_point_from_disparity((0.0, d), ANGLE, CENTER)), 2: (0, CENTER)}
    out = {"d": d, "seed": seed}
    for e in LADDER:
        regions = _measure(left, right, e, labels=labels).regions
        out[e] = [{**_centre_errors(regions[k], t), "err": float(abs(regions[k].disparity - dd))}
                  for k, (dd, t) in truths.items()]
    return out


def real_valued_pair(d: float, seed: int, density: float = 0.05):
    """Dots at continuous random positions (numpy's default generator), rendered to the
    nearest pixel in the left image and again after a shift of `d` in the right one:
    ``right(p) = left(p + (0, d))`` before rounding."""
    rng = np.random.default_rng(seed)
    pad = int(np.ceil(abs(d))) + 1
    n = int(round(density * SHAPE[0] * (SHAPE[1] + 2 * pad)))
    rows = rng.uniform(-0.5, SHAPE[0] - 0.5, n)
    cols = rng.uniform(-0.5 - pad, SHAPE[1] - 0.5 + pad, n)

    def render(r, c):
        r, c = np.rint(r).astype(np.int64), np.rint(c).astype(np.int64)
        inside = (r >= 0) & (r < SHAPE[0]) & (c >= 0) & (c < SHAPE[1])
        image = np.zeros(SHAPE, dtype=bool)
        image[r[inside], c[inside]] = True
        return image

    return render(rows, cols), render(rows, cols - d)


#: Sub-pixel shifts in 0.25-px steps, integers left out (a rounded answer errs by
#: 0.25 or 0.5 px on every one of them).
SUBPIXEL_SHIFTS = tuple(float(d) for d in np.arange(0.25, 5.0, 0.25) if d % 1)


def subpixel_trial(d: float, seed: int) -> dict:
    """Every rung and both peers on a pair rendered from real-valued positions."""
    left, right = real_valued_pair(d, seed)
    out = {"d": d, "seed": seed}
    for e in LADDER:
        r = _measure(left, right, e)
        out[e] = float(r.disparity - d)
    out["skimage"] = pcc_disparity(left, right) - d
    out["cv2"] = cv2_disparity(left, right) - d
    return out


def independent_moire(d: int, seed: int) -> np.ndarray:
    """A two-region Moiré image made without the project's code: numpy's default
    generator for the dots, slicing for the shift, cv2.warpAffine for the rotation."""
    pad = d + 1
    scene = np.random.default_rng(seed).random((SHAPE[0], SHAPE[1] + 2 * pad)) < 0.05
    left = scene[:, pad : pad + SHAPE[1]]
    right = left.copy()
    right[:SPLIT] = scene[:SPLIT, pad + d : pad + d + SHAPE[1]]  # right[:, x] = left[:, x + d]
    m = cv2.getRotationMatrix2D((float(CENTER[1]), float(CENTER[0])), ANGLE, 1.0)
    rotated = cv2.warpAffine(right.astype(np.uint8), m, SHAPE[::-1], flags=cv2.INTER_NEAREST)
    return left | (rotated > 0)


def project_moire(d: int, seed: int) -> np.ndarray:
    left, right = random_dot_stereo_pair(SHAPE, d, seed=seed, split_row=SPLIT)
    return nm.superimpose(left, right, ANGLE, CENTER)


def fig5_trial(d: int, seed: int, source: str) -> dict:
    """Paper Fig. 5: both regions in one image, two centres asked for."""
    moire = (project_moire if source == "project" else independent_moire)(d, seed)
    truths = [fixed_point_from_disparity((0.0, d), ANGLE, CENTER), CENTER]
    out = {"d": d, "seed": seed, "source": source}
    for e in ("paper", "moire"):
        kw = {"threshold": 0.0} if e == "paper" else {"threshold": 5.0}
        rings = nm.find_ring_centers(moire, max_centers=2, angle=ANGLE, estimator=e, **kw)
        miss = [float(min((np.hypot(*(q - t)) for q in rings.centers), default=np.inf))
                for t in truths]
        out[e] = {"n": len(rings), "top_miss": miss[0], "bottom_miss": miss[1]}
    return out


def _tangent_error(lines, q) -> np.ndarray:
    """Angle (degrees) between each local line and the ring tangent at its window."""
    radius = lines.positions - q
    tangent = np.stack([-radius[:, 1], radius[:, 0]], axis=1)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    cos = np.abs(np.sum(tangent * lines.directions, axis=1))
    return np.rad2deg(np.arccos(np.clip(cos, 0.0, 1.0)))


def evidence_trial(d: int, seed: int) -> dict:
    """Why the faithful paper rung misses: its local lines, and a random-direction null."""
    left, right = random_dot_stereo_pair(SHAPE, d, seed=seed)
    moire = nm.superimpose(left, right, ANGLE, CENTER)
    truth = fixed_point_from_disparity((0.0, d), ANGLE, CENTER)
    lines = dominant_lines(window_hough_lines(np.argwhere(moire), SHAPE), SHAPE)
    acc = normal_votes(lines, SHAPE, 0)
    theta = np.random.default_rng(seed).uniform(0.0, np.pi, len(lines))
    null = type(lines)(lines.positions, lines.displacements,
                       np.stack([np.cos(theta), np.sin(theta)], axis=1), lines.counts)
    cell = np.clip(np.rint(truth + 0.5).astype(int), 0, np.array(SHAPE) - 1)
    return {"d": d, "seed": seed,
            "tangent_share": float(np.mean(_tangent_error(lines, truth) <= ANGLE)),
            "peak": float(acc.max()), "at_truth": float(acc[tuple(cell)]),
            "null_peak": float(normal_votes(null, SHAPE, 0).max()),
            "dots_on_line": float(np.mean(lines.counts))}


def _camera(size: int = 256) -> np.ndarray:
    from skimage.data import camera
    from skimage.transform import resize

    return resize(camera().astype(np.float64), (size, size), anti_aliasing=True)  # 0-255


def real_pairs(noise_sigma: float = 10.0) -> list:
    """Paper §2.2 / Table 3: an image and its 2-px-shifted copy, with noise, a real pair."""
    from skimage.data import stereo_motorcycle

    scene = _camera()
    left, right = scene[64:192, 64:192], scene[64:192, 66:194]
    noisy = right + np.random.default_rng(0).normal(0.0, noise_sigma, right.shape)
    pairs = [("camera, copy shifted by 2 px", left, right, 2.0),
             (f"camera, shifted copy plus Gaussian noise σ = {noise_sigma:g}", left, noisy, 2.0)]
    left_m, right_m, truth = stereo_motorcycle()
    r0, c0, size = 150, 300, 128  # a mostly fronto-parallel patch (the bike's body)
    patch = truth[r0 : r0 + size, c0 : c0 + size]
    true_d = float(np.median(patch[np.isfinite(patch)]))
    pre = int(round(true_d)) - 2  # the paper set its cameras up for about 2 px
    pairs.append(("Middlebury Motorcycle patch, right pre-shifted to d ≈ 2 px",
                  left_m.mean(axis=2)[r0 : r0 + size, c0 : c0 + size],
                  right_m.mean(axis=2)[r0 : r0 + size, c0 - pre : c0 - pre + size],
                  true_d - pre))
    return pairs


def real_trials() -> list:
    rows = []
    for name, left, right, true_d in real_pairs():
        row = {"pair": name, "true_d": true_d}
        for e in LADDER:
            r = _measure(left, right, e, average=3)
            row[e] = {"d": float(r.disparity), "score": float(r.score), "reason": r.reason}
        row["skimage"] = pcc_disparity(left, right)
        row["cv2"] = cv2_disparity(left, right)
        rows.append(row)
    return rows


def paper_rule_score(probe, image, angle: float = 3.0) -> float:
    """The paper's matching score with the faithful local stage: the probe's dots
    (3×3 Laplacian, 5 %) rotated by `angle` about the centre over the image's, and the
    ``"paper"`` accumulator's maximum within half the smoothing box of the centre."""
    a, b = nm.to_dots(probe, density=0.05), nm.to_dots(image, density=0.05)
    moire = nm.superimpose(b, a, angle)
    rings = nm.find_ring_centers(moire, estimator="paper", threshold=0.0)
    acc = rings.accumulator
    grid = [rings.accumulator_origin[k] + np.arange(n) for k, n in enumerate(acc.shape)]
    c = image_center(moire.shape)
    near = np.hypot(grid[0][:, None] - c[0], grid[1][None, :] - c[1]) <= 10.0
    return float(acc[near].max())


def face_trials(seeds: int) -> dict:
    """Paper Fig. 9 (image 4 against images 1-4) and Figs. 10-11 (image 4 noisier).

    The faces are photo 1 of ORL subjects s1-s4 from ``../shared/datasets/orl_faces``.
    """
    import imageio.v3 as iio

    from napari_moire.similarity import add_noise

    folder = ROOT.parent / "shared" / "datasets" / "orl_faces"
    if not (folder / "s1" / "1.pgm").is_file():
        raise SystemExit(f"the ORL faces are not at {folder} (folders s1..s40 of 10 PGM "
                         "photos); the face experiments need them")
    gallery = [iio.imread(folder / f"s{subject}" / "1.pgm") for subject in (1, 2, 3, 4)]
    probe = 3
    out = {"fig9": {}, "noise": {}}
    for method in ("paper", "pairs"):
        out["fig9"][method] = [float(nm.match(gallery[probe], g, method=method).score)
                               for g in gallery]
    out["fig9"]["paper-rung"] = [paper_rule_score(gallery[probe], g) for g in gallery]
    out["fig9"]["ncc"] = [float(nm.normalized_correlation(gallery[probe], g)) for g in gallery]
    levels = np.arange(0, 21)
    for method in ("paper", "pairs"):
        res = nm.noise_experiment(gallery, probe=probe, sigmas=levels * SIGMA_PER_PAPER_LEVEL,
                                  seeds=tuple(range(seeds)), method=method)
        out["noise"][method] = {"true": res.true_scores.tolist(),
                                "other": res.best_other_scores.tolist()}
    for name, score in (("paper-rung", paper_rule_score), ("ncc", nm.normalized_correlation)):
        true, other = [], []
        for level in levels:
            t_row, o_row = [], []
            for seed in range(seeds):
                noisy = add_noise(gallery[probe], level * SIGMA_PER_PAPER_LEVEL, seed)
                scores = [float(score(noisy, g)) for g in gallery]
                t_row.append(scores[probe])
                o_row.append(max(v for k, v in enumerate(scores) if k != probe))
            true.append(t_row)
            other.append(o_row)
        out["noise"][name] = {"true": true, "other": other}
    return out


def run(seeds: int) -> dict:
    shifts = range(1, 6)
    return {
        "machine": machine(),
        "seeds": seeds,
        "table1": [table1_trial(d, s) for d in shifts for s in range(1, seeds + 1)],
        "table2": [table2_trial(d, s) for d in (1, 3, 5) for s in range(1, seeds + 1)],
        "fig5": [fig5_trial(d, s, src) for src in ("project", "independent") for d in shifts
                 for s in range(1, seeds + 1)],
        "evidence": [evidence_trial(d, s) for d in shifts for s in range(1, seeds + 1)],
        "subpixel": [subpixel_trial(d, s) for d in SUBPIXEL_SHIFTS
                     for s in range(max(2, seeds // 8))],
        "real": real_trials(),
        "faces": face_trials(max(2, seeds // 4)),
    }


# --- rendering: the page from the stored results only -------------------------------------

def _f(v, digits=3) -> str:
    return "–" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def _rung_rows(trials, pick, n_label):
    rows = []
    for e in LADDER:
        items = [x for t in trials for x in pick(t, e)]
        declared = sum(x["score"] >= PAPER_THRESHOLD for x in items) if e in PEAK_ESTIMATORS \
            else sum(x["found"] for x in items)
        ok = [x for x in items if x["found"]]
        rows.append([f"`{e}`", f"{declared}/{len(items)}",
                     _f(np.mean([x["cx"] for x in ok])), _f(np.mean([x["cy"] for x in ok])),
                     _f(np.median([x["cy"] for x in ok])),
                     _f(np.mean([x["err"] for x in ok]), 4),
                     _f(np.median([x["err"] for x in ok]), 4)])
    return table(["rung", n_label, "mean centre error x (px)", "mean y", "median y",
                  "mean abs(d error) (px)", "median"], rows)


def render_table1(res) -> str:
    t = res["table1"]
    body = _rung_rows(t, lambda tr, e: [tr[e]],
                      "declared (peak ≥ 25 lines; fit significant)")
    per_shift = []
    for d in range(1, 6):
        sel = [x for x in t if x["d"] == d]
        per_shift.append([d, *(f"{_f(np.mean([x[e]['cx'] for x in sel]), 2)} / "
                               f"{_f(np.mean([x[e]['cy'] for x in sel]), 2)}"
                               for e in LADDER)])
    peers = table(["peer (same pairs)", "mean abs(d error) (px)", "median"],
                  [[name, _f(np.mean([x[k]["err"] for x in t]), 4),
                    _f(np.median([x[k]["err"] for x in t]), 4)]
                   for name, k in (("skimage `phase_cross_correlation` (upsample 100, "
                                    "normalised)", "skimage"),
                                   ("`cv2.phaseCorrelate`", "cv2"))])
    return "\n\n".join([body, "Mean centre error x / y (px) per shift:",
                        table(["shift d", *(f"`{e}`" for e in LADDER)], per_shift), peers])


def render_evidence(res) -> str:
    ev = res["evidence"]
    mean = {k: np.mean([x[k] for x in ev]) for k in ("tangent_share", "peak", "at_truth",
                                                        "null_peak", "dots_on_line")}
    sets = [[x["paper"] for x in res["table1"] if x["seed"] == s]
            for s in sorted({x["seed"] for x in res["table1"]})]
    lucky = sum(np.mean([x["cx"] for x in t]) <= PAPER["t1"][0]
                and np.mean([x["cy"] for x in t]) <= PAPER["t1"][1] for t in sets)
    return table(["measured on the Table 1 pairs (paper rung)", "value"], [
        ["windows whose dominant line is within 5° of the ring tangent",
         f"{mean['tangent_share']:.1%} (chance: {10 / 180:.1%})"],
        ["dots on a window's dominant line (mean)", _f(mean["dots_on_line"], 1)],
        ["accumulator maximum, lines (mean)", _f(mean["peak"], 1)],
        ["accumulator at the true centre, lines (mean)", _f(mean["at_truth"], 1)],
        ["accumulator maximum with the same lines pointing at random (mean)",
         _f(mean["null_peak"], 1)],
        ["pairs whose peak reaches the paper's 25 lines",
         f"{sum(x['peak'] >= PAPER_THRESHOLD for x in ev)}/{len(ev)}"],
        ["seeds whose five scenes (one per shift, as in the paper's table) average within "
         "the paper's 0.27 / 0.85 px", f"{lucky}/{len(sets)}"],
    ])


def render_table2(res) -> str:
    return _rung_rows(res["table2"], lambda tr, e: tr[e],
                      "regions declared (peak ≥ 25; fit significant)")


def render_fig5(res) -> str:
    rows = []
    for src in ("project", "independent"):
        for e in ("paper", "moire"):
            row = [src, f"`{e}`"]
            for d in range(1, 6):
                sel = [x for x in res["fig5"] if x["source"] == src and x["d"] == d]
                both = sum(max(x[e]["top_miss"], x[e]["bottom_miss"]) < 3 for x in sel)
                row.append(f"{both}/{len(sel)}")
            sel = [x for x in res["fig5"] if x["source"] == src and x["d"] >= 2]
            both = sum(max(x[e]["top_miss"], x[e]["bottom_miss"]) < 3 for x in sel)
            row.append(f"**{both / len(sel):.0%}**")
            rows.append(row)
    return table(["pairs made by", "rung", *(f"top shift {d}" for d in range(1, 6)),
                  "shifts 2–5"], rows)


def render_subpixel(res) -> str:
    t = res["subpixel"]
    names = [(f"`{e}`", e) for e in LADDER] + [("skimage PCC", "skimage"),
                                                  ("cv2.phaseCorrelate", "cv2")]
    rounded = [abs(np.round(x["d"]) - x["d"]) for x in t]
    rows = [[name, _f(np.mean([abs(x[k]) for x in t]), 4), _f(np.median([abs(x[k]) for x in t]), 4),
             _f(np.max([abs(x[k]) for x in t]), 4), _f(np.mean([x[k] for x in t]), 4)]
            for name, k in names]
    rows.append(["`np.round(d)` (a rounded answer)", _f(np.mean(rounded), 4),
                 _f(np.median(rounded), 4), _f(np.max(rounded), 4), "–"])
    return table(["estimator", "mean abs(d error) (px)", "median", "max", "mean signed error"],
                 rows)


def render_real(res) -> str:
    rows = [[r["pair"], _f(r["true_d"], 2),
             *(_f(r[e]["d"]) if np.isfinite(r[e]["d"]) else "not found" for e in LADDER),
             _f(r["skimage"]), _f(r["cv2"])] for r in res["real"]]
    body = table(["pair (5 % dots, `measure_disparity`'s conversion, mean filter 3)", "true d",
                  *(f"`{e}` d" for e in LADDER), "skimage PCC", "cv2.phaseCorrelate"], rows)
    misses = [f"- {r['pair']}, `{e}`: {r[e]['reason']}" for r in res["real"] for e in LADDER
              if not np.isfinite(r[e]["d"])]
    return body + ("\n\nWhy not found:\n\n" + "\n".join(misses) if misses else "")


def _holds_up_to(true, other) -> int:
    """Highest noise level up to which the true pair outscores every other, all seeds."""
    level = -1
    for k, (t, o) in enumerate(zip(true, other, strict=True)):
        if not all(a > b for a, b in zip(t, o, strict=True)):
            break
        level = k
    return level


FACE_RULES = (
    ("the paper's rule, faithful local stage (`paper` rung accumulator at the centre, lines)",
     "paper-rung"),
    ("`match(method='paper')`: the paper's rule on `moire`-rung local lines (lines)", "paper"),
    ("`match()` (pairs score)", "pairs"),
    ("normalised correlation (peer)", "ncc"),
)


def render_faces(res) -> str:
    f = res["faces"]
    fig9 = table(["score of image 4 against", "image 1", "image 2", "image 3", "image 4"],
                 [[name, *(_f(v, 3) for v in f["fig9"][k])] for name, k in FACE_RULES])
    seeds = len(f["noise"]["paper"]["true"][0])
    rows = [["the paper (its faces, Paint Shop Pro noise)", str(PAPER["noise_level"]), "–"]]
    for name, k in FACE_RULES:
        n = f["noise"][k]
        rank1 = np.mean([[a > b for a, b in zip(t, o, strict=True)]
                         for t, o in zip(n["true"], n["other"], strict=True)], axis=1)
        rows.append([name, str(_holds_up_to(n["true"], n["other"])),
                     " ".join(f"{v:.0%}" for v in rank1)])
    noise = table(["rule", "matching holds up to level", "rank-1 rate at levels 0, 1, …, 20"],
                  rows)
    faithful = f["fig9"]["paper-rung"]
    gap = (f"With the faithful local stage the true pair scores {faithful[3]:.1f} lines "
           f"against {min(faithful[:3]):.1f}–{max(faithful[:3]):.1f} for the others, all below "
           "the paper's 25: the line Hough's local lines are mostly chance alignments (Table 1, "
           "above), so chance crossings at the centre are nearly as many as the ring's, and a "
           "little noise reverses the order. The paper's level 14 needs local lines that find "
           "the ring tangents. The `pairs` score counts only dot pairs that the rotation "
           "explains, against the chance level of the same dots.")
    return fig9, noise + "\n\n" + gap, seeds


LADDER_TABLE = table(["rung", "what it computes", "knows"], [
    ["`paper`", "in each 16×16 window the strongest line of a standard (ρ, θ) Hough transform "
     "of its dots at 5° (`skimage.transform.hough_line`, vectorised); its normal votes into "
     "an image-sized accumulator, smoothed 20×20; the centre is the maximum cell; rings are "
     "declared at ≥ 25 lines", "the Moiré image"],
    ["`subpixel-peak`", "the same accumulator, the centroid of its upper half around the peak",
     "the Moiré image"],
    ["`moire`", "local lines from dot-pair offsets (not the paper's), then the rotation field "
     "p ↦ p + M(p − q*) fitted on the dot pairs it explains, dots pairing among themselves; "
     "accepted when it pairs 5 σ more dots than chance", "the Moiré image (and θ)"],
    ["`pairs` (`measure_disparity`'s default)", "every left–right dot pair votes for the fixed "
     "point it implies (exact votes, no lines); the rotation field is then fitted on the "
     "pairs it explains, each left dot paired only with a rotated right dot: the mean "
     "displacement of the matched dots (gray views: averaged over the blob scales); "
     "refused when another disparity explains nearly as many",
     "which dot came from which image"],
])


def render(res: dict) -> str:
    t1 = res["table1"]
    paper_y = _f(np.mean([t["paper"]["cy"] for t in t1]), 2)
    paper_d = PAPER["t1"][1] * 2 * np.tan(np.deg2rad(ANGLE / 2))
    per_shift = len(res["subpixel"]) // len(SUBPIXEL_SHIFTS)
    shifts = ", ".join(f"{d:g}" for d in SUBPIXEL_SHIFTS)
    fig9, noise, face_seeds = render_faces(res)
    return f"""# Reproducing the paper

S. Hadi, *Circular Moiré Patterns in 3D Computer Vision Applications*, KOMMIT 2002,
side by side with napari-moire. Every number below comes from
`python benchmarks/reproduce_paper.py` ({res['seeds']} random-dot scenes per setting; the
paper's tables show one scene per shift), on: {res['machine']}. The per-trial values
are in `benchmarks/reproduction_results.json`; `tests/test_reproduction.py` fails
when this page or those values are stale.

## The ladder of estimators

Each experiment runs every rung on the same trials (`estimator=` of
`measure_disparity` and `find_ring_centers`):

{LADDER_TABLE}

The peak rungs are run with `threshold=0` so that every trial gives a centre; the
"declared" column counts the trials whose peak reaches the paper's 25 lines. The
`moire` and `pairs` rungs gate candidates at 5 lines and decide by their dot-pair
significance (they do not use the 25-line rule).

## Table 1: one region, shifts 1–5 px

Paper: mean centre error **{PAPER['t1'][0]} / {PAPER['t1'][1]} px** (x / y). Its centres give a
disparity error of about {PAPER['t1'][1]} × 2 tan 2.5° = {paper_d:.3f} px (the y error carries
the disparity; the paper prints no disparity error of its own).

{render_table1(res)}

### Why the faithful paper rung does not reach the paper's numbers

The `paper` rung is the algorithm as the paper states it; it does not come near
0.27 / 0.85 px (its mean y error is {paper_y} px). Measured on the same pairs:

{render_evidence(res)}

A 16×16 window of the superimposed image holds about 26 dots. Its strongest
line is nearly always a chance alignment of a few of them, not the ring tangent:
the dipoles of a Glass pattern are pairs, and a pair adds one dot to a line that
chance alignments fill with four or five. Only a few windows more than chance
point along the tangent, so the 64 normals barely cross at the centre, and the
accumulator maximum is close to what the same lines give with random directions
(and mostly below the paper's own 25-line threshold). The paper's numbers need
local lines that are right in most windows. Plausible differences, none stated in
the paper: denser or larger windows (overlapping windows multiply the lines),
local lines taken from dot pairs rather than single-dot votes (what the `moire`
rung does), larger dots, or hand-picked images (the paper's tables hold one scene
per shift). The page reports the faithful rung as measured and does not change it.

## Table 2: two regions split at row 64

The shift is applied to the top region only; each region measured on its own
(napari `Labels`, the `labels=` argument). Paper: **{PAPER['t2'][0]} / {PAPER['t2'][1]} px**.

{render_table2(res)}

## Fig. 5: both regions in one image, two peaks

`find_ring_centers(moire, max_centers=2, angle=5)`: the images where *both*
centres are found within 3 px, for the project's pairs and for pairs made
without the project's code (numpy's `default_rng` dots, a slice for the shift,
`cv2.warpAffine` with nearest-neighbour for the rotation). The `paper` rung
reports its two highest peaks.

{render_fig5(res)}

![Two regions and their Hough accumulator](images/reproduction_two_regions.png)

Two ring systems are separable when their rotation fields differ by more than the
pairing tolerance: the fields of the two regions differ by the constant δ (the top
shift) everywhere, so at 1 px (within the 1-px tolerance of dots pairing among
themselves) they pair the same dots and one centre between them is found, about
5 px from each. From 4 px on, the top region's fixed point lies in the bottom
region (row 63.5 + 11.4 d), so the top region is seen only 45 px and more from its
centre, where its dots move by 4 px or more, about the dot spacing: its normals
come from one side, nearly parallel, and cross 20 px or more from the centre along
them. The `moire` rung therefore also starts its fits along the normals of a later
peak. `cv2.warpAffine` maps every output pixel back to one input pixel, so some
dots are doubled and others lost.

## Sub-pixel shifts (not in the paper)

Shifts {shifts} px, {per_shift} pairs each, dots at real-valued positions (numpy's
generator, not the project's) rounded to the pixel grid in both images. The
tolerances of tests/test_estimators.py come from this table.

{render_subpixel(res)}

The `moire` rung's error is a pull towards whole pixels: its dots pair among
themselves within 1 px (a wider radius finds chance partners for half of them),
which truncates the residuals of a fractional shift. `pairs` pairs within 1.5 px.

## Real images (paper §2.2, Table 3, Figs. 6–8)

The paper's own images (the UNB lab) are not available; the same experiments on
scikit-image's `camera` and on a patch of the Middlebury Motorcycle pair:

{render_real(res)}

The paper found "accurate results only for the y coordinate" and blamed the
quantisation of the rotated image and the Hough resolution.

## Face matching (paper Fig. 9) and noise (Figs. 10–11)

Four ORL faces (the paper's four faces are not available); image 4 compared with
images 1–4, as in Fig. 9. The paper's rule is the accumulator count at the image
centre of image 4's dots rotated by 3° over the other's; it is shown with the
faithful local stage (`paper` rung) and as `match(method='paper')` computes it
today, on the dot-pair local lines of the `moire` rung:

{fig9}

Image 4 with Gaussian noise of σ = level × {SIGMA_PER_PAPER_LEVEL:.2f} gray levels (the paper's
Paint Shop Pro levels 1–20 read as uniform noise of ±level % of 255, an assumption),
{face_seeds} noisy probes per level; matching "holds" while the true pair outscores the
three others for every probe:

{noise}
"""


def figure_two_regions(path: Path) -> None:
    """Paper Figs. 4-5: two regions, the paper rung's accumulator and both rungs' centres."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    moire = project_moire(5, 3)
    paper = nm.find_ring_centers(moire, max_centers=2, angle=ANGLE, estimator="paper",
                                 threshold=0.0)
    fitted = nm.find_ring_centers(moire, max_centers=2, angle=ANGLE, threshold=5.0)
    s, (r0, c0), (h, w) = paper.accumulator_scale, paper.accumulator_origin, paper.accumulator.shape
    extent = (c0 - s / 2, c0 + (w - 0.5) * s, r0 + (h - 0.5) * s, r0 - s / 2)
    truths = np.array([fixed_point_from_disparity((0.0, 5.0), ANGLE, CENTER), CENTER])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    axes[0].imshow(moire, cmap="gray", interpolation="nearest")
    axes[0].axhline(SPLIT - 0.5, color="y", ls=":", lw=1)
    axes[1].imshow(paper.accumulator, cmap="magma", extent=extent)
    for ax in axes:
        ax.plot(truths[:, 1], truths[:, 0], "o", mfc="none", mec="lime", ms=14, mew=1.5)
        ax.plot(paper.centers[:, 1], paper.centers[:, 0], "cx", ms=12, mew=2)
        ax.plot(fitted.centers[:, 1], fitted.centers[:, 0], "r+", ms=15, mew=2)
    axes[0].set_title("top shifted 5 px, bottom 0 px")
    axes[1].set_title("paper rung's accumulator (lines)")
    fig.suptitle("green: true centres; cyan ×: paper rung's two peaks; red +: moire rung")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="4 seeds, to check the script")
    args = parser.parse_args(argv)
    results = run(4 if args.quick else 40)
    RESULTS.write_text(json.dumps(results, indent=1) + "\n", encoding="utf-8")
    DOC.write_text(render(results), encoding="utf-8")
    IMAGES.mkdir(parents=True, exist_ok=True)
    figure_two_regions(IMAGES / "reproduction_two_regions.png")
    print(f"wrote {RESULTS} and {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
