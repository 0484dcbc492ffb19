"""The frame every napari-moire dock widget shares.

A :class:`StageWidget` is a magicgui ``Container`` with

- input layer pickers (kept in sync with the viewer's layer list; each starts on
  the layer a user means: the selected layer if it fits, else the newest layer of
  the right kind, and follows the layer list until the user picks one),
- parameters whose defaults come from the core functions' signatures
  (:mod:`.fields`), remembered between runs and sessions (a small JSON file per
  widget in the user's config folder), with **Reset to defaults** and a ``•``
  after the label of every value that differs from its default,
- **Run** / **Cancel** buttons, a progress bar and a status line,

and it runs its *steps* — a generator function of plain arguments that yields a
message after each step and returns a :class:`~.._napari.layers.StageOutput`
(:mod:`.._napari.steps`) — in a napari ``thread_worker`` (progress also shows in
napari's activity dock).
**Cancel** takes effect at once: the widget is free again, the run's result is
discarded, and the worker stops at its next step boundary or the next
:func:`~.._napari.steps.check_cancelled` of a core progress callback.
Input errors from the core (``ValueError`` / ``TypeError``) become napari
notifications, never tracebacks.

When a widget opens, the compiled loops of its core functions (``compiles``) start
compiling in a child process (:func:`~.._compiled.background_warm_up`; tens of
seconds once after an install, then loaded from numba's cache): a Run started
meanwhile waits for them, and Cancel ends that wait at once.

A new widget subclasses it, passes its widgets to ``__init__`` and sets
``steps``; override :meth:`arguments` to translate widget values. A widget with a
``table`` attribute (a :class:`~.table.ResultsTable`) gets its rows filled.
"""

from __future__ import annotations

import inspect
import json
import os
import threading
from functools import partial
from pathlib import Path

from magicgui.widgets import ComboBox, Container, Label, ProgressBar, PushButton, Select

from .._compiled import background_warm_up
from .._napari.layers import StageOutput, add_outputs, is_moire, is_output, layer_kind
from .._napari.steps import Cancelled, after_warm_up, cancellable, run_steps, warm_up_steps
from .fields import core_value, form, form_fields
from .table import ResultsTable

__all__ = ["StageWidget", "form_inputs", "layer_picker", "layers_picker", "prefer_left",
           "prefer_right", "prefer_moire", "prefer_named", "settings_dir"]

#: Marker appended to the label of a parameter that differs from its default.
CHANGED = " •"
_UNSET = object()


def settings_dir() -> Path:
    """Where widgets remember their parameters (``$NAPARI_MOIRE_SETTINGS`` overrides it)."""
    override = os.environ.get("NAPARI_MOIRE_SETTINGS")
    if override:
        return Path(override)
    import platformdirs

    return Path(platformdirs.user_config_dir("napari-moire"))


# -- which layer a picker starts on ---------------------------------------------------------
def _newest_first(layers, wanted):
    return [layer for layer in reversed(layers) if wanted(layer)]


def _rank(layers, selected, fits, prefer, *, last_selected=False) -> list:
    """`layers` ordered: selected that fit, then preferred (newest first), then the rest."""
    chosen = [layer for layer in layers if layer in selected and fits(layer)]
    if last_selected:
        chosen = chosen[::-1]
    ordered = chosen + _newest_first(layers, lambda layer: fits(layer) and prefer(layer))
    ordered += [layer for layer in layers if fits(layer)]
    ordered += layers
    unique = []
    for layer in ordered:
        if layer not in unique:
            unique.append(layer)
    return unique


def _named(layer, prefix) -> bool:
    return layer.name.lower().startswith(prefix)


def _pair_selection(layers, selected, fits):
    """The selected layers that fit, when a pair (two or more) is selected; else none.

    napari selects each new layer, so one selected layer says little about a pair."""
    chosen = [layer for layer in layers if layer in selected and fits(layer)]
    return chosen if len(chosen) >= 2 else []


