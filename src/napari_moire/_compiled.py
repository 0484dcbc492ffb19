"""The compiled loops (numba), imported on first use, with Ctrl-C held while they compile.

Loading numba costs a noticeable part of a second that ``import napari_moire``
(and the CLI's ``--help``) need not pay, so the ``_kernels`` modules are imported
by :func:`kernels` when a computation first needs them.

A loop's first call with new argument types compiles it (or loads it from numba's
cache), and the compiler calls back into Python through ctypes, which swallows an
exception raised there: a Ctrl-C that lands in that window would be lost and the
work would go on. So in the main thread a loop compiles with SIGINT held, and a
Ctrl-C that arrived meanwhile is raised again when it is done. The compiled calls
themselves go straight to numba's dispatcher (nopython code does not see signals
anyway): holding SIGINT around each of them cost two ``signal.signal`` calls per
call, a tenth of a small measurement.
"""

from __future__ import annotations

import signal
import threading
from functools import cache
from importlib import import_module

__all__ = ["kernels"]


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
def kernels(package: str):
    """The ``_kernels`` module of `package` (``napari_moire`` or a subpackage), its loops
    compiling with Ctrl-C held (see the module's notes)."""
    from numba.core.dispatcher import Dispatcher

    module = import_module("._kernels", package)
    for loop in vars(module).values():
        if isinstance(loop, Dispatcher):
            # numba's dispatcher calls this (looked up on the instance) when no compiled
            # version fits the arguments, and only then.
            loop._compile_for_args = _holding_interrupts(loop._compile_for_args)
    return module
