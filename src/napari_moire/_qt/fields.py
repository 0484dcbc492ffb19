"""Parameter fields whose defaults are the core functions' own (``inspect.signature``).

The library, the widgets and the CLI then agree on every default, and a default
changed in the core (or a new estimator's) reaches the widgets by itself. A core
default of ``None`` ("the function decides") is shown as a sentinel value, labelled
with `auto_text`, that :func:`core_value` turns back into ``None``.
"""

from __future__ import annotations

import inspect

from magicgui.widgets import CheckBox, ComboBox, FloatSpinBox, SpinBox

__all__ = ["core_choice", "core_defaults", "core_field", "core_value", "density_field",
           "estimator_fields"]


def core_defaults(func) -> dict:
    """Keyword defaults of `func`, by parameter name."""
    return {name: p.default for name, p in inspect.signature(func).parameters.items()
            if p.default is not inspect.Parameter.empty}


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
    default = core_defaults(func)[name]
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


def density_field(func) -> FloatSpinBox:
    """The dot-density field every widget shares, at `func`'s default."""
    return core_field(func, "density", label="density", minimum=0.001, maximum=0.5,
                      step=0.005, decimals=3,
                      tooltip="Fraction of pixels that become dots when a layer is a gray "
                              "image, 0–1 (0.05 = 5 %, the paper's value); dot layers are "
                              "used as they are")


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
