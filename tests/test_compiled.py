"""The compiled loops' home: a Ctrl-C during a loop's call (its compilation) is not lost."""

import signal
import sys
from pathlib import Path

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


# -- the warm-up ------------------------------------------------------------------------------
#: In a fresh process: for each function, calls as users make them (other sizes, dtypes, RGB,
#: maps of several blocks, options left at their defaults) after the warm-up of that function
#: alone, in fresh ``_kernels`` modules (their loops loaded from numba's cache, none from
#: another function's warm-up); print the loops that compiled a new variant for the calls.
CALLS_AFTER_WARM_UP = r"""
import json
import sys

import numpy as np
from numba.core.dispatcher import Dispatcher

import napari_moire as m
from napari_moire._compiled import WARM_UPS, kernels, warm_up
from napari_moire.synthetic import random_dot_stereo_pair

dots = random_dot_stereo_pair((512, 384), 3.2, seed=5)
gray = m.textured_stereo_pair((300, 400), 4.3, seed=2)
gray8 = tuple((image * 255).astype(np.uint8) for image in gray)
rgb = tuple(np.stack([image] * 3, axis=-1) for image in gray8)
moire = m.Moire.from_dots(*dots, 6.0)
left, right = m.textured_stereo_pair((400, 900), 20.5, seed=1)
CALLS = {
    "to_dots": lambda: [m.to_dots(image) for image in (gray8[0], gray[0].astype(np.float32),
                                                       rgb[0])],
    "superimpose": lambda: (m.superimpose(*dots, 6.0), m.Moire.from_dots(*dots, 6.0)),
    "find_ring_centers": lambda: (m.find_ring_centers(moire.image, 2, angle=6.0),
                                  m.find_ring_centers(moire.image, 1)),
    "measure_disparity": lambda: [
        m.measure_disparity(*pair, 4.0)
        for pair in (dots, tuple(d.astype(np.uint8) for d in dots), gray, gray8,
                     tuple(g.astype(np.float32) for g in gray))],
    "match": lambda: (m.match(*gray8), m.match(*gray8, method="paper")),
    "disparity_map": lambda: (
        m.disparity_map(left, right, 64), m.disparity_map(*rgb, 32),
        m.disparity_map((left * 255).astype(np.uint8), (right * 255).astype(np.uint8), 64,
                        refine="lk")),
}
assert set(CALLS) == set(WARM_UPS), set(CALLS) ^ set(WARM_UPS)


def variants():
    return {f"{package}.{name}": len(loop.overloads)
            for package in ("napari_moire", "napari_moire.stereo")
            for name, loop in vars(kernels(package)).items() if isinstance(loop, Dispatcher)}


compiled = {}
for function, calls in CALLS.items():
    kernels.cache_clear()  # the callers look their loops up in kernels() at each call
    for package in ("napari_moire._kernels", "napari_moire.stereo._kernels"):
        sys.modules.pop(package, None)
    warm_up(function)
    before = variants()
    calls()
    after = variants()
    compiled[function] = {name: after[name] - before[name] for name in after
                          if after[name] != before[name]}
print(json.dumps(compiled))
"""


def test_each_warm_up_compiles_every_loop_its_function_needs():
    """A run waits for the warm-up of its own functions only: else its first real call
    compiles, seconds in one step that Cancel cannot split (with a cold cache this
    process would first compile them all: a minute)."""
    import json
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", CALLS_AFTER_WARM_UP], capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    compiled = json.loads(done.stdout.splitlines()[-1])
    assert compiled == dict.fromkeys(compiled, {}), compiled


def test_unknown_functions_are_refused():
    from napari_moire._compiled import background_warm_up, warm_up

    with pytest.raises(ValueError, match="choose from to_dots"):
        warm_up("disparity")
    with pytest.raises(ValueError, match="'measure'"):
        background_warm_up("measure")


def test_a_background_warm_up_is_a_process_that_ends_when_stopped(tmp_path, monkeypatch):
    """Cold, it compiles for many seconds; stopping it (at exit) ends it at once."""
    import time

    from napari_moire._compiled import _Background

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # the child's cache: empty
    warming = _Background()
    warming.start(["disparity_map"])
    warming.start(["disparity_map"])  # asked again: nothing new
    assert not warming.ready()
    assert not warming.wait(None, 1.0)
    child = warming._process
    assert child is not None and child.poll() is None
    start = time.perf_counter()
    warming.stop()
    assert warming.wait(None, 1.0) and warming.ready()
    child.wait(timeout=1.0)
    assert time.perf_counter() - start < 1.0
    warming.start(["match"])  # stopped: starts nothing
    time.sleep(0.3)
    assert warming._process in (None, child)  # (its driver may not have seen it end yet)
    assert warming.wait(None, 1.0) and warming.ready(["match"])


