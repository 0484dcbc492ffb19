"""Parameter fields whose defaults are the core functions' own (``inspect.signature``).

The library, the widgets and the CLI then agree on every default, and a default
changed in the core (or a new estimator's) reaches the widgets by itself. A core
default of ``None`` ("the function decides") is shown as a sentinel value, labelled
with `auto_text`, that :func:`core_value` turns back into ``None``.
"""

from __future__ import annotations

import inspect

from magicgui.widgets import CheckBox, ComboBox, FloatSpinBox, SpinBox

__all__ = ["core_defaults", "core_field", "core_value", "density_field"]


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
