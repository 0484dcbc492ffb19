"""Match: a probe layer against one or many candidate layers (the paper's §3).

The ranking and the yes/no decisions are :func:`napari_moire.identify`'s; the
Moiré image of the probe with its best candidate (:func:`napari_moire.match`)
is added so the rings (or their absence) can be seen.
"""

from __future__ import annotations

import inspect

from magicgui.widgets import ComboBox, FloatSpinBox, SpinBox

from .. import identify, match
from ._base import StageWidget, layer_picker, layers_picker, run_steps
from ._layers import StageOutput, image_array, output_tuple
from ._table import ResultsTable

__all__ = ["MatchWidget", "match_steps", "match_layers", "MATCH_METHODS"]

#: Defaults of :func:`napari_moire.match`, which the widget and the functions start from.
CORE = {name: p.default for name, p in inspect.signature(match).parameters.items()}

#: Choices of the method drop-down: (label, value of ``method``).
MATCH_METHODS = [
    ("ring pairs vs chance", "pairs"),
    ("paper (accumulator count)", "paper"),
]


def _prefer_probe(layers: list) -> list:
    return sorted(layers, key=lambda layer: "probe" not in layer.name.lower())


def _options(method, density, average, tolerance, max_shift, max_rotation, min_significance,
             threshold) -> dict:
    """Keyword options of ``identify`` / ``match``; −1 / 0 keep the core's defaults."""
    options = {"method": method, "density": density, "tolerance": tolerance,
               "max_shift": max_shift, "max_rotation": max_rotation,
               "min_significance": min_significance}
    if average >= 0:
        options["average"] = average
    if method == "paper" and threshold > 0:
        options["threshold"] = threshold
    return options


def match_steps(probe, candidates=(), angle: float = CORE["angle"],
                method: str = CORE["method"], density: float = CORE["density"],
                average: int = -1, tolerance: float = CORE["tolerance"],
                max_shift: int = CORE["max_shift"], max_rotation: float = CORE["max_rotation"],
                min_significance: float = CORE["min_significance"], threshold: float = 0.0):
    """Steps of :func:`match_layers` (a generator, for the widget's worker)."""
    probe_array = image_array(probe)
    candidates = list(candidates)
    if not candidates:
        raise ValueError("choose one or more candidate layers to compare the probe with")
    gallery = [image_array(layer) for layer in candidates]
    yield "images read"
    options = _options(method, density, average, tolerance, max_shift, max_rotation,
                       min_significance, threshold)
    ranking = identify(probe_array, gallery, angle, **options)
    yield "candidates ranked"
    best = ranking.best
    moire = match(probe_array, gallery[best], angle, **options).moire
    yield "Moiré of the best candidate"

    rows = []
    for rank, k in enumerate(ranking.order, start=1):
        rows.append({
            "rank": rank,
            "candidate": candidates[k].name,
            "score": float(ranking.scores[k]),
            "match": bool(ranking.is_match[k]),
            "threshold": float(ranking.thresholds[k]),
            "significance": float(ranking.significance[k]),
            "shift row (px)": float(ranking.shifts[k][0]),
            "shift col (px)": float(ranking.shifts[k][1]),
            "rotation (deg)": float(ranking.rotations[k]),
        })
    name = candidates[best].name
    layer = output_tuple(moire, f"Moiré ({probe.name}, best candidate)", "image", probe,
                         info={"angle": float(angle), "best": name}, colormap="gray",
                         contrast_limits=(0, 1))
    matches = int(ranking.is_match.sum())
    if ranking.identified:
        message = (f"best: {name}, a match (score {ranking.scores[best]:.3f}, needs "
                   f"{ranking.thresholds[best]:.3f}); {matches} of {len(candidates)} match")
        notice = ""
    else:
        message = notice = (f"no candidate matches {probe.name!r}; the closest is {name} "
                            f"(score {ranking.scores[best]:.3f}, needs "
                            f"{ranking.thresholds[best]:.3f})")
    return StageOutput([layer], rows, ranking, message, notice)


def match_layers(probe, candidates, angle: float = CORE["angle"],
                 method: str = CORE["method"], density: float = CORE["density"],
                 average: int = -1, tolerance: float = CORE["tolerance"],
                 max_shift: int = CORE["max_shift"], max_rotation: float = CORE["max_rotation"],
                 min_significance: float = CORE["min_significance"],
                 threshold: float = 0.0) -> StageOutput:
    """Rank candidate layers by their Moiré similarity to a probe layer, with yes/no.

    Parameters
    ----------
    probe : napari.layers.Image
        The image to identify (any 2-D image; RGB converted).
    candidates : list of napari.layers.Image
        Images of the probe's size.
    angle : float
        Moiré rotation, degrees, counter-clockwise positive (paper: 3).
    method, density, tolerance, max_shift, max_rotation, min_significance
        Options of :func:`napari_moire.match` (same defaults).
    average : int
        Mean filter (px) before the Laplacian; −1: the method's default.
    threshold : float
        ``"paper"`` method: least accumulator count; 0: the core's default.

    Returns
    -------
    StageOutput
        ``.result``: the ``IdentifyResult`` (``.order``, ``.scores``, ``.is_match``);
        ``.rows``: the ranking, best first; ``.layers``: the Moiré image of the
        probe with the best candidate, ``"Moiré (<probe>, best candidate)"``.
    """
    return run_steps(match_steps(probe, candidates, angle, method, density, average, tolerance,
                                 max_shift, max_rotation, min_significance, threshold))


