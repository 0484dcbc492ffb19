"""Parameter fields whose defaults are the core functions' own (``inspect.signature``).

The library, the widgets and the CLI then agree on every default, and a default
changed in the core (or a new estimator's) reaches the widgets by itself. A core
default of ``None`` ("the function decides") is shown as a sentinel value, labelled
with `auto_text`, that :func:`core_value` turns back into ``None``.

Each widget's form — its pickers and fields, their labels, ranges and tooltips —
is one table in ``forms.toml`` (:func:`form`); :func:`form_fields` builds the
fields of a form, at the defaults of the core function and the widget's steps.
"""

from __future__ import annotations

import tomllib
from functools import cache
from importlib.resources import files

from magicgui.widgets import CheckBox, ComboBox, FloatSlider, FloatSpinBox, LineEdit, SpinBox

from .._napari.steps import core_defaults

__all__ = ["core_choice", "core_field", "core_value",
           "estimator_fields", "form", "form_fields"]


def core_field(func, name: str, *, label: str, tooltip: str, minimum, maximum, step=None,
               decimals: int | None = None, none_value=None, auto_text: str = ""):
    """A spin box (check box for booleans) for parameter `name` of `func`, at its default.

    Parameters
    ----------
    minimum, maximum, step
        Range of the field; it is widened to hold the default if need be.
    none_value
        For a default of ``None``: the field value that stands for it (default
        `minimum`); shown as `auto_text` when it is the minimum.
    """
    return field_at(name, core_defaults(func)[name], label=label, tooltip=tooltip,
                    minimum=minimum, maximum=maximum, step=step, decimals=decimals,
                    none_value=none_value, auto_text=auto_text)


def field_at(name: str, default, *, label: str, tooltip: str, minimum=None, maximum=None,
             step=None, decimals: int | None = None, none_value=None, auto_text: str = ""):
    """The field of :func:`core_field` for parameter `name` at `default` (a text box for a
    string, a check box for a boolean, else a spin box or a drop-down)."""
    if isinstance(default, str):
        return LineEdit(name=name, label=label, value=default, tooltip=tooltip)
    if isinstance(default, bool):
        return CheckBox(name=name, label=label, value=default, tooltip=tooltip)
    if default is None and isinstance(minimum, int) and isinstance(maximum, int) and \
            maximum - minimum <= 40:
        choices = [(auto_text or "auto", None)] + [(str(v), v) for v in
                                                   range(minimum, maximum + 1)]
        return ComboBox(name=name, label=label, choices=choices, value=None, tooltip=tooltip)
    sentinel = None
    if default is None:
        sentinel = minimum if none_value is None else none_value
        default = sentinel
    integer = isinstance(default, int) and isinstance(minimum, int) and isinstance(maximum, int)
    kind = SpinBox if integer else FloatSpinBox
    options = {"step": step} if step is not None else {}
    widget = kind(name=name, label=label, value=default, min=min(minimum, default),
                  max=max(maximum, default), tooltip=tooltip, **options)
    if decimals is not None and not integer:
        widget.native.setDecimals(decimals)
    if sentinel is not None:
        widget._napari_moire_none = sentinel
        if auto_text and sentinel == widget.min:
            widget.native.setSpecialValueText(auto_text)
    return widget


def core_value(widget):
    """The value `widget` passes to the core (``None`` for an "auto" field at its sentinel)."""
    value = widget.value
    sentinel = getattr(widget, "_napari_moire_none", None)
    if sentinel is not None and value == sentinel:
        return None
    return value


def core_choice(func, name: str, choices, *, label: str, tooltip: str) -> ComboBox:
    """A drop-down of `choices` for parameter `name` of `func`, at its default."""
    return ComboBox(name=name, label=label, choices=list(choices),
                    value=core_defaults(func)[name], tooltip=tooltip)


def estimator_fields(func, choices) -> tuple[ComboBox, FloatSpinBox]:
    """The estimator drop-down of `func` and its Hough-threshold field.

    The threshold starts on "auto", which passes ``None``: the core then uses the
    estimator's own default (:data:`napari_moire.hough.THRESHOLDS`), shown in the
    field as "auto (25 lines)"; for an estimator that takes none the field is off,
    back on "auto".
    """
    from ..hough import THRESHOLDS

    estimator = core_choice(
        func, "estimator", choices, label="estimator",
        tooltip="How the ring centre is estimated: paper = the paper's accumulator peak; "
                "subpixel-peak = its centroid; moire = fitted to the dots of the Moiré image; "
                "pairs = fitted to the dot pairs of the two images (the most accurate)")
    threshold = core_field(
        func, "threshold", label="threshold (lines)", minimum=-1.0, maximum=10000.0, step=1.0,
        none_value=-1.0, auto_text="auto",
        tooltip="Least number of local lines crossing at a centre; auto = the estimator's "
                "default (" + ", ".join(f"{k} {v:g}" for k, v in THRESHOLDS.items()) + ")")

    def follow(value=None):
        value = estimator.value if value is None else value
        threshold.enabled = value in THRESHOLDS
        if not threshold.enabled:
            threshold.value = threshold.min  # "auto": None
        text = f"auto ({THRESHOLDS[value]:g} lines)" if value in THRESHOLDS else "not used"
        threshold.native.setSpecialValueText(text)

    estimator.changed.connect(follow)
    follow()
    return estimator, threshold


@cache
def _forms() -> dict:
    return tomllib.loads(files(__package__).joinpath("forms.toml").read_text("utf-8"))


def form(name: str) -> tuple[dict, dict]:
    """The inputs and parameters of form `name` of ``forms.toml``, in order, each entry
    on top of the ``shared`` entry of its name."""
    forms = _forms()
    shared, own = forms["shared"], forms[name]
    return tuple({key: {**shared.get(part, {}).get(key, {}), **spec}
                  for key, spec in own.get(part, {}).items()}
                 for part in ("inputs", "parameters"))


def form_fields(name: str, core, steps, *, estimators=(), choices=None) -> list:
    """The parameter fields of form `name`, in its order.

    A field's default is `core`'s for a parameter of the core function, else the
    `steps` signature's (a field only the widget has), else the form's ``value``.
    `estimators` are the choices of an ``estimator`` builder (it makes the estimator
    drop-down and the ``threshold`` field, placed where the form lists it);
    `choices` maps the name a form gives as ``choices = "name"`` to its values.
    """
    defaults = {**core_defaults(steps), **core_defaults(core)}
    fields, made = [], {}
    for key, spec in form(name)[1].items():
        spec = dict(spec)
        if spec.pop("builder", None) == "estimator":
            made["estimator"], made["threshold"] = estimator_fields(core, estimators)
        if key in made:
            fields.append(made[key])
            continue
        default = defaults.get(key, spec.pop("value", None))
        label = spec.pop("label", key.replace("_", " "))
        options = spec.pop("choices", None)
        if options is not None:
            options = (choices or {})[options] if isinstance(options, str) else \
                [tuple(option) for option in options]
            fields.append(ComboBox(name=key, label=label, choices=list(options), value=default,
                                   tooltip=spec.get("tooltip", "")))
        elif spec.pop("slider", False):
            slider = FloatSlider(name=key, label=label, value=default, min=spec["minimum"],
                                 max=spec["maximum"], step=spec.get("step"),
                                 tooltip=spec.get("tooltip", ""))
            slider.native.setMinimumWidth(spec.get("width", 0))
            fields.append(slider)
        else:
            fields.append(field_at(key, default, label=label, tooltip=spec.pop("tooltip", ""),
                                   **spec))
    return fields
