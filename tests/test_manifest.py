"""The npe2 manifest: valid (with imports), widgets in the Layers menu, in napari's menus."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

npe2 = pytest.importorskip("npe2")

#: The widgets of issue 3 (others, e.g. issue 4's disparity map, may join them).
WIDGETS = {"Moiré pipeline", "Convert to dots", "Superimpose", "Find ring centres",
           "Measure disparity / depth", "Match"}


def _manifest():
    return npe2.PluginManifest.from_distribution("napari-moire")


def test_npe2_validate_with_imports():
    exe = shutil.which("npe2")
    command = [exe] if exe else [sys.executable, "-m", "npe2"]
    done = subprocess.run([*command, "validate", "napari-moire", "--imports"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "valid" in (done.stdout + done.stderr).lower()


def test_contributions():
    manifest = _manifest()
    assert {str(c) for c in manifest.categories} == {"Image Processing", "Measurement"}
    assert {w.display_name for w in manifest.contributions.widgets} >= WIDGETS
    assert {s.key for s in manifest.contributions.sample_data} == {
        "random_dots", "two_regions", "camera", "motorcycle", "faces"}
    menus = manifest.contributions.menus
    in_menus = {item.command for items in menus.values() for item in items}
    assert in_menus == {w.command for w in manifest.contributions.widgets}
    assert set(menus) == {"napari/layers/filter", "napari/layers/measure"}


def test_every_command_imports():
    manifest = _manifest()
    for command in manifest.contributions.commands:
        module, _, name = command.python_name.partition(":")
        __import__(module)
        assert callable(getattr(sys.modules[module], name)), command.id


def _menu_titles(menu):
    titles = []
    for action in menu.actions():
        titles.append(action.text().replace("&", ""))
        if action.menu() is not None:
            titles += _menu_titles(action.menu())
    return titles


def test_widgets_in_plugins_and_layers_menus(make_napari_viewer):
    viewer = make_napari_viewer()
    window = viewer.window
    plugins = _menu_titles(window.plugins_menu)
    layers = _menu_titles(window.layers_menu)
    for name in {w.display_name for w in _manifest().contributions.widgets}:
        assert any(name in title for title in plugins), (name, plugins)
        assert any(name in title for title in layers), (name, layers)
    _dock, widget = window.add_plugin_dock_widget("napari-moire", "Find ring centres")
    assert type(widget).__name__ == "DetectWidget"


def _pyproject() -> dict:
    import tomllib
    from pathlib import Path

    return tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text("utf-8"))


def test_license_is_an_spdx_string_so_pip_install_warns_nothing():
    """setuptools ≥ 77 warns, at every install, about a ``license`` table or a
    ``License ::`` classifier; the SPDX string form is quiet."""
    project = _pyproject()["project"]
    assert isinstance(project["license"], str) and " " not in project["license"]
    assert not any(c.startswith("License ::") for c in project["classifiers"])
    requires = _pyproject()["build-system"]["requires"]
    assert any(r.replace(" ", "").startswith("setuptools>=") and
               int(r.split(">=")[1].split(".")[0]) >= 77 for r in requires)


def test_data_files_the_package_reads_are_package_data():
    """The manifest and the widget forms ship in the wheel (include-package-data is off)."""
    data = _pyproject()["tool"]["setuptools"]["package-data"]
    assert "napari.yaml" in data["napari_moire"]
    assert "forms.toml" in data["napari_moire._qt"]
    packages = _pyproject()["tool"]["setuptools"]["packages"]
    assert {"napari_moire._qt", "napari_moire._napari"} <= set(packages)
