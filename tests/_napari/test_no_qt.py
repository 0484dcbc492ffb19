"""The core and the napari-aware modules never import Qt: only ``_qt/`` does.

Three checks: no import statement of a Qt binding, magicgui or napari's Qt side in
any module outside ``_qt/`` (also the lazy ones inside functions); importing every
such module in a fresh interpreter loads none of them (``widgets.py`` too: it
imports a dock widget only when one is asked for); and a stage's function on
layers runs, on napari layers made without a viewer, with Qt and ``_qt/`` blocked.
"""

import ast
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "napari_moire"
QT = ("qtpy", "PyQt5", "PyQt6", "PySide2", "PySide6", "magicgui", "superqt", "napari.qt",
      "napari._qt", "napari.window", "napari._vispy")


#: The stages whose steps and function on layers live in ``_napari/`` (their widgets in
#: ``_qt/`` of the same name), and the frame that runs steps without Qt.
STAGES = ("convert", "superimpose", "detect", "measure", "match", "pipeline", "stereo",
          "steps")


def _modules():
    """Dotted names of the package's modules outside ``_qt/``."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[0] == "_qt":
            continue
        parts = parts[:-1] if parts[-1] == "__init__" else parts
        names.append(".".join(("napari_moire", *parts)))
    return names


def _is_qt(name: str) -> bool:
    return any(name == q or name.startswith(q + ".") for q in QT)


def _imported(path: Path) -> list[str]:
    names = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names += [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
    return names


def test_qt_check_recognises_qt():
    assert _is_qt("qtpy.QtWidgets") and _is_qt("magicgui") and _is_qt("napari.qt.threading")
    assert not _is_qt("napari.layers") and not _is_qt("qtpyx")


def test_no_module_outside_qt_names_qt():
    offenders = {}
    for path in PACKAGE.rglob("*.py"):
        if path.relative_to(PACKAGE).parts[0] == "_qt":
            continue
        qt = [name for name in _imported(path) if _is_qt(name)]
        if qt:
            offenders[str(path.relative_to(PACKAGE))] = qt
    assert not offenders, f"Qt imported outside _qt/: {offenders}"


def test_importing_the_core_and_napari_side_loads_no_qt():
    modules = _modules()
    assert {"napari_moire._napari.results", "napari_moire.cli", "napari_moire.widgets"} <= set(
        modules)
    assert {f"napari_moire._napari.{stage}" for stage in STAGES} <= set(modules)
    code = (
        "import importlib, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "print('\\n'.join(sorted(sys.modules)))\n"
    )
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True).stdout.split()
    assert "napari_moire._napari.layers" in loaded
    qt = [name for name in loaded if _is_qt(name)]
    assert not qt, f"importing the core and _napari loads Qt: {qt[:10]}"


HEADLESS = """
import importlib.abc, json, sys

class Block(importlib.abc.MetaPathFinder):
    blocked = set(QT) | {"napari_moire._qt"}

    def find_spec(self, name, path=None, target=None):
        if any(name == b or name.startswith(b + ".") for b in self.blocked):
            raise ImportError(name + " is blocked: this run must need no Qt")

block = Block()
sys.meta_path.insert(0, block)
from napari_moire.widgets import run_pipeline  # with magicgui blocked as well
try:
    from napari_moire.widgets import PipelineWidget
    widget_blocked = False
except ImportError:
    widget_blocked = True
block.blocked.discard("magicgui")  # napari's layers import it themselves (napari's dependency)
import numpy as np
from napari.layers import Image

left, right = np.load(sys.argv[1]), np.load(sys.argv[2])
out = run_pipeline(Image(left, name="left"), Image(right, name="right"))
print(json.dumps({"disparity": out.result.disparity, "found": out.result.found,
                  "layers": [meta["name"] for _, meta, _ in out.layers],
                  "rows": out.rows, "widget_blocked": widget_blocked,
                  "qt": sorted(m for m in sys.modules if m.startswith(tuple(block.blocked)))}))
"""


def test_a_stage_runs_on_layers_without_qt(tmp_path):
    """``run_pipeline`` on two napari Image layers, no viewer, Qt and ``_qt/`` blocked:
    the same disparity as ``measure_disparity`` on the arrays."""
    from napari_moire import measure_disparity, random_dots

    left = random_dots((128, 128), seed=1)
    right = np.roll(left, -3, axis=1)  # right[:, x] == left[:, x + 3]: d = +3
    np.save(tmp_path / "left.npy", left)
    np.save(tmp_path / "right.npy", right)
    code = f"QT = {QT!r}\n" + textwrap.dedent(HEADLESS)
    run = subprocess.run([sys.executable, "-c", code, str(tmp_path / "left.npy"),
                          str(tmp_path / "right.npy")], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout.splitlines()[-1])
    assert out["widget_blocked"], "the blocker let a dock widget (and magicgui) in"
    assert out["qt"] == []
    assert out["found"] and out["disparity"] == measure_disparity(left, right).disparity
    assert abs(out["disparity"] - 3.0) < 0.1
    assert out["layers"] == ["Moiré (left, right)", "left disparity", "left disparity labels"]
    assert len(out["rows"]) == 1
