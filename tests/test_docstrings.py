"""Every Examples section in the package's docstrings runs and gives what it shows."""

import doctest
import importlib
from pathlib import Path

import pytest

import napari_moire

PACKAGE = Path(napari_moire.__file__).parent
#: The modules users script with: each must show how, in a docstring example.
PUBLIC = ["dots", "geometry", "superimpose", "hough", "disparity", "synthetic", "stereo",
          "matching.score", "matching.identify", "matching.noise", "matching.gallery",
          "matching.peers"]


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


WITH_EXAMPLES = sorted(_module_name(p) for p in PACKAGE.rglob("*.py")
                       if ">>>" in p.read_text(encoding="utf-8"))


def test_every_public_module_has_examples():
    assert set(PUBLIC) <= set(WITH_EXAMPLES), set(PUBLIC) - set(WITH_EXAMPLES)


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_docstring_examples(name):
    module = importlib.import_module(f"napari_moire.{name}")
    flags = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS
    result = doctest.testmod(module, optionflags=flags, report=True, verbose=False)
    assert result.attempted > 0, f"napari_moire.{name} has no docstring examples"
    assert result.failed == 0, f"{result.failed} docstring example(s) of napari_moire.{name} fail"
