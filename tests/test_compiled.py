"""The compiled loops' home: a Ctrl-C during a loop's call (its compilation) is not lost."""

import signal

import pytest

from napari_moire._compiled import _holding_interrupts, kernels


def _swallowing():
    # what numba's compiler does to an exception raised in its ctypes callbacks
    try:
        signal.raise_signal(signal.SIGINT)
        sum(range(1000))  # the handler runs at a bytecode boundary in here
    except KeyboardInterrupt:
        pass
    return "done"


@pytest.fixture
def default_ctrl_c():
    """Python's own SIGINT handler for the test (an earlier test's library may have
    installed another), the previous one restored afterwards."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_a_ctrl_c_swallowed_inside_a_loop_is_raised_when_it_returns(default_ctrl_c):
    assert _swallowing() == "done"  # unheld, the Ctrl-C is lost
    with pytest.raises(KeyboardInterrupt):
        _holding_interrupts(_swallowing)()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_the_loops_keep_their_names_and_are_wrapped_once():
    loop = kernels("napari_moire").count_paired
    assert loop.__name__ == "count_paired"
    assert loop is kernels("napari_moire").count_paired


def test_only_a_compilation_holds_ctrl_c(monkeypatch):
    import numpy as np

    from napari_moire import _compiled

    loop = kernels("napari_moire").count_paired
    image = np.zeros((10, 10), dtype=bool)
    image[3, 4] = True
    args = (image, np.array([[5, 5]]), np.array([[0, 0]]), np.array([[2, 1]]))
    assert loop(*args).tolist() == [1]  # compiled (or loaded) now
    calls, original = [], signal.signal

    def spy(*a):
        calls.append(a)
        return original(*a)

    monkeypatch.setattr(_compiled.signal, "signal", spy)
    loop(*args)
    assert calls == []  # a compiled call goes straight to numba
    loop._compile_for_args(*args)  # where numba compiles: SIGINT held, then restored
    assert [a[0] for a in calls] == [signal.SIGINT, signal.SIGINT]
