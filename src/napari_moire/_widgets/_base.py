"""The frame every napari-moire dock widget shares.

A :class:`StageWidget` is a magicgui ``Container`` with

- input layer pickers (kept in sync with the viewer's layer list),
- parameters, remembered between runs and sessions (a small JSON file per
  widget in the user's config folder),
- **Run** / **Cancel** buttons, a progress bar and a status line,

and it runs its *steps* — a generator function of plain arguments that yields a
message after each step and returns a :class:`~._layers.StageOutput` — in a
napari ``thread_worker`` (progress also shows in napari's activity dock).
Cancelling takes effect at the next step boundary and discards the result.
Input errors from the core (``ValueError`` / ``TypeError``) become napari
notifications, never tracebacks.

A new widget subclasses it, passes its widgets to ``__init__`` and sets
``steps``; override :meth:`arguments` to translate widget values, and
`present` to show more than the output layers (e.g. a table).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from magicgui.widgets import ComboBox, Container, Label, ProgressBar, PushButton, Select

from ._layers import StageOutput, add_outputs, layer_kind

__all__ = ["StageWidget", "layer_picker", "layers_picker", "prefer_left", "prefer_right",
           "run_steps", "settings_dir"]


def settings_dir() -> Path:
    """Where widgets remember their parameters (``$NAPARI_MOIRE_SETTINGS`` overrides it)."""
    override = os.environ.get("NAPARI_MOIRE_SETTINGS")
    if override:
        return Path(override)
    import platformdirs

    return Path(platformdirs.user_config_dir("napari-moire"))


def run_steps(steps) -> StageOutput:
    """Run a steps generator to the end in the calling thread; return its output."""
    while True:
        try:
            next(steps)
        except StopIteration as stop:
            return stop.value


def prefer_left(layers: list) -> list:
    """Layers named "left…" first (the default of a left-image picker)."""
    return sorted(layers, key=lambda layer: not layer.name.lower().startswith("left"))


def prefer_right(layers: list) -> list:
    """Layers named "right…" first; else the second layer first (the default of a right picker)."""
    rights = [layer for layer in layers if layer.name.lower().startswith("right")]
    if rights:
        return rights + [layer for layer in layers if layer not in rights]
    return layers[1:2] + layers[:1] + layers[2:]


def layer_picker(viewer, name: str, kinds=("image",), *, optional: bool = False,
                 none_first: bool = False, label: str | None = None, tooltip: str = "",
                 order=None) -> ComboBox:
    """A drop-down of the viewer's layers of the given types.

    Parameters
    ----------
    kinds : tuple of str
        napari layer type strings (``"image"``, ``"labels"``, ``"points"``).
    optional : bool
        Offer "none" (value ``None``), as the last choice (so the picker starts on
        the first layer of its type) or, with `none_first`, as the first.
    order : callable, optional
        ``order(layers) -> layers``: the first one is the picker's default
        (e.g. :func:`prefer_left`).
    """

    def choices(_widget=None):
        layers = [layer for layer in viewer.layers if layer_kind(layer) in kinds]
        if order is not None:
            layers = order(layers)
        options = [(layer.name, layer) for layer in layers]
        if optional:
            options.insert(0 if none_first else len(options), ("none", None))
        return options

    return ComboBox(name=name, label=label or name.replace("_", " "), choices=choices,
                    tooltip=tooltip)


def layers_picker(viewer, name: str, kinds=("image",), *, label: str | None = None,
                  tooltip: str = "") -> Select:
    """A multiple-choice list of the viewer's layers of the given types."""

    def choices(_widget=None):
        return [(layer.name, layer) for layer in viewer.layers if layer_kind(layer) in kinds]

    return Select(name=name, label=label or name.replace("_", " "), choices=choices,
                  tooltip=tooltip)


