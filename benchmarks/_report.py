"""Shared helpers for the benchmark scripts: machine facts, timing, and docs/benchmarks.md.

Each script owns one section of ``docs/benchmarks.md``, delimited by
``<!-- begin NAME -->`` / ``<!-- end NAME -->``, and rewrites only that section,
so the scripts can run in any order.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import hashlib
import json
import os
import platform
import re
import statistics
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
REPORT = ROOT / "docs" / "benchmarks.md"
ORL_DIR = ROOT.parent / "shared" / "datasets" / "orl_faces"

_HEADER = """# Benchmarks

Written by the scripts in `benchmarks/` (each rewrites its own section; run
`python benchmarks/run_all.py` for all of them). Peers run in the same process,
in the same run, on the same inputs. The machines are shared and noisy: times are
medians of repeats and are best read as ratios to the peers in the same table.
"""


@contextlib.contextmanager
def default_widget_settings():
    """The widgets start from their defaults: their remembered parameters go to a fresh
    folder for the run, so a script neither reads a user's (or an earlier script's)
    nor changes them."""
    with tempfile.TemporaryDirectory(prefix="napari-moire-settings-") as folder:
        previous = os.environ.get("NAPARI_MOIRE_SETTINGS")
        os.environ["NAPARI_MOIRE_SETTINGS"] = folder
        try:
            yield
        finally:
            if previous is None:
                del os.environ["NAPARI_MOIRE_SETTINGS"]
            else:
                os.environ["NAPARI_MOIRE_SETTINGS"] = previous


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
    """A Markdown table; floats are printed as given (format them before).

    A ``|`` inside a cell is escaped, so that it cannot split the cell.
    """
    def cells(row):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |"

    lines = [cells(header), "|" + "---|" * len(header)]
    lines += [cells(row) for row in rows]
    return "\n".join(lines)


PACKAGE = ROOT / "src" / "napari_moire"
#: What the numbers of a section depend on, by default: the package without its front
#: ends (widgets, CLI, samples), which cannot move a measured figure.
FRONT_ENDS = ("_qt", "_napari", "cli.py", "samples.py", "widgets.py", "_demo.py")


def core_sources() -> list[str]:
    """The package's core modules, as paths relative to the package folder."""
    return sorted(str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                  if not any(part in FRONT_ENDS for part in p.relative_to(PACKAGE).parts))


def digest(script: str, sources) -> str:
    """A short hash of a benchmark script and the package sources its figures rest on."""
    h = hashlib.sha256()
    for path in [HERE / script] + [PACKAGE / s for s in sorted(sources)]:
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:16]


README = ROOT / "README.md"


def write_section(name: str, title: str, body: str, sources=None, headlines=()) -> None:
    """Replace (or append) section `name` of docs/benchmarks.md with `body`.

    The section records a digest of its script and of `sources` (package modules,
    default :func:`core_sources`), and its `headlines` — rows ``(task, napari-moire,
    peers)`` for the README's table, which is rendered again from every section
    (:func:`render_headlines`). tests/test_docs_current.py fails when the sources
    change and the section was not written again, or when the README's table is not
    the rendering of the sections.
    """
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    stamp = _dt.datetime.now().strftime("%Y-%m-%d %H:%M")
    sources = core_sources() if sources is None else list(sources)
    block = (
        f"<!-- begin {name} -->\n## {title}\n\n"
        f"_Run {stamp} by `python benchmarks/{name}.py` on: {machine()}._\n\n"
        f"{body.strip()}\n"
        f"<!-- digest {digest(name + '.py', sources)} of {' '.join(sorted(sources))} -->\n"
        f"<!-- headlines {json.dumps([list(map(str, row)) for row in headlines])} -->\n"
        f"<!-- end {name} -->"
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
        readme = README.read_text(encoding="utf-8")
        README.write_text(_HEADLINES.sub(lambda _: render_headlines(text), readme),
                          encoding="utf-8")
    print(f"wrote section '{name}' of {REPORT} and the README's table")


_HEADLINES = re.compile(r"<!-- begin headlines -->.*?<!-- end headlines -->", re.S)


def render_headlines(report_text: str) -> str:
    """The README's table of headline figures, from every section's headlines."""
    rows = []
    for name, body in re.findall(r"<!-- begin (\S+) -->(.*?)<!-- end \1 -->", report_text,
                                 re.S):
        found = re.search(r"<!-- headlines (.*?) -->", body)
        rows += [row + [f"`benchmarks/{name}.py`"] for row in
                 (json.loads(found.group(1)) if found else [])]
    return ("<!-- begin headlines -->\n"
            + table(["task", "napari-moire", "peers (same inputs, same run)", "script"], rows)
            + "\n<!-- end headlines -->")
