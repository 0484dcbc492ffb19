"""Running a stage's steps, with or without a widget: the Qt-free part of the frame.

A stage is a generator function of plain arguments (its *steps*) that yields a
message after each step and returns a :class:`~.layers.StageOutput`.
:func:`run_steps` runs one to the end in the calling thread (the stage functions
on layers, scripts, notebooks); a dock widget runs it in a worker through
:func:`cancellable`, and the steps (or a core ``progress`` callback) call
:func:`check_cancelled` to stop at once when the user presses Cancel.
:func:`core_defaults` gives the core functions' keyword defaults, which the steps
and the widgets' fields start from.
"""

from __future__ import annotations

import contextvars
import inspect

from .layers import StageOutput

__all__ = ["Cancelled", "after_warm_up", "cancellable", "check_cancelled", "core_defaults",
           "run_steps", "warm_up_steps"]

#: The message of a run waiting for the background warm-up.
WAITING = ("waiting for the compiled loops (compiled once after an install, then loaded "
           "from numba's cache)…")


def core_defaults(func) -> dict:
    """Keyword defaults of `func`, by parameter name."""
    return {name: p.default for name, p in inspect.signature(func).parameters.items()
            if p.default is not inspect.Parameter.empty}


class Cancelled(Exception):
    """Raised inside a worker whose run was cancelled (never reaches the user)."""


_CANCEL: contextvars.ContextVar = contextvars.ContextVar("napari_moire_cancel", default=None)


def check_cancelled(*_):
    """Raise :class:`Cancelled` when the run of the calling worker was cancelled.

    Its signature fits the core's ``progress(done, total)`` callbacks, so long core
    calls stop between their own steps. Outside a widget's worker it does nothing
    (headless code runs the steps without Qt).
    """
    event = _CANCEL.get()
    if event is not None and event.is_set():
        raise Cancelled


def cancellable(event, steps, arguments):
    """`steps` run with `event` (a ``threading.Event``) as the worker thread's cancel flag.

    A generator: it yields the messages of ``steps(**arguments)`` and returns its
    output; once `event` is set, the next step boundary or :func:`check_cancelled`
    raises :class:`Cancelled`.
    """
    generator = steps(**arguments)
    while True:
        # the flag is the thread's only while a step runs: a generator has no context
        # of its own, and a pool thread runs other work between the steps and after
        token = _CANCEL.set(event)
        try:
            check_cancelled()
            message = next(generator)
        except StopIteration as stop:
            return stop.value
        finally:
            _CANCEL.reset(token)
        yield message


def warm_up_steps(names) -> int:
    """How many messages :func:`after_warm_up` adds for the core functions `names`: two
    while their background warm-up runs (:data:`WAITING`, then the outcome), one when it
    failed (that the run compiles them itself), else none."""
    from .._compiled import background_warm_up

    warming = background_warm_up()
    if not warming.ready(names):
        return 2
    return int(warming.failure(names) is not None)


def after_warm_up(steps, names, **arguments):
    """`steps` with `arguments`, once the background warm-up of the compiled loops of the
    core functions `names` ended.

    A generator: while :func:`napari_moire._compiled.background_warm_up` of one of
    `names` runs, it yields :data:`WAITING` and then waits, calling
    :func:`check_cancelled` every 0.1 s, so Cancel ends a run that waits; a loop
    compiled meanwhile in the run itself would hold it for seconds (one call, which
    nothing can interrupt). The wait is bounded (``_compiled.WARM_UP_TIMEOUT`` per
    function): when the warm-up failed, hung or could not start, the run says so and
    compiles the loops itself (the first run that ends does: later ones say nothing).
    """
    from .._compiled import background_warm_up

    warming = background_warm_up()
    if not warming.ready(names):
        yield WAITING
        while not warming.wait(names, 0.1):
            check_cancelled()
        failure = warming.failure(names)
        yield "compiled loops ready" if failure is None else _compiling_here(failure)
    elif warming.failure(names) is not None:
        yield _compiling_here(warming.failure(names))
    output = yield from steps(**arguments)
    warming.compiled_here(names)
    return output


def _compiling_here(failure: str) -> str:
    return (f"{failure}: compiling the loops in this run (tens of seconds, once after an "
            "install; Cancel takes effect after it)")


def run_steps(steps) -> StageOutput:
    """Run a steps generator to the end in the calling thread; return its output."""
    while True:
        try:
            next(steps)
        except StopIteration as stop:
            return stop.value
