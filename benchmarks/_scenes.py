"""Real stereo scenes with ground truth for the benchmarks: Motorcycle (scikit-image)
and the Middlebury development set in ``../shared/datasets/middlebury`` (when present).

Every scene is ``(name, left_rgb, right_rgb, gt)`` with ``gt`` in pixels of disparity
d = x_left − x_right, NaN where unknown.
"""

from __future__ import annotations

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np

MIDDLEBURY_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "middlebury"


def motorcycle():
    from skimage import data

    left, right, gt = data.stereo_motorcycle()
    gt = np.where(np.isfinite(gt), gt, np.nan).astype(np.float64)
    return "Motorcycle", left, right, gt


def middlebury(name: str):
    folder = MIDDLEBURY_DIR / name
    meta = json.loads((folder / "scene.json").read_text())
    left = iio.imread(folder / meta["left"])
    right = iio.imread(folder / meta["right"])
    raw = iio.imread(folder / meta["gt"]).astype(np.float64)
    if raw.ndim == 3:
        raw = raw[..., 0]
    gt = np.where(raw == meta["invalid"], np.nan, raw / meta["gt_scale"])
    return meta["name"], left[..., :3], right[..., :3], gt


def scenes():
    """Motorcycle, then every Middlebury scene that is present (a note when absent)."""
    found = [motorcycle()]
    for name in ("tsukuba", "teddy", "books"):
        if (MIDDLEBURY_DIR / name / "scene.json").exists():
            found.append(middlebury(name))
        else:
            print(f"note: Middlebury scene {name!r} not found in {MIDDLEBURY_DIR}; skipped")
    return found


def each_scene(study, names) -> int:
    """Run ``study(name)`` for each scene of `names`, saying which are skipped because
    their data is absent; 0, the exit status of a study script."""
    for name in names:
        try:
            study(name)
        except FileNotFoundError as error:
            print(f"\n{name}: skipped, the scene is not available ({error})")
    return 0



def cpu_rounds(peer, runs, measure, rounds):
    """CPU seconds of `peer()` and of `measure()` inside each of `runs`, round by round.

    `runs` maps a label to a context-manager factory (the variant's set-up); in each of
    `rounds` rounds the peer runs once, then every variant, so that a change of the host's
    load hits them alike. Returns ``(cpu, peer_result, results)``: ``cpu["peer"]`` and
    ``cpu[label]`` are lists of seconds, the results are the last round's.
    """
    import time

    cpu = {"peer": [], **{label: [] for label in runs}}
    peer_result, results = None, {}
    for _ in range(rounds):
        start = time.process_time()
        peer_result = peer()
        cpu["peer"].append(time.process_time() - start)
        for label, make in runs.items():
            with make():
                start = time.process_time()
                results[label] = measure()
                cpu[label].append(time.process_time() - start)
    return cpu, peer_result, results
