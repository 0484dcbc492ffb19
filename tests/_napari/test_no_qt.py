"""The core and the napari-aware modules never import Qt: only ``_qt/`` does.

Two checks: no import statement of a Qt binding, magicgui or napari's Qt side in
any module outside ``_qt/`` (also the lazy ones inside functions), and importing
every such module in a fresh interpreter loads none of them (``widgets.py``, the
public re-export of the dock widgets, is ``_qt``'s front door and left out).
"""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "napari_moire"
QT = ("qtpy", "PyQt5", "PyQt6", "PySide2", "PySide6", "magicgui", "superqt", "napari.qt",
      "napari._qt", "napari.window", "napari._vispy")


def _modules():
    """Dotted names of the package's modules outside ``_qt/``."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        if parts[0] in ("_qt", "widgets"):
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
    assert "napari_moire._napari.results" in modules and "napari_moire.cli" in modules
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
