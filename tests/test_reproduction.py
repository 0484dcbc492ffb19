"""docs/reproduction.md and its stored trials are what benchmarks/reproduce_paper.py makes now.

The page is rendered from ``benchmarks/reproduction_results.json`` alone; a few of the
stored trials are run again here. Either check fails when the code, the script or the
page changed without ``python benchmarks/reproduce_paper.py`` being rerun.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
reproduce = pytest.importorskip("reproduce_paper")

STALE = "docs/reproduction.md is stale: run python benchmarks/reproduce_paper.py"


@pytest.fixture(scope="module")
def stored():
    assert reproduce.RESULTS.exists(), STALE
    return json.loads(reproduce.RESULTS.read_text(encoding="utf-8"))


def test_page_is_rendered_from_the_stored_results(stored):
    assert reproduce.DOC.read_text(encoding="utf-8") == reproduce.render(stored), STALE


def test_stored_results_use_the_papers_trial_counts(stored):
    assert stored["seeds"] == 40, "the page must come from a full run (40 seeds), not --quick"
    assert len(stored["table1"]) == 5 * 40 and len(stored["table2"]) == 3 * 40


def _close(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float):
        return bool(np.isclose(a, b, rtol=1e-6, atol=1e-9) or (np.isnan(a) and np.isnan(b)))
    return a == b


@pytest.mark.parametrize("d", [1, 3, 5])
def test_stored_table1_trials_are_what_the_code_gives(stored, d):
    trial = next(t for t in stored["table1"] if t["d"] == d and t["seed"] == 1)
    assert _close(json.loads(json.dumps(reproduce.table1_trial(d, 1))), trial), STALE


def test_stored_two_region_trials_are_what_the_code_gives(stored):
    trial = next(t for t in stored["fig5"] if t["d"] == 3 and t["seed"] == 1
                 and t["source"] == "independent")
    assert _close(json.loads(json.dumps(reproduce.fig5_trial(3, 1, "independent"))), trial), STALE
    trial = next(t for t in stored["table2"] if t["d"] == 3 and t["seed"] == 1)
    assert _close(json.loads(json.dumps(reproduce.table2_trial(3, 1))), trial), STALE


def test_stored_subpixel_trial_is_what_the_code_gives(stored):
    trial = next(t for t in stored["subpixel"] if t["d"] == 2.5 and t["seed"] == 0)
    assert _close(json.loads(json.dumps(reproduce.subpixel_trial(2.5, 0))), trial), STALE