def test_the_slow_compile_hook_is_called_once_while_the_time_passes(monkeypatch):
    import time

    from napari_moire import _compiled

    calls = []
    monkeypatch.setattr(_compiled, "_spent", [0.0])
    monkeypatch.setattr(_compiled, "SLOW_COMPILE", 0.2)
    monkeypatch.setattr(_compiled, "on_slow_compile", lambda: calls.append(time.perf_counter()))
    slow = _holding_interrupts(lambda: time.sleep(0.5))
    start = time.perf_counter()
    slow()
    assert len(calls) == 1 and calls[0] - start < 0.4  # during the call, not after it
    slow()
    assert len(calls) == 1


def _run_with_numba_caches_refused(code: str, **environment):
    """`code` run in a fresh Python where numba can write its cache next to neither the
    sources nor the user's cache folder (a read-only install and home), without
    NUMBA_CACHE_DIR; the finished process, checked to have exited cleanly."""
    import os
    import subprocess

    refused = ("import numba.core.caching as caching\n"
               "def refuse(self): raise OSError('read-only')\n"
               "caching.InTreeCacheLocator.ensure_cache_path = refuse\n"
               "caching.UserWideCacheLocator.ensure_cache_path = refuse\n")
    env = {key: value for key, value in os.environ.items() if key != "NUMBA_CACHE_DIR"}
    done = subprocess.run([sys.executable, "-c", refused + code], capture_output=True,
                          text=True, env={**env, **environment}, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return done


def test_with_no_writable_cache_folder_the_loops_cache_in_the_temporary_one(tmp_path):
    """A read-only install and home: numba alone refuses to define a cached loop
    (RuntimeError "cannot cache function … no locator available")."""
    done = _run_with_numba_caches_refused(
        "import numpy as np, numba\n"
        "from napari_moire._compiled import kernels\n"
        "image = np.zeros((10, 10), dtype=bool); image[3, 4] = True\n"
        "print(kernels('napari_moire').count_paired(image, np.array([[5, 5]]),\n"
        "      np.array([[0, 0]]), np.array([[2, 1]])).tolist(), numba.config.CACHE_DIR)\n",
        TMPDIR=str(tmp_path))
    counts, folder = done.stdout.split()
    assert counts == "[1]" and folder.startswith(str(tmp_path))
    assert any(p.suffix == ".nbi" for p in Path(folder).rglob("*"))


def test_with_no_writable_folder_at_all_the_error_says_what_to_do(tmp_path):
    done = _run_with_numba_caches_refused(
        "import tempfile\n"
        f"tempfile.tempdir = {str(tmp_path / 'absent')!r}  # as one that cannot be written\n"
        "from napari_moire._compiled import kernels\n"
        "try:\n"
        "    kernels('napari_moire')\n"
        "except RuntimeError as exc:\n"
        "    print(exc)\n")
    assert "set NUMBA_CACHE_DIR to a writable folder" in done.stdout, done.stdout


# -- the temporary cache folder ---------------------------------------------------------------
@pytest.mark.skipif(not hasattr(__import__("os"), "getuid"), reason="POSIX user ids")
def test_the_temporary_cache_folder_is_the_users_own_or_a_new_private_one(tmp_path,
                                                                         monkeypatch):
    """numba loads code from its cache: a folder another user made or can write is refused."""
    import os
    import stat
    import tempfile

    from napari_moire._compiled import _private_folder

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    shared = tmp_path / f"napari-moire-numba-{os.getuid()}"
    assert _private_folder() == str(shared)  # made now, 0700
    info = shared.lstat()
    assert stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid()
    assert not info.st_mode & 0o077
    assert _private_folder() == str(shared)  # the same for the next process

    def refused():
        folder = _private_folder()
        assert folder != str(shared) and Path(folder).parent == tmp_path
        assert not Path(folder).stat().st_mode & 0o077  # mkdtemp's: private, this process's
        return folder

    shared.chmod(0o777)  # opened up: anyone could plant an index
    refused()
    shared.rmdir()
    (tmp_path / "elsewhere").mkdir(mode=0o700)
    shared.symlink_to(tmp_path / "elsewhere")  # a link made beforehand
    refused()
    # made by another user (here: the folder of a user id that is not the one who made it)
    other = os.getuid() + 1
    (tmp_path / f"napari-moire-numba-{other}").mkdir(mode=0o700)
    monkeypatch.setattr(os, "getuid", lambda: other)
    refused()


@pytest.mark.skipif(not hasattr(__import__("os"), "getuid"), reason="POSIX user ids")
def test_a_child_without_the_shared_temporary_cache_fails_rather_than_compile_for_nothing(
        tmp_path, monkeypatch):
    """Its own temporary folder would be removed with it: the run would compile again."""
    import os
    import sys

    from napari_moire import _compiled

    refused = ("import numba.core.caching as caching\n"
               "def refuse(self): raise OSError('read-only')\n"
               "caching.InTreeCacheLocator.ensure_cache_path = refuse\n"
               "caching.UserWideCacheLocator.ensure_cache_path = refuse\n")
    command = _compiled._Background._command(["to_dots"])
    command[command.index("-c") + 1] = refused + command[command.index("-c") + 1]
    monkeypatch.setattr(_compiled._Background, "_command", staticmethod(lambda names: command))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    (tmp_path / f"napari-moire-numba-{os.getuid()}").mkdir(mode=0o700)
    (tmp_path / f"napari-moire-numba-{os.getuid()}").chmod(0o777)  # opened up: refused
    warming = _compiled._Background()
    warming.start(["to_dots"])
    assert warming.wait(["to_dots"], 120)
    assert warming.failure(["to_dots"]) == "the background warm-up ended with exit code 1"
    assert sys.modules["napari_moire._compiled"]._PER_PROCESS_CACHE  # this process: may


# -- the background warm-up's child -----------------------------------------------------------
def _child_says(monkeypatch, code: str):
    """A :class:`_Background` whose child is ``python -c code`` (names as its arguments)."""
    import sys

    from napari_moire._compiled import _Background

    monkeypatch.setattr(_Background, "_command",
                        staticmethod(lambda names: [sys.executable, "-c", code, *names]))
    return _Background()


def test_a_function_warmed_up_in_this_process_starts_no_child(monkeypatch):
    """Its loops are in this process's memory (the widget tests warm up every function
    first, so no widget of theirs starts a child and waits for it)."""
    from napari_moire import _compiled

    warming = _child_says(monkeypatch, "import time; time.sleep(60)")
    monkeypatch.setattr(_compiled, "_BACKGROUND", warming)
    monkeypatch.setattr(_compiled, "_WARMED", set())
    _compiled.warm_up("to_dots")
    assert _compiled.background_warm_up("to_dots") is warming
    assert warming.ready() and warming._process is None
    _compiled.background_warm_up("match")  # not warmed up here: its child starts
    try:
        assert not warming.ready(["match"]) and warming.ready(["to_dots"])
    finally:
        warming.stop()


def test_a_run_waits_for_its_own_functions_and_a_hung_child_is_ended(monkeypatch):
    import time

    from napari_moire import _compiled

    monkeypatch.setattr(_compiled, "WARM_UP_TIMEOUT", 3.0)
    warming = _child_says(monkeypatch, "import time; print('to_dots', flush=True); "
                                       "time.sleep(60)")
    start = time.perf_counter()
    warming.start(["to_dots", "match"])
    assert warming.wait(["to_dots"], 10) and warming.failure(["to_dots"]) is None
    assert time.perf_counter() - start < 2.5  # not after the other one
    assert not warming.ready(["match"]) and not warming.ready()
    child = warming._process
    assert warming.wait(["match"], 10)
    assert 3.0 <= time.perf_counter() - start < 6.0
    assert warming.failure(["match"]) == "the background warm-up took over 3 s for match"
    assert child.poll() is not None  # killed
    assert warming.failure(["to_dots"]) is None and warming.ready()


def test_the_functions_a_run_waits_for_go_first_in_the_next_child(monkeypatch):
    warming = _child_says(monkeypatch, "import sys, time\n"
                                       "for name in sys.argv[1:]:\n"
                                       "    time.sleep(0.5); print(name, flush=True)")
    warming.start(["to_dots"])
    warming.start(["match", "superimpose", "disparity_map"])  # queued behind it
    assert warming.wait(["disparity_map"], 10)  # to_dots, then disparity_map
    assert warming.ready(["to_dots"]) and not warming.ready(["match"])
    assert not warming.ready(["superimpose"])
    assert warming.wait(None, 10) and warming.failure(["match", "superimpose"]) is None


def test_a_failed_or_impossible_child_leaves_the_loops_to_the_run(monkeypatch, tmp_path):
    import sys

    from napari_moire import _compiled

    warming = _child_says(monkeypatch, "import sys; sys.exit(3)")
    warming.start(["match"])
    assert warming.wait(["match"], 10)
    assert warming.failure(["to_dots", "match"]) == "the background warm-up ended with exit code 3"
    warming.start(["match"])  # failed: not tried again
    assert warming.ready() and warming._process is None
    # a frozen application (napari's bundle), or Python embedded in another program
    monkeypatch.undo()
    monkeypatch.setattr(sys, "frozen", True, raising=False)
    assert _compiled._interpreter() is None
    monkeypatch.setattr(sys, "frozen", False)
    program = tmp_path / "napari"
    program.write_text("")
    monkeypatch.setattr(sys, "executable", str(program))
    assert _compiled._interpreter() is None
    warming = _compiled._Background()
    warming.start(["match"])
    assert warming.wait(["match"], 10)
    assert "no Python interpreter to start" in warming.failure(["match"])


def test_the_child_does_not_import_modules_from_the_working_folder(tmp_path, monkeypatch):
    """``python -c`` puts the working folder first on sys.path: a numba.py there would run."""
    from napari_moire._compiled import _Background

    for name in ("numba", "numpy", "napari_moire"):
        (tmp_path / f"{name}.py").write_text(
            f"open({str(tmp_path / 'imported')!r}, 'a').write({name!r})\n")
    monkeypatch.chdir(tmp_path)
    warming = _Background()
    warming.start(["match"])
    assert warming.wait(["match"], 300)
    assert warming.failure(["match"]) is None
    assert not (tmp_path / "imported").exists()


def test_the_child_exits_cleanly():
    """Its pipe-watching thread must not abort the interpreter's exit ("Fatal Python error:
    could not acquire lock for stdin", SIGABRT: a core dump or crash report per child)."""
    import subprocess

    from napari_moire._compiled import _Background

    child = subprocess.Popen(_Background._command(["match"]), stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        said = child.stdout.read()  # to its end: stdin stays open meanwhile
        errors = child.stderr.read()
        assert child.wait(60) == 0, errors[-2000:]
    finally:
        child.kill()
        child.stdin.close()
    assert said == "match\n" and "Fatal" not in errors


def _ended(pid: int) -> bool:
    """Whether process `pid` ended (gone, or a zombie its new parent has not reaped)."""
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] == "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="looks the child up with os.kill(pid, 0) and /proc (Linux)")
def test_the_child_ends_when_its_parent_is_killed(tmp_path):
    """No atexit runs in a killed napari: the child sees its stdin pipe close."""
    import os
    import signal
    import subprocess
    import sys
    import time

    parent = subprocess.Popen(
        [sys.executable, "-c",
         "import time\n"
         "from napari_moire._compiled import _BACKGROUND, background_warm_up\n"
         "background_warm_up('disparity_map')\n"
         "while _BACKGROUND._process is None: time.sleep(0.01)\n"
         "print(_BACKGROUND._process.pid, flush=True)\n"
         "time.sleep(600)\n"],
        env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)},  # empty: compiling a while
        stdout=subprocess.PIPE, text=True)
    child = None
    try:
        child = int(parent.stdout.readline())
        time.sleep(1.5)  # the child is importing numba, compiling
        assert not _ended(child)
        parent.kill()
        parent.wait(5)
        end = time.perf_counter() + 5
        while time.perf_counter() < end and not _ended(child):
            time.sleep(0.05)
        assert _ended(child), "the warm-up's child outlived its killed parent"
    finally:
        parent.kill()
        if child is not None:
            try:
                os.kill(child, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_a_run_says_it_waits_and_compiles_itself_when_the_warm_up_failed(monkeypatch):
    """The messages (and so the progress steps) a widget's run adds for the warm-up."""
    from napari_moire import _compiled
    from napari_moire._napari.steps import WAITING, after_warm_up, run_steps, warm_up_steps

    def steps(value):
        yield "the work"
        return value

    def messages(names):
        generator, said = after_warm_up(steps, names, value=7), []
        while True:
            try:
                said.append(next(generator))
            except StopIteration as stop:
                assert stop.value == 7
                return said

    warming = _child_says(monkeypatch, "import sys, time; time.sleep(0.5); "
                                       "print(sys.argv[1], flush=True); sys.exit(1)")
    monkeypatch.setattr(_compiled, "_BACKGROUND", warming)
    warming.start(["to_dots", "match"])
    assert warm_up_steps(["to_dots"]) == 2 and warm_up_steps([]) == 0
    assert messages(["to_dots"]) == [WAITING, "compiled loops ready", "the work"]
    assert warming.wait(None, 10)
    counted = warm_up_steps(["match"])
    failed = messages(["match", "to_dots"])
    assert counted == len(failed) - 1 == 1
    assert failed[0].startswith("the background warm-up ended with exit code 1: compiling "
                                "the loops in this run")
    # that run compiled them: the next ones say nothing of it (not on every run)
    assert messages(["match"]) == ["the work"] and warm_up_steps(["match"]) == 0
    assert messages(["to_dots"]) == ["the work"] and warm_up_steps(["to_dots"]) == 0
    assert run_steps(after_warm_up(steps, ["to_dots"], value=7)) == 7
