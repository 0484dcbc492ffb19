"""Shared fixtures of the widget tests: a viewer with a sample, a worker runner."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session", autouse=True)
def _compiled_loops():
    """Every compiled loop compiled (or loaded from numba's cache) in this process before
    the first widget test, so no widget starts a background warm-up: on a fresh install
    that is a minute, which a test's run would wait for (test_first_run.py runs a fresh
    install's first run, in a process of its own)."""
    from napari_moire._compiled import warm_up

    warm_up()


@pytest.fixture(autouse=True)
def _fresh_settings(tmp_path, monkeypatch):
    """Each test starts with the widgets' default parameters (nothing remembered)."""
    monkeypatch.setenv("NAPARI_MOIRE_SETTINGS", str(tmp_path / "settings"))


@pytest.fixture
def notifications(monkeypatch):
    """Messages the widgets send to napari's notifications, by kind."""
    import napari.utils.notifications as notes

    sent = {"error": [], "warning": [], "info": []}
    for kind in sent:
        monkeypatch.setattr(notes, f"show_{kind}", sent[kind].append)
    return sent


@pytest.fixture
def viewer_with(make_napari_viewer):
    """``viewer_with("two_regions")``: a viewer with a napari-moire sample opened."""

    def make(sample: str | None = None, **kwargs):
        viewer = make_napari_viewer(**kwargs)
        if sample is not None:
            viewer.open_sample("napari-moire", sample)
        return viewer

    return make


@pytest.fixture
def run_widget(qtbot):
    """Press the widget's Run button as a user would and wait for its worker to finish."""

    def run(widget, timeout: int = 30000):
        widget.run_button.native.click()
        qtbot.waitUntil(lambda: widget.worker is None, timeout=timeout)
        return widget.output

    return run


@pytest.fixture
def freeze():
    """``check = freeze(viewer)`` copies every layer's data; ``check()`` asserts it is intact."""

    def take(viewer):
        before = {layer.name: np.array(layer.data, copy=True) for layer in viewer.layers}

        def check():
            for name, data in before.items():
                assert name in viewer.layers, f"layer {name!r} disappeared"
                np.testing.assert_array_equal(np.asarray(viewer.layers[name].data), data)

        return check

    return take
