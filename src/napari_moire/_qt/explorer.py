"""Moiré explorer: drag the rotation centre and the angle, watch the rings and their centre.

The paper's idea made tangible: rotating the right image about a point c and
superimposing it on the left gives circular rings around the fixed point
q* = c + (I − A⁻¹)⁻¹ δ (docs/method.md §4). Drag the ``rotation centre`` point or the
angle slider: the rings move, the detected ring centre follows them, and the
disparity it implies stays the same — the disparity is a property of the pair, the
centre only of where it is looked at from.

The detection runs in a napari ``thread_worker``, so the slider never waits for it:
one detection at a time, the newest request waiting for it (a newer angle, centre or
shift replaces a waiting one), and a result is shown only when it belongs to the
newest request — never one of an older Moiré over a newer one. Closing the widget
(or the viewer) drops the waiting request and asks the running one to quit: its search
(one call, a fraction of a second at 512²) runs to its end in its thread, and its
answer is dropped.
"""

from __future__ import annotations

import time

import numpy as np
from magicgui.widgets import CheckBox

from .. import find_ring_centers
from .._napari.layers import add_outputs, image_array, label_layer, layer_shape, moire_info
from .._napari.results import ring_center_layers, ring_center_records
from .._napari.superimpose import rotation_center
from .superimpose import SuperimposeWidget

__all__ = ["ExplorerWidget"]

#: Name of the Points layer the explorer creates for the rotation centre.
CENTRE_LAYER = "rotation centre"


