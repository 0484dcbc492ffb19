#!/usr/bin/env bash
# The main job, headless: install napari-moire (core only) and run its demo on the
# bundled samples. Prints true vs measured disparities, writes napari-moire-demo/moire_demo.png.
source "$(dirname "$0")/_env.sh"
"$VENV_PY" -m pip install -q .
.venv/bin/napari-moire demo --out napari-moire-demo --force "$@"
