#!/usr/bin/env bash
# The whole test suite: Debian packages for Qt under Xvfb, the package with its
# test extra (a regular, non-editable install, as users get it), then pytest
# (pytest-xvfb starts a virtual display). Extra arguments go to pytest.
source "$(dirname "$0")/_env.sh"
apt_install xvfb libgl1 libglx-mesa0 libegl1 libdbus-1-3 libxkbcommon-x11-0 \
  libxcb-cursor0 libxcb-icccm4 libxcb-image0 libxcb-keysyms1 libxcb-randr0 \
  libxcb-render-util0 libxcb-shape0 libxcb-xfixes0 libxcb-xinerama0
"$VENV_PY" -m pip install -q --force-reinstall --no-deps .
"$VENV_PY" -m pip install -q ".[testing]"
unset QT_QPA_PLATFORM  # image layers need a real (virtual) display, not offscreen
"$VENV_PY" -m pytest "$@"