class ExplorerWidget(SuperimposeWidget):
    """The Superimpose widget with a draggable rotation centre and live ring detection."""

    title = "Moiré explorer"
    compiles = ("superimpose", "find_ring_centers")

    def __init__(self, napari_viewer):
        super().__init__(napari_viewer)
        self.detect = CheckBox(name="detect", label="find the ring centre live", value=True,
                               tooltip="After every change, find the rings' centre (the "
                                       "rotation is known) and show the disparity it implies")
        self.append(self.detect)
        self._centre_layer = None
        self._detector = None  # the running detection's worker
        self._waiting = None  # the newest request, while one runs: (ticket, moire, info)
        self._ticket = 0  # the newest request's number
        self._last_warning = ""
        self._blocking = False  # run_blocking: detect in the calling thread
        self.last_detect_ms = float("nan")
        self.inputs.center_points.changed.connect(self._watch_centre)
        self.detect.changed.connect(self._on_detect_toggled)

    def run(self, *_):
        """Run; without a centre layer, first add a draggable ``rotation centre`` point."""
        self._ensure_centre()
        return super().run()

    def run_blocking(self):
        """As :meth:`run`, in the calling thread (scripts), the ring centre included."""
        self._ensure_centre()
        self._blocking = True
        try:
            return super().run_blocking()
        finally:
            self._blocking = False

    def _ensure_centre(self):
        if self.inputs.center_points.value is None and self.inputs.a.value is not None:
            try:
                self.add_centre_layer()
            except ValueError:  # not a 2-D image: the run says so
                pass

    def add_centre_layer(self):
        """A Points layer with one point at the fixed layer's centre, chosen as the centre."""
        a = self.inputs.a.value
        image_array(a)  # a 2-D image, or a clear error
        world = a.data_to_world(rotation_center(a))
        size = max(4.0, min(layer_shape(a)) / 25.0) * float(min(abs(a.scale[-2:])))
        points = self.viewer.add_points([world[-2:]], name=CENTRE_LAYER, size=size,
                                        face_color="magenta", border_color="white",
                                        symbol="disc")
        points.mode = "select"  # ready to be dragged
        self.inputs.center_points.value = points
        return points

    def _watch_centre(self, *_):
        layer = self.inputs.center_points.value
        if layer is self._centre_layer:
            return
        if self._centre_layer is not None:
            self._centre_layer.events.data.disconnect(self.render_live)
        self._centre_layer = layer
        if layer is not None:
            layer.events.data.connect(self.render_live)

    def _on_destroyed(self, *_):
        if self._centre_layer is not None:
            self._centre_layer.events.data.disconnect(self.render_live)
        self._ticket += 1  # nothing pending is shown, and nothing waiting starts
        self._waiting = None
        detector, self._detector = self._detector, None
        if detector is not None:  # its search ends in its thread; its answer is dropped
            detector.quit()
        super()._on_destroyed()

    def present(self, output, protect=()):
        super().present(output, protect)
        centre = self.inputs.center_points.value
        if centre is not None and centre in self.viewer.layers:  # above the Moiré: draggable
            self.viewer.layers.move(self.viewer.layers.index(centre), len(self.viewer.layers))
        if self.detect.value:
            self._detect(self.viewer.layers[output.layers[0][1]["name"]])

    def render_live(self, *_):
        layer = super().render_live()
        if layer is not None and self.detect.value:
            self._detect(layer)
        return layer

    @property
    def detecting(self) -> bool:
        """True while the newest request's ring centre is not shown yet."""
        return self._detector is not None

    def _detect(self, moire):
        """Find the ring centre of the live Moiré layer off the GUI thread, then show it.

        A request made while a detection runs waits for it, replacing any request
        waiting already; a result is shown only if no request came after its own.
        """
        if moire is None:
            return
        self._ticket += 1
        info, _problem = moire_info(moire)
        request = (self._ticket, moire, info, self.status.value, time.perf_counter())
        if self._blocking:
            try:
                rings = find_ring_centers(moire.data, 1, angle=self._angle(info))
            except (ValueError, TypeError) as exc:
                self._on_detect_error(request, exc)
                return
            self._on_rings(request, rings)
            return
        if self._detector is not None:
            self._waiting = request
            return
        self._start(request)

    def _shown_moire(self):
        """The Moiré layer of the last run, if it is still shown (None while a run works:
        its end detects)."""
        if self.output is None or self.worker is not None:
            return None
        name = self.output.layers[0][1]["name"]
        return self.viewer.layers[name] if name in self.viewer.layers else None

    @staticmethod
    def _angle(info):
        """The recorded rotation (known: only the centre is fitted), if the layer has one."""
        return None if info is None else info["angle"]

    def _on_detect_toggled(self, value):
        if value:  # the centre of the Moiré on screen, not of the next change only
            self._detect(self._shown_moire())
        else:  # nothing pending is shown any more
            self._ticket += 1
            self._waiting = None

    def _start(self, request):
        from napari.qt.threading import create_worker

        _ticket, moire, info, status, _start = request
        data = np.array(moire.data, copy=True)  # the thread's own, whatever the layer does
        worker = create_worker(find_ring_centers, data, 1, angle=self._angle(info),
                               _start_thread=False, _ignore_errors=True)
        worker.returned.connect(lambda rings: self._on_rings(request, rings))
        worker.errored.connect(lambda exc: self._on_detect_error(request, exc))
        worker.finished.connect(lambda: self._on_detect_finished(worker))
        self._detector = worker
        self.status.value = f"{status} · finding the ring centre…"
        worker.start()

    def _on_detect_finished(self, worker):
        if worker is not self._detector:
            return
        self._detector = None
        request, self._waiting = self._waiting, None
        if request is not None and not self._closed:
            self._start(request)

    def _current(self, request) -> bool:
        """Whether `request` is the newest one and its Moiré layer is still shown."""
        ticket, moire = request[:2]
        return ticket == self._ticket and not self._closed and moire in self.viewer.layers

    def _on_detect_error(self, request, exc):
        if not self._current(request):
            return
        status = request[3]
        if isinstance(exc, (ValueError, TypeError)):
            message = f"rings not searched: {exc}"
        else:
            message = f"rings not searched: unexpected {type(exc).__name__}: {exc}"
        self.status.value = f"{status} · {message}"
        if message != self._last_warning:  # once, not on every slider step
            self._last_warning = message
            from napari.utils.notifications import show_warning

            show_warning(f"napari-moire: {message}")

    def _on_rings(self, request, rings):
        """Show the ring centre of `request` (unless a newer request came)."""
        if not self._current(request):
            return
        _ticket, moire, info, status, start = request
        self._last_warning = ""
        layers = ring_center_layers(moire, rings, text=False, accumulator=False)
        rows = ring_center_records(rings, info)
        texts = [f"d = {row['disparity']:+.2f} px" if "disparity" in row
                 else f"{row['score']:.0f} lines" for row in rows]
        layers.append(label_layer(moire, f"{moire.name} ring centre labels", rings.centers,
                                  texts, "yellow"))
        add_outputs(self.viewer, layers, protect=self.input_layers())
        self.last_detect_ms = 1000 * (time.perf_counter() - start)
        if rings.found and texts:
            self.status.value = f"{status} · ring centre at row {rings.centers[0][0]:.1f}, " \
                                f"col {rings.centers[0][1]:.1f}: {texts[0]}"
        else:
            self.status.value = f"{status} · {rings.reason}"
