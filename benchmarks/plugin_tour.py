"""The guided tour of docs/plugin.md: every step run in a shown napari, screenshotted.

Each step does what the tour tells a user to do (open a sample, dock a widget,
press Run, drag), takes a screenshot of the whole window into ``docs/images/``
and records what the widget said; the section between ``<!-- begin tour -->`` and
``<!-- end tour -->`` of docs/plugin.md is rewritten from them, so its numbers are
the widgets' own. tests/_qt/test_tour.py reruns the tour and fails when the
section is stale.

    xvfb-run -a python benchmarks/plugin_tour.py          # needs a display
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import default_widget_settings  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "plugin.md"
IMAGES = ROOT / "docs" / "images"
BEGIN, END = "<!-- begin tour -->", "<!-- end tour -->"
WINDOW = (1400, 800)


@dataclass(frozen=True)
class Step:
    """One step of the tour: what to do, what the widget said, its screenshot's file."""

    title: str
    action: str
    result: str
    image: str


def _viewer(sample: str):
    import napari

    viewer = napari.Viewer(show=True)
    viewer.window._qt_window.resize(*WINDOW)
    viewer.open_sample("napari-moire", sample)
    return viewer


def _shot(viewer, folder: Path, name: str) -> str:
    from qtpy.QtWidgets import QApplication

    for _ in range(3):  # the dock's layout settles, as it does between a user's clicks
        QApplication.processEvents()
    viewer.reset_view()
    QApplication.processEvents()
    viewer.screenshot(path=str(folder / name), canvas_only=False)
    return name


def _until_detected(explorer, timeout: float = 30.0) -> None:
    """Let the explorer's detection thread show the centre, as a user watching waits."""
    import time

    from qtpy.QtWidgets import QApplication

    end = time.monotonic() + timeout
    while explorer.detecting:
        if time.monotonic() > end:
            raise RuntimeError(f"the explorer found no ring centre within {timeout:g} s")
        QApplication.processEvents()
        time.sleep(0.01)


_DOCKS: dict = {}


def _dock(viewer, widget, name):
    """Dock `widget` alone (the tour's previous dock goes)."""
    previous = _DOCKS.pop(id(viewer), None)
    if previous is not None:
        viewer.window.remove_dock_widget(previous)
    _DOCKS[id(viewer)] = viewer.window.add_dock_widget(widget, name=name, area="right")
    return widget


def _table(rows, columns) -> str:
    from napari_moire._qt.table import format_cell

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(format_cell(row[c], 2) for c in columns) + " |" for row in rows]
    return "\n".join(lines)


def tour(folder: Path) -> list[Step]:
    """Run the tour from the widgets' defaults; write its screenshots into `folder`;
    return its steps."""
    with default_widget_settings():
        return _tour(folder)


