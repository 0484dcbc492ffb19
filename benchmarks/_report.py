"""Shared helpers for the benchmark scripts: machine facts, timing, and docs/benchmarks.md.

Each script owns one section of ``docs/benchmarks.md``, delimited by
``<!-- begin NAME -->`` / ``<!-- end NAME -->``, and rewrites only that section,
so the scripts can run in any order.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import os
import platform
import re
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "docs" / "benchmarks.md"
ORL_DIR = ROOT.parent / "shared" / "datasets" / "orl_faces"

_HEADER = """# Benchmarks

Written by the scripts in `benchmarks/` (each rewrites its own section; run
`python benchmarks/run_all.py` for all of them). Peers run in the same process,
in the same run, on the same inputs. The machines are shared and noisy: times are
medians of repeats and are best read as ratios to the peers in the same table.
"""


def machine() -> str:
    """One line describing the machine and the library versions that matter."""
    import cv2
    import numpy
    import scipy
    import skimage

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"numpy {numpy.__version__}, scipy {scipy.__version__}, "
        f"scikit-image {skimage.__version__}, OpenCV {cv2.__version__}"
    )


def median_time(fn, repeats: int = 5, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in seconds over `repeats` runs after `warmup`."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def table(header: list[str], rows: list[list]) -> str:
    """A Markdown table; floats are printed as given (format them before)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def write_section(name: str, title: str, body: str) -> None:
    """Replace (or append) section `name` of docs/benchmarks.md with `body`."""
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    block = (
        f"<!-- begin {name} -->\n## {title}\n\n"
        f"_Run {stamp} by `benchmarks/{name}.py` on: {machine()}._\n\n"
        f"{body.strip()}\n<!-- end {name} -->"
    )
    with open(REPORT.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        text = REPORT.read_text(encoding="utf-8") if REPORT.exists() else _HEADER
        pattern = re.compile(
            rf"<!-- begin {re.escape(name)} -->.*?<!-- end {re.escape(name)} -->", re.S
        )
        if pattern.search(text):
            text = pattern.sub(lambda _: block, text)
        else:
            text = text.rstrip() + "\n\n" + block + "\n"
        REPORT.write_text(text, encoding="utf-8")
    print(f"wrote section '{name}' of {REPORT}")
