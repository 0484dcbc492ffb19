"""``napari-moire gui`` without a display: one line that says so, exit 2 (no Qt needed)."""

import subprocess
import sys

import pytest

from napari_moire._napari.launch import NO_DISPLAY, check_display


def test_check_display():
    with pytest.raises(RuntimeError, match="no display"):
        check_display({}, "linux")
    check_display({"DISPLAY": ":0"}, "linux")
    check_display({"WAYLAND_DISPLAY": "wayland-0"}, "linux")
    check_display({"QT_QPA_PLATFORM": "offscreen"}, "linux")
    check_display({}, "darwin")
    check_display({}, "win32")


def test_gui_without_a_display_says_so(tmp_path):
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), "PYTHONPATH": ":".join(sys.path)}
    done = subprocess.run([sys.executable, "-m", "napari_moire.cli", "gui"], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert NO_DISPLAY in done.stderr and "xcb" not in done.stderr
    assert "Traceback" not in done.stderr