def prefer_left(layers: list, selected=()) -> list:
    """Left-image picker: the first of a selected pair, else the newest "left…" layer,
    else the first input image."""
    def fits(layer):
        return not is_moire(layer) and not _named(layer, "right")

    return _rank(layers, _pair_selection(layers, selected, fits), fits,
                 lambda layer: _named(layer, "left"))


def prefer_right(layers: list, selected=()) -> list:
    """Right-image picker: the last of a selected pair, else the newest "right…" layer,
    else the second input image."""
    def fits(layer):
        return not is_moire(layer) and not _named(layer, "left")

    pair = _pair_selection(layers, selected, fits)
    ranked = _rank(layers, pair, fits, lambda layer: _named(layer, "right"),
                   last_selected=True)
    if not pair and not any(_named(layer, "right") for layer in layers):
        inputs = [layer for layer in layers if not is_output(layer)] or layers
        ranked = inputs[1:2] + [layer for layer in ranked if layer not in inputs[1:2]]
    return ranked


def prefer_moire(layers: list, selected=()) -> list:
    """Moiré picker: a selected Moiré layer, else the newest Moiré layer."""
    return _rank(layers, selected, is_moire, lambda layer: True)


def prefer_named(word: str):
    """Order: the newest layer whose name contains `word`, else the selected layer, else
    the newest layer."""
    def order(layers, selected=()):
        named = _newest_first(layers, lambda layer: word in layer.name.lower())
        rest = _rank(layers, selected, lambda layer: True, lambda layer: True)
        return named + [layer for layer in rest if layer not in named]

    return order


def prefer_inputs(layers: list, selected=()) -> list:
    """A selected layer, else the newest layer the plugin did not make."""
    return _rank(layers, selected, lambda layer: True, lambda layer: not is_output(layer))


def _ordered(order, layers, selected):
    if order is None:
        return layers
    if len(inspect.signature(order).parameters) > 1:
        return order(layers, selected)
    return order(layers)


def layer_picker(viewer, name: str, kinds=("image",), *, optional: bool = False,
                 none_first: bool = False, label: str | None = None, tooltip: str = "",
                 order=prefer_inputs) -> ComboBox:
    """A drop-down of the viewer's layers of the given types.

    Parameters
    ----------
    kinds : tuple of str
        napari layer type strings (``"image"``, ``"labels"``, ``"points"``).
    optional : bool
        Offer "none" (value ``None``), as the last choice (so the picker starts on
        the first layer of its type) or, with `none_first`, as the first.
    order : callable, optional
        ``order(layers, selected) -> layers``: the first one is the picker's
        default (e.g. :func:`prefer_left`); ``order(layers)`` is accepted too.
    """

    def choices(_widget=None):
        layers = [layer for layer in viewer.layers if layer_kind(layer) in kinds]
        selected = [layer for layer in viewer.layers.selection if layer in layers]
        options = [(layer.name, layer) for layer in _ordered(order, layers, selected)]
        if optional:
            options.insert(0 if none_first else len(options), ("none", None))
        return options

    picker = ComboBox(name=name, label=label or name.replace("_", " "), choices=choices,
                      tooltip=tooltip)
    picker._napari_moire_choices = choices
    return picker


def layers_picker(viewer, name: str, kinds=("image",), *, label: str | None = None,
                  tooltip: str = "") -> Select:
    """A multiple-choice list of the viewer's layers of the given types."""

    def choices(_widget=None):
        return [(layer.name, layer) for layer in viewer.layers if layer_kind(layer) in kinds]

    return Select(name=name, label=label or name.replace("_", " "), choices=choices,
                  tooltip=tooltip)


def _order(name: str):
    """The picker order a form names: inputs, left, right, moire or named:WORD."""
    if name.startswith("named:"):
        return prefer_named(name.split(":", 1)[1])
    return {"inputs": prefer_inputs, "left": prefer_left, "right": prefer_right,
            "moire": prefer_moire}[name]


