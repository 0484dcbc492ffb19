"""Cancel stops the Measure and Pipeline workers inside measure_disparity at 2048², within a
second: the core reports its steps to the widgets' cancel check (``progress=``)."""

import time

import pytest

from napari_moire import random_dots
from napari_moire._qt.measure import MeasureWidget
from napari_moire._qt.pipeline import PipelineWidget

# The step each widget yields just before it calls measure_disparity.
CASES = [(MeasureWidget, "right image as dots"), (PipelineWidget, "superimposed")]


@pytest.mark.parametrize("widget_type, before_measuring", CASES)
def test_cancel_inside_the_measurement_stops_the_worker_within_a_second(
        widget_type, before_measuring, make_napari_viewer, qtbot, notifications):
    viewer = make_napari_viewer()
    scene = random_dots((2048, 2048 + 3), seed=1)
    viewer.add_image(scene[:, :2048], name="left")
    viewer.add_image(scene[:, 3:], name="right")
    widget = widget_type(viewer)
    steps, finished, cancelled = [], [], []

    def on_step(message):
        steps.append(message)
        if message == before_measuring:  # the worker is in measure_disparity now
            cancelled.append(time.perf_counter())
            widget.cancel_button.native.click()

    worker = widget.run()
    worker.yielded.connect(on_step)
    worker.finished.connect(lambda: finished.append(time.perf_counter()))
    qtbot.waitUntil(lambda: bool(finished), timeout=120000)
    assert cancelled, f"never reached {before_measuring!r}: {steps}"
    assert finished[0] - cancelled[0] < 1.0, \
        f"the worker ran on {finished[0] - cancelled[0]:.2f} s after Cancel"
    assert "measured" not in steps  # stopped inside the measurement, not after it
    qtbot.wait(100)
    assert "left disparity" not in viewer.layers
    assert widget.status.value.startswith("cancelled")
    assert not notifications["error"]
