"""The widgets' forms (forms.toml): one per widget, each the signature of its steps."""

from __future__ import annotations

import importlib
import inspect

import pytest

from napari_moire._qt.fields import _forms, form

WIDGETS = [("convert", "ConvertWidget"), ("superimpose", "SuperimposeWidget"),
           ("detect", "DetectWidget"), ("measure", "MeasureWidget"),
           ("pipeline", "PipelineWidget"), ("stereo", "StereoWidget"),
           ("match", "MatchWidget"), ("explorer", "ExplorerWidget")]


def _class(module, name):
    return getattr(importlib.import_module(f"napari_moire._qt.{module}"), name)


@pytest.mark.parametrize("module, name", WIDGETS)
def test_a_widget_passes_its_steps_every_parameter_and_nothing_else(module, name,
                                                                    make_napari_viewer):
    widget = _class(module, name)(make_napari_viewer())
    steps = inspect.signature(widget.steps).parameters
    assert set(widget.arguments()) == set(steps)
    inputs, parameters = form(widget.form)
    assert [w.name for w in widget.inputs] == list(inputs)
    assert [w.name for w in widget.parameters] == list(parameters)
    for field in widget.parameters:  # every field says what it is
        assert field.tooltip, (name, field.name)


def test_every_form_is_a_widgets_and_shared_entries_are_used():
    forms = _forms()
    used = {_class(module, name).form for module, name in WIDGETS}
    assert set(forms) - {"shared"} == used
    for part in ("inputs", "parameters"):
        for key in forms["shared"][part]:
            assert any(key in forms[f].get(part, {}) for f in used), key


def test_a_form_entry_is_its_shared_entry_overridden():
    _inputs, parameters = form("detect")
    shared = _forms()["shared"]["parameters"]["angle"]
    assert parameters["angle"]["step"] == shared["step"]  # from shared
    assert parameters["angle"]["maximum"] == 89.0 != shared["maximum"]  # its own
