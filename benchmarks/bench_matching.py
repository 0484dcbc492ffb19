"""Moiré matching and face identification vs normalised correlation, SSIM and SAD (issue 5).

On the ORL faces (../shared/datasets/orl_faces: 40 subjects x 10 PGM photos, 92 x 112;
gallery = photo 1 of each subject), in one run and on the same probes:

1. the paper's protocol: the gallery photo plus Gaussian noise, several sigmas and seeds:
   rank-1 identification rate, ROC AUC of true-pair vs other-pair scores, and the
   true-/false-positive rates of the yes/no decision;
2. a different photo of the same person as the probe (photos 2-10);
3. time per comparison and per identification (40- and 400-image galleries) and
   identify_many throughput with 1, 2 and 4 dask workers;
4. the noise experiment of the paper's Figs. 10-11 (docs/images/matching_noise.png);
5. the same checks on images that are not faces (scikit-image photographs and random
   textures), with shifts, rotations and brightness changes, so nothing rests on ORL.

Peers have no yes/no rule of their own; they get, in each run, the threshold that lets
1 % of the other pairs through (an oracle advantage), and Moiré is shown at that rate too.

Run: ``nice -n 10 python benchmarks/bench_matching.py`` (about 10 minutes on 2 cores;
``--quick``: one seed, fewer levels and probes). Exits with status 2 when the ORL
faces are not there. Writes the ``bench_matching`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import imageio.v3 as iio
import numpy as np
from scipy import ndimage
from skimage import data, transform
from skimage.metrics import structural_similarity

from _report import ORL_DIR, ROOT, median_time, table, write_section
from napari_moire import identify, identify_many, match, noise_experiment, plot_noise_experiment
from napari_moire.similarity import SIGMA_PER_PAPER_LEVEL, add_noise

PLOT = ROOT / "docs" / "images" / "matching_noise.png"
SUBJECTS, PHOTOS = 40, 10


def load_orl(folder: Path) -> np.ndarray:
    """ORL photos as a (subject, photo, rows, cols) uint8 array."""
    faces = np.zeros((SUBJECTS, PHOTOS, 112, 92), dtype=np.uint8)
    for s in range(SUBJECTS):
        for k in range(PHOTOS):
            faces[s, k] = iio.imread(folder / f"s{s + 1}" / f"{k + 1}.pgm")
    return faces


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


# ------------------------------------------------------------------------- the measures


def ncc(probe, image) -> float:
    return float(cv2.matchTemplate(probe.astype(np.float32), image.astype(np.float32),
                                   cv2.TM_CCOEFF_NORMED)[0, 0])


def ssim(probe, image) -> float:
    return float(structural_similarity(np.asarray(probe, np.float64),
                                       np.asarray(image, np.float64), data_range=255.0))


def sad(probe, image) -> float:
    return -float(np.abs(np.asarray(probe, np.float64) - image).sum())


PEERS = {"normalised correlation": ncc, "SSIM": ssim, "SAD": sad}
MOIRE = {"Moiré pairs": {}, "Moiré (paper's rule)": {"method": "paper"}}
MEASURES = [*MOIRE, *PEERS]


def score_matrices(probes, gallery) -> dict:
    """name -> (scores (P, G), decisions (P, G) or None), every measure on the same probes."""
    out = {}
    for name, options in MOIRE.items():
        batch = identify_many(probes, gallery, scheduler="synchronous", progress=False,
                              **options)
        out[name] = (batch.scores, batch.is_match)
    gallery_f = [np.asarray(g, np.float64) for g in gallery]
    for name, fn in PEERS.items():
        out[name] = (np.array([[fn(p, g) for g in gallery_f] for p in probes]), None)
    return out


def rank1(scores, truth) -> float:
    return float(np.mean(np.argmax(scores, axis=1) == truth))


def split(values, truth):
    mask = np.zeros(values.shape, dtype=bool)
    mask[np.arange(len(values)), truth] = True
    return values[mask], values[~mask]


def auc(scores, truth) -> float:
    pos, neg = split(scores, truth)
    pos, neg = pos[np.isfinite(pos)], neg[np.isfinite(neg)]
    greater = (pos[:, None] > neg[None]).mean()
    ties = (pos[:, None] == neg[None]).mean()
    return float(greater + 0.5 * ties)


def tpr_at_fpr(scores, truth, fpr=0.01) -> float:
    pos, neg = split(scores, truth)
    cut = np.quantile(neg, 1.0 - fpr, method="higher")
    return float(np.mean(pos > cut))


def rates(decisions, truth) -> tuple[float, float]:
    pos, neg = split(decisions, truth)
    return float(pos.mean()), float(neg.mean())


def pct(x) -> str:
    return f"{100 * x:.1f} %"


def summarise(runs: list[tuple[dict, np.ndarray]]) -> dict:
    """Pool several runs (seeds): rank-1 and AUC averaged, decisions pooled."""
    out = {}
    for name in MEASURES:
        r1 = np.mean([rank1(m[name][0], t) for m, t in runs])
        areas = np.mean([auc(m[name][0], t) for m, t in runs])
        at1 = np.mean([tpr_at_fpr(m[name][0], t) for m, t in runs])
        decided = None
        if runs[0][0][name][1] is not None:
            tp = np.mean([rates(m[name][1], t)[0] for m, t in runs])
            fp = np.mean([rates(m[name][1], t)[1] for m, t in runs])
            decided = (tp, fp)
        out[name] = {"rank1": r1, "auc": areas, "tpr@1%": at1, "decision": decided}
    return out


# ------------------------------------------------------------------------- protocols


def noise_protocol(gallery, sigmas, seeds) -> tuple[str, dict]:
    truth = np.arange(len(gallery))
    results = {}
    for sigma in sigmas:
        runs = []
        for seed in seeds:
            probes = [add_noise(g, sigma, seed * 1000 + k) for k, g in enumerate(gallery)]
            runs.append((score_matrices(probes, gallery), truth))
        results[sigma] = summarise(runs)
        print(f"  noise sigma={sigma}: "
              + ", ".join(f"{n} {results[sigma][n]['rank1']:.2f}" for n in MEASURES), flush=True)
    header = ["σ (gray levels)", *MEASURES]
    rank_rows = [[f"{s:g}", *(pct(results[s][n]["rank1"]) for n in MEASURES)] for s in sigmas]
    auc_rows = [[f"{s:g}", *(f"{results[s][n]['auc']:.4f}" for n in MEASURES)] for s in sigmas]
    decision_rows = []
    for s in sigmas:
        row = [f"{s:g}"]
        for name in MOIRE:
            tp, fp = results[s][name]["decision"]
            row.append(f"{pct(tp)} / {pct(fp)}")
        row += [pct(results[s][n]["tpr@1%"]) for n in MEASURES]
        decision_rows.append(row)
    text = "\n\n".join([
        f"**Rank-1 identification rate** (40 probes per seed, {len(seeds)} seed(s)):",
        table(header, rank_rows),
        "**ROC AUC**, true pair vs the 39 other pairs of each probe:",
        table(header, auc_rows),
        "**Yes/no decision.** True-positive / false-positive rate of Moiré's own rule, then "
        "the true-positive rate of every measure at the threshold that lets 1 % of the other "
        "pairs through (set in the same run: an advantage the peers need, having no rule):",
        table(["σ", *(f"{n}: TPR / FPR" for n in MOIRE),
               *(f"{n}: TPR @ 1 % FPR" for n in MEASURES)], decision_rows),
    ])
    return text, results


def other_photo_protocol(faces, photos) -> tuple[str, dict]:
    gallery = list(faces[:, 0])
    probes = [faces[s, p] for s in range(SUBJECTS) for p in photos]
    truth = np.repeat(np.arange(SUBJECTS), len(photos))
    result = summarise([(score_matrices(probes, gallery), truth)])
    rows = []
    for name in MEASURES:
        r = result[name]
        decided = f"{pct(r['decision'][0])} / {pct(r['decision'][1])}" if r["decision"] else "–"
        rows.append([name, pct(r["rank1"]), f"{r['auc']:.3f}", pct(r["tpr@1%"]), decided])
    text = (f"Probe = photo {photos[0] + 1}–{photos[-1] + 1} of each subject "
            f"({len(probes)} probes), gallery = photo 1:\n\n"
            + table(["measure", "rank-1", "ROC AUC", "TPR @ 1 % FPR", "own rule: TPR / FPR"],
                    rows))
    return text, result


def general_protocol() -> str:
    images, names = general_images()
    truth = np.arange(len(images))

    def shifted_rotated(im, k):
        moved = ndimage.shift(im, (2, -2), mode="nearest")
        return transform.rotate(moved, 2.0, mode="edge", preserve_range=True)

    cases = {
        "σ = 10 noise": lambda im, k: add_noise(im, 10.0, k),
        "σ = 20 noise": lambda im, k: add_noise(im, 20.0, k),
        "σ = 40 noise": lambda im, k: add_noise(im, 40.0, k),
        "shift (2, −2) px + 2° rotation": shifted_rotated,
        "contrast × 0.6 + 40": lambda im, k: 0.6 * im + 40.0,
        "gamma 0.6": lambda im, k: 255.0 * (im / 255.0) ** 0.6,
    }
    rows = []
    for label, perturb in cases.items():
        probes = [perturb(im, k) for k, im in enumerate(images)]
        r = summarise([(score_matrices(probes, images), truth)])
        tp, fp = r["Moiré pairs"]["decision"]
        rows.append([label, *(pct(r[n]["rank1"]) for n in MEASURES),
                     f"{pct(tp)} / {pct(fp)}"])
        print(f"  general {label}: " + ", ".join(f"{n} {r[n]['rank1']:.2f}" for n in MEASURES),
              flush=True)
    return (f"{len(images)} images ({', '.join(names)}), 128 × 128, each probe against all of "
            "them. Rank-1 rate, and the Moiré decision's TPR / FPR:\n\n"
            + table(["probe", *MEASURES, "Moiré pairs: TPR / FPR"], rows))


def timing(faces, repeats: int) -> str:
    gallery40 = list(faces[:, 0])
    gallery400 = list(faces.reshape(-1, *faces.shape[2:]))
    probe = add_noise(faces[0, 0], 10.0, 0)
    other = faces[1, 0]
    rows = [["Moiré pairs: match(a, b) (both images converted)",
             median_time(lambda: match(probe, other), repeats) * 1e3]]
    rows.append(["Moiré (paper's rule): match(a, b, method='paper')",
                 median_time(lambda: match(probe, other, method="paper"), repeats) * 1e3])
    for name, fn in PEERS.items():
        rows.append([name, median_time(lambda fn=fn: fn(probe, np.asarray(other, float)),
                                       repeats) * 1e3])
    per_comparison = table(["one comparison", "time (ms)"],
                           [[n, f"{t:.2f}"] for n, t in rows])

    id_rows = []
    for label, gallery in (("40", gallery40), ("400", gallery400)):
        t_identify = median_time(lambda g=gallery: identify(probe, g), max(2, repeats // 2))
        probes = [add_noise(faces[k % SUBJECTS, 0], 10.0, k) for k in range(20)]
        start = time.perf_counter()
        identify_many(probes, gallery, scheduler="synchronous", progress=False)
        t_prepared = (time.perf_counter() - start) / len(probes)
        gallery_f = [np.asarray(g, np.float64) for g in gallery]
        peer_times = [median_time(lambda fn=fn, g=gallery_f: [fn(probe, x) for x in g],
                                  max(2, repeats // 2)) for fn in PEERS.values()]
        id_rows.append([label, f"{t_identify:.2f}", f"{t_prepared:.3f}",
                        *(f"{t:.3f}" for t in peer_times)])
    per_identification = table(
        ["gallery", "Moiré identify() (s, gallery converted in the call)",
         "Moiré identify_many (s per probe, gallery prepared once)",
         *(f"{n} (s)" for n in PEERS)], id_rows)

    probes = [add_noise(faces[k % SUBJECTS, k // SUBJECTS], 10.0, k) for k in range(80)]
    through = []
    for scheduler in ("threads", "processes"):
        for workers in (1, 2, 4):
            start = time.perf_counter()
            identify_many(probes, gallery40, scheduler=scheduler, num_workers=workers,
                          progress=False)
            elapsed = time.perf_counter() - start
            through.append([scheduler, workers, f"{len(probes) / elapsed:.1f}",
                            f"{len(probes) * len(gallery40) / elapsed:.0f}"])
    try:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            identify_many(probes[:4], gallery40, client=client, progress=False)  # warm up
            start = time.perf_counter()
            identify_many(probes, gallery40, client=client, progress=False)
            elapsed = time.perf_counter() - start
        through.append(["distributed LocalCluster", 2, f"{len(probes) / elapsed:.1f}",
                        f"{len(probes) * len(gallery40) / elapsed:.0f}"])
    except ImportError:
        pass
    throughput = table(["dask scheduler", "workers", "probes / s", "comparisons / s"], through)
    return "\n\n".join([
        per_comparison,
        "Per identification (one noisy probe against the gallery):",
        per_identification,
        f"identify_many throughput, {len(probes)} probes against the 40-image gallery. "
        f"The machine has {os.cpu_count()} cores, so more than 2 workers cannot add speed; "
        "process workers pay for starting and for shipping the prepared gallery:",
        throughput,
    ])


def noise_figure(gallery, seeds) -> str:
    result = noise_experiment(gallery, probe=0, seeds=seeds)
    PLOT.parent.mkdir(parents=True, exist_ok=True)
    plot_noise_experiment(result, PLOT, title="ORL subject 1 + noise vs the 40-face gallery")
    rows = [[f"{r['sigma']:g}", f"{r['sigma'] / SIGMA_PER_PAPER_LEVEL:.1f}",
             f"{r['true_score']:.3f}", f"{r['best_other_score']:.3f}", f"{r['threshold']:.3f}",
             pct(r["rank1"]), pct(r["true_match_rate"]), f"{r['false_matches']:.1f}"]
            for r in result.table()]
    return (f"`noise_experiment` (the paper's Figs. 10–11): ORL subject 1 plus noise against "
            f"the 40-face gallery, {len(seeds)} seed(s) per level; means over the seeds. The "
            "paper's level is σ / 1.47, an assumption (docs/matching.md).\n\n"
            + table(["σ", "≈ paper level", "true-pair score", "best other", "threshold",
                     "rank-1", "true pair a match", "false matches"], rows)
            + f"\n\n![Moiré score vs noise](images/{PLOT.name})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="one seed, fewer levels and probes (a smoke run)")
    args = parser.parse_args(argv)
    if not (ORL_DIR / "s1" / "1.pgm").is_file():
        print(f"bench_matching: the ORL faces are not at {ORL_DIR} (40 folders s1..s40 of "
              "10 PGM photos each); put them there (or beside the clone as "
              "../shared/datasets/orl_faces) and run again. Nothing was written.",
              file=sys.stderr)
        return 2
    faces = load_orl(ORL_DIR)
    gallery = list(faces[:, 0])
    sigmas = (0, 20, 80) if args.quick else (0, 5, 10, 20, 40, 80)
    seeds = (0,) if args.quick else (0, 1, 2)
    photos = (1,) if args.quick else tuple(range(1, PHOTOS))
    print("noise protocol", flush=True)
    noise_text, _ = noise_protocol(gallery, sigmas, seeds)
    print("different photos", flush=True)
    photo_text, _ = other_photo_protocol(faces, photos)
    print("noise experiment", flush=True)
    figure_text = noise_figure(gallery, seeds)
    print("general images", flush=True)
    general_text = general_protocol()
    print("timing", flush=True)
    timing_text = timing(faces, 3 if args.quick else 7)
    body = "\n\n".join([
        "ORL faces (40 subjects, gallery = photo 1 of each, 92 × 112); napari-moire's "
        "`identify` with its defaults (\"pairs\": 3° rotation, 3×3 Laplacian dots at 5 % "
        "after 3×3 averaging, shifts up to 2 px and rotations up to 2° searched), the paper's "
        "own rule (`method=\"paper\"`: no averaging, accumulator count at the centre, 25 lines "
        "per 64 windows), `cv2.matchTemplate` TM_CCOEFF_NORMED on same-size images, "
        "`skimage.metrics.structural_similarity` and the sum of absolute differences, in one "
        "run on the same probes. Noise: Gaussian, σ in gray levels, rounded and clipped to "
        "0–255."
        + (" **Quick run** (one seed, fewer levels and probes)." if args.quick else ""),
        "### 1. Same photo plus noise (the paper's protocol)",
        noise_text,
        "### 2. A different photo of the same person",
        photo_text,
        "### 3. Noise experiment (paper Figs. 10–11)",
        figure_text,
        "### 4. Not faces: photographs and textures",
        general_text,
        "### 5. Time",
        timing_text,
    ])
    write_section("bench_matching", "Moiré matching and face identification (issue 5)", body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
