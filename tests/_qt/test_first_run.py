"""A fresh install's first run: the compiled loops compile (tens of seconds) in a child
process while the widget is usable; Cancel and closing napari do not wait for them.

The run happens in a process of its own whose numba cache is an empty folder, as on
a machine that never ran napari-moire (this test process has long compiled them).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from napari_moire._napari.steps import WAITING

SCRIPT = r"""
import json, sys, time

import napari
from qtpy.QtWidgets import QApplication

from napari_moire import _compiled
from napari_moire._qt.stereo import StereoWidget
from napari_moire.stereo import textured_stereo_pair

viewer = napari.Viewer(show=False)
left, right = textured_stereo_pair((192, 384), 14.4, seed=1)
viewer.add_image(left, name="left")
viewer.add_image(right, name="right")
app = QApplication.instance()


def pump(seconds, until=lambda: False):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end and not until():
        app.processEvents()
        time.sleep(0.01)


widget = StereoWidget(viewer)
steps, finished = [], []
worker = widget.run()
worker.yielded.connect(steps.append)
worker.finished.connect(lambda: finished.append(time.perf_counter()))
pump(60, lambda: bool(steps))
pump(1.0)  # the run is well into its wait (or, without a warm-up, into a compilation)
start = time.perf_counter()
widget.cancel_button.native.click()
pump(60, lambda: bool(finished))
pump(0.2)
child = _compiled._BACKGROUND._process
result = {"steps": steps, "ended": finished[0] - start if finished else None,
          "added": "left disparity" in viewer.layers, "status": widget.status.value,
          "free": widget.run_button.enabled, "child": child.pid if child else None}
begin = time.perf_counter()
viewer.close()  # the warm-up still compiling
result["close"] = time.perf_counter() - begin
print(json.dumps(result), flush=True)
"""


def _gone(pid: int, timeout: float) -> bool:
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"),
                    reason="looks the child up with os.kill(pid, 0), which ends it on Windows")
def test_cancel_and_close_during_the_first_compilation(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
           "NAPARI_MOIRE_SETTINGS": str(tmp_path / "settings")}
    process = subprocess.Popen([sys.executable, "-c", SCRIPT], env=env, text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        line = process.stdout.readline()
        printed = time.perf_counter()
        _, errors = process.communicate(timeout=60)
        exited = time.perf_counter() - printed
    finally:
        process.kill()
    assert line, f"the script failed:\n{errors[-3000:]}"
    result = json.loads(line)
    # the run waited for the warm-up, and Cancel ended the waiting worker at once
    assert result["steps"] == [WAITING]
    assert result["ended"] is not None and result["ended"] < 1.0, result
    assert result["free"] and result["status"].startswith("cancelled")
    assert not result["added"]
    # closing napari, and then the interpreter, does not wait for the compilation
    assert result["child"] is not None, "no warm-up was running: the cache was not cold"
    assert result["close"] < 5.0
    assert exited < 5.0, f"the process took {exited:.1f} s to exit"
    assert _gone(result["child"], 5.0), "the warm-up's process outlived napari"
    assert "Traceback" not in errors and "Exception" not in errors, errors[-3000:]