def form_inputs(viewer, name: str) -> list:
    """The layer pickers of form `name` of ``forms.toml``, in its order."""
    pickers = []
    for key, spec in form(name)[0].items():
        kinds = tuple(spec.get("kinds", ("image",)))
        common = {"label": spec.get("label"), "tooltip": spec.get("tooltip", "")}
        if spec.get("many"):
            pickers.append(layers_picker(viewer, key, kinds, **common))
            continue
        pickers.append(layer_picker(viewer, key, kinds, optional=spec.get("optional", False),
                                    none_first=spec.get("none_first", False),
                                    order=_order(spec.get("order", "inputs")), **common))
    return pickers


class StageWidget(Container):
    """Base of the dock widgets (see the module docstring)."""

    #: Title of the progress bar in napari's activity dock.
    title = "napari-moire"
    #: Number of messages the steps yield (the length of the progress bar); override
    #: :meth:`step_count` when it depends on the arguments.
    n_steps = 1
    #: Its table in forms.toml (the pickers and the fields).
    form = ""
    #: The core function whose defaults the fields take.
    core = None
    #: The core functions whose compiled loops the runs need (names of
    #: ``napari_moire._compiled.WARM_UPS``), compiled in the background when it opens.
    compiles: tuple = ()
    #: Choices of the form's ``estimator`` builder, and of its ``choices = "name"`` fields.
    estimators = ()
    choices: dict = {}
    #: Name of the widget's ResultsTable (and its default CSV file name); none: no table.
    table_name = ""
    table = None

    @staticmethod
    def steps(**arguments):  # pragma: no cover - every subclass sets it
        raise NotImplementedError

    def __init__(self, napari_viewer, extra=(), actions=()):
        viewer = self.viewer = napari_viewer
        self.worker = None
        self._cancel_event = None
        self.output: StageOutput | None = None
        if self.table_name:
            self.table = ResultsTable(self.table_name)
            extra = [*extra, self.table]
        self.inputs = Container(widgets=form_inputs(viewer, self.form), name="inputs")
        self.parameters = Container(
            widgets=form_fields(self.form, self.core, self.steps, estimators=self.estimators,
                                choices=self.choices), name="parameters")
        self.run_button = PushButton(text="Run", name="run",
                                     tooltip="Compute, off the GUI thread, and show the result")
        self.cancel_button = PushButton(text="Cancel", name="cancel", enabled=False,
                                        tooltip="Stop now; nothing is added")
        self.reset_button = PushButton(text="Reset to defaults", name="reset",
                                       tooltip="Every parameter back to its default "
                                               "(a • marks the ones that differ)")
        buttons = Container(widgets=[self.run_button, self.cancel_button, self.reset_button],
                            layout="horizontal", labels=False, name="buttons")
        self.progress = ProgressBar(value=0, min=0, max=self.n_steps, name="progress",
                                    visible=False)
        self.status = Label(value="", name="status")
        self.status.native.setWordWrap(True)
        super().__init__(
            widgets=[self.inputs, self.parameters, *actions, buttons, self.progress,
                     self.status, *extra],
            labels=False,
        )
        self.native.setMinimumWidth(380)
        self.defaults = {w.name: w.value for w in self.parameters}
        self._labels = {w.name: w.label for w in self.parameters}
        self._auto, self._pinned = {}, set()
        self.run_button.changed.connect(self.run)
        self.cancel_button.changed.connect(self.cancel)
        self.reset_button.changed.connect(self.reset_defaults)
        self._load_settings()
        self._mark_changed()
        self.parameters.changed.connect(self._on_parameter)
        self._closed = False
        events = viewer.layers.events
        self._layer_events = (events.inserted, events.removed, events.reordered,
                              events.renamed)
        self._layer_events += (viewer.layers.selection.events.changed,)
        for event in self._layer_events:
            event.connect(self.reset_choices)
        self.native.destroyed.connect(self._on_destroyed)
        self.reset_choices()
        background_warm_up(*self.compiles)

    def _on_destroyed(self, *_):
        """The dock (or the viewer) was closed: stop listening, stop the worker."""
        self._closed = True
        for event in self._layer_events:
            event.disconnect(self.reset_choices)
        self.cancel()

    # -- pickers ------------------------------------------------------------------------
    def reset_choices(self, *_):
        """Refresh the pickers. One the user has set, or a run has used, keeps its layer
        while it exists; the others follow the layer a user means (selection, newest)."""
        super().reset_choices()
        for picker in self.inputs:
            choices = getattr(picker, "_napari_moire_choices", None)
            if choices is None:
                continue
            options = [value for _, value in choices()]
            auto = self._auto.get(picker.name, _UNSET)
            if auto is not _UNSET and picker.value is not auto and any(
                    value is auto for value in options):
                self._pinned.add(picker.name)  # the user chose this one
            if picker.name in self._pinned and any(value is picker.value for value in options):
                continue
            self._pinned.discard(picker.name)
            if options and options[0] is not None:
                picker.value = options[0]
            self._auto[picker.name] = picker.value

    # -- parameters remembered between runs -----------------------------------------------
    @property
    def _settings_file(self) -> Path:
        return settings_dir() / f"{type(self).__name__}.json"

    def _on_parameter(self, *_):
        self._mark_changed()
        self._save_settings()

    def changed_parameters(self) -> list[str]:
        """Names of the parameters whose value differs from the default."""
        return [w.name for w in self.parameters if w.value != self.defaults[w.name]]

    def _mark_changed(self):
        changed = set(self.changed_parameters())
        for widget in self.parameters:
            label = self._labels[widget.name] + (CHANGED if widget.name in changed else "")
            if widget.label != label:
                widget.label = label
        self.reset_button.enabled = bool(changed)

    def reset_defaults(self, *_):
        """Every parameter back to its default (from the core's signatures)."""
        with self.parameters.changed.blocked():
            for widget in self.parameters:
                widget.value = self.defaults[widget.name]
        self._mark_changed()
        self._save_settings()
        self.parameters.changed.emit(self.parameters)

    def _save_settings(self, *_):
        values = {w.name: w.value for w in self.parameters
                  if isinstance(w.value, (bool, int, float, str))}
        try:
            self._settings_file.parent.mkdir(parents=True, exist_ok=True)
            self._settings_file.write_text(json.dumps(values, indent=1))
        except OSError:  # a read-only home must not break the widget
            pass

    def _load_settings(self):
        path = self._settings_file
        try:
            text = path.read_text()
        except OSError:
            return
        try:
            values = json.loads(text)
        except ValueError:
            values = None
        if not isinstance(values, dict):
            self._notify_warning(f"remembered settings in {path} are not readable "
                                 f"({text[:40].strip()!r}): ignored, defaults used")
            return
        bad = []
        for widget in self.parameters:
            if widget.name not in values:
                continue
            value, default = values[widget.name], self.defaults[widget.name]
            if not isinstance(widget, ComboBox) and type(value) is not type(default) and not (
                    type(value) is int and isinstance(default, float)):
                bad.append(widget.name)
                continue
            try:
                widget.value = value
            except (ValueError, TypeError):
                bad.append(widget.name)
        if bad:
            self._notify_warning(f"remembered {', '.join(bad)} in {path} not usable: "
                                 "ignored, defaults used")

    # -- running ------------------------------------------------------------------------
    def arguments(self) -> dict:
        """Keyword arguments of :attr:`steps`, from the widgets (GUI thread)."""
        values = {w.name: core_value(w) for w in self.parameters}
        return {**self.inputs.asdict(), **values}

    def step_count(self, arguments: dict) -> int:
        """How many messages :attr:`steps` will yield for these arguments."""
        return self.n_steps

    def check_work(self, arguments: dict) -> None:
        """Refuse (``ValueError``) arguments whose work the machine cannot do; no-op here."""

    def input_layers(self) -> list:
        """The layers this run reads (never updated in place)."""
        layers = []
        for widget in self.inputs:
            values = widget.value if isinstance(widget.value, (list, tuple)) else [widget.value]
            layers += [value for value in values if layer_kind(value)]
        return layers

    def run(self, *_):
        """Start the computation in a worker thread; return the worker (None if refused)."""
        from napari.qt.threading import create_worker

        if self.worker is not None:
            self._notify_warning("already running: wait for it or press Cancel")
            return None
        try:
            arguments = self.arguments()
            self.check_work(arguments)
        except (ValueError, TypeError) as exc:
            self._on_error(exc)
            return None
        self._save_settings()
        protect = self.input_layers()
        total = self.step_count(arguments) + warm_up_steps(self.compiles)
        event = threading.Event()
        worker = create_worker(
            cancellable, event, partial(after_warm_up, self.steps, self.compiles), arguments,
            _progress={"total": total, "desc": self.title},
            _start_thread=False, _ignore_errors=True,
        )
        worker.yielded.connect(lambda message: self._on_step(worker, message))
        worker.returned.connect(lambda output: self._on_returned(worker, output, protect))
        worker.errored.connect(lambda exc: self._on_worker_error(worker, exc))
        worker.aborted.connect(lambda: self._on_aborted(worker))
        worker.finished.connect(lambda: self._on_finished(worker))
        self.worker = worker
        self._cancel_event = event
        self.output = None
        self.progress.max = total
        self.progress.value = 0
        self.progress.visible = True
        self.run_button.enabled = False
        self.cancel_button.enabled = True
        self.status.value = "running…"
        worker.start()
        return worker

    def run_blocking(self) -> StageOutput | None:
        """Run in the calling thread (scripts, notebooks) and show the result; return it."""
        try:
            arguments = self.arguments()
            self.check_work(arguments)
            output = run_steps(after_warm_up(self.steps, self.compiles, **arguments))
        except (ValueError, TypeError) as exc:
            self._on_error(exc)
            return None
        self._present(output, self.input_layers())
        return output

    def cancel(self, *_):
        """Stop the run now: the widget is free at once and nothing of the run is added."""
        worker = self.worker
        if worker is None:
            return
        self._cancel_event.set()
        worker.quit()
        self._idle()
        if not self._closed:
            self.status.value = "cancelled: nothing was added"

    def _idle(self):
        self.worker = None
        if self._closed:
            return
        self.run_button.enabled = True
        self.cancel_button.enabled = False
        self.progress.visible = False

    def _on_step(self, worker, message):
        if self._closed or worker is not self.worker:
            return
        self.progress.value = min(self.progress.value + 1, self.progress.max)
        self.status.value = str(message)

    def _on_returned(self, worker, output, protect):
        if worker is self.worker:
            self._present(output, protect)

    def _on_worker_error(self, worker, exc):
        if worker is self.worker and not isinstance(exc, Cancelled):
            self._on_error(exc)

    def _present(self, output: StageOutput, protect):
        if self._closed:
            return
        # the inputs of a run stay chosen: the widget's own new layers do not take over
        self._pinned.update(picker.name for picker in self.inputs
                            if hasattr(picker, "_napari_moire_choices"))
        try:
            self.present(output, protect)
        except (ValueError, TypeError) as exc:  # e.g. napari refusing a layer's metadata
            self._on_error(exc)
            return
        self.output = output
        self.status.value = output.message
        if output.notice:
            from napari.utils.notifications import show_info

            show_info(f"napari-moire: {output.notice}")

    def present(self, output: StageOutput, protect=()):
        """Put the output in the viewer, and its rows in the widget's table."""
        add_outputs(self.viewer, output.layers, protect=protect)
        if self.table is not None:
            self.table.set_rows(output.rows)

    def _on_aborted(self, worker):
        if worker is self.worker and not self._closed:
            self.status.value = "cancelled: nothing was added"

    def _on_finished(self, worker):
        if worker is self.worker:
            self._idle()

    def _on_error(self, exc):
        if isinstance(exc, (ValueError, TypeError)):
            message = str(exc)
        else:
            message = f"unexpected {type(exc).__name__}: {exc}"
        if self._closed:
            return
        self.status.value = f"error: {message}"
        from napari.utils.notifications import show_error

        show_error(f"napari-moire: {message}")

    def _notify_warning(self, message: str):
        from napari.utils.notifications import show_warning

        self.status.value = message
        show_warning(f"napari-moire: {message}")
