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

Compiling is slow the first time only: numba caches what it compiled on disk, in
the first of these it can write: ``$NUMBA_CACHE_DIR``; the package's ``__pycache__``
folders; numba's folder in the user's cache folder; else (a read-only install and
home, where numba would refuse to define a cached loop) :func:`_private_folder` of
the temporary folder. A later process loads it in a fraction of a second
(``benchmarks/bench_first_run.py``).
:func:`warm_up` is the one place that compiles the loops a core function needs, by
calling it on small inputs; the dock widgets run it in a child process when they
open (:func:`background_warm_up`): a compilation cannot be interrupted, holds
numba's compiler lock and, in a thread, would share the interpreter with napari,
while a process compiles on its own core and is simply ended when napari closes
(or dies). A run waits for its own functions' warm-up (and for the child compiling
before theirs, if one is), at most :data:`WARM_UP_TIMEOUT` seconds per function.
"""

from __future__ import annotations

import atexit
import os
import queue
import re
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
from functools import cache
from importlib import import_module
from pathlib import Path

import numpy as np

__all__ = ["WARM_UPS", "background_warm_up", "kernels", "warm_up"]

#: Called once (in a timer's thread, without arguments) when this process has spent
#: :data:`SLOW_COMPILE` seconds compiling loops: the CLI then says why it is slow.
on_slow_compile = None
SLOW_COMPILE = 2.0
_spent = [0.0]  # seconds spent compiling (or loading compiled) loops so far


def _watch():
    """A started timer that calls :data:`on_slow_compile` when the time spent compiling
    reaches :data:`SLOW_COMPILE`, or None (no hook, or it has been called)."""
    if on_slow_compile is None or _spent[0] >= SLOW_COMPILE:
        return None
    timer = threading.Timer(SLOW_COMPILE - _spent[0], on_slow_compile)
    timer.daemon = True
    timer.start()
    return timer


def _holding_interrupts(loop):
    def call(*args):
        timer, start = _watch(), time.perf_counter()
        try:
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
        finally:
            _spent[0] += time.perf_counter() - start
            if timer is not None:
                timer.cancel()

    call.__name__ = call.__qualname__ = getattr(loop, "__name__", "loop")
    call.__doc__ = getattr(loop, "__doc__", None)
    return call


def _private_folder() -> str:
    """A folder of the temporary directory that only this user can write, for numba's cache.

    The same for every process of the user (``napari-moire-numba-<uid>``, made with mode
    0700) when it is a real folder (no link) owned by the user that no one else can
    enter; else (someone made it first, it was opened up, or the platform has no user
    ids) a new private folder for this process, removed at exit. numba loads code from
    its cache (pickled index files), so a folder others can write would let them plant it.
    """
    if hasattr(os, "getuid"):
        folder = os.path.join(tempfile.gettempdir(), f"napari-moire-numba-{os.getuid()}")
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
        except OSError:
            folder = None
        if folder is not None and _is_private(folder):
            return folder
    if not _PER_PROCESS_CACHE:
        raise OSError("no temporary cache folder shared with the process that started this one")
    folder = tempfile.mkdtemp(prefix="napari-moire-numba-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


#: Whether :func:`_private_folder` may give a folder of this process alone. Not in the
#: background warm-up's child: what it compiled there would be removed with it, and the
#: run it was for would compile it all again, uncancellably, after "compiled loops ready";
#: so the child fails, and the run says it compiles the loops itself.
_PER_PROCESS_CACHE = True


def _is_private(folder: str) -> bool:
    """Whether `folder` is a folder (not a link to one) of this user, closed to the others."""
    info = os.lstat(folder)
    return (stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid()
            and not info.st_mode & 0o077)


def _cache_in_temp() -> None:
    """numba's cache in :func:`_private_folder`: the package's folder and the user's cache
    folder are read-only (a shared install, a container), where numba would refuse to
    define a cached loop at all."""
    import numba

    try:
        numba.config.CACHE_DIR = _private_folder()
    except OSError as exc:  # no writable temporary folder either
        raise RuntimeError(
            "numba can write the compiled loops' cache nowhere (the install, the user's "
            f"cache folder and the temporary folder are read-only: {exc}); set "
            "NUMBA_CACHE_DIR to a writable folder") from exc


@cache
def kernels(package: str):
    """The ``_kernels`` module of `package` (``napari_moire`` or a subpackage), its loops
    compiling with Ctrl-C held (see the module's notes)."""
    from numba.core.dispatcher import Dispatcher

    try:
        module = import_module("._kernels", package)
    except RuntimeError as exc:  # numba found no folder it can write its cache to
        if "no locator available" not in str(exc):
            raise
        _cache_in_temp()
        module = import_module("._kernels", package)
    for loop in vars(module).values():
        if isinstance(loop, Dispatcher):
            # numba's dispatcher calls this (looked up on the instance) when no compiled
            # version fits the arguments, and only then.
            loop._compile_for_args = _holding_interrupts(loop._compile_for_args)
    return module


def _pairs():
    """A random-dot pair and a textured gray pair, 128², disparity 2.5 px."""
    from .stereo import textured_stereo_pair
    from .synthetic import random_dot_stereo_pair

    return (random_dot_stereo_pair((128, 128), 2.5, seed=0),
            textured_stereo_pair((128, 128), 2.5, seed=0))


def _to_dots():
    from .dots import DOT_METHODS, to_dots

    gray = _pairs()[1][0]
    for method in DOT_METHODS:
        to_dots(gray, method)
    to_dots(gray, average=3, equalize=True)


def _superimpose():
    from .superimpose import Moire

    _to_dots()
    Moire.from_dots(*_pairs()[0], 5.0)


def _find_ring_centers():
    from .hough import IMAGE_ESTIMATORS, find_ring_centers
    from .superimpose import Moire

    moire = Moire.from_dots(*_pairs()[0], 5.0)
    for estimator in IMAGE_ESTIMATORS:
        find_ring_centers(moire.image, 1, angle=5.0, estimator=estimator)
    find_ring_centers(moire.image, 1)  # the rotation unknown
    find_ring_centers(moire.image, 2, angle=5.0)  # the dots a first centre left (k-d tree)


def _measure_disparity():
    from .disparity import measure_disparity
    from .hough import ESTIMATORS

    dots, gray = _pairs()
    for estimator in ESTIMATORS:
        measure_disparity(*dots, estimator=estimator)
    measure_disparity(*gray)
    labels = np.zeros((128, 128), dtype=np.int32)
    labels[64:] = 1
    measure_disparity(*dots, labels=labels)


def _match():
    from .matching import METHODS, match

    gray = _pairs()[1]
    for method in METHODS:
        match(*gray, method=method)


def _disparity_map():
    from .stereo import REFINEMENTS, disparity_map, textured_stereo_pair

    left, right = textured_stereo_pair((128, 192), 14.4, seed=7)
    for refine in REFINEMENTS:  # in one block, and in four (their views are not contiguous)
        disparity_map(left, right, 31, refine=refine)
        disparity_map(left, right, 31, refine=refine, block=64)


#: The core functions whose loops :func:`warm_up` compiles, each by calls on small inputs
#: that take the paths of real ones (every estimator, method and refinement a widget offers).
WARM_UPS = {"to_dots": _to_dots, "superimpose": _superimpose,
            "find_ring_centers": _find_ring_centers, "measure_disparity": _measure_disparity,
            "match": _match, "disparity_map": _disparity_map}


def _check(functions) -> None:
    unknown = [name for name in functions if name not in WARM_UPS]
    if unknown:
        raise ValueError(f"no warm-up for {', '.join(map(repr, unknown))}; choose from "
                         f"{', '.join(WARM_UPS)}")


def warm_up(*functions: str) -> None:
    """Compile (or load from numba's cache) the loops the named core functions need.

    Parameters
    ----------
    *functions : str
        Names of :data:`WARM_UPS` (``"measure_disparity"``, ``"disparity_map"``, …);
        none: all of them.

    Notes
    -----
    The first call after an install compiles, tens of seconds for all of them; later
    processes load the compiled code from the cache (see the module's notes).
    """
    _check(functions)
    for name in functions or WARM_UPS:
        WARM_UPS[name]()
        _WARMED.add(name)


#: The functions warmed up in this process (its loops are compiled in its memory).
_WARMED: set[str] = set()

#: Seconds a background warm-up may spend on one function (its child reports each one as
#: it ends) before it is ended and the runs needing the rest compile in their own process.
#: Cold, one function takes 13–22 s on a 2-core machine (``benchmarks/bench_first_run.py``).
WARM_UP_TIMEOUT = 120.0

#: The child's program (``python -P -c``: not the working folder first on ``sys.path``,
#: where a ``numba.py`` would be imported instead). It ends when its stdin closes (the
#: parent exited or was killed) and prints each function's name when it is warmed up.
_CHILD = """\
import os, sys, threading


def orphaned():  # the raw fd: a buffered read would hold a lock that aborts the exit
    while os.read(sys.stdin.fileno(), 4096):
        pass
    os._exit(1)


threading.Thread(target=orphaned, daemon=True).start()
if {folder!r} not in sys.path:
    sys.path.insert(0, {folder!r})
from napari_moire import _compiled
from napari_moire._compiled import warm_up

_compiled._PER_PROCESS_CACHE = False

for name in sys.argv[1:]:
    warm_up(name)
    print(name, flush=True)
"""


def _interpreter() -> str | None:
    """``sys.executable`` if it is a Python interpreter that can run the child, else None:
    a frozen application (PyInstaller, napari's bundle) or a program embedding Python
    (there it is the program itself, which a ``-c`` would start again)."""
    executable = sys.executable
    if (getattr(sys, "frozen", False) or not executable or not os.path.isfile(executable)
            or not re.match(r"(python|pypy)", Path(executable).name.lower())):
        return None
    return executable


class _Background:
    """The warm-ups of this process, one child process at a time (two compiling the same
    loop would race on numba's cache files), driven by a daemon thread that reads what
    the child reports: each function is ready as soon as its own warm-up ended, so work
    waits for its functions (:meth:`wait`; those not in the running child go first in
    the next one, which starts when it ends).

    A child that fails, or reports nothing for :data:`WARM_UP_TIMEOUT` seconds (it is
    then killed), leaves its remaining functions to the work itself, which compiles them
    in its process (:meth:`failure` says why)."""

    def __init__(self):
        self._changed = threading.Condition()
        self._wanted: list[str] = []
        self._ended: set[str] = set()
        self._failed: dict[str, str] = {}
        self._process = None
        self._driving = False
        self._stopped = False

    def start(self, names) -> None:
        with self._changed:
            self._wanted += [name for name in names if name not in self._wanted]
            if self._driving or self._stopped or self.ready():
                return
            self._driving = True
        threading.Thread(target=self._drive, name="napari-moire warm-up", daemon=True).start()

    @staticmethod
    def _command(names) -> list[str] | None:
        """The child's command line, or None when this process has no interpreter to start."""
        executable = _interpreter()
        if executable is None:
            return None
        folder = str(Path(__file__).resolve().parents[1])  # this very package, not another
        return [executable, "-P", "-c", _CHILD.format(folder=folder), *names]

    def _drive(self) -> None:
        while True:
            with self._changed:
                names = [name for name in self._wanted
                         if name not in self._ended and name not in self._failed]
                if not names or self._stopped:
                    self._driving = False
                    self._changed.notify_all()
                    return
                command = self._command(names)
                try:
                    if command is None:
                        raise OSError("no Python interpreter to start (a frozen or embedded "
                                      f"application: {sys.executable or 'none'})")
                    self._process = subprocess.Popen(
                        command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                        stderr=subprocess.DEVNULL, text=True)
                except OSError as exc:
                    self._failed.update(dict.fromkeys(
                        names, f"the background warm-up could not start: {exc}"))
                    continue
                process = self._process
            self._follow(process, names)

    def _follow(self, process, names) -> None:
        """Mark `names` ready as `process` reports them; the rest failed when it ends."""
        lines = queue.SimpleQueue()

        def read():
            for line in process.stdout:
                lines.put(line.strip())
            lines.put(None)

        threading.Thread(target=read, daemon=True).start()
        waiting, reason = list(names), None
        while waiting:
            try:
                line = lines.get(timeout=WARM_UP_TIMEOUT)
            except queue.Empty:
                process.kill()
                reason = f"took over {WARM_UP_TIMEOUT:g} s for {waiting[0]}"
                break
            if line is None:
                reason = f"ended with exit code {process.wait()}"
                break
            if line in waiting:
                waiting.remove(line)
                with self._changed:
                    self._ended.add(line)
                    self._changed.notify_all()
        try:
            process.wait(WARM_UP_TIMEOUT)  # it has nothing more to do
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        process.stdin.close()
        process.stdout.close()
        with self._changed:
            self._failed.update(dict.fromkeys(waiting, f"the background warm-up {reason}"))
            self._process = None
            self._changed.notify_all()

    def _pending(self, names) -> set[str]:
        names = set(self._wanted) if names is None else set(names) & set(self._wanted)
        return set() if self._stopped else names - self._ended - set(self._failed)

    def ready(self, names=None) -> bool:
        """Whether no warm-up of `names` (None: of any function) is waiting or running."""
        with self._changed:
            return not self._pending(names)

    def wait(self, names=None, timeout: float | None = None) -> bool:
        """Wait up to `timeout` seconds (None: until it ends, at most
        :data:`WARM_UP_TIMEOUT` per function) for :meth:`ready`; return it. `names` not
        started yet go first in the next child."""
        with self._changed:
            if names is not None:
                first = [name for name in self._wanted if name in names]
                self._wanted = first + [name for name in self._wanted if name not in first]
            return self._changed.wait_for(lambda: not self._pending(names), timeout)

    def failure(self, names) -> str | None:
        """Why the warm-up of one of `names` did not happen (their work compiles them
        itself), or None."""
        with self._changed:
            return next((self._failed[name] for name in names if name in self._failed), None)

    def compiled_here(self, names) -> None:
        """The work compiled the loops of `names` whose warm-up failed: no later work
        says it compiles them (their failure is reported once)."""
        with self._changed:
            for name in names:
                if self._failed.pop(name, None) is not None:
                    self._ended.add(name)

    def stop(self) -> None:
        """End the running child and start no other (at exit: nothing waits for one)."""
        with self._changed:
            self._stopped = True
            if self._process is not None:
                self._process.terminate()
            self._changed.notify_all()


_BACKGROUND = _Background()
atexit.register(_BACKGROUND.stop)


def background_warm_up(*functions: str) -> _Background:
    """Start :func:`warm_up` of `functions` in a child process; return the handle
    (``.ready(names)``, ``.wait(names, timeout)``, ``.failure(names)``) shared by the
    whole process.

    A name already warmed up (or warming up) in this process starts nothing; so
    ``background_warm_up()`` only gives the handle. Where ``sys.executable`` is no
    Python interpreter (a frozen application) nothing starts and
    ``.failure(names)`` says so.
    """
    _check(functions)
    _BACKGROUND.start([name for name in functions if name not in _WARMED])
    return _BACKGROUND
