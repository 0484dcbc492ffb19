"""The compiled loops (numba), imported on first use, with Ctrl-C held while they run.

Loading numba costs a noticeable part of a second that ``import napari_moire``
(and the CLI's ``--help``) need not pay, so the ``_kernels`` modules are imported
by :func:`kernels` when a computation first needs them.

A loop's first call compiles it (or loads it from numba's cache), and the compiler
calls back into Python through ctypes, which swallows an exception raised there: a
Ctrl-C that lands in that window would be lost and the work would go on. So in
the main thread a loop runs with SIGINT held, and a Ctrl-C that arrived meanwhile
is raised again when it returns (nopython code does not see signals anyway).
"""

from __future__ import annotations

import signal
import threading
from functools import cache
from importlib import import_module

__all__ = ["kernels"]


class _HeldInterrupts:
    """A ``_kernels`` module whose loops run with Ctrl-C held (see the module's notes)."""

    def __init__(self, module):
        self._module = module
        self._loops = {}

    def __getattr__(self, name: str):
        loop = self._loops.get(name)
        if loop is None:
            loop = self._loops[name] = _holding_interrupts(getattr(self._module, name))
        return loop


def _holding_interrupts(loop):
    def call(*args):
        if (threading.current_thread() is not threading.main_thread()
                or signal.getsignal(signal.SIGINT) is None):
            return loop(*args)
        held = []
        previous = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
        try:
            return loop(*args)
        finally:
            signal.signal(signal.SIGINT, previous)
            if held:
                signal.raise_signal(signal.SIGINT)  # as if it came now: the usual handler

    call.__name__ = call.__qualname__ = getattr(loop, "__name__", "loop")
    call.__doc__ = getattr(loop, "__doc__", None)
    return call


@cache
def kernels(package: str) -> _HeldInterrupts:
    """The ``_kernels`` module of `package` (``napari_moire`` or a subpackage)."""
    return _HeldInterrupts(import_module("._kernels", package))