def _tour(folder: Path) -> list[Step]:
    from napari_moire._qt import (
        DetectWidget,
        ExplorerWidget,
        MatchWidget,
        MeasureWidget,
        SuperimposeWidget,
    )

    folder.mkdir(parents=True, exist_ok=True)
    steps = []
    viewer = _viewer("two_regions")
    try:
        names = ", ".join(f"`{layer.name}`" for layer in viewer.layers)
        steps.append(Step(
            "Open a sample", "**File → Open Sample → napari Moiré → Two regions**.",
            f"Layers {names}: a random-dot pair whose top half is shifted by 4 px and "
            "bottom half not at all, and the two regions as labels.",
            _shot(viewer, folder, "tour_1_sample.png")))

        superimpose = _dock(viewer, SuperimposeWidget(viewer), "Superimpose")
        superimpose.run_blocking()
        for angle in (2.0, 3.5, 5.0):  # dragging the slider
            superimpose.parameters.angle.value = angle
        viewer.layers["regions"].visible = False
        steps.append(Step(
            "Superimpose", "**Layers → Filter → Superimpose**, **Run**, then drag the "
            "*angle* slider: the Moiré layer re-renders as you drag.",
            f"{superimpose.output.message}. Two ring systems: one per region.",
            _shot(viewer, folder, "tour_2_superimpose.png")))

        detect = _dock(viewer, DetectWidget(viewer), "Find ring centres")
        detect.parameters.max_centers.value = 2
        detect.parameters.angle.value = 5.0
        detect.run_blocking()
        viewer.layers[f"{detect.inputs.moire.value.name} accumulator"].visible = False
        rows = detect.table.rows
        steps.append(Step(
            "Find the ring centres", "**Layers → Measure → Find ring centres**: it starts "
            "on the Moiré layer. Set *max centres* 2 and the *known angle* 5, **Run**.",
            f"Yellow crosses at the centres, labelled with their line count; the table "
            f"gives the disparity each implies:\n\n"
            f"{_table(rows, ['rank', 'disparity', 'center_row', 'center_col', 'score'])}",
            _shot(viewer, folder, "tour_3_centres.png")))

        for name in [layer.name for layer in viewer.layers if "ring centre" in layer.name]:
            viewer.layers[name].visible = False
        viewer.layers["regions"].visible = True
        measure = _dock(viewer, MeasureWidget(viewer), "Measure disparity / depth")
        measure.run_blocking()
        rows = measure.table.rows
        steps.append(Step(
            "Measure each region", "**Layers → Measure → Measure disparity / depth**: it "
            "takes `left`, `right` and `regions` by itself. **Run**.",
            "Each region's label sits in the region, with a leader line to its ring "
            "centre when that lies outside (the top region's does):\n\n"
            f"{_table(rows, ['region', 'disparity', 'found', 'reason'])}",
            _shot(viewer, folder, "tour_4_measure.png")))
    finally:
        viewer.close()

    viewer = _viewer("random_dots")
    try:
        explorer = _dock(viewer, ExplorerWidget(viewer), "Moiré explorer")
        explorer.run_blocking()
        centre = viewer.layers["rotation centre"]
        centre.data = [[40.0, 40.0]]  # dragged to the upper left
        _until_detected(explorer)
        if "rings not searched" in explorer.status.value:
            raise RuntimeError(f"the explorer's search failed: {explorer.status.value}")
        label = viewer.layers["Moiré (left, right) ring centre labels"].features["label"][0]
        found = viewer.layers["Moiré (left, right) ring centres"].data[0]
        steps.append(Step(
            "Explore", "Open **Random-dot stereo pair** and **Layers → Filter → Moiré "
            "explorer**, **Run**, and drag the magenta `rotation centre` point (or the "
            "angle).",
            f"With the centre dragged to (40, 40) the rings' centre moves to "
            f"(row {found[0]:.1f}, col {found[1]:.1f}) and still says {label}: the "
            "disparity belongs to the pair, the ring centre to where it is looked at from.",
            _shot(viewer, folder, "tour_5_explorer.png")))
    finally:
        viewer.close()

    viewer = _viewer("faces")
    try:
        match = _dock(viewer, MatchWidget(viewer), "Match")
        match.run_blocking()
        rows = match.table.rows
        steps.append(Step(
            "Match a face", "Open **Five faces and a probe** (laid out as a grid) and "
            "**Layers → Measure → Match**: the probe and the five candidates are chosen. "
            "**Run**.",
            f"{match.output.message}. The Moiré image of the probe with its best candidate "
            "lands beside the probe:\n\n"
            f"{_table(rows, ['rank', 'gallery', 'is_match', 'reason'])}",
            _shot(viewer, folder, "tour_6_match.png")))
    finally:
        viewer.close()
    return steps


def markdown(steps: list[Step], images: str = "images") -> str:
    """The tour section of docs/plugin.md."""
    parts = [BEGIN, "## A guided tour", "",
             "_Written by `benchmarks/plugin_tour.py` (`xvfb-run -a python "
             "benchmarks/plugin_tour.py`): each screenshot and each number below is the "
             "widgets' own, from running the step._", ""]
    for k, step in enumerate(steps, start=1):
        parts += [f"### {k}. {step.title}", "", step.action, "",
                  f"![{step.title}]({images}/{step.image})", "", step.result, ""]
    parts.append(END)
    return "\n".join(parts)


def write_section(text: str, doc: Path = DOC) -> None:
    """Replace the tour section of `doc` (appended when it has none)."""
    old = doc.read_text(encoding="utf-8")
    pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
    new = pattern.sub(lambda _m: text, old) if pattern.search(old) else old.rstrip() + \
        "\n\n" + text + "\n"
    doc.write_text(new, encoding="utf-8")


def section(doc: Path = DOC) -> str:
    """The tour section as it stands in `doc` ("" when it has none)."""
    found = re.search(re.escape(BEGIN) + ".*?" + re.escape(END), doc.read_text("utf-8"), re.S)
    return found.group(0) if found else ""


def main(argv=None) -> int:
    steps = tour(IMAGES)
    write_section(markdown(steps))
    print(f"wrote {len(steps)} steps to {DOC} and their screenshots to {IMAGES}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