class MatchWidget(StageWidget):
    """Dock widget: probe, candidates → ranking table with scores and yes/no."""

    title = "Match"
    n_steps = 3
    steps = staticmethod(match_steps)

    def __init__(self, napari_viewer):
        viewer = napari_viewer
        probe = layer_picker(viewer, "probe", order=_prefer_probe,
                             tooltip="The image to identify (any 2-D image layer)")
        candidates = layers_picker(viewer, "candidates", tooltip=(
            "Layers to compare the probe with (select one or many; Ctrl/Shift-click); "
            "same size as the probe"))
        angle = FloatSpinBox(name="angle", label="angle (deg)", value=CORE["angle"], min=-45.0,
                             max=45.0, step=0.5,
                             tooltip="Moiré rotation of the candidate, degrees, "
                                     "counter-clockwise (paper: 3)")
        method = ComboBox(name="method", choices=MATCH_METHODS, value=CORE["method"], tooltip=(
            "ring pairs: fraction of the probe's dots whose ring partner is in the rotated "
            "candidate, best over small shifts/rotations, decided against measured chance; "
            "paper: the Hough accumulator count at the centre (≥ 25 lines per 128² image)"))
        density = FloatSpinBox(name="density", value=CORE["density"], min=0.001, max=0.5,
                               step=0.005,
                               tooltip="Dot density of the 3×3-Laplacian dots (0–1)")
        average = SpinBox(name="average", label="mean filter (px)", value=-1, min=-1, max=15,
                          tooltip="Mean filter before the Laplacian, pixels, against noise; "
                                  "−1 = the method's default (3 for ring pairs, 0 for paper)")
        tolerance = FloatSpinBox(name="tolerance", label="tolerance (px)",
                                 value=CORE["tolerance"], min=0.25, max=10.0, step=0.25,
                                 tooltip="How far (pixels) a ring partner may be from where "
                                         "the rings put it; larger forgives deformation")
        max_shift = SpinBox(name="max_shift", label="max shift (px)", value=CORE["max_shift"],
                            min=0, max=20,
                            tooltip="Largest shift between probe and candidate searched, "
                                    "pixels per axis (ring pairs)")
        max_rotation = FloatSpinBox(name="max_rotation", label="max rotation (deg)",
                                    value=CORE["max_rotation"],
                                    min=0.0, max=20.0, step=0.5,
                                    tooltip="Largest rotation between probe and candidate "
                                            "searched, degrees (ring pairs)")
        min_significance = FloatSpinBox(name="min_significance", label="significance",
                                        value=CORE["min_significance"], min=0.0, max=100.0,
                                        step=0.5,
                                        tooltip="Spreads above chance a score needs to be a "
                                                "match (ring pairs)")
        threshold = FloatSpinBox(name="threshold", label="threshold (lines)", value=0.0,
                                 min=0.0, max=10000.0, step=1.0,
                                 tooltip="Paper method: least accumulator count at the centre,"
                                         " lines; 0 = 25 per 128² image, scaled with size")
        self.table = ResultsTable("ranking")
        super().__init__(viewer, [probe, candidates],
                         [angle, method, density, average, tolerance, max_shift, max_rotation,
                          min_significance, threshold], extra=[self.table])
        method.changed.connect(self._enable_fields)
        self._enable_fields()
        self.select_all_candidates()

    def select_all_candidates(self, *_):
        """Select every image layer of the probe's shape but the probe itself."""
        probe = self.inputs.probe.value
        if probe is None:
            return
        shape = image_array(probe).shape
        self.inputs.candidates.value = [
            layer for layer in self.inputs.candidates.choices
            if layer is not probe and image_array(layer).shape == shape
        ]

    def _enable_fields(self, *_):
        pairs = self.parameters.method.value == "pairs"
        for name in ("tolerance", "max_shift", "max_rotation", "min_significance"):
            self.parameters[name].enabled = pairs
        self.parameters.threshold.enabled = not pairs

    def present(self, output: StageOutput, protect=()):
        super().present(output, protect)
        self.table.set_rows(output.rows)
