"""docs/plugin.md's guided tour: rerun, its section must match, its screenshots must show it."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import plugin_tour  # noqa: E402


@pytest.fixture(scope="module")
def tour(tmp_path_factory):
    # In a process of its own: the tour starts napari, which registers the plugin once per
    # process, and the other widget tests of this run have registered it already.
    import dataclasses
    import json
    import subprocess

    folder = tmp_path_factory.mktemp("tour")
    code = ("import dataclasses, json, sys; from pathlib import Path; "
            f"sys.path.insert(0, {str(ROOT / 'benchmarks')!r}); import plugin_tour; "
            f"steps = plugin_tour.tour(Path({str(folder)!r})); "
            "print(json.dumps([dataclasses.asdict(s) for s in steps]))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=600, check=True)
    fields = {f.name for f in dataclasses.fields(plugin_tour.Step)}
    steps = [plugin_tour.Step(**{k: v for k, v in row.items() if k in fields})
             for row in json.loads(run.stdout.strip().splitlines()[-1])]
    return folder, steps


def _image(folder, step):
    from skimage.io import imread

    return imread(folder / step.image)[..., :3].astype(int)


def test_the_tour_section_is_up_to_date(tour):
    _folder, steps = tour
    assert plugin_tour.section() == plugin_tour.markdown(steps), (
        "docs/plugin.md's tour is stale: run xvfb-run -a python benchmarks/plugin_tour.py")
    for step in steps:  # the committed screenshots are there
        assert (plugin_tour.IMAGES / step.image).stat().st_size > 20_000


def _count(image, rgb_low, rgb_high):
    low, high = np.array(rgb_low), np.array(rgb_high)
    return int(((image >= low) & (image <= high)).all(axis=-1).sum())


def test_the_screenshots_show_what_the_steps_say(tour):
    folder, steps = tour
    by_title = {step.title: _image(folder, step) for step in steps}
    yellow = ((200, 200, 0), (255, 255, 90))
    cyan = ((0, 200, 200), (90, 255, 255))
    magenta = ((200, 0, 200), (255, 90, 255))
    assert _count(by_title["Open a sample"], *yellow) < 200  # nothing detected yet
    assert _count(by_title["Find the ring centres"], *yellow) > 600  # crosses and labels
    assert _count(by_title["Measure each region"], *cyan) > 1500  # rings, labels, leader
    assert _count(by_title["Explore"], *magenta) > 50  # the draggable centre, on top
    assert _count(by_title["Explore"], *yellow) > 1500
    # three columns of faces (the grid), then the Moiré's white dots beside the probe
    canvas = by_title["Match a face"][40:760, 340:1000].mean(axis=-1)
    rows = (canvas > 40).mean(axis=1) > 0.15  # rows of the grid that hold faces
    top = np.flatnonzero(rows)[0]
    top_row = slice(top, top + np.flatnonzero(~rows[top:])[0])  # the first row of faces
    faces = canvas[top_row].max(axis=0) > 40  # black only between the faces
    starts = np.flatnonzero(np.diff(faces.astype(int)) == 1)
    assert len(starts) + int(faces[0]) == 3
    beyond = canvas[:, np.flatnonzero(faces)[-1] + 5:]
    assert (beyond > 200).sum() > 500
