"""The Examples sections of the core modules' docstrings run and give what they show."""

import doctest
import importlib
import importlib.util

import pytest

CORE = ["dots", "geometry", "superimpose", "hough", "disparity", "synthetic",
        "matching.score", "matching.identify", "matching.noise", "matching.gallery",
        "matching.peers"]
OPTIONAL = ["stereo"]  # written by other engineers; tested once they exist
MODULES = CORE + [m for m in OPTIONAL if importlib.util.find_spec(f"napari_moire.{m}")]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(f"napari_moire.{name}")
    flags = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS
    result = doctest.testmod(module, optionflags=flags, report=True, verbose=False)
    assert result.attempted > 0, f"napari_moire.{name} has no docstring examples"
    assert result.failed == 0, f"{result.failed} docstring example(s) of napari_moire.{name} fail"
