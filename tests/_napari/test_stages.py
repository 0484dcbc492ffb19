"""The stages' steps and functions on layers, without a viewer (no Qt)."""

import threading
import tracemalloc

import numpy as np
import pytest
from napari.layers import Image

from napari_moire import match, random_dots
from napari_moire._napari.match import match_work
from napari_moire._napari.steps import Cancelled, cancellable, check_cancelled, run_steps


def _steps(n, pings=()):
    for k in range(n):
        for ping in pings:
            ping(k, n)
        yield f"step {k}"
    return "done"


def test_check_cancelled_is_a_no_op_outside_a_worker():
    check_cancelled()
    check_cancelled(3, 10)  # the core's progress(done, total) signature


def test_run_steps_returns_what_the_steps_return():
    assert run_steps(_steps(3)) == "done"


def test_cancellable_stops_at_the_next_boundary_or_check():
    event = threading.Event()
    run = cancellable(event, _steps, {"n": 5})
    assert next(run) == "step 0"
    event.set()
    with pytest.raises(Cancelled):
        next(run)
    # inside the steps too: a core progress callback stops the run between its own steps
    event = threading.Event()
    stopped = []

    def ping(done, total):
        if done == 2:
            event.set()
        stopped.append(done)
        check_cancelled(done, total)

    run = cancellable(event, _steps, {"n": 5, "pings": (ping,)})
    with pytest.raises(Cancelled):
        list(run)
    assert stopped == [0, 1, 2]


def test_a_cancelled_run_leaves_no_flag_on_its_thread():
    """A pool thread runs other work after a cancelled run: its check must not fire."""
    event = threading.Event()
    run = cancellable(event, _steps, {"n": 5})
    next(run)
    event.set()
    with pytest.raises(Cancelled):
        next(run)
    check_cancelled()  # the same thread, outside the run: nothing to cancel
    assert run_steps(cancellable(threading.Event(), _steps, {"n": 2})) == "done"


def test_match_work_estimate_is_the_measured_order():
    """The estimate stays within a factor 2 of the peak memory a search really takes."""
    a, b = random_dots((128, 128), seed=1), random_dots((128, 128), seed=2)
    estimate, _ = match_work((128, 128), 1, density=float(a.mean()), max_shift=5,
                             max_rotation=4.0)
    tracemalloc.start()
    match(a, b, max_shift=5, max_rotation=4.0)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert 0.5 < estimate / peak < 2.0, (estimate, peak)


def test_a_stage_function_takes_layers_made_without_a_viewer():
    from napari_moire._napari.convert import convert_to_dots

    image = Image(np.linspace(0, 1, 64 * 80).reshape(64, 80) ** 2, name="ramp",
                  scale=(2.0, 0.5))
    out = convert_to_dots(image, method="random", density=0.1, seed=3)
    data, meta, kind = out.layers[0]
    assert kind == "image" and meta["name"] == "ramp dots" and data.dtype == bool
    assert tuple(meta["scale"]) == (2.0, 0.5)
    np.testing.assert_array_equal(data, random_dots((64, 80), 0.1, 3))


def test_an_unusable_recorded_angle_is_fitted_instead_with_a_notice():
    from napari_moire import find_ring_centers, superimpose
    from napari_moire._napari.detect import find_centers

    dots = random_dots((128, 128), seed=1)
    image = superimpose(dots, dots, angle=3.0)
    for bad in (0.0, float("nan"), 95.0):
        layer = Image(image, name="Moiré edited",
                      metadata={"napari_moire": {"angle": bad, "center": (63.5, 63.5)}})
        out = find_centers(layer)
        np.testing.assert_array_equal(out.result.centers, find_ring_centers(image).centers)
        assert "angle" in out.notice and "fitted" in out.notice, out.notice