class StageWidget(Container):
    """Base of the dock widgets (see the module docstring)."""

    #: Title of the progress bar in napari's activity dock.
    title = "napari-moire"
    #: Number of messages the steps yield (the length of the progress bar); override
    #: :meth:`step_count` when it depends on the arguments.
    n_steps = 1

    @staticmethod
    def steps(**arguments):  # pragma: no cover - every subclass sets it
        raise NotImplementedError

    def __init__(self, viewer, inputs, parameters, extra=()):
        self.viewer = viewer
        self.worker = None
        self.output: StageOutput | None = None
        self.inputs = Container(widgets=list(inputs), name="inputs")
        self.parameters = Container(widgets=list(parameters), name="parameters")
        self.run_button = PushButton(text="Run", name="run",
                                     tooltip="Compute, off the GUI thread, and show the result")
        self.cancel_button = PushButton(text="Cancel", name="cancel", enabled=False,
                                        tooltip="Stop after the current step; nothing is added")
        buttons = Container(widgets=[self.run_button, self.cancel_button], layout="horizontal",
                            labels=False, name="buttons")
        self.progress = ProgressBar(value=0, min=0, max=self.n_steps, name="progress",
                                    visible=False)
        self.status = Label(value="", name="status")
        self.status.native.setWordWrap(True)
        super().__init__(
            widgets=[self.inputs, self.parameters, buttons, self.progress, self.status,
                     *extra],
            labels=False,
        )
        self.run_button.changed.connect(self.run)
        self.cancel_button.changed.connect(self.cancel)
        self._load_settings()
        self.parameters.changed.connect(self._save_settings)
        self._closed = False
        events = viewer.layers.events
        self._layer_events = (events.inserted, events.removed, events.reordered,
                              events.renamed)
        for event in self._layer_events:
            event.connect(self.reset_choices)
        self.native.destroyed.connect(self._on_destroyed)
        self.reset_choices()

    def _on_destroyed(self, *_):
        """The dock (or the viewer) was closed: stop listening, stop the worker."""
        self._closed = True
        for event in self._layer_events:
            event.disconnect(self.reset_choices)
        if self.worker is not None:
            self.worker.quit()

    # -- parameters remembered between runs -----------------------------------------------
    @property
    def _settings_file(self) -> Path:
        return settings_dir() / f"{type(self).__name__}.json"

    def _save_settings(self, *_):
        values = {w.name: w.value for w in self.parameters
                  if isinstance(w.value, (bool, int, float, str))}
        try:
            self._settings_file.parent.mkdir(parents=True, exist_ok=True)
            self._settings_file.write_text(json.dumps(values, indent=1))
        except OSError:  # a read-only home must not break the widget
            pass

    def _load_settings(self):
        try:
            values = json.loads(self._settings_file.read_text())
        except (OSError, ValueError):
            return
        for widget in self.parameters:
            if widget.name in values:
                try:
                    widget.value = values[widget.name]
                except (ValueError, TypeError):
                    pass

    # -- running ------------------------------------------------------------------------
    def arguments(self) -> dict:
        """Keyword arguments of :attr:`steps`, from the widgets (GUI thread)."""
        return {**self.inputs.asdict(), **self.parameters.asdict()}

    def step_count(self, arguments: dict) -> int:
        """How many messages :attr:`steps` will yield for these arguments."""
        return self.n_steps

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
        except (ValueError, TypeError) as exc:
            self._on_error(exc)
            return None
        self._save_settings()
        protect = self.input_layers()
        total = self.step_count(arguments)
        worker = create_worker(
            self.steps, **arguments,
            _progress={"total": total, "desc": self.title},
            _connect={"errored": self._on_error},
            _start_thread=False,
        )
        worker.yielded.connect(self._on_step)
        worker.returned.connect(lambda output: self._present(output, protect))
        worker.aborted.connect(self._on_aborted)
        worker.finished.connect(self._on_finished)
        self.worker = worker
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
            output = run_steps(self.steps(**arguments))
        except (ValueError, TypeError) as exc:
            self._on_error(exc)
            return None
        self._present(output, self.input_layers())
        return output

    def cancel(self, *_):
        if self.worker is not None:
            self.worker.quit()
            self.status.value = "cancelling: stops after the current step…"

    def _on_step(self, message):
        if self._closed:
            return
        self.progress.value = min(self.progress.value + 1, self.progress.max)
        self.status.value = str(message)

    def _present(self, output: StageOutput, protect):
        if self._closed:
            return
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
        """Put the output in the viewer (override to add tables and the like)."""
        add_outputs(self.viewer, output.layers, protect=protect)

    def _on_aborted(self):
        if not self._closed:
            self.status.value = "cancelled: nothing was added"

    def _on_finished(self):
        self.worker = None
        if self._closed:
            return
        self.run_button.enabled = True
        self.cancel_button.enabled = False
        self.progress.visible = False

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
